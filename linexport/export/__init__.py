"""Export of linear models to files: .mat, .npz and FMI 3.0 FMUs."""

from .files import FORMAT, export, load, metadata
from .fmu import export_fmu, export_nonlinear_fmu

__all__ = ["FORMAT", "export", "export_fmu", "export_nonlinear_fmu", "load", "metadata"]
