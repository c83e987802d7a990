"""Looking at one run: particle maps (:func:`plot_run`) and VTK files for ParaView (:func:`export_vtk`)."""

from ekflow.visual.fields import PlotError, plot_run, plottable_fields, run_figure
from ekflow.visual.export import ExportError, export_vtk

__all__ = ["ExportError", "PlotError", "export_vtk", "plot_run", "plottable_fields", "run_figure"]
