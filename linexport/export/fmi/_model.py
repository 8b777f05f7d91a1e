"""What an FMU computes, independent of the FMI version: variables, start values and CasADi functions.

An :class:`FMUModel` is the one contract between the two model sources (a linear plant, a nonlinear
mechanism) and the writers (C sources, model descriptions, the build): continuous states x, inputs u,
outputs y and tunable parameters p, with

* ``ode(x, u, p) -> (ẋ, y)``: the equations;
* ``fwd(x, u, p, dx, du) -> (dẋ, dy)``: their directional derivative (forward-mode AD), which the FMU's
  ``GetDirectionalDerivative`` evaluates and, for a linear plant, the co-simulation's zero-order hold reads
  [A B] from;
* ``step(x, u, p, h) -> x(h)`` (nonlinear only): one step of CasADi's Radau IIA collocation integrator,
  code-generated, with inputs held over the step; the C layer controls its error by step doubling.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re

import numpy as np

from ...errors import ExportError, MethodError
from ..fmu_penalty import DEFAULT_STOP_TIME, DEFAULT_TOLERANCE

_IDENT = re.compile(r"[^A-Za-z0-9_]")


def sanitize_identifier(name: str, what: str = "model name") -> str:
    """A C identifier from ``name`` (invalid characters become '_'), or ExportError if nothing usable is left."""
    if not isinstance(name, str):
        raise ExportError(f"{what}: expected a string, received {type(name).__name__}")
    ident = _IDENT.sub("_", name.strip())
    ident = re.sub(r"_+", "_", ident).strip("_")
    if not ident or not ident[0].isalpha():
        raise ExportError(f"{what} {name!r} cannot be made a C identifier (it must start with a letter)")
    return ident[:48]


def state_names(states, inputs, outputs) -> list[str]:
    """The one naming rule of both FMUs: inputs and outputs keep their names; a state named like one of them
    is prefixed ``x_`` (MCS's state ``phi`` and the nonlinear FMU's coordinate ``phi`` are also outputs)."""
    taken = set(inputs) | set(outputs)
    return [f"x_{s}" if s in taken else s for s in states]


@dataclasses.dataclass(frozen=True)
class Variables:
    """Names and start values of an FMU's variables, in value-reference order within each group."""

    states: tuple
    inputs: tuple
    outputs: tuple
    parameters: tuple
    x_start: np.ndarray
    u_start: np.ndarray
    p_start: np.ndarray

    def __post_init__(self):
        names = [*self.states, *self.inputs, *self.outputs, *self.parameters]
        if len(set(names)) != len(names):
            raise ExportError("FMU export: state, input, output and parameter names must be distinct after "
                              "sanitising")


@dataclasses.dataclass(frozen=True)
class FMUModel:
    """One FMU's content (see the module docstring).

    Attributes
    ----------
    base : str
        The model identifier's stem; :attr:`identifier` appends a digest of the content, so two different
        exports never share an identifier (their C symbols are prefixed by it).
    variables : Variables
    linear : bool
        A linear plant (co-simulation by zero-order hold) or a nonlinear ODE (co-simulation by Radau).
    functions : dict
        ``ode``, ``fwd`` and, nonlinear, ``step``: CasADi Functions of the signatures above.
    tolerance : float
        The DefaultExperiment's tolerance (the nonlinear stepper's rtol and atol).
    description : str
    annotation : dict
        linexport's record (JSON), stored as the model description's ``org.linexport`` annotation.
    digest_source : str
        What the identifier's digest is taken of (the equations' serialisation and the variables).
    fixed_identifier : bool
        The identifier is ``base`` itself (a name the caller chose).
    stop_time : float
        The DefaultExperiment's ``stopTime`` [s].
    """

    base: str
    variables: Variables
    linear: bool
    functions: dict
    tolerance: float
    description: str
    annotation: dict
    digest_source: str
    fixed_identifier: bool = False
    stop_time: float = DEFAULT_STOP_TIME

    @property
    def digest(self) -> str:
        return hashlib.sha256(self.digest_source.encode()).hexdigest()

    @property
    def identifier(self) -> str:
        return self.base if self.fixed_identifier else f"{self.base}_{self.digest[:8]}"

    @property
    def token(self) -> str:
        """The FMI 2.0 GUID and FMI 3.0 instantiationToken, a UUID formed from the digest."""
        d = self.digest
        return "{" + f"{d[:8]}-{d[8:12]}-{d[12:16]}-{d[16:20]}-{d[20:32]}" + "}"


def _digest_source(functions: dict, variables: Variables, extra: dict) -> str:
    record = {"functions": {k: f.serialize() for k, f in sorted(functions.items())},
              "names": [variables.states, variables.inputs, variables.outputs, variables.parameters],
              "start": [variables.x_start.tolist(), variables.u_start.tolist(), variables.p_start.tolist()],
              **extra}
    return json.dumps(record, sort_keys=True, default=str)


def _functions(x, u, p, xdot, y, step=None) -> dict:
    """ode and fwd (and step) from symbolic x, u, p and the expressions ẋ, y."""
    import casadi as ca

    sym = type(x)
    dx, du = sym.sym("dx", x.shape[0]), sym.sym("du", u.shape[0])
    known, seed = ca.vertcat(x, u), ca.vertcat(dx, du)
    funcs = {"ode": ca.Function("ode", [x, u, p], [xdot, y], ["x", "u", "p"], ["xdot", "y"]),
             "fwd": ca.Function("fwd", [x, u, p, dx, du],
                                [ca.jtimes(xdot, known, seed), ca.jtimes(y, known, seed)],
                                ["x", "u", "p", "dx", "du"], ["dxdot", "dy"])}
    if step is not None:
        funcs["step"] = step
    return funcs


def _plant(system, outputs, reduction):
    """(A, B, C, D, state, input and output names, metadata) of a StateSpace or a Linearization."""
    import control as ct

    from ...linearize.result import Linearization
    from ..files import metadata

    if isinstance(system, Linearization):
        try:
            real = system.realization(outputs, reduction)
        except MethodError as exc:
            raise ExportError(f"FMU export: {exc}") from None
        idx = system.output_indices(outputs)
        return (real.A, real.B, real.C, real.D, real.states, system.inputs, [system.outputs[i] for i in idx],
                system.realization_metadata(real, outputs), None)
    if not isinstance(system, ct.StateSpace):
        raise ExportError(f"FMU export: expected a control.StateSpace or a linexport.Linearization, received "
                          f"{type(system).__name__}")
    if outputs is not None or reduction != "auto":
        raise ExportError("FMU export: outputs and reduction apply to a Linearization; a StateSpace has its own")
    if system.dt not in (0, None):
        raise ExportError("FMU export: a continuous-time StateSpace is expected (an FMU integrates it itself)")
    return (system.A, system.B, system.C, system.D, system.state_labels, system.input_labels, system.output_labels,
            metadata(system), system.name)


def linear_model(system, *, absolute: bool, name: str | None, outputs=None, reduction: str = "auto") -> FMUModel:
    """The FMUModel of a continuous-time plant ẋ = A x + B δu, y = C x + D δu: a python-control StateSpace, or
    a Linearization realised here (which, unlike a StateSpace, may have no inputs)."""
    import casadi as ca
    import scipy.sparse as sp

    A, B, C, D, states, inputs, outs, meta, sys_name = _plant(system, outputs, reduction)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (A, B, C, D))
    nx, nu, ny = A.shape[0], len(inputs), len(outs)
    B, D = B.reshape(nx, nu), D.reshape(ny, nu)
    if nx == 0:
        raise ExportError("FMU export: the plant has no states (a static gain is not an FMU of this kind)")
    if ny == 0:
        raise ExportError("FMU export: the plant has no outputs (add them to the mechanism, e.g. Mechanism.with_outputs)")
    unames = [sanitize_identifier(s, "input name") for s in inputs]
    ynames = [sanitize_identifier(s, "output name") for s in outs]
    snames = state_names([sanitize_identifier(s, "state name") for s in states], unames, ynames)
    u0 = np.asarray(meta.get("u0", np.zeros(nu)), dtype=float).ravel() if absolute else np.zeros(nu)
    y0 = np.asarray(meta.get("y0", np.zeros(ny)), dtype=float).ravel() if absolute else np.zeros(ny)
    if absolute and (u0.size != nu or y0.size != ny):
        raise ExportError("FMU export: absolute=True needs the plant's operating point (u0, y0) in its metadata")
    variables = Variables(tuple(snames), tuple(unames), tuple(ynames), (), np.zeros(nx), u0.copy(), np.zeros(0))
    stem = f"{meta['model']}_{meta['method']}" if meta.get("model") and meta.get("method") else sys_name
    base = sanitize_identifier(name or stem or "plant")
    x, u, p = ca.MX.sym("x", nx), ca.MX.sym("u", nu), ca.MX.sym("p", 0)

    def const(M):
        return ca.DM(sp.csc_matrix(M))

    du = u - ca.DM(u0)
    xdot = ca.mtimes(const(A), x) + ca.mtimes(const(B), du)
    y = ca.mtimes(const(C), x) + ca.mtimes(const(D), du) + ca.DM(y0)
    funcs = _functions(x, u, p, xdot, y)
    description = (f"linexport {str(meta.get('method', '')).upper()} linearization of {meta.get('model', '?')} "
                   f"({'absolute' if absolute else 'deviation'} inputs and outputs)")
    annotation = {k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v) for k, v in meta.items()}
    source = _digest_source(funcs, variables, {"absolute": absolute, "kind": "linear"})
    model = FMUModel(base, variables, True, funcs, DEFAULT_TOLERANCE, description, annotation, source,
                     fixed_identifier=name is not None)
    return _renamed(model)


def _renamed(model: FMUModel) -> FMUModel:
    """Name the CasADi functions after the final identifier (their C symbols carry it)."""
    ident = model.identifier
    funcs = {k: _rename(f, f"{ident}_{k}") for k, f in model.functions.items()}
    return dataclasses.replace(model, functions=funcs)


def _rename(f, name):
    import casadi as ca

    args = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    return ca.Function(name, args, f.call(args), f.name_in(), f.name_out())


#: Options of the Radau IIA step CasADi generates for a nonlinear FMU's co-simulation: one finite element of
#: three Radau points (order 5, stiffly accurate, L-stable: the penalty ODE is stiff by design), the
#: collocation equations solved by CasADi's code-generable Newton method (``fast_newton``, exact Jacobian)
#: as an MX graph (``simplify``), so that the whole step is C code with no plug-in.  Newton stops at a
#: residual or step below 1e-14 or after 12 iterations, and the step is kept (its last iterates may stall at
#: the rounding of the accelerations, eps cond(M_p) relative): the step-doubling error test of the C layer
#: decides whether the step is accurate.
RADAU_OPTIONS = {"simplify": True, "rootfinder": "fast_newton", "number_of_finite_elements": 1,
                 "interpolation_order": 3, "collocation_scheme": "radau",
                 "rootfinder_options": {"abstol": 1e-14, "abstolStep": 1e-14, "max_iter": 12,
                                        "error_on_fail": False}}


def nonlinear_model(mech, acc, op_p, tolerance: float, *, name: str | None, description: str,
                    annotation: dict, stop_time: float = DEFAULT_STOP_TIME) -> FMUModel:
    """The FMUModel of the ODE ``acc(q, q̇, u, p) -> q̈`` of ``mech`` (penalty or index-1), starting at rest at ``op_p``.

    The Radau step integrates the explicit ODE (x = (q, q̇)).  The implicit form, with q̈ algebraic and
    H3 = 0 as its equation, was tried: its Newton matrix mixes rows of the penalty's scale (α) with rows of
    order h, and the unpivoted QR of CasADi's Newton solver lost the step at small h (step-doubling
    estimates of 1e3 tolerances at h = 1e-4 s where h = 7e-4 s gave 1e-9, on the cart-pole).
    """
    import casadi as ca

    g = mech.graph
    qn = [sanitize_identifier(c, "coordinate name") for c in mech.coordinates]
    unames = [sanitize_identifier(s, "input name") for s in mech.inputs]
    pnames = [sanitize_identifier(prm.name, "parameter name") for prm in mech.parameters]
    outs = [k for k in mech.outputs if k not in g.lambda_outputs]
    ynames = [sanitize_identifier(k, "output name") for k in outs]
    snames = state_names(qn + [f"{c}_dot" for c in qn], unames, ynames)
    n = mech.n
    u_start = np.asarray(op_p.u, dtype=float).ravel() if len(mech.inputs) else np.zeros(0)
    variables = Variables(tuple(snames), tuple(unames), tuple(ynames), tuple(pnames),
                          np.concatenate([op_p.q, np.zeros(n)]), u_start,
                          np.asarray(mech.parameter_values, dtype=float).ravel())
    h_out = ca.Function("h", [g.q, g.qd, g.u, g.p, g.t],
                        [ca.vertcat(*[g.outputs[k] for k in outs]) if outs else g.sym(0, 1)])
    x, u, p = ca.MX.sym("x", 2 * n), ca.MX.sym("u", len(mech.inputs)), ca.MX.sym("p", len(pnames))
    q, qd = x[:n], x[n:]
    xdot = ca.vertcat(qd, acc(q, qd, u, p))  # autonomous (checked by the caller)
    y = h_out(q, qd, u, p, 0.0)
    h = ca.MX.sym("h")
    dae = {"x": x, "p": ca.vertcat(u, p, h), "ode": h * xdot}  # time scaled to [0, 1]: the step is a parameter
    try:
        radau = ca.integrator("radau", "collocation", dae, 0.0, 1.0, RADAU_OPTIONS)
    except RuntimeError as exc:
        raise ExportError(f"nonlinear FMU export: CasADi's collocation integrator failed "
                          f"({str(exc).strip().splitlines()[-1]})") from None
    step = ca.Function("step", [x, u, p, h], [radau(x0=x, p=ca.vertcat(u, p, h))["xf"]],
                       ["x", "u", "p", "h"], ["xf"])
    funcs = _functions(x, u, p, xdot, y, step)
    source = _digest_source(funcs, variables, {"kind": "nonlinear", "tolerance": tolerance,
                                                     "stop": stop_time})
    model = FMUModel(sanitize_identifier(name or f"{mech.name}_nonlinear"), variables, False, funcs, tolerance,
                     description, annotation, source, fixed_identifier=name is not None,
                     stop_time=stop_time)
    return _renamed(model)
