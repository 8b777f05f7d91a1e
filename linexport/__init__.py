"""linexport: exact linearizations of constrained mechanisms.

Describe a mechanism as a CasADi graph (:func:`mechanism`), find its static
equilibrium (:func:`static_equilibrium`) and linearize it with the three
approaches of Gonzalez, Masarati, Cuadrado & Naya (2017) — MCS, RCS, UCS —
using exact derivatives (:func:`linearize`).  The pipeline, one module each:
model → equilibrium → linearize (one module per method behind one contract)
→ eigen → systems → export → cli.
"""

from .assembly import Assembly
from .display import format_eigenvalue, format_value
from .eigen import Classifier, Spectrum, eigenpairs
from .equilibrium import OperatingPoint, operating_point, penalty_equilibrium, static_equilibria, static_equilibrium
from .errors import (
    AccuracyWarning,
    ConvergenceError,
    ExportError,
    FallbackWarning,
    LinexportError,
    LinexportWarning,
    MethodError,
    ModelClashWarning,
    ModelError,
    Note,
    OperatingPointError,
    ParameterError,
    SingularConfigurationError,
)
from .export import export, export_fmu, export_nonlinear_fmu, load
from .linearize import (
    METHODS,
    Linearization,
    MCSOptions,
    Method,
    MethodOptions,
    MethodTerms,
    RCSOptions,
    UCSOptions,
    get_method,
    linearize,
    linearize_batch,
    methods,
    penalty_ode,
    register_method,
    unregister_method,
)
from .model import Mechanism, Parameter, mechanism
from .stability import Verdict, stability_verdict
from .study import CriticalPoint, Grid, Sensitivity, Sweep, critical, grid, points, sensitivity, sweep
from .systems import DescriptorSystem, Realization, descriptor
from .version import __version__

__all__ = [
    "METHODS",
    "AccuracyWarning",
    "Assembly",
    "Classifier",
    "ConvergenceError",
    "CriticalPoint",
    "DescriptorSystem",
    "ExportError",
    "FallbackWarning",
    "Grid",
    "Linearization",
    "LinexportError",
    "LinexportWarning",
    "MCSOptions",
    "Mechanism",
    "Method",
    "MethodError",
    "MethodOptions",
    "MethodTerms",
    "ModelClashWarning",
    "ModelError",
    "Note",
    "OperatingPoint",
    "OperatingPointError",
    "Parameter",
    "ParameterError",
    "RCSOptions",
    "Realization",
    "Sensitivity",
    "SingularConfigurationError",
    "Spectrum",
    "Sweep",
    "UCSOptions",
    "Verdict",
    "__version__",
    "critical",
    "descriptor",
    "eigenpairs",
    "export",
    "export_fmu",
    "export_nonlinear_fmu",
    "format_eigenvalue",
    "format_value",
    "get_method",
    "grid",
    "linearize",
    "linearize_batch",
    "load",
    "mechanism",
    "methods",
    "operating_point",
    "penalty_equilibrium",
    "penalty_ode",
    "points",
    "register_method",
    "sensitivity",
    "stability_verdict",
    "static_equilibria",
    "static_equilibrium",
    "sweep",
    "unregister_method",
]
