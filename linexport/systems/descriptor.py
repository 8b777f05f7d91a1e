r"""Descriptor (generalized state-space) systems, which python-control does not have.

A :class:`DescriptorSystem` is

.. math:: \mathbf E\dot{\mathbf x} = \mathbf A\mathbf x + \mathbf B\mathbf u,\qquad
          \mathbf y = \mathbf C\mathbf x + \mathbf D\mathbf u,

with E possibly singular — the RCS linearization of Eqs. 8–9 with
x = [δq; δq̇; δλ].  :meth:`DescriptorSystem.to_statespace` reduces it exactly
to its finite (slow) part: an ordered QZ decomposition (scipy.linalg.ordqz)
puts the finite eigenvalues first,

.. math:: \mathbf Q^{\mathrm T}(\mathbf A, \mathbf E)\mathbf Z =
   \left(\begin{bmatrix}\mathbf A_{11} & \mathbf A_{12}\\ 0 & \mathbf A_{22}\end{bmatrix},
         \begin{bmatrix}\mathbf E_{11} & \mathbf E_{12}\\ 0 & \mathbf E_{22}\end{bmatrix}\right),

the generalized Sylvester equation (LAPACK tgsyl) A11 X + Y A22 = −A12,
E11 X + Y E22 = −E12 decouples the two blocks, and the infinite block,
whose E22 is nilpotent, contributes only the feedthrough −C₂A₂₂⁻¹B₂ (any
derivative terms C₂N^kA₂₂⁻¹B₂, N = A₂₂⁻¹E₂₂, are checked to vanish).  The
result is a python-control StateSpace with the same input–output behaviour.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import scipy.linalg as sla

from ..eigen import Classifier, eigenpairs, equilibrate_pencil, finite_mask
from ..errors import ConvergenceError, FallbackWarning, MethodError, note
from ..matrices import one_blas_thread, to_dense
from .statespace import Realization, finish_statespace, named_statespace

__all__ = ["DescriptorSystem", "descriptor"]


def _frozen(x):
    try:
        a = np.array(to_dense(x), dtype=float)
    except (TypeError, ValueError):
        raise MethodError(f"descriptor: expected real matrices, received {type(x).__name__}") from None
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class DescriptorSystem:
    """E ẋ = A x + B u, y = C x + D u, with names (continuous time unless ``dt``).

    Create with :func:`descriptor` or ``Linearization.to_descriptor()``.

    Attributes
    ----------
    E, A, B, C, D : ndarray
    states, inputs, outputs : tuple of str
    n_finite : int or None
        Number of finite eigenvalues if known (RCS: 2(n − r)); otherwise they
        are told apart by the chordal gap of the QZ pairs.
    metadata : Mapping
        Model, method, operating point … carried into exports.
    """

    E: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    n_finite: int | None = None
    metadata: Mapping[str, object] = field(default_factory=dict)

    def classifier(self) -> Classifier:
        """The eigen engine's classifier of this pencil: finite eigenvalues physical (count ``n_finite``)."""
        return Classifier.infinite(self.n_finite)

    def finite_eigenvalues(self) -> np.ndarray:
        """The finite generalized eigenvalues of (A, E), sorted by modulus."""
        return eigenpairs(self.A, self.E, self.classifier()).physical

    def frequency_response(self, omega) -> np.ndarray:
        """G(jω) = C (jωE − A)⁻¹ B + D, shape (len(omega), outputs, inputs)."""
        try:
            omega = np.atleast_1d(np.asarray(omega, dtype=float)).ravel()
        except (TypeError, ValueError):
            raise MethodError(f"frequency_response: expected real frequencies [rad/s], received {omega!r}") from None
        if not np.all(np.isfinite(omega)):
            raise MethodError("frequency_response: expected finite frequencies")
        out = np.empty((omega.size, self.C.shape[0], self.B.shape[1]), dtype=complex)
        for i, w in enumerate(omega):
            try:
                out[i] = self.C @ np.linalg.solve(1j * w * self.E - self.A, self.B) + self.D
            except np.linalg.LinAlgError:
                raise MethodError(f"frequency_response: jωE − A is singular at ω = {w:g} rad/s (a pole on the "
                                  "imaginary axis)") from None
        return out

    def to_statespace(self, dt: float | None = None, modes: int | None = None, sigma: complex = 0.0):
        """The exactly equivalent python-control StateSpace of the finite subsystem (ordered QZ).

        With ``modes`` instead the modal reduced-order model from the ``modes``
        modes nearest ``sigma`` (sparse shift-invert; :mod:`linexport.systems.modal`).

        Its states are QZ coordinates of the finite part, named ``x0, x1, …``.
        With ``dt`` the zero-order-hold discretisation (python-control ``sample``).
        The descriptor's metadata travel in the attribute ``linexport_metadata``.
        """
        if modes is not None:
            from .modal import modal_realization

            real = modal_realization(self.E, self.A, self.B, self.C, self.D, modes, self.classifier(), sigma=sigma)
            sys = named_statespace(real.A, real.B, real.C, real.D, real.states, self.inputs, self.outputs)
            return finish_statespace(sys, dt, {**self.metadata, "modes": int(modes), "reduction": "modal"})
        real = self.realization()
        sys = named_statespace(real.A, real.B, real.C, real.D, real.states, self.inputs, self.outputs)
        meta = {**self.metadata, "reduction": "qz"}
        if real.notes:
            meta["notes"] = [*meta.get("notes", []), *(n.as_dict() for n in real.notes)]
        return finish_statespace(sys, dt, meta)

    def realization(self) -> Realization:
        r"""The finite subsystem as an exactly equivalent state-space realization (the module text's ordered QZ).

        LAPACK's reordering (tgsen, inside scipy.linalg.ordqz) may refuse a swap whose result would leave
        Schur form by more than its tolerance (an ill-conditioned separation of finite and infinite
        eigenvalues; seen on the flexible pendulum's RCS pencil, n_p = 50, under one OpenBLAS kernel).  The
        same finite subsystem then comes from another exact form, with other swaps and the same zero
        structure, tried in turn, each retry a :class:`~linexport.Note` (kind ``"qz-retry"``) with a
        :class:`~linexport.FallbackWarning`:

        1. the infinite eigenvalues ordered first and the finite block taken from the bottom right;
        2. the dual system (Aᵀ, Eᵀ, Cᵀ, Bᵀ, Dᵀ), whose transfer function is Gᵀ, finite first and then
           finite last: its realization (A_d, B_d, C_d, D_d) transposed, (A_dᵀ, C_dᵀ, B_dᵀ, D_dᵀ), realizes G.

        Returns
        -------
        Realization
            States ``x0, x1, …`` (QZ coordinates), ``reduction="qz"``, the retries' notes.

        Raises
        ------
        ConvergenceError
            If every form fails; for a linearization, ``reduction="nullspace"`` is the other exact way.
        MethodError
            For a singular (non-regular) pencil, no finite eigenvalues, or an improper transfer function.
        """
        # Ruiz equilibration (D1 A D2, D1 E D2, D1 B, C D2) leaves the transfer function unchanged
        A, E, r, c = equilibrate_pencil(self.A, self.E, dense=True)
        B, C, D = r[:, None] * self.B, self.C * c[None, :], np.asarray(self.D)

        def dual(finite_first):
            Ad, Bd, Cd, Dd = _qz_reduction(A.T, E.T, C.T, B.T, D.T, self.n_finite, finite_first)
            return Ad.T, Cd.T, Bd.T, Dd.T

        forms = (("the system", lambda: _qz_reduction(A, E, B, C, D, self.n_finite, True)),
                 ("the system with its infinite eigenvalues ordered first",
                  lambda: _qz_reduction(A, E, B, C, D, self.n_finite, False)),
                 ("its dual (transposed) system", lambda: dual(True)),
                 ("its dual system with the infinite eigenvalues first", lambda: dual(False)))
        failures = []
        for what, reduce in forms:
            try:
                A_ss, B_ss, C_ss, D_ss = reduce()
            except ConvergenceError as exc:
                failures.append(f"{what}: {exc}")
                continue
            notes = ()
            if failures:
                notes = (note("qz-retry", f"the ordered QZ reduction failed ({'; '.join(failures)}); {what} was "
                              "reduced instead (exactly equivalent)", FallbackWarning, stacklevel=4),)
            return Realization(A_ss, B_ss, C_ss, D_ss, tuple(f"x{i}" for i in range(A_ss.shape[0])), "qz", notes)
        raise ConvergenceError(f"the ordered QZ reduction failed on every equivalent form ({'; '.join(failures)})")


def _qz_reduction(A, E, B, C, D, n_finite, finite_first: bool):
    """(A_ss, B_ss, C_ss, D_ss) of the finite part of the dense pencil by ordered QZ (its finite eigenvalues in
    the leading block, or with ``finite_first=False`` in the trailing one), decoupling, and the infinite
    block's feedthrough (the module text); ConvergenceError where LAPACK fails."""
    count = {}

    def select(a, b):  # ordqz hands the callable all eigenvalues of its unordered QZ at once
        mask = finite_mask(a, b, n_finite)
        count["nf"] = int(mask.sum())
        return mask if finite_first else ~mask

    try:
        with one_blas_thread():
            AA, EE, _, _, Q, Z = sla.ordqz(A, E, sort=select, output="real")
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise ConvergenceError(f"the ordered QZ reordering failed ({exc})") from None
    nf, n = count["nf"], A.shape[0]
    if nf == 0:
        raise MethodError("the descriptor system has no finite eigenvalues")
    k = nf if finite_first else n - nf  # the size of the leading block
    A11, A12, A22 = AA[:k, :k], AA[:k, k:], AA[k:, k:]
    E11, E12, E22 = EE[:k, :k], EE[:k, k:], EE[k:, k:]
    Bq, Cz = Q.T @ B, C @ Z
    if 0 < k < n:
        # decouple: [I Y; 0 I] (A, E) [I X; 0 I] block diagonal; tgsyl solves A11 R - L A22 = C, E11 R - L E22 = F
        R, L, scale, _, info = sla.lapack.dtgsyl(A11, A22, -A12, E11, E22, -E12)
        if info != 0:
            raise ConvergenceError(f"the generalized Sylvester equation of the QZ reduction failed (info {info})")
        X, Y = R / scale, -L / scale  # A11 X + Y A22 = -A12, E11 X + Y E22 = -E12
        Bq = np.vstack([Bq[:k] + Y @ Bq[k:], Bq[k:]])
        Cz = np.hstack([Cz[:, :k], Cz[:, k:] + Cz[:, :k] @ X])
    lead, trail = slice(0, k), slice(k, n)
    fin, inf = (lead, trail) if finite_first else (trail, lead)
    Af, Ef, Bf, Cf = AA[fin, fin], EE[fin, fin], Bq[fin], Cz[:, fin]
    Ai, Ei, Bi, Ci = AA[inf, inf], EE[inf, inf], Bq[inf], Cz[:, inf]
    if nf < n and Bq.shape[1]:  # without inputs there is no feedthrough to form
        try:
            Ai_inv_Bi = np.linalg.solve(Ai, Bi)
        except np.linalg.LinAlgError:
            raise MethodError("the descriptor system is not regular (det(sE - A) = 0)") from None
        D = D - Ci @ Ai_inv_Bi
        N = np.linalg.solve(Ai, Ei)
        term, scale_ref = Ai_inv_Bi, max(np.abs(D).max(), np.abs(Cf).max() * np.abs(Bf).max(), 1e-300)
        for _ in range(Ai.shape[0]):
            term = N @ term
            if np.abs(Ci @ term).max() > 1e-8 * scale_ref:
                raise MethodError("the descriptor system has an improper transfer function "
                                  "(outputs respond to derivatives of the inputs)")
    try:
        return np.linalg.solve(Ef, Af), np.linalg.solve(Ef, Bf), Cf, D
    except np.linalg.LinAlgError:
        raise MethodError(f"the descriptor system's finite part is singular: n_finite = {n_finite} does not "
                          "match its pencil") from None


def descriptor(E, A, B, C, D=None, *, states=None, inputs=None, outputs=None, n_finite=None,
               metadata=None) -> DescriptorSystem:
    """Create a :class:`DescriptorSystem`, checking shapes and names."""
    E, A, B, C = (_frozen(x) for x in (E, A, B, C))
    n, nu, ny = A.shape[0], B.shape[1], C.shape[0]
    D = _frozen(np.zeros((ny, nu)) if D is None else D)
    for M, shape, what in ((E, (n, n), "E"), (A, (n, n), "A"), (B, (n, nu), "B"), (C, (ny, n), "C"),
                           (D, (ny, nu), "D")):
        if M.shape != shape:
            raise MethodError(f"descriptor {what}: expected shape {shape}, received {M.shape}")
    for M, what in ((E, "E"), (A, "A"), (B, "B"), (C, "C"), (D, "D")):
        if not np.all(np.isfinite(M)):
            raise MethodError(f"descriptor {what}: expected finite entries")
    if n_finite is not None and (isinstance(n_finite, bool) or not isinstance(n_finite, (int, np.integer))
                                 or not 0 <= n_finite <= n):
        raise MethodError(f"descriptor n_finite: expected an integer from 0 to {n} (the states), "
                          f"received {n_finite!r}")
    names = []
    for given, size, prefix in ((states, n, "x"), (inputs, nu, "u"), (outputs, ny, "y")):
        given = tuple(given) if given is not None else tuple(f"{prefix}{i}" for i in range(size))
        if len(given) != size:
            raise MethodError(f"descriptor names: expected {size} {prefix}-names, received {len(given)}")
        names.append(given)
    return DescriptorSystem(E, A, B, C, D, *names, n_finite=n_finite, metadata=dict(metadata or {}))
