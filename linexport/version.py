"""The version of linexport (one place, read by the package, the CLI and the exporters)."""

__all__ = ["__version__"]

__version__ = "0.2.0"
