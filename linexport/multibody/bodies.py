r"""Rigid bodies in natural coordinates (García de Jalón & Bayo 1994, the paper's ref. [22]).

A body is described by *basic elements*: points (positions) and, in space,
unit vectors, whose global components are the coordinates q.  A material
point of the body with local coordinates :math:`\mathbf c` in the body basis
is

.. math:: \mathbf r(\mathbf c) = \mathbf r_0 + \mathbf X\,\mathbf c, \qquad
          \mathbf X = [\mathbf e_1, \dots, \mathbf e_d],

with :math:`\mathbf r_0` the body's first point and :math:`\mathbf e_k` the
differences of its other points to it or its vectors (in the plane,
:math:`\mathbf X = [\mathbf e_1, \mathbf S\mathbf e_1]` with
:math:`\mathbf S` the rotation by 90°).  The map is linear in q, so the mass
matrix is constant:

.. math:: \mathbf M = m\,\mathbf J_0^{\mathrm T}\mathbf J_0
   + \sum_k m\bar c_k(\mathbf J_0^{\mathrm T}\mathbf J_k + \mathbf J_k^{\mathrm T}\mathbf J_0)
   + \sum_{k,l} \Pi_{kl}\,\mathbf J_k^{\mathrm T}\mathbf J_l,

where :math:`\mathbf J_0 = \partial\mathbf r_0/\partial\mathbf q`,
:math:`\mathbf J_k = \partial\mathbf e_k/\partial\mathbf q`, :math:`\bar{\mathbf c}`
the centre of mass in local coordinates and :math:`\boldsymbol\Pi = \int
\mathbf c\,\mathbf c^{\mathrm T}\,dm = \mathbf X_0^{-1}[\bar{\mathbf I} +
m\,\mathbf d\,\mathbf d^{\mathrm T}]\mathbf X_0^{-\mathrm T}` from the second
moment :math:`\bar{\mathbf I} = \tfrac12\operatorname{tr}(\mathbf I)\mathbf 1 -
\mathbf I` of the inertia tensor about the centre of mass
(:math:`\mathbf d` = centre of mass − r₀, :math:`\mathbf X_0` the basis in the
reference configuration).  The body stays rigid under the constraints

.. math:: \mathbf e_k\cdot\mathbf e_l - (\mathbf e_k\cdot\mathbf e_l)_0 = 0, \qquad
          \mathbf x - \mathbf r_0 - \mathbf X\mathbf c_x = 0 \ \text{(further points)}, \qquad
          \mathbf v - \mathbf X\mathbf c_v = 0 \ \text{(further vectors)},

quadratic and linear, so their exact derivatives are cheap.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import ModelError

__all__ = ["Body", "Element", "basis_choice", "perp"]


@dataclass(frozen=True)
class Element:
    """A basic point or vector of a multibody model (a user's handle; its coordinates are ``name_x``…).

    Attributes
    ----------
    name : str
        The user's name.
    kind : str
        ``"point"`` or ``"vector"``.
    ground : bool
        Fixed to the ground (no coordinates).
    """

    name: str
    kind: str
    ground: bool


def perp(e):
    """The planar vector e turned by +90°: S e = (−e_y, e_x)."""
    return ca.vertcat(-e[1], e[0])


@dataclass
class Body:
    """A rigid body on basic elements, with its mass data (internal record of a builder).

    ``com`` is the centre of mass and ``inertia`` the inertia tensor about it (a
    scalar about the normal in the plane), both in the reference configuration
    and global axes; ``slender`` marks a uniform rod whose only basis direction
    is its axis (no inertia about it).
    """

    name: str
    elements: tuple[str, ...]
    mass: ca.SX
    com: ca.SX
    inertia: ca.SX
    slender: bool = False
    basis: tuple[str, ...] = ()  # the elements giving e_1..e_k (after the origin elements[0])
    welded: str | None = None  # joint name that expresses this body's elements in another's basis


def basis_choice(name: str, origin: np.ndarray, candidates: list[tuple[str, np.ndarray]], dim: int) -> tuple[str, ...]:
    """The first ``dim`` (planar: 1) linearly independent directions among a body's candidate elements.

    ``candidates`` are (element, direction at the reference) pairs: points'
    offsets from the origin and vectors.  Returns as many as are independent
    (0 for a point mass).
    """
    chosen: list[str] = []
    rows: list[np.ndarray] = []
    need = 1 if dim == 2 else 3
    scale = max([np.linalg.norm(v) for _, v in candidates] + [np.linalg.norm(origin), 1.0])
    for el, v in candidates:
        trial = np.array(rows + [v])
        if np.linalg.matrix_rank(trial, tol=1e-9 * scale) == len(trial):
            chosen.append(el)
            rows.append(v)
        if len(chosen) == need:
            break
    if dim == 3 and len(chosen) == 2:
        raise ModelError(f"body {name!r}: its points and vectors span only a plane at the reference configuration; "
                         "add a point or unit vector off that plane (natural coordinates need 3 directions)")
    return tuple(chosen)


def check_inertia(body: Body, mass: float, inertia: np.ndarray, dim: int) -> None:
    """ModelError naming the body if its mass or inertia is not physical (evaluated at the default parameters)."""
    if not np.isfinite(mass) or mass <= 0:
        raise ModelError(f"body {body.name!r}: mass must be positive, received {mass:g}")
    if dim == 2:
        if not np.isfinite(inertia).all() or float(inertia.reshape(-1)[0]) < 0:
            raise ModelError(f"body {body.name!r}: moment of inertia must be ≥ 0, received {float(inertia.reshape(-1)[0]):g}")
        return
    I = inertia.reshape(3, 3)
    if not np.isfinite(I).all() or np.max(np.abs(I - I.T)) > 1e-12 * max(np.max(np.abs(I)), 1e-300):
        raise ModelError(f"body {body.name!r}: inertia tensor must be symmetric, received {I.tolist()}")
    second = 0.5 * np.trace(I) * np.eye(3) - I  # second moment about the centre of mass: must be PSD
    if np.min(np.linalg.eigvalsh(I)) < 0 or np.min(np.linalg.eigvalsh(second)) < -1e-12 * max(np.trace(I), 1e-300):
        raise ModelError(f"body {body.name!r}: inertia tensor is not that of a mass distribution (positive "
                         "semi-definite, each principal moment at most the sum of the other two); received "
                         f"{I.tolist()}")


def second_moment(inertia: ca.SX, dim: int) -> ca.SX:
    """Ī = ½ tr(I)·1 − I about the centre of mass (planar: the isotropic 2×2 with trace I_z, which gives
    the same mass matrix as any other with that trace)."""
    if dim == 2:
        return inertia[0] / 2 * ca.SX.eye(2)
    I = ca.reshape(inertia, 3, 3)
    return 0.5 * ca.trace(I) * ca.SX.eye(3) - I
