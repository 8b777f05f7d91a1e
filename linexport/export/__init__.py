"""Export of linear models to files: .mat, .npz, and FMUs (FMI 2.0 and 3.0) of linear plants and mechanisms."""

from .files import FORMAT, export, load, metadata, read_notes
from .fmi import FORMULATIONS, export_fmu, export_nonlinear_fmu, read_annotation
from .fmu_baumgarte import fmu_baumgarte
from .fmu_penalty import fmu_penalty, penalty_tolerance

__all__ = ["FORMAT", "FORMULATIONS", "export", "export_fmu", "export_nonlinear_fmu", "fmu_baumgarte", "fmu_penalty",
           "load", "metadata", "penalty_tolerance", "read_annotation", "read_notes"]
