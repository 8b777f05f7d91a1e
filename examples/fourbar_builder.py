"""The paper's N-loop four-bar (Section 4.1) written with the multibody builder, in 25 lines of model.

It is the same mechanism as the gallery's hand-written ``linexport.models.fourbar`` (same coordinates, constraints
and forces; tests/test_multibody.py checks equilibrium and eigenvalues against it to 1e-12).
Run: python examples/fourbar_builder.py
"""

import math

import linexport as lx
from linexport import multibody as mb


def fourbar(N: int = 1, phi_guess: float = 2.0) -> lx.Mechanism:
    b = mb.Planar(f"fourbar_builder{N}")
    l = b.parameter("l", 1.0, "rod length [m]", positive=True, lower=0.0)
    m = b.parameter("mass", 1.0, "rod mass [kg]", positive=True, lower=0.0)
    k = b.parameter("k", 25.0, "spring stiffness [N/m]", lower=0.0)
    c = b.parameter("c", 0.0, "damping along the springs [N s/m]", lower=0.0)
    gx, gy = b.parameter("gx", 0.0, "gravity x [m/s^2]"), b.parameter("gy", -9.81, "gravity y [m/s^2]")
    A = [b.ground(f"A{i}", (i * l, 0)) for i in range(N + 1)]
    B = [b.point(f"B{i}", (i * l, l), guess=(i + math.cos(phi_guess), math.sin(phi_guess))) for i in range(N + 1)]
    for i in range(N + 1):
        b.rod(f"crank{i}", A[i], B[i], mass=m)
    for i in range(1, N + 1):
        b.rod(f"coupler{i}", B[i - 1], B[i], mass=m)
    b.angle_coordinate("phi", A[N], B[N], guess=phi_guess)  # the paper's angle of the last crank
    for i in range(1, N + 1):
        b.spring(f"spring{i}", B[i], A[i - 1], k=k, l0=math.sqrt(2.0), c=c)
    b.revolute("drive", A[0], "ground", "crank0")
    b.torque("drive", b.input("tau"))
    b.gravity((gx, gy))
    b.output("phi", b.angle("phi"))
    return b.build()


if __name__ == "__main__":
    mech = fourbar(N=5, phi_guess=2.0).with_parameters(c=1.0)
    op = lx.static_equilibrium(mech)
    print(f"phi = {op.q[mech.index('phi')]:.6f} rad")
    for method in lx.METHODS:
        print(method, lx.linearize(mech, op, method).eigenvalues().round(6))
