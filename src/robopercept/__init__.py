"""robopercept: robot perception with one API and measured accuracy."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("robopercept")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
