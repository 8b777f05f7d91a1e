"""Closed forms of the gallery's four-bar, derived by hand from the mechanism's energies — independent of
linexport's linearizers (no code shared with them): the reference of ``linexport bench`` and of the tests.

``fourbar``: the N-loop four-bar of the paper (Section 4.1) is a parallelogram linkage whose every crank
is at the same angle phi, so its motion is one-dimensional with

* kinetic energy  T = I phi'^2 / 2,  I = m l^2 ((N + 1)/3 + N)  (N + 1 cranks of inertia m l^2/3 about
  their ground points, N couplers translating with speed l phi');
* potential energy V(phi) = g m l (3N + 1)/2 sin(phi) + N k (L - l0)^2 / 2, with the spring length
  L = l sqrt(2 + 2 cos phi) (the diagonal B_i A_{i-1});
* damping along the springs: a Rayleigh function N c L'^2 phi'^2 / 2.

Equilibrium: V'(phi0) = 0 on the leaning branch (phi in (pi/2, pi)); linearization:
I s^2 + N c L'(phi0)^2 s + V''(phi0) = 0, with every derivative written out by hand below.  Evaluated
with mpmath at 40 digits, so that the reference is exact to double precision.
"""

import math

import mpmath
import numpy as np

__all__ = ["fourbar"]


def fourbar(N, g=9.81, m=1.0, l=1.0, k=25.0, l0=math.sqrt(2.0), c=0.0, bracket=(1.6, 3.0), at=None):
    """(phi0, the two roots s of the linearized equation) of the N-loop four-bar, to double precision.

    ``at``: linearize at rest at this angle instead of phi0 (a frozen linearization away from equilibrium:
    at rest, with I constant, the perturbation of phi obeys I dphi'' = -V''(phi) dphi; in another coordinate
    h(phi) the accelerating point adds h'' phi'' dphi, so this is the spectrum in phi)."""
    with mpmath.workdps(40):
        g, m, l, k, l0, c = (mpmath.mpf(v) for v in (g, m, l, k, l0, c))
        I = m * l**2 * (mpmath.mpf(N + 1) / 3 + N)
        w = g * m * l * (3 * N + 1) / 2

        def lengths(phi):
            root = mpmath.sqrt(2 + 2 * mpmath.cos(phi))
            return l * root, -l * mpmath.sin(phi) / root, -l * mpmath.cos(phi) / root - l * mpmath.sin(phi) ** 2 / root**3

        def dV(phi):
            L, dL, _ = lengths(phi)
            return w * mpmath.cos(phi) + N * k * (L - l0) * dL

        phi0 = mpmath.findroot(dV, bracket, solver="anderson") if at is None else mpmath.mpf(at)
        L, dL, ddL = lengths(phi0)
        stiffness = -w * mpmath.sin(phi0) + N * k * (dL**2 + (L - l0) * ddL)
        damping = N * c * dL**2
        disc = mpmath.sqrt(damping**2 - 4 * I * stiffness)
        roots = [(-damping + disc) / (2 * I), (-damping - disc) / (2 * I)]
        return float(phi0), np.array([complex(r) for r in roots])
