"""linexport: exact linearizations of constrained mechanisms.

Describe a mechanism as a CasADi graph (:func:`mechanism`), find its static
equilibrium (:func:`static_equilibrium`) and linearize it with the three
approaches of Gonzalez, Masarati, Cuadrado & Naya (2017) — MCS, RCS, UCS —
using exact derivatives (:func:`linearize`).
"""

from .equilibrium import OperatingPoint, operating_point, penalty_equilibrium, static_equilibrium
from .errors import (
    ConvergenceError,
    ExportError,
    LinexportError,
    MethodError,
    ModelError,
    OperatingPointError,
    ParameterError,
    SingularConfigurationError,
)
from .linearize import METHODS, Linearization, MCSOptions, RCSOptions, UCSOptions, linearize
from .model import Mechanism, Parameter, mechanism
from .export import export, export_fmu, load
from .spectrum import Spectrum
from .systems import DescriptorSystem, descriptor

__version__ = "0.1.0"

__all__ = [
    "METHODS",
    "ConvergenceError",
    "DescriptorSystem",
    "ExportError",
    "Linearization",
    "LinexportError",
    "MCSOptions",
    "Mechanism",
    "MethodError",
    "ModelError",
    "OperatingPoint",
    "OperatingPointError",
    "Parameter",
    "ParameterError",
    "RCSOptions",
    "SingularConfigurationError",
    "Spectrum",
    "UCSOptions",
    "descriptor",
    "export",
    "export_fmu",
    "linearize",
    "load",
    "mechanism",
    "operating_point",
    "penalty_equilibrium",
    "static_equilibrium",
]
