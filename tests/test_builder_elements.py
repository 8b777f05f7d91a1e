"""The multibody builder's element assembly (linexport.multibody.elements) and its flexible beams.

Every gallery model the builder makes is built both ways (``derivatives="elements"``, the default, and
``"graph"``: one global SX graph of the same contributions): the element functions perform the same
operations on the same numbers, so the terms agree to rounding (1e-12 of each matrix's largest entry, as in
``test_assembly.py``), the equilibria within their tolerance and the eigenvalues within both error bounds.
The builder's beam body is checked against the hand-written floating-frame pendulum
(``flexible_pendulum.build(derivatives="graph")``, an independent derivation) and the paper's Table 3.
"""

import math

import numpy as np
import pytest

import linexport as lx
from linexport import multibody as mb
from linexport import terms
from linexport.matrices import to_dense
from linexport.models import andrews, bricard, cartpole, flexible_pendulum, flyball, pendulum, slider_crank, ziegler

GALLERY = [pendulum, slider_crank, andrews, bricard, ziegler, cartpole]
TABLE3 = (1.3357, 3.5244, 9.4175, 22.4054)  # Table 3: the four lowest eigenvalues, n_p = 50 (imaginary parts)


def both(module):
    builder = module.model()
    builder.derivatives = "graph"
    return builder.build(), module.build()


def close(a, b):
    a = to_dense(a) if not isinstance(a, np.ndarray) else a
    b = to_dense(b) if not isinstance(b, np.ndarray) else b
    return not a.size or np.max(np.abs(a - b)) <= 1e-12 * max(float(np.max(np.abs(a))), 1e-300)


@pytest.mark.parametrize("module", GALLERY, ids=[m.__name__.rsplit(".", 1)[1] for m in GALLERY])
def test_gallery_elements_equal_the_graph(module):
    graph, elements = both(module)
    assert (graph.derivatives, elements.derivatives) == ("graph", "elements")
    assert (graph.coordinates, graph.outputs, graph.m) == (elements.coordinates, elements.outputs, elements.m)
    rng = np.random.default_rng(5)
    q = graph.q_guess + 0.01 * rng.standard_normal(graph.n)
    qd, lam, u = (rng.standard_normal(k) for k in (graph.n, graph.m, graph.n_inputs))
    Tg, Te = (terms.first_order_terms(m, q, qd, u, 0.0, lam) for m in (graph, elements))
    for field in Tg.__dataclass_fields__:
        assert close(getattr(Tg, field), getattr(Te, field)), field
    for x, y in zip(terms.output_terms(graph, q, qd, u, 0.0, lam), terms.output_terms(elements, q, qd, u, 0.0, lam)):
        assert close(x, y)


@pytest.mark.uses_bounds
@pytest.mark.parametrize("method", ["mcs", "rcs"])
@pytest.mark.parametrize("module", GALLERY, ids=[m.__name__.rsplit(".", 1)[1] for m in GALLERY])
def test_gallery_linearizations_agree_within_their_bounds(module, method):
    graph, elements = both(module)
    og, oe = lx.static_equilibrium(graph), lx.static_equilibrium(elements)
    assert np.max(np.abs(og.q - oe.q)) <= 1e-10 * (1 + np.max(np.abs(og.q)))
    lg, le = lx.linearize(graph, og, method), lx.linearize(elements, oe, method)
    sg, se = lg.eigenvalues(), le.eigenvalues()
    for s, bound in zip(se, le.eigenvalue_bounds):
        j = int(np.argmin(np.abs(sg - s)))
        assert abs(sg[j] - s) <= bound + lg.eigenvalue_bounds[j]


def test_a_rotating_frame_keeps_the_graph():
    """The fictitious forces of a rotating frame (the flyball governor) couple every coordinate: the builder
    says it built the global graph."""
    assert flyball.build().derivatives == "graph"


def beam_pendulum(n_p: int) -> lx.Mechanism:
    """The paper's flexible double pendulum (Section 4.2) from two builder beams: pinned at O, the second
    pinned to the first one's tip, the input torque on the first frame's angle."""
    b = mb.planar("beam_pendulum")
    L, rho, E, r = (b.parameter(k, v, positive=True) for k, v in (("L", 4.0), ("rho", 1500.0), ("E", 1e8),
                                                                  ("r", 0.15)))
    area = math.pi * r**2
    b.ground("O", (0, 0))
    props = dict(elements=n_p, mass_per_length=rho * area, EA=E * area, EI=E * math.pi * r**4 / 4)
    link1 = b.beam("L1", (0, 0), (0, -L), **props)
    link2 = b.beam("L2", (0, -L), (0, -2 * L), **props)
    b.gravity((0, -9.81))
    b.pin("pin_O", "O", link1.node(0))
    b.pin("pin_P1", link1.tip, link2.node(0))
    b.torque("L1_th", b.input("tau"))
    b.output("th1", b.coordinate("L1_th"))
    b.output("tip_deflection", b.coordinate(f"L2_v{n_p}"))
    return b.build()


@pytest.mark.uses_bounds
@pytest.mark.parametrize("n_p", [2, 50])
def test_the_builder_beams_reproduce_the_hand_written_pendulum(n_p):
    """Same coordinates in the same order, the same equilibrium (to 1e-15 of the model's size: the same
    Newton steps on terms equal to rounding) and the same modes within their bounds; at n_p = 50 the four
    lowest are Table 3's."""
    a, h = beam_pendulum(n_p), flexible_pendulum.build(n_p=n_p, derivatives="graph")
    assert (a.n, a.m, a.derivatives) == (h.n, h.m, "elements")
    oa, oh = lx.static_equilibrium(a), lx.static_equilibrium(h)
    assert np.max(np.abs(oa.q - oh.q)) <= 1e-15 * (1 + np.max(np.abs(oh.q)))
    for method in ("mcs", "rcs", "ucs"):
        la, lh = lx.linearize(a, oa, method, eigs=4), lx.linearize(h, oh, method, eigs=4)
        sa, sh = la.eigenvalues(), lh.eigenvalues()
        assert np.all(np.abs(sa - sh) <= la.eigenvalue_bounds + lh.eigenvalue_bounds)
        if n_p == 50:
            up = np.sort(sa[sa.imag > 0].imag)
            assert [round(x, 4) for x in up] == list(TABLE3)


def test_the_builder_beams_as_one_graph_equal_their_elements():
    """derivatives="graph" inlines the same beam element functions into one SX graph: the terms agree to
    rounding at a moving state."""
    elements = beam_pendulum(3)
    original = mb.planar
    try:
        mb.planar = lambda name, **options: original(name, derivatives="graph")
        graph = beam_pendulum(3)
    finally:
        mb.planar = original
    assert (graph.derivatives, elements.derivatives) == ("graph", "elements")
    rng = np.random.default_rng(0)
    q = elements.q_guess + 0.05 * rng.standard_normal(elements.n)
    qd, lam = rng.standard_normal(elements.n), rng.standard_normal(elements.m)
    Tg, Te = (terms.first_order_terms(m, q, qd, [0.2], 0.0, lam) for m in (graph, elements))
    for field in Tg.__dataclass_fields__:
        assert close(getattr(Tg, field), getattr(Te, field)), field


def test_beam_input_errors():
    b = mb.planar("bad")
    with pytest.raises(lx.ModelError, match="elements must be a positive integer"):
        b.beam("B", (0, 0), (1, 0), elements=0, mass_per_length=1, EA=1, EI=1)
    with pytest.raises(lx.ModelError, match="start and end coincide"):
        b.beam("C", (0, 0), (0, 0), elements=2, mass_per_length=1, EA=1, EI=1)
    with pytest.raises(lx.ModelError, match="EI must be positive"):
        b.beam("D", (0, 0), (1, 0), elements=2, mass_per_length=1, EA=1, EI=0)
    beam = b.beam("E", (0, 0), (1, 0), elements=2, mass_per_length=1, EA=1, EI=1)
    with pytest.raises(lx.ModelError, match="node 3 outside 0..2"):
        beam.node(3)
    with pytest.raises(lx.ModelError, match="expected an integer node number"):
        beam.node("tip")
    b.gravity((0, -9.81))
    with pytest.raises(lx.ModelError, match="connected to nothing"):
        b.build()


def test_a_pin_to_a_rigid_point_has_no_angle():
    b = mb.planar("mixed")
    b.ground("O", (0, 0))
    P = b.point("P", (1, 0))
    b.rod("rod", "O", P, mass=1.0)
    beam = b.beam("B", (1, 0), (2, 0), elements=2, mass_per_length=1.0, EA=1e4, EI=1e2)
    b.pin("pin", P, beam.node(0))
    with pytest.raises(lx.ModelError, match="joins a point of a rigid body"):
        b.torque("pin", 1.0)


def test_a_truss_of_beams_reaches_its_equilibrium():
    """A 20 × 4 lattice of 260 beams (4680 coordinates): Newton's trial point met the stopping test while
    the monotonicity test, on an ill-conditioned J, refused it (it then stalled 90 times above the tolerance);
    a point that meets the test is a solution."""
    from linexport.models import truss_boom

    mech = truss_boom.build(20, 4, 4, r=0.02)
    op = lx.static_equilibrium(mech)
    assert op.residual <= 1e-6 and mech.derivatives == "elements"


@pytest.mark.uses_bounds
def test_the_truss_static_gain_equals_differences_of_equilibria():
    """The RCS system's static gain from the tip force to the tip's height is d(tip_y)/dF of the nonlinear
    equilibria (central differences: measured 6e-11 relative at h = 100 N, 9e-10 at 10 N where the
    equilibria's own tolerance takes over; 1e-6 leaves that room on any machine)."""
    from linexport.models import truss_boom

    mech = truss_boom.build(6, 2, 2)
    op = lx.static_equilibrium(mech)
    gain = lx.linearize(mech, op, "rcs").to_statespace(outputs=["tip_y"]).dcgain()
    h = 100.0  # N, against the boom's weight of 3e4 N
    ys = []
    for F in (h, -h):
        moved = lx.static_equilibrium(mech, op.q, u=[F])
        ys.append(lx.terms.output_terms(mech, moved.q, moved.qd, moved.u, 0.0, moved.lam)[0][0])
    assert float(gain) == pytest.approx((ys[0] - ys[1]) / (2 * h), rel=1e-6)
