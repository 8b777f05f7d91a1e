"""Export of linear models to files: .mat and .npz (FMU export is planned)."""

from .files import FORMAT, export, load, metadata

__all__ = ["FORMAT", "export", "load", "metadata"]
