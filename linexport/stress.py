"""``linexport stress``: a numerical-stability suite a user runs on their own mechanism.

Every case linearizes the mechanism in a way whose answer is known to be the same (or is known
exactly) and checks that the numbers agree **within their reported error bounds**; a case whose numbers
disagree beyond them is a failure (exit status 1 on the command line).  A case that cannot be carried out
(a clear linexport error, e.g. no equilibrium for a fuzzed parameter set) is reported as ``error`` and is
not a failure if that error is one of linexport's own.  A case whose bound is infinite (the result says it
cannot tell, with a note) is ``unbounded``: it checked nothing, and says so.

Cases:

* ``methods``: MCS, RCS and UCS give the same physical eigenvalues, within the sum of their bounds;
* ``alpha``: UCS over the decades of α around ``"auto"``, each against MCS within its bound (the
  U-shaped error curve is in the table);
* ``redundant``: the mechanism with every constraint stated twice (a rank-deficient Φ_q everywhere) gives
  the eigenvalues of the original, by every method;
* ``perturbed``: the operating point moved by its own remaining Newton correction changes no
  eigenvalue beyond its bound;
* ``fuzz``: seeded random parameter values (each default times a log-uniform factor in [1/2, 2],
  clipped to its documented range): equilibrium and MCS/RCS agreement within bounds, or a clear error;
* ``singular`` (the gallery's four-bar): gravity tilted by t from Section 5.1's singular configuration,
  where s1 = ±i√11.772 for every t (closed form below): the error stays within the bound as t → 0,
  or the bound is infinite where the data no longer decide the rank of Φ_q;
* ``units`` (the gallery's four-bar): lengths in millimetres and in kilometres (l, l0 and g in the new
  unit; k, in kg/s², keeps its value): the eigenvalues are the same, MCS and RCS to 1e-9 relative and
  within their bounds;
* ``bar`` (the gallery's four-bar): a redundant bar, a third crank of length l from (l/2, 0) to the middle
  of the coupler B0 B1 — implied by the other rods at every configuration (Grübler's count drops by one,
  the mobility does not) — changes no eigenvalue, by every method;
* ``large`` (the gallery's models, with ``large=True``): the largest sizes measured to fit this 2-core,
  24 GB machine in seconds (the four-bar at N = 1000, n = 2003; the pendulum at n_p = 2000, n = 12,012),
  MCS against RCS within their bounds, with the time each took.
"""

from __future__ import annotations

import math
import time
import warnings

import casadi as ca
import numpy as np

from .equilibrium import static_equilibrium
from .errors import LinexportError, LinexportWarning
from .linearize import linearize
from .model import Mechanism, mechanism
from .progress import progress_bar

__all__ = ["stress", "format_stress"]

#: Section 5.1's singular case, N = 1, k = 0: |s1| for every tilt t of gravity.  With V(φ) = −g m l (3N+1)/2
#: cos(φ − t) and I = m l² ((N+1)/3 + N) (the parallelogram's energies), s1² = −g (3N+1)/2 / (l ((N+1)/3 + N)).
SINGULAR_S1 = math.sqrt(9.81 * 2.0 / (2.0 / 3.0 + 1.0))


def _row(case: str, detail: str, value: float, bound: float, ok: bool | None, seconds: float) -> dict:
    """One row; its verdict ``ok`` (within a finite bound), ``FAIL``, ``error`` (a clear linexport error) or
    ``unbounded`` (the result's own bound is infinite: it says it cannot tell, e.g. a rank that the data
    do not decide near a singular configuration; no check was made, and none failed)."""
    if ok is None:
        verdict = "error"
    elif not math.isfinite(bound):
        verdict = "unbounded"
    else:
        verdict = "ok" if ok else "FAIL"
    return {"case": case, "detail": detail, "difference": float(value), "bound": float(bound), "verdict": verdict,
            "seconds": seconds}


def _gap(a, b) -> tuple[float, np.ndarray]:
    """Largest |a_i − nearest b| and the index into b of each nearest."""
    idx = np.array([int(np.argmin(np.abs(b - v))) for v in a])
    return float(np.max(np.abs(a - b[idx]))) if a.size else 0.0, idx


def _agreement(lin, ref) -> tuple[float, float, bool]:
    gap, idx = _gap(lin.eigenvalues(), ref.eigenvalues())
    d = np.abs(lin.eigenvalues() - ref.eigenvalues()[idx])
    bound = lin.eigenvalue_bounds + ref.eigenvalue_bounds[idx]
    return gap, float(np.max(bound)), bool(np.all(d <= bound))


def _eigs(mech: Mechanism) -> int | str:
    return "all" if mech.n <= 400 else 4


def _timed(fn):
    t0 = time.perf_counter()
    try:
        out = fn()
    except LinexportError as exc:
        return None, str(exc), time.perf_counter() - t0
    return out, None, time.perf_counter() - t0


def _guess(mech: Mechanism):
    """The gallery's own guess for its models (it follows their parameters, e.g. the four-bar's rod length)."""
    from . import models

    return models.guess(mech.name, mech, {}) if mech.name in models.available() else None


def _redundant(mech: Mechanism, extra=None) -> Mechanism:
    """The mechanism with its constraints and ``extra`` ones (default: every constraint again)."""
    g = mech.graph
    extra = g.phi if extra is None else extra
    return mechanism(f"{mech.name}_redundant", q=g.q, qd=g.qd, M=g.M, f=g.f, phi=ca.vertcat(g.phi, extra),
                     coordinates=mech.coordinates, q_guess=mech.q_guess, u=g.u if g.u.numel() else None,
                     inputs=mech.inputs, p=g.p if g.p.numel() else None, parameters=mech.parameters, t=g.t,
                     structure=mech.structure).with_parameters(**{p.name: v for p, v in
                                                                   zip(mech.parameters, mech.parameter_values)})


#: The ``large`` case: gallery model -> (structural option, size, eigs).
LARGEST = {"fourbar": ("N", 1000, 1), "flexible_pendulum": ("n_p", 2000, 4)}


def stress(mech: Mechanism, *, samples: int = 5, seed: int = 0, show_progress: bool = False,
           large: bool = False) -> dict:
    """Run the suite on ``mech``; a JSON-ready dict with ``rows`` and ``failures`` (see the module text).

    The cases probe loss of accuracy on purpose, so linexport's warnings are not issued while they run:
    what they say is in the table (the bounds).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LinexportWarning)
        return _stress(mech, samples, seed, show_progress, large)


def _stress(mech: Mechanism, samples: int, seed: int, show_progress: bool, large: bool) -> dict:
    rows = []
    eigs = _eigs(mech)
    steps = 3 + 7 + 2 + samples + (7 if mech.name == "fourbar" else 0) + (1 if large else 0)
    bar = progress_bar(steps, "stress", show_progress)

    def step(name):
        bar.set_postfix_str(name)
        bar.update()

    op, err, sec = _timed(lambda: static_equilibrium(mech))
    if op is None:
        bar.close()
        return {"model": mech.name, "rows": [_row("equilibrium", err, math.nan, math.nan, None, sec)],
                "failures": 0}
    lins = {}
    for meth in ("mcs", "rcs", "ucs"):
        lins[meth], err, sec = _timed(lambda: linearize(mech, op, meth, eigs=eigs, bounds=True))
        step(f"methods: {meth}")
        if lins[meth] is None:
            rows.append(_row("methods", f"{meth}: {err}", math.nan, math.nan, None, sec))
    ref = lins.get("mcs")
    for meth in ("rcs", "ucs"):
        if ref is not None and lins.get(meth) is not None:
            gap, bound, ok = _agreement(lins[meth], ref)
            rows.append(_row("methods", f"{meth.upper()} vs MCS", gap, bound, ok, 0.0))
    # alpha sweep around auto
    if ref is not None and lins.get("ucs") is not None and mech.m:
        auto = float(lins["ucs"].options["alpha"])
        for factor in (1e-3, 1e-2, 1e-1, 1.0, 1e1, 1e2, 1e3):
            lin, err, sec = _timed(lambda: linearize(mech, op, "ucs", eigs=eigs, alpha=auto * factor, bounds=True))
            step(f"alpha x{factor:g}")
            if lin is None:
                rows.append(_row("alpha", f"alpha = {auto * factor:.3g}: {err}", math.nan, math.nan, None, sec))
                continue
            gap, bound, ok = _agreement(lin, ref)
            rows.append(_row("alpha", f"alpha = {auto * factor:.3g} (auto x {factor:g})", gap, bound, ok, sec))
    # every constraint stated twice
    if mech.m:
        twice, err, sec = _timed(lambda: _redundant(mech))
        op2, err2, _ = _timed(lambda: static_equilibrium(twice, op.q)) if twice is not None else (None, err, 0)
        for meth in ("mcs", "rcs", "ucs"):
            if op2 is None or ref is None:
                rows.append(_row("redundant", f"{meth}: {err2}", math.nan, math.nan, None, sec))
                continue
            lin, err, sec = _timed(lambda: linearize(twice, op2, meth, eigs=eigs, bounds=True))
            if lin is None:
                rows.append(_row("redundant", f"{meth}: {err}", math.nan, math.nan, None, sec))
                continue
            gap, bound, ok = _agreement(lin, lins[meth] if lins.get(meth) is not None else ref)
            rows.append(_row("redundant", f"{meth.upper()}, every constraint twice", gap, bound, ok, sec))
        step("redundant")
    # the operating point moved by its own correction
    if ref is not None and op.correction is not None:
        import dataclasses

        moved = dataclasses.replace(op, q=op.q + op.correction)
        lin, err, sec = _timed(lambda: linearize(mech, moved, "mcs", eigs=eigs, bounds=True))
        if lin is None:
            rows.append(_row("perturbed", err, math.nan, math.nan, None, sec))
        else:
            gap, bound, ok = _agreement(lin, ref)
            rows.append(_row("perturbed", "q + its Newton correction, MCS", gap, bound, ok, sec))
    step("perturbed")
    # seeded parameter fuzzing
    rng = np.random.default_rng(seed)
    for i in range(samples):
        values = {}
        for p, v in zip(mech.parameters, mech.parameter_values):
            x = v * 2.0 ** rng.uniform(-1.0, 1.0) if v != 0 else 0.0
            lo = p.lower if math.isfinite(p.lower) else -math.inf
            values[p.name] = float(min(max(x, lo), p.upper)) if not (p.positive and x <= p.lower) else v
        detail = ", ".join(f"{k}={v:.4g}" for k, v in values.items())
        try:
            fuzzed = mech.with_parameters(**values)
            op_f = static_equilibrium(fuzzed, _guess(fuzzed))
            a = linearize(fuzzed, op_f, "mcs", eigs=eigs, bounds=True)
            b = linearize(fuzzed, op_f, "rcs", eigs=eigs, bounds=True)
            gap, bound, ok = _agreement(b, a)
            rows.append(_row("fuzz", detail, gap, bound, ok, 0.0))
        except LinexportError as exc:
            rows.append(_row("fuzz", f"{detail}: {exc}", math.nan, math.nan, None, 0.0))
        step(f"fuzz {i + 1}")
    if mech.name == "fourbar" and "gx" in {p.name for p in mech.parameters}:
        from .models import fourbar

        for t in (1e-3, 1e-5, 1e-7, 1e-8):
            base = fourbar.build(N=1, k=0.0, gx=9.81 * math.cos(t), gy=9.81 * math.sin(t), phi_guess=0.1)
            lin, err, sec = _timed(lambda: linearize(base, static_equilibrium(base), "mcs", bounds=True))
            step(f"singular, t = {t:g}")
            if lin is None:
                rows.append(_row("singular", f"N = 1, tilt {t:g}: {err}", math.nan, math.nan, None, sec))
                continue
            s = lin.eigenvalues()
            i = int(np.argmin(np.abs(np.abs(s) - SINGULAR_S1)))
            e = abs(abs(s[i]) - SINGULAR_S1)
            rows.append(_row("singular", f"gravity tilted by {t:g} (N = 1, s1 = {SINGULAR_S1:.10f}i)", e,
                             float(lin.eigenvalue_bounds[i]), e <= lin.eigenvalue_bounds[i], sec))
    if mech.name == "fourbar" and ref is not None and {"l", "l0", "k", "gy"} <= {p.name for p in mech.parameters}:
        pv = mech.parameter_dict
        for unit in (1e-3, 1e3):  # a length unit of a millimetre and of a kilometre
            # lengths in the new unit; k in kg/s^2 keeps its value (force in kg·unit/s^2, per unit length)
            values = {"l": pv["l"] / unit, "l0": pv["l0"] / unit, "gx": pv["gx"] / unit, "gy": pv["gy"] / unit}
            scaled = mech.with_parameters(**values)
            for meth in ("mcs", "rcs"):
                guess = op.q / unit
                guess[mech.index("phi")] = op.q[mech.index("phi")]  # an angle keeps its unit
                lin, err, sec = _timed(lambda: linearize(scaled, static_equilibrium(scaled, guess), meth, eigs=eigs,
                                                         bounds=True))
                if lin is None:
                    rows.append(_row("units", f"{meth.upper()}, lengths in {'mm' if unit < 1 else 'km'}: {err}",
                                     math.nan, math.nan,
                                     None, sec))
                    continue
                s_ref = lins[meth].eigenvalues() if lins.get(meth) is not None else ref.eigenvalues()
                expected = s_ref  # every term of omega^2 (g / l, k / m) keeps its value
                gap, idx = _gap(lin.eigenvalues(), expected)
                bound = np.max(lin.eigenvalue_bounds + ref.eigenvalue_bounds[idx])
                rel = gap / float(np.max(np.abs(expected)))
                rows.append(_row("units", f"{meth.upper()}, lengths in {'mm' if unit < 1 else 'km'}", gap,
                                 bound, gap <= bound and rel <= 1e-9, sec))
            step(f"units {unit:g}")
    if mech.name == "fourbar" and ref is not None:
        g = mech.graph
        l = g.p[[p.name for p in mech.parameters].index("l")]
        middle = 0.5 * (g.q[0:2] + g.q[2:4]) - ca.vertcat(0.5 * l, 0)
        barred, err, sec = _timed(lambda: _redundant(mech, ca.sumsqr(middle) - l**2))
        op3, err, _ = _timed(lambda: static_equilibrium(barred, op.q)) if barred is not None else (None, err, 0)
        for meth in ("mcs", "rcs", "ucs"):
            lin, err2, sec = _timed(lambda: linearize(barred, op3, meth, eigs=eigs, bounds=True)) if op3 is not None \
                else (None, err, 0.0)
            if lin is None or lins.get(meth) is None:
                rows.append(_row("bar", f"{meth}: {err2}", math.nan, math.nan, None, sec))
                continue
            gap, bound, ok = _agreement(lin, lins[meth])
            rows.append(_row("bar", f"{meth.upper()}, a redundant third crank on the coupler", gap, bound,
                             ok and lin.dof == lins[meth].dof, sec))
        step("redundant bar")
    if large and mech.name in LARGEST:
        from . import models

        key, size, k = LARGEST[mech.name]
        t0 = time.perf_counter()
        try:
            big = models.build(mech.name, **{key: size})
            op_b = static_equilibrium(big)
            a, b = linearize(big, op_b, "mcs", eigs=k, bounds=True), linearize(big, op_b, "rcs", eigs=k, bounds=True)
            gap, bound, ok = _agreement(b, a)
            rows.append(_row("large", f"{key} = {size} (n = {big.n}): RCS vs MCS, {k} modes", gap, bound, ok,
                             time.perf_counter() - t0))
        except LinexportError as exc:
            rows.append(_row("large", f"{key} = {size}: {exc}", math.nan, math.nan, None, time.perf_counter() - t0))
        step("large")
    bar.close()
    return {"model": mech.name, "parameters": mech.parameter_dict, "rows": rows,
            "failures": sum(r["verdict"] == "FAIL" for r in rows)}


def format_stress(res: dict) -> str:
    """The suite's table."""
    out = [f"stress suite of {res['model']}: {len(res['rows'])} cases, {res['failures']} beyond their bounds",
           f"{'case':<10} {'difference':>11} {'bound':>11}  {'verdict':<7} detail"]
    for r in res["rows"]:
        out.append(f"{r['case']:<10} {r['difference']:>11.2e} {r['bound']:>11.2e}  {r['verdict']:<7} {r['detail']}")
    return "\n".join(out)
