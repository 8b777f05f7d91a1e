"""No LAPACK failure ends a run that has another exact way (the QZ retries of linexport.eigen.qz and of
DescriptorSystem.realization, and bounds whose own re-evaluation fails).

LAPACK's QZ (ggev) and its reordering (tgsen, in scipy's ordqz) stop without convergence only on some pencils
under some BLAS kernels (seen: the stiff UCS four-bar and the RCS flexible pendulum under OpenBLAS' SkylakeX
kernels), so the failures are injected here: the first call, or every call, of the LAPACK driver returns
what LAPACK returns then (dggev, which linexport calls directly: info = 6, "the QZ iteration failed"), or
raises what scipy raises (ordqz).  References: the closed form of the four-bar (tests/closed_forms.py), the descriptor's own
frequency response, and the paper's Table 3 through MCS.
"""

import numpy as np
import pytest
import scipy.linalg

import linexport as lx
from closed_forms import fourbar as closed_form
from linexport import eigen
from linexport.models import flexible_pendulum, fourbar

pytestmark = pytest.mark.uses_bounds

GGEV_INFO = 6  # dggev's info = 1..n: the QZ iteration failed


def ggev_failing_first(times):
    """A stand-in for LAPACK's dggev whose first ``times`` calls report the QZ iteration as failed."""
    real = scipy.linalg.lapack.dggev
    calls = {"n": 0}

    def wrapper(*args, **kwargs):
        calls["n"] += 1
        *out, info = real(*args, **kwargs)
        return (*out, GGEV_INFO if calls["n"] <= times else info)

    return wrapper


def failing_first(real, times, exc):
    """A stand-in for ``real`` whose first ``times`` calls raise ``exc``."""
    calls = {"n": 0}

    def wrapper(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] <= times:
            raise exc
        return real(*args, **kwargs)

    return wrapper


@pytest.mark.parametrize("times, form", [(1, "the transposed pencil"), (2, "the reversed pencil \\(E, A\\)"),
                                         (3, "the reversed pencil transposed")])
@pytest.mark.parametrize("method", ["rcs", "ucs"])
def test_a_qz_that_does_not_converge_is_retried_on_an_equivalent_pencil(monkeypatch, method, times, form):
    mech = fourbar.build(N=2, c=1.0)
    op = lx.static_equilibrium(mech)
    monkeypatch.setattr(scipy.linalg.lapack, "dggev", ggev_failing_first(times))
    with pytest.warns(lx.FallbackWarning, match=form):
        lin = lx.linearize(mech, op, method, solver="qz")
    retry = [n for n in lin.notes if n.kind == "qz-retry"]
    assert len(retry) == 1 and f"info={GGEV_INFO}" in retry[0].message
    exact = closed_form(2, c=1.0)[1]
    err = np.array([np.min(np.abs(exact - s)) for s in lin.eigenvalues()])
    assert lin.eigenvalues().size == 2 and np.all(err <= lin.eigenvalue_bounds)


def test_qz_failing_on_every_form_is_a_convergence_error(monkeypatch):
    A, E = np.diag([1.0, 2.0]), np.eye(2)
    monkeypatch.setattr(scipy.linalg.lapack, "dggev", ggev_failing_first(4))
    with pytest.raises(lx.ConvergenceError, match="every equivalent form.*transposed.*reversed"):
        eigen.qz(A, E)


def test_qz_retries_return_the_original_pencils_eigenvectors(monkeypatch):
    rng = np.random.default_rng(1)
    A, E = rng.standard_normal((6, 6)), rng.standard_normal((6, 6))
    for times in (1, 2, 3):
        monkeypatch.setattr(scipy.linalg.lapack, "dggev", ggev_failing_first(times))
        with pytest.warns(lx.FallbackWarning):
            alpha, beta, V, W, notes = eigen.qz(A, E, right=True, left=True)
        s = alpha / beta
        scale = np.abs(A).max() + np.abs(s).max() * np.abs(E).max()
        assert np.max(np.abs(A @ V - E @ V * s)) <= 1e3 * np.finfo(float).eps * scale  # right: A v = s E v
        assert np.max(np.abs(W.conj().T @ A - s[:, None] * (W.conj().T @ E))) <= 1e3 * np.finfo(float).eps * scale
        assert [n.kind for n in notes] == ["qz-retry"]
        monkeypatch.undo()


def test_a_bound_whose_re_evaluation_fails_is_infinite_with_a_note(monkeypatch):
    """Away from its penalty equilibrium (penalty_equilibrium=False) UCS's penalty error is estimated from a
    second linearization at 2α: if its QZ fails on every form, the answer stands, its bounds are infinite and
    a note says why (before: the whole call raised).  (At its penalty equilibrium the error is ds/dα, from the
    same eigenvectors, with no second eigen-solution.)"""
    mech = fourbar.build(N=2, c=1.0)
    op = lx.static_equilibrium(mech)
    bare = lx.linearize(mech, op, "ucs", solver="qz", penalty_equilibrium=False, bounds=False).eigenvalues()
    real = scipy.linalg.lapack.dggev
    calls = {"n": 0}

    def first_only(*args, **kwargs):
        calls["n"] += 1
        *out, info = real(*args, **kwargs)
        return (*out, info if calls["n"] == 1 else GGEV_INFO)

    monkeypatch.setattr(scipy.linalg.lapack, "dggev", first_only)
    with pytest.warns(lx.AccuracyWarning, match="truncation error could not be estimated"):
        lin = lx.linearize(mech, op, "ucs", solver="qz", penalty_equilibrium=False)
    assert "bound-failed" in {n.kind for n in lin.notes}
    assert np.all(np.isinf(lin.eigenvalue_bounds))
    assert np.array_equal(lin.eigenvalues(), bare)  # the answer itself stands


@pytest.fixture(scope="module")
def pendulum50():
    mech = flexible_pendulum.build(n_p=50)
    op = lx.static_equilibrium(mech)
    return lx.linearize(mech, op, "rcs", eigs=None)


ORDQZ_FAILURE = ValueError("Reordering failed in <s,d,c,z>tgsen.")


@pytest.mark.parametrize("times, form", [(1, "infinite eigenvalues ordered first"), (2, "dual")])
def test_an_ordered_qz_that_fails_is_retried_on_an_equivalent_system(pendulum50, monkeypatch, times, form):
    """The paper's n_p = 50 RCS descriptor (where the reordering failed under one kernel): the retried
    reduction has the descriptor's own frequency response."""
    lin = pendulum50
    monkeypatch.setattr(scipy.linalg, "ordqz", failing_first(scipy.linalg.ordqz, times, ORDQZ_FAILURE))
    with pytest.warns(lx.FallbackWarning, match=form):
        sys = lin.to_statespace(outputs=["th1"], reduction="qz")
    meta = sys.linexport_metadata
    assert meta["reduction"] == "qz" and "qz-retry" in [n["kind"] for n in meta["notes"]]
    w = np.logspace(-1, 1, 15)
    ref = lin.to_descriptor(["th1"]).frequency_response(w)[:, 0, 0]
    G = np.array([sys(1j * x) for x in w]).ravel()
    assert np.max(np.abs(G - ref)) <= 1e-6 * np.max(np.abs(ref))


def test_reduction_qz_failing_on_every_form_names_the_alternative(pendulum50, monkeypatch):
    """Every form tried (the fourth, the dual with its infinite eigenvalues first, fails on this pencil by
    itself on some kernels), then linexport's error naming the other exact way."""
    monkeypatch.setattr(scipy.linalg, "ordqz", failing_first(scipy.linalg.ordqz, 4, ORDQZ_FAILURE))
    with pytest.raises(lx.ConvergenceError, match="reduction='nullspace' is the other exact realization"):
        pendulum50.to_statespace(outputs=["th1"], reduction="qz")


def arpack_converging_only(keep):
    """A stand-in for scipy's eigs that runs it, then raises ArpackNoConvergence with only the pairs that
    ``keep(nu)`` selects (its boolean mask over the Ritz values ν = 1/(s − σ)) as converged."""
    real = scipy.sparse.linalg.eigs

    def wrapper(*args, **kwargs):
        nu, V = real(*args, **kwargs)
        mask = keep(nu)
        raise scipy.sparse.linalg.ArpackNoConvergence("ARPACK error -1: No convergence (injected)", nu[mask],
                                                      V[:, mask])

    return wrapper


def test_a_partial_arpack_solution_serves_when_every_physical_pair_converged(monkeypatch):
    """ARPACK stopping with some pairs converged (seen: UCS's 2m penalty eigenvalues clustered at −ω) ends
    no run whose physical eigenvalues are among them: the reference is the closed form; the largest |ν|
    (the eigenvalues nearest σ = 0, here the physical pair) are the ones that converged."""
    mech = fourbar.build(N=100)  # the UCS pencil has 406 rows: the automatic choice is shift-invert
    op = lx.static_equilibrium(mech)
    nearest4 = arpack_converging_only(lambda nu: np.abs(nu) >= np.sort(np.abs(nu))[-4])
    monkeypatch.setattr(scipy.sparse.linalg, "eigs", nearest4)
    lin = lx.linearize(mech, op, "ucs", solver="shift-invert")
    assert "arpack-partial" in {n.kind for n in lin.notes}
    exact = closed_form(100)[1]
    err = np.array([np.min(np.abs(exact - s)) for s in lin.eigenvalues()])
    assert lin.eigenvalues().size == 2 and np.all(err <= lin.eigenvalue_bounds)
    # without the physical pair among the converged ones: an error naming the count
    monkeypatch.undo()
    others = arpack_converging_only(lambda nu: np.abs(nu) < np.sort(np.abs(nu))[-2])
    monkeypatch.setattr(scipy.sparse.linalg, "eigs", others)
    with pytest.raises(lx.ConvergenceError, match="0 of the 2 physical ones clearly"):
        lx.linearize(mech, op, "ucs", solver="shift-invert")
    with pytest.warns(lx.FallbackWarning, match="dense QZ was used"):  # the automatic choice has QZ to go to
        assert lx.linearize(mech, op, "ucs").spectrum.solver == "qz"
