"""Reports and figures."""

from robopercept.viz.figures import new_figure, printable, save_figure
from robopercept.viz.report import Report, Section

__all__ = ["Report", "Section", "new_figure", "printable", "save_figure"]
