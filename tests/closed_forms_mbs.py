"""High-precision references for three textbook mechanisms, derived by hand from their energies.

This module is an independent check for models built with linexport's multibody builder. It uses no
linexport code: only mpmath, at 40 significant digits by default. Every function derives its quantities
from a kinetic energy ``T = q'^T M(q) q' / 2``, a potential ``V(q)`` and a Rayleigh dissipation function,
written in *minimal* coordinates:

* :func:`cartpole` -- cart on a rail carrying a uniform-rod pole (2 DOF, closed-form adjugate).
* :func:`slider_crank` -- planar crank, connecting rod and sprung slider (1 DOF, closed-form derivatives).
* :func:`bricard` -- Bricard's over-constrained 6R loop, IFToMM benchmark A04 (1 DOF, exact closure
  ``(1 + sin phi)(1 + sin psi) = 1``).

Conventions
-----------
Planar models lie in the x-y plane, and gravity ``g`` acts along -y. A "uniform rod" has its mass spread
evenly along a segment, so its centroidal inertia is ``m L^2 / 12``. The linearization of
``M(q) q'' = f(q, q', u)`` about a static equilibrium is ``M ds'' + C ds' + K ds = B du``. Its
eigenvalues are the roots of ``det(M s^2 + C s + K) = 0``, returned as ``mpmath.mpc``. A transfer
function is ``G(s) = c^T (M s^2 + C s + K)^{-1} b``, where ``b`` is the column of generalized forces of
the input and ``c`` is the row of partial derivatives of the output with respect to the coordinates.
Because ``G`` does not depend on the choice of coordinates, a model written in other (for example
redundant or natural) coordinates must give the same values at the same complex ``s``.

The returned numbers are mpmath numbers that keep their full precision. Outside a
``mpmath.workdps`` block, arithmetic on them runs at mpmath's global precision.
"""

import mpmath

__all__ = [
    "BRICARD_AXES",
    "BRICARD_POINTS",
    "bricard",
    "bricard_chain",
    "bricard_kinematics",
    "bricard_relation",
    "cartpole",
    "cartpole_energies",
    "slider_crank",
    "slider_crank_energies",
]

DPS = 40


def _mpf(x):
    """A number at the working precision; a Python float is read as the decimal it prints as (9.81 is
    9.81, not the nearest binary double), so that the references are exact for the stated decimals."""
    return mpmath.mpf(repr(float(x))) if isinstance(x, float) else mpmath.mpf(x)


def _mpc(s):
    if s is None:
        return None
    s = complex(s) if isinstance(s, (int, float, complex)) else mpmath.mpc(s)
    return mpmath.mpc(_mpf(s.real), _mpf(s.imag))


def _clean(z, scale):
    """An mpc with a real/imaginary part below round-off (relative to ``scale``) set to exactly zero."""
    z = mpmath.mpc(z)
    tol = scale * mpmath.mpf(10) ** (-(mpmath.mp.dps - 8))
    re = z.real if abs(z.real) > tol else mpmath.mpf(0)
    im = z.imag if abs(z.imag) > tol else mpmath.mpf(0)
    return mpmath.mpc(re, im)


def _sort(eigs):
    return sorted(eigs, key=lambda z: (z.imag, z.real))


def _poly_roots(coeffs):
    """Roots of ``sum coeffs[k] s^k`` (ascending coefficients). Exactly zero low-order coefficients are
    taken out as exact zero roots; the remaining polynomial is solved by ``mpmath.polyroots``."""
    coeffs = list(coeffs)
    zeros = 0
    while coeffs and coeffs[0] == 0:
        coeffs.pop(0)
        zeros += 1
    while coeffs and coeffs[-1] == 0:
        coeffs.pop()
    roots = [mpmath.mpc(0)] * zeros
    if len(coeffs) > 1:
        scale = max(abs(c) for c in coeffs) / abs(coeffs[-1])
        found = mpmath.polyroots(coeffs[::-1], maxsteps=200, extraprec=2 * mpmath.mp.prec)
        roots += [_clean(r, 1 + scale) for r in found]
    return roots


def _quadratic_roots(a, b, c):
    """The two roots of ``a s^2 + b s + c = 0``."""
    disc = mpmath.sqrt(mpmath.mpc(b * b - 4 * a * c))
    return [_clean((-b + disc) / (2 * a), 1), _clean((-b - disc) / (2 * a), 1)]


# ----------------------------------------------------------------------------------------------------
# 1. cart-pole
# ----------------------------------------------------------------------------------------------------

def cartpole(m_cart=1.0, m_pole=0.2, L=0.5, g=9.81, b=0.0, upright=True, s=None, dps=DPS):
    """Cart-pole linearized about the upright or the hanging equilibrium.

    The model is a cart of mass ``m_cart`` that moves along x on a horizontal, frictionless rail. A
    viscous force ``-b x'`` acts on the cart, and the input is a horizontal force ``F`` on the cart. A
    uniform rod of length ``L`` and mass ``m_pole`` is hinged to the cart's reference point
    ``(x, 0)`` by a frictionless revolute joint about z. Gravity acts along -y.

    Parameters
    ----------
    m_cart, m_pole, L, g, b : float
        Cart mass, pole mass, pole length, gravity and the cart's viscous friction coefficient.
    upright : bool
        True linearizes about the pole pointing straight up, False about it hanging straight down.
    s : complex, optional
        If given, the transfer functions are evaluated at this Laplace variable.
    dps : int
        mpmath working precision in decimal digits.

    Returns
    -------
    dict
        ``eigenvalues``
            The 4 roots of ``det(M s^2 + C s + K)``, sorted by (imag, real), as ``mpmath.mpc``.
        ``M``, ``C``, ``K``
            The 2 x 2 linearized matrices (``mpmath.matrix``) in ``q = (x, theta)``.
        ``B``
            The input column ``(1, 0)``.
        ``outputs``
            The output rows ``{"x": (1, 0), "tip_x": (1, -sigma L), "theta": (0, 1)}``.
        ``G``
            Only if ``s`` is given: ``{"x", "tip_x", "theta"}``, the transfer functions from F to the
            cart position, to the x coordinate of the pole tip and to the pole's CCW angle.

    Notes
    -----
    Coordinates are ``q = (x, theta)``, where theta is the pole's counter-clockwise angle measured from
    the vertical of the chosen equilibrium. Write ``sigma = +1`` for upright and ``-1`` for hanging.
    The unit vector along the pole, from pivot to tip, is ``e = (-sigma sin theta, sigma cos theta)``.
    The pole's centre is at ``(x, 0) + (L/2) e`` and its tip at ``(x, 0) + L e``, so the tip's x
    coordinate is ``x - sigma L sin theta``. The increment ``d theta`` is the pole's CCW rotation away
    from the equilibrium, so it is the same whichever vertical theta is measured from.

    The energies are::

        T = (m_cart + m_pole) x'^2 / 2 - sigma (m_pole L / 2) cos(theta) x' theta' + (m_pole L^2 / 3) theta'^2 / 2
        V = sigma m_pole g (L / 2) cos(theta),    Rayleigh D = b x'^2 / 2.

    Here ``m_pole L^2/3 = m_pole (L/2)^2 + m_pole L^2/12`` is the pole's inertia about the pivot.
    Linearizing at ``theta = 0`` gives, with ``J = m_pole L^2/3``, ``h = m_pole L/2`` and
    ``Mt = m_cart + m_pole``::

        M = [[Mt, -sigma h], [-sigma h, J]],   C = diag(b, 0),   K = diag(0, -sigma h g),   B = (1, 0).

    The characteristic polynomial is
    ``Delta(s) = (Mt s^2 + b s)(J s^2 - sigma h g) - h^2 s^4``. Its roots are found with
    ``mpmath.polyroots``, after the exact zero roots are taken out. The adjugate gives::

        G_x     = (J s^2 - sigma h g) / Delta
        G_theta = sigma h s^2 / Delta
        G_tip   = G_x - sigma L G_theta = -(m_pole L^2/6 s^2 + sigma h g) / Delta.
    """
    with mpmath.workdps(dps):
        mc, mp_, L, g, b = (_mpf(v) for v in (m_cart, m_pole, L, g, b))
        sig = 1 if upright else -1
        Mt, J, h = mc + mp_, mp_ * L**2 / 3, mp_ * L / 2
        M = mpmath.matrix([[Mt, -sig * h], [-sig * h, J]])
        C = mpmath.matrix([[b, 0], [0, 0]])
        K = mpmath.matrix([[0, 0], [0, -sig * h * g]])
        # Delta(s) = (Mt s^2 + b s)(J s^2 - sig h g) - h^2 s^4, ascending coefficients
        coeffs = [mpmath.mpf(0), -sig * h * g * b, -sig * h * g * Mt, b * J, Mt * J - h * h]
        out = {
            "eigenvalues": _sort(_poly_roots(coeffs)),
            "M": M, "C": C, "K": K,
            "B": mpmath.matrix([1, 0]),
            "outputs": {"x": (mpmath.mpf(1), mpmath.mpf(0)), "tip_x": (mpmath.mpf(1), -sig * L),
                        "theta": (mpmath.mpf(0), mpmath.mpf(1))},
        }
        s = _mpc(s)
        if s is not None:
            delta = (Mt * s**2 + b * s) * (J * s**2 - sig * h * g) - h**2 * s**4
            gx = (J * s**2 - sig * h * g) / delta
            gth = sig * h * s**2 / delta
            out["G"] = {"x": gx, "tip_x": -(mp_ * L**2 / 6 * s**2 + sig * h * g) / delta, "theta": gth}
        return out


def cartpole_energies(q, qd, m_cart=1.0, m_pole=0.2, L=0.5, g=9.81, upright=True):
    """``(T, V)`` of the cart-pole at ``q = (x, theta)`` and ``qd = (x', theta')`` (see :func:`cartpole`)."""
    _, th = q
    xd, thd = qd
    m_cart, m_pole, L, g = (_mpf(v) for v in (m_cart, m_pole, L, g))
    sig = 1 if upright else -1
    T = ((m_cart + m_pole) * xd**2 / 2 - sig * m_pole * L / 2 * mpmath.cos(th) * xd * thd
         + m_pole * L**2 / 3 * thd**2 / 2)
    V = sig * m_pole * g * L / 2 * mpmath.cos(th)
    return T, V


# ----------------------------------------------------------------------------------------------------
# 2. slider-crank
# ----------------------------------------------------------------------------------------------------

def _slider_crank_geometry(th, r, l):
    """``x_B`` and its first and second derivatives with respect to theta, and ``beta'``, where beta is
    the connecting rod's angle. Here ``S = sqrt(l^2 - r^2 sin^2 theta)``."""
    sn, cs = mpmath.sin(th), mpmath.cos(th)
    S = mpmath.sqrt(l**2 - r**2 * sn**2)
    xB = r * cs + S
    dxB = -r * sn - r**2 * sn * cs / S
    ddxB = -r * cs - r**2 * (cs**2 - sn**2) / S - r**4 * sn**2 * cs**2 / S**3
    dbeta = -r * cs / S
    return xB, dxB, ddxB, dbeta


def slider_crank_energies(th, thd, r=0.2, l=0.5, m1=1.0, m2=1.5, m3=2.0, k=1000.0, x0=0.5, g=9.81):
    """``(T, V)`` of the slider-crank at crank angle ``th`` and rate ``thd`` (see :func:`slider_crank`)."""
    r, l, m1, m2, m3, k, x0, g = (_mpf(v) for v in (r, l, m1, m2, m3, k, x0, g))
    xB, dxB, _, dbeta = _slider_crank_geometry(th, r, l)
    dG2 = ((-r * mpmath.sin(th) + dxB) / 2, r * mpmath.cos(th) / 2)
    meff = m1 * r**2 / 3 + m2 * (dG2[0]**2 + dG2[1]**2) + m2 * l**2 / 12 * dbeta**2 + m3 * dxB**2
    V = (m1 + m2) * g * r / 2 * mpmath.sin(th) + k * (xB - x0)**2 / 2
    return meff * thd**2 / 2, V


def slider_crank(r=0.2, l=0.5, m1=1.0, m2=1.5, m3=2.0, k=1000.0, x0=0.5, c=0.0, g=9.81, theta_guess=1.0,
                 s=None, dps=DPS):
    """Planar slider-crank with a sprung slider: the static equilibrium and its linearization.

    The model has the ground pivot O at the origin. The crank OA is a uniform rod of length ``r`` and
    mass ``m1``, with ``A = r (cos theta, sin theta)``. The connecting rod AB is a uniform rod of length
    ``l`` and mass ``m2``, with revolute joints at A and B. The slider is a point mass ``m3`` at
    ``B = (x_B, 0)`` on the x axis, on the branch with B to the right of O::

        x_B = r cos(theta) + S,    S = sqrt(l^2 - r^2 sin^2 theta).

    A spring force ``-k (x_B - x0)`` and a damper force ``-c x_B'`` act on the slider along x. Gravity
    acts along -y on the crank and the rod; on the slider it does no work. The input is a torque
    ``tau`` on the crank about O (CCW positive), so its generalized force is ``tau`` itself.

    Parameters
    ----------
    r, l, m1, m2, m3, k, x0, c, g : float
        Crank length, rod length, the three masses, spring stiffness, spring free position, damper
        coefficient and gravity.
    theta_guess : float
        The equilibrium returned is the root of ``V'(theta) = 0`` nearest to this angle.
    s : complex, optional
        If given, the transfer functions are evaluated at this Laplace variable.
    dps : int
        mpmath working precision.

    Returns
    -------
    dict
        ``theta``, ``x_B``
            The equilibrium crank angle theta* and the slider position x_B(theta*).
        ``m_eff``, ``stiffness``, ``damping``
            ``m_eff(theta*)``, ``V''(theta*)`` and ``c x_B'(theta*)^2``.
        ``dxB``
            ``x_B'(theta*)``, the output row of x_B.
        ``eigenvalues``
            The two roots of ``m_eff s^2 + c x_B'^2 s + V'' = 0``, sorted by (imag, real).
        ``stable``
            True if ``V''(theta*) > 0``.
        ``equilibria``
            Every root of ``V'`` in ``[theta_guess - pi, theta_guess + pi)``.
        ``G``
            Only if ``s`` is given: ``{"x_B", "theta"}``, the transfer functions from tau.

    Notes
    -----
    The connecting rod's angle is ``beta = -asin(r sin theta / l)``, so ``beta' = -r cos theta / S``.
    Its centre is ``G2 = (A + B) / 2``, so
    ``G2' = ((-r sin theta + x_B') / 2, r cos theta / 2)``. The derivatives of x_B, written out by
    hand, are::

        x_B'  = -r sin th - r^2 sin th cos th / S
        x_B'' = -r cos th - r^2 cos 2th / S - r^4 sin^2 th cos^2 th / S^3

    The energies are::

        T = m_eff(theta) theta'^2 / 2,
        m_eff = m1 r^2/3 + m2 |G2'|^2 + m2 l^2/12 beta'^2 + m3 x_B'^2,
        V = (m1 + m2) g (r/2) sin theta + k (x_B - x0)^2 / 2,    D = c x_B'^2 theta'^2 / 2,

    which give::

        V'  = (m1 + m2) g (r/2) cos theta + k (x_B - x0) x_B'
        V'' = -(m1 + m2) g (r/2) sin theta + k (x_B'^2 + (x_B - x0) x_B'').

    Because the equilibrium is at rest, the ``m_eff'`` term drops out of the linearization:
    ``m_eff d theta'' + c x_B'^2 d theta' + V'' d theta = d tau``. So
    ``G_theta = 1 / (m_eff s^2 + c x_B'^2 s + V'')`` and ``G_xB = x_B' G_theta``.

    The roots of V' are found by sampling it at 720 points over one turn centred on ``theta_guess``.
    Each sign change is refined with ``mpmath.findroot`` (Anderson's method on the bracket, then
    Newton's method with V''), and the root nearest ``theta_guess`` is linearized.
    """
    with mpmath.workdps(dps):
        r, l, m1, m2, m3, k, x0, c, g = (_mpf(v) for v in (r, l, m1, m2, m3, k, x0, c, g))
        if not r < l:
            raise ValueError("needs r < l (the slider-crank locks otherwise)")
        wg = (m1 + m2) * g * r / 2

        def dV(th):
            xB, dxB, _, _ = _slider_crank_geometry(th, r, l)
            return wg * mpmath.cos(th) + k * (xB - x0) * dxB

        def ddV(th):
            xB, dxB, ddxB, _ = _slider_crank_geometry(th, r, l)
            return -wg * mpmath.sin(th) + k * (dxB**2 + (xB - x0) * ddxB)

        guess = _mpf(theta_guess)
        n = 720
        grid = [guess - mpmath.pi + 2 * mpmath.pi * i / n for i in range(n + 1)]
        vals = [dV(t) for t in grid]
        roots = []
        for a, bb, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]):
            if fa == 0:
                roots.append(a)
            elif fa * fb < 0:
                t = mpmath.findroot(dV, (a, bb), solver="anderson")
                t = mpmath.findroot(dV, t, solver="newton", df=ddV)
                roots.append(t)
        if not roots:
            raise ValueError("no static equilibrium found")
        th = min(roots, key=lambda t: abs(t - guess))
        xB, dxB, _, _ = _slider_crank_geometry(th, r, l)
        meff = 2 * slider_crank_energies(th, 1, r, l, m1, m2, m3, k, x0, g)[0]
        stiff = ddV(th)
        damp = c * dxB**2
        out = {
            "theta": th, "x_B": xB, "dxB": dxB, "m_eff": meff, "stiffness": stiff, "damping": damp,
            "eigenvalues": _sort(_quadratic_roots(meff, damp, stiff)), "stable": stiff > 0,
            "equilibria": roots, "dV_residual": dV(th),
        }
        s = _mpc(s)
        if s is not None:
            gth = 1 / (meff * s**2 + damp * s + stiff)
            out["G"] = {"x_B": dxB * gth, "theta": gth}
        return out


# ----------------------------------------------------------------------------------------------------
# 3. Bricard's mechanism (IFToMM A04)
# ----------------------------------------------------------------------------------------------------

#: Joint points P1..P6 in the assembly configuration (m), as specified by the IFToMM
#: benchmark A04 in its OpenSim re-implementation (repo RehabEngGroup/MBSbenchmarksInOpenSim, src/A04) and
#: the Chrono course model (repo taylome/ME751_Fall2016, ME751_HW9_P3.cpp), which agree.
BRICARD_POINTS = ((0, 0, 0), (1, 0, 0), (1, -1, 0), (1, -1, 1), (0, -1, 1), (0, 0, 1))
#: Joint axes 1..6 (unit vectors, right-hand positive rotation) in the assembly configuration.
BRICARD_AXES = ((0, 1, 0), (0, 0, 1), (1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 0, 0))
_ROD_MASS = 1


def _rod_inertia():
    """(I_long, I_trans) of a 1 kg, 1 x 0.1 x 0.1 m box, at the working precision."""
    a = mpmath.mpf(1) / 10
    return _ROD_MASS * (a**2 + a**2) / 12, _ROD_MASS * (1 + a**2) / 12   # 1.6667e-3, 8.4167e-2 kg m^2


def _v(p):
    return [mpmath.mpf(x) for x in p]


def _matvec(R, x):
    return [R[i][0] * x[0] + R[i][1] * x[1] + R[i][2] * x[2] for i in range(3)]


def _matmul(A, B):
    return [[sum(A[i][k] * B[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _sub(a, b):
    return [x - y for x, y in zip(a, b)]


def _add(a, b):
    return [x + y for x, y in zip(a, b)]


def _rot(a, t):
    """Rodrigues' rotation by angle t about the unit axis a."""
    c, s = mpmath.cos(t), mpmath.sin(t)
    x, y, z = a
    C = 1 - c
    return [[c + x * x * C, x * y * C - z * s, x * z * C + y * s],
            [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
            [z * x * C - y * s, z * y * C + x * s, c + z * z * C]]


def bricard_relation(phi, branch="small"):
    """Joint angle psi (joints 2, 4, 6) as a function of phi (joints 1, 3, 5) on the loop's two branches.

    The closure condition is ``(1 + sin phi)(1 + sin psi) = 1``, that is
    ``sin phi + sin psi + sin phi sin psi = 0``. It is the same relation as the stated
    ``u w^2 + (u + 1)^2 w + u = 0`` with ``u = tan(phi/2)`` and ``w = tan(psi/2)``. Solving for psi
    gives ``psi = asin(-sin phi / (1 + sin phi))`` on the ``"small"`` branch, with psi in
    [-pi/6, pi/2], which contains the assembly configuration phi = psi = 0. On the ``"large"`` branch
    ``psi = pi - asin(...)``. Both need ``sin phi >= -1/2``. Returns ``(psi, dpsi/dphi)``; the slope
    comes from implicit differentiation,
    ``psi' = -cos phi (1 + sin psi) / (cos psi (1 + sin phi))``.
    """
    phi = _mpf(phi)
    sp = mpmath.sin(phi)
    arg = -sp / (1 + sp)
    if arg > 1:
        raise ValueError("phi outside the reachable range sin(phi) >= -1/2")
    a = mpmath.asin(arg)
    psi = a if branch == "small" else mpmath.pi - a
    dpsi = -mpmath.cos(phi) * (1 + mpmath.sin(psi)) / (mpmath.cos(psi) * (1 + sp))
    return psi, dpsi


def bricard_chain(angles):
    """Poses of rods 1..5 for the six joint angles ``(t1, ..., t6)`` (product of exponentials).

    In the assembly configuration (all angles zero) the rods lie along the cube edges in
    ``BRICARD_POINTS``, and each rod's frame coincides with the world frame. Joint i turns body i
    relative to body i-1 by ``t_i`` about the axis ``BRICARD_AXES[i]`` through ``BRICARD_POINTS[i]``,
    both taken in the assembly configuration. Body 0 is the ground and body 6 is the ground again. The
    pose of body k is ``g_k = e^(xi_1 t1) ... e^(xi_k tk)``, with ``e^(xi t) x = R(t)(x - P) + P``.

    Returns a list of 6 tuples ``(R_k, p_k, axis_k, point_k)`` for k = 1..6. ``x -> R_k x + p_k`` is
    the pose of body k (k = 6 is the end of the chain, which closure requires to be the identity).
    ``axis_k`` and ``point_k`` are joint k's current axis and point in the world frame. The
    velocities use them: ``dc/dt_i = axis_i x (c - point_i)`` for a point c of any body k >= i.
    """
    R = [[mpmath.mpf(int(i == j)) for j in range(3)] for i in range(3)]
    p = [mpmath.mpf(0)] * 3
    out = []
    for a, P, t in zip(BRICARD_AXES, BRICARD_POINTS, angles):
        a, P = _v(a), _v(P)
        axis, point = _matvec(R, a), _add(_matvec(R, P), p)
        Ri = _rot(a, t)
        pi = _sub(P, _matvec(Ri, P))
        p = _add(_matvec(R, pi), p)
        R = _matmul(R, Ri)
        out.append((R, p, axis, point))
    return out


def bricard_kinematics(phi, branch="small", g=9.81):
    """Positions, potential energy and effective inertia of Bricard's mechanism at joint-1 angle phi.

    Parameters
    ----------
    phi : number
        The configuration parameter. It is the rotation of rod 1 relative to the ground about joint
        1's axis +y (right-hand rule), measured from the assembly configuration. Joints 3 and 5 turn by
        the same phi, and joints 2, 4 and 6 by ``psi(phi)`` from :func:`bricard_relation`. Every joint
        angle is the relative rotation of body i with respect to body i-1 about ``BRICARD_AXES[i]``,
        where the bodies are numbered ground, rod 1, ..., rod 5, ground.
    branch : {"small", "large"}
        The branch of psi (see :func:`bricard_relation`).
    g : float
        Gravity along -y.

    Returns
    -------
    dict
        ``psi``, ``dpsi``
            psi and dpsi/dphi.
        ``angles``
            The six joint angles ``(phi, psi, phi, psi, phi, psi)``.
        ``points``
            P1..P6, the joint points in the world frame. Joint i joins rod i-1 and rod i; ``P_{i+1}`` is
            computed as the image of the assembly point under rod i's pose.
        ``centres``
            The rods' centres of mass (their midpoints).
        ``closure``
            The largest entry of ``g_6 - identity``, which is zero when the loop closes exactly.
        ``V``
            ``sum_k m_k g y_{c,k}``: gravity on the rods' centres, with the datum at y = 0.
        ``dV``
            dV/dphi, computed exactly from the joint twists.
        ``m_eff``
            ``sum_k (m |c_k'|^2 + omega_k . I_k omega_k)``, where ``'`` is d/dphi, so that
            ``T = m_eff phi'^2 / 2``. ``omega_k = sum_{i<=k} axis_i theta_i'`` and
            ``c_k' = sum_{i<=k} axis_i x (c_k - point_i) theta_i'``, with
            ``theta' = (1, psi', 1, psi', 1, psi')``. The world inertia is
            ``I_k = R_k I_k0 R_k^T``, and ``I_k0 = I_long e e^T + I_trans (1 - e e^T)`` for a rod along
            the unit vector e in the assembly configuration.
    """
    phi = _mpf(phi)
    psi, dpsi = bricard_relation(phi, branch)
    out = _bricard_state([phi, psi, phi, psi, phi, psi], [1, dpsi, 1, dpsi, 1, dpsi], _mpf(g))
    out.update(psi=psi, dpsi=dpsi)
    return out


def _bricard_state(angles, rates, g):
    """Points, V, dV/dp and m_eff (about a parameter p) for joint angles ``angles`` and rates ``dangles/dp``."""
    chain = bricard_chain(angles)
    eye = [[int(i == j) for j in range(3)] for i in range(3)]
    R6, p6 = chain[5][0], chain[5][1]
    closure = max([abs(R6[i][j] - eye[i][j]) for i in range(3) for j in range(3)] + [abs(x) for x in p6])
    pts = [_v(P) for P in BRICARD_POINTS]
    points = [chain[0][3]] + [_add(_matvec(chain[k][0], pts[k + 1]), chain[k][1]) for k in range(5)]
    centres, V, dV, meff = [], 0, 0, 0
    i_long, i_trans = _rod_inertia()
    for k in range(5):
        R, p = chain[k][0], chain[k][1]
        c0 = [(x + y) / 2 for x, y in zip(pts[k], pts[k + 1])]
        c = _add(_matvec(R, c0), p)
        centres.append(c)
        omega, vc = [0, 0, 0], [0, 0, 0]
        for i in range(k + 1):
            ax, pt = chain[i][2], chain[i][3]
            omega = _add(omega, [x * rates[i] for x in ax])
            vc = _add(vc, [x * rates[i] for x in _cross(ax, _sub(c, pt))])
        e = _sub(pts[k + 1], pts[k])
        # omega . R I0 R^T omega with I0 = I_long e e^T + I_trans (1 - e e^T)
        wb = [_dot([R[0][j], R[1][j], R[2][j]], omega) for j in range(3)]      # R^T omega
        we = _dot(wb, e)
        rot = i_long * we**2 + i_trans * (_dot(wb, wb) - we**2)
        meff += _ROD_MASS * _dot(vc, vc) + rot
        V += _ROD_MASS * g * c[1]
        dV += _ROD_MASS * g * vc[1]
    return {"angles": angles, "points": points, "centres": centres, "closure": closure, "V": V, "dV": dV,
            "m_eff": meff}


def bricard(phi=None, s=None, branch="small", g=9.81, dps=DPS):
    """Bricard's mechanism (IFToMM A04): its equilibria under gravity and the small oscillation about the stable one.

    The model has five rods, each 1 m long with mass 1 kg and a 0.1 x 0.1 m square section. Their
    inertia is ``1.6667e-3 kg m^2`` about the long axis and ``8.4167e-2 kg m^2`` about both
    transverse axes. Six revolute joints join ground, rod 1, ..., rod 5 and ground again, with the
    points and axes of ``BRICARD_POINTS`` and ``BRICARD_AXES`` (A04 table). Gravity 9.81 acts along -y
    on the rods' centres. Grubler's count gives 0 DOF, but the motion is
    ``(t1..t6) = (phi, psi, phi, psi, phi, psi)`` with ``(1 + sin phi)(1 + sin psi) = 1``, a single
    closed curve on the (phi, psi) torus. The loop closes identically along it, as checked in the
    tests to 1e-25.

    Parameters
    ----------
    phi : number, optional
        If given, the kinematics of :func:`bricard_kinematics` at this joint-1 angle are added
        under ``"at"``, together with ``V''(phi)``.
    s : complex, optional
        If given, ``G`` holds the transfer functions from a torque ``tau1`` at joint 1 (on rod 1
        about +y, with the reaction on the ground) to phi and to P3's coordinates x, y and z, at the
        stable equilibrium. The generalized force of tau1 is ``tau1 dt1/dphi = tau1``.
    branch : {"small", "large"}
        The branch used for ``"at"``.
    g : float
        Gravity.
    dps : int
        mpmath working precision.

    Returns
    -------
    dict
        ``equilibria``
            A list of dicts ``{phi, psi, branch, V, V2, m_eff, stable, eigenvalues}``, one per
            equilibrium found over the full cycle.
        ``phi``, ``psi``
            The stable equilibrium, where ``phi = pi/2`` and ``psi = -pi/6``.
        ``V``, ``m_eff``, ``V2``
            V, m_eff and ``V''`` (d/dphi) at the stable equilibrium.
        ``eigenvalues``
            ``+-sqrt(-V''/m_eff)``, sorted by (imag, real).
        ``omega``, ``period``
            ``sqrt(V''/m_eff)`` and ``2 pi / omega``.
        ``P3``
            The joint-3 point at the stable equilibrium.
        ``points``
            All six joint points at the stable equilibrium.
        ``dP3``
            ``dP3/dphi`` at the stable equilibrium, the output rows of P3.
        ``at``, ``G``
            As described under Parameters.

    Notes
    -----
    Closure relation. The stated relation ``u w^2 + (u+1)^2 w + u = 0``, with ``u = tan(phi/2)``,
    ``w = tan(psi/2)``, joints 1, 3, 5 turning by phi and joints 2, 4 (and 6, which the statement
    leaves out) by psi, is correct for the table's axes taken positive in the right-hand sense. In
    symmetric functions ``sigma = u + w`` and ``pi = u w`` it reads ``sigma (pi + 1) = -2 pi``, that is
    ``sin phi + sin psi + sin phi sin psi = 0``. It is used here in that form.

    The cycle. Since ``sin phi >= -1/2``, phi only ranges over [-pi/6, 7pi/6]. The curve runs along
    the small branch (psi in [-pi/6, pi/2]) from ``(-pi/6, pi/2)`` through the assembly point (0, 0)
    and ``(pi/2, -pi/6)`` to ``(7pi/6, pi/2)``. It comes back along the large branch
    (``psi -> pi - psi``). phi turns back at ``phi = -pi/6`` and ``phi = 7pi/6``, where ``psi = pi/2``.

    Equilibria. dV along the cycle is sampled in the phi chart on both branches (away from the
    turning points) and in the psi chart near them. In the psi chart, ``phi = asin(-sin psi/(1 + sin
    psi))`` or ``pi - asin(...)``, with ``dphi/dpsi`` from the same implicit differentiation. Sign
    changes are refined with ``mpmath.findroot``. The free mechanism has two equilibria on the cycle.
    The minimum of V is at ``(phi, psi) = (pi/2, -pi/6)`` on the small branch (stable). The maximum is
    at ``(pi/2, 7pi/6)`` on the large branch (unstable). Both lie at phi = pi/2 exactly, because the
    curve and V are symmetric under ``phi -> pi - phi``. ``V'' = d^2 V/dphi^2`` is
    ``mpmath.diff`` of the exact dV/dphi. Since dV = 0 there, ``V''/m_eff`` is the same in any
    coordinate.

    Closed forms at the stable equilibrium, for g = 9.81 (checked in the tests to 1e-25): the joint
    points are P1..P6 = (0,0,0), (0,0,-1), (0,-sqrt3/2,-1/2), (0,-sqrt3,0), (0,-sqrt3/2,1/2),
    (0,0,1), a planar hexagon in x = 0. Also ``V = -2 sqrt(3) g``, ``V'' = sqrt(3) g / 6``,
    ``m_eff = 4411/2400``, ``omega^2 = 400 sqrt(3) g / 4411`` and ``dP3/dphi = (-1/2, 0, 0)``.
    The unstable equilibrium has ``V = +2 sqrt(3) g`` and the same ``|V''|`` and m_eff. For
    comparison with A04's plots, the large swing released from rest at the assembly
    configuration (phi from 0 to pi and back) has period
    ``2 int_0^pi sqrt(m_eff / (2 (V(0) - V))) dphi = 4.99171 s`` (computed once with
    ``mpmath.quad``, not returned).
    """
    with mpmath.workdps(dps):
        g = _mpf(g)

        def dV(ph, br):
            return bricard_kinematics(ph, br, g)["dV"]

        def dV_psi_chart(ps, br):
            # the relation is symmetric: phi(psi) on branch br; returns dV/dpsi
            ph, dph = bricard_relation(ps, br)
            return _bricard_state([ph, ps, ph, ps, ph, ps], [dph, 1, dph, 1, dph, 1], g)["dV"]

        # --- scan the cycle for critical points of V -------------------------------------------
        found = []
        with mpmath.workdps(20):
            lo, hi, n = -mpmath.pi / 6 + mpmath.mpf("0.05"), 7 * mpmath.pi / 6 - mpmath.mpf("0.05"), 96
            for br in ("small", "large"):
                grid = [lo + (hi - lo) * i / n for i in range(n + 1)]
                vals = [dV(t, br) for t in grid]
                for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]):
                    if fa * fb <= 0:
                        found.append(("phi", br, (a, b)))
            # near the turning points: psi chart, psi in (pi/2 - 0.6, pi/2 + 0.6), both phi-branches
            lo, hi, n = mpmath.pi / 2 - mpmath.mpf("0.6"), mpmath.pi / 2 + mpmath.mpf("0.6"), 24
            for br in ("small", "large"):
                grid = [lo + (hi - lo) * i / n for i in range(n + 1)]
                vals = [dV_psi_chart(t, br) for t in grid]
                for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]):
                    if fa * fb <= 0:
                        found.append(("psi", br, (a, b)))
        equilibria = []
        for chart, br, (a, b) in found:
            if chart == "phi":
                ph = mpmath.findroot(lambda t, br=br: dV(t, br), (mpmath.mpf(a), mpmath.mpf(b)), solver="anderson")
                psi = bricard_relation(ph, br)[0]
                bphi = br
            else:  # pragma: no cover - no equilibrium lies near the turning points
                ps = mpmath.findroot(lambda t, br=br: dV_psi_chart(t, br), (mpmath.mpf(a), mpmath.mpf(b)),
                                     solver="anderson")
                ph = bricard_relation(ps, br)[0]
                bphi = min(("small", "large"), key=lambda b_: abs(bricard_relation(ph, b_)[0] - ps))
                psi = ps
            if any(abs(ph - e["phi"]) < 1e-10 and abs(psi - e["psi"]) < 1e-10 for e in equilibria):
                continue
            kin = bricard_kinematics(ph, bphi, g)
            V2 = mpmath.diff(lambda t, bphi=bphi: dV(t, bphi), ph)
            eigs = _sort([_clean(mpmath.sqrt(mpmath.mpc(-V2 / kin["m_eff"])), 1),
                          _clean(-mpmath.sqrt(mpmath.mpc(-V2 / kin["m_eff"])), 1)])
            equilibria.append({"phi": ph, "psi": psi, "branch": bphi, "V": kin["V"], "V2": V2,
                               "m_eff": kin["m_eff"], "stable": V2 > 0, "eigenvalues": eigs,
                               "dV_residual": kin["dV"]})
        stable = [e for e in equilibria if e["stable"]]
        if len(stable) != 1:
            raise RuntimeError(f"expected one stable equilibrium, found {len(stable)}")
        e = stable[0]
        kin = bricard_kinematics(e["phi"], e["branch"], g)
        omega = mpmath.sqrt(e["V2"] / e["m_eff"])
        dP3 = [mpmath.diff(lambda t, i=i: bricard_kinematics(t, e["branch"], g)["points"][2][i], e["phi"])
               for i in range(3)]
        out = {"equilibria": equilibria, "phi": e["phi"], "psi": e["psi"], "branch": e["branch"],
               "V": e["V"], "m_eff": e["m_eff"], "V2": e["V2"], "eigenvalues": e["eigenvalues"],
               "omega": omega, "period": 2 * mpmath.pi / omega, "P3": kin["points"][2],
               "points": kin["points"], "dP3": dP3, "closure": kin["closure"]}
        if phi is not None:
            at = bricard_kinematics(_mpf(phi), branch, g)
            at["V2"] = mpmath.diff(lambda t: dV(t, branch), _mpf(phi))
            out["at"] = at
        s = _mpc(s)
        if s is not None:
            gphi = 1 / (e["m_eff"] * s**2 + e["V2"])
            out["G"] = {"phi": gphi, "P3x": dP3[0] * gphi, "P3y": dP3[1] * gphi, "P3z": dP3[2] * gphi}
        return out
