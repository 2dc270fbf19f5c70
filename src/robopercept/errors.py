"""Public home of robopercept's exceptions (defined in :mod:`robopercept.core.errors`)."""

from robopercept.core.errors import *  # noqa: F403
from robopercept.core.errors import __all__  # noqa: F401
