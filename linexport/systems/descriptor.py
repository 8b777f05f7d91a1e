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
from ..errors import ConvergenceError, MethodError
from ..matrices import to_dense
from .statespace import finish_statespace, named_statespace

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
        # Ruiz equilibration (D1 A D2, D1 E D2, D1 B, C D2) leaves the transfer function unchanged
        As, Es, r, c = equilibrate_pencil(self.A, self.E)
        A, E = As.toarray(), Es.toarray()
        Bs, Cs = r[:, None] * self.B, self.C * c[None, :]
        # the finite eigenvalues first; ordqz hands the callable all eigenvalues of its unordered QZ at once
        count = {}

        def finite(a, b):
            mask = finite_mask(a, b, self.n_finite)
            count["nf"] = int(mask.sum())
            return mask

        try:
            AA, EE, _, _, Q, Z = sla.ordqz(A, E, sort=finite, output="real")
        except ValueError as exc:
            raise ConvergenceError(f"the ordered QZ reordering failed ({exc})") from None
        nf = count["nf"]
        if nf == 0:
            raise MethodError("the descriptor system has no finite eigenvalues")
        A11, A12, A22 = AA[:nf, :nf], AA[:nf, nf:], AA[nf:, nf:]
        E11, E12, E22 = EE[:nf, :nf], EE[:nf, nf:], EE[nf:, nf:]
        Bq, Cz = Q.T @ Bs, Cs @ Z
        if nf < A.shape[0]:
            # decouple: [I Y; 0 I] (A, E) [I X; 0 I] block diagonal; tgsyl solves A11 R - L A22 = C, E11 R - L E22 = F
            R, L, scale, _, info = sla.lapack.dtgsyl(A11, A22, -A12, E11, E22, -E12)
            if info != 0:
                raise ConvergenceError(f"the generalized Sylvester equation of the QZ reduction failed (info {info})")
            X, Y = R / scale, -L / scale  # A11 X + Y A22 = -A12, E11 X + Y E22 = -E12
            B1 = Bq[:nf] + Y @ Bq[nf:]
            C1, C2 = Cz[:, :nf], Cz[:, nf:] + Cz[:, :nf] @ X
            B2 = Bq[nf:]
            try:
                A22inv_B2 = np.linalg.solve(A22, B2)
            except np.linalg.LinAlgError:
                raise MethodError("the descriptor system is not regular (det(sE - A) = 0)") from None
            D = self.D - C2 @ A22inv_B2
            N = np.linalg.solve(A22, E22)
            term, scale_ref = A22inv_B2, max(np.abs(D).max(), np.abs(C1).max() * np.abs(B1).max(), 1e-300)
            for _ in range(A22.shape[0]):
                term = N @ term
                if np.abs(C2 @ term).max() > 1e-8 * scale_ref:
                    raise MethodError("the descriptor system has an improper transfer function "
                                      "(outputs respond to derivatives of the inputs)")
        else:
            B1, C1, D = Bq, Cz, self.D
        try:
            A_ss = np.linalg.solve(E11, A11)
            B_ss = np.linalg.solve(E11, B1)
        except np.linalg.LinAlgError:
            raise MethodError(f"the descriptor system's finite part is singular: n_finite = {self.n_finite} does not "
                              "match its pencil") from None
        sys = named_statespace(A_ss, B_ss, C1, D, [f"x{i}" for i in range(nf)], self.inputs, self.outputs)
        return finish_statespace(sys, dt, {**self.metadata, "reduction": "qz"})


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
