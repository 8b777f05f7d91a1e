"""Every python-control plant linexport makes is named after its model and method (it was sys[N])."""

import warnings

import control as ct
import pytest

import linexport as lx
from linexport.models import fourbar
from linexport.systems.statespace import plant_name


@pytest.fixture(scope="module")
def four_bar():
    mech = fourbar.build(N=2)
    op = lx.static_equilibrium(mech)
    return {method: lx.linearize(mech, op, method) for method in ("mcs", "rcs")}


def test_every_realisation_is_named_after_model_and_method(four_bar):
    mcs, rcs = four_bar["mcs"], four_bar["rcs"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", lx.LinexportWarning)
        systems = {"direct": mcs.to_statespace(), "sampled": mcs.to_statespace(dt=0.01),
                   "modal": mcs.modal_statespace(1), "rcs": rcs.to_statespace(),
                   "descriptor qz": rcs.to_descriptor().to_statespace(),
                   "descriptor modal": rcs.to_descriptor().to_statespace(modes=1)}
    names = {what: sys.name for what, sys in systems.items()}
    assert names == {"direct": "fourbar_mcs", "sampled": "fourbar_mcs", "modal": "fourbar_mcs",
                     "rcs": "fourbar_rcs", "descriptor qz": "fourbar_rcs", "descriptor modal": "fourbar_rcs"}
    assert systems["sampled"].dt == 0.01


def test_interconnected_states_read_as_the_model(four_bar):
    plant = four_bar["mcs"].to_statespace(["phi"])
    ctrl = ct.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], inputs=["e"], outputs=["u"], states=["xc"], name="ctrl")
    loop = ct.interconnect([plant, ctrl], connections=[["fourbar_mcs.tau", "ctrl.u"], ["ctrl.e", "-fourbar_mcs.phi"]],
                           inplist=["ctrl.e"], outlist=["fourbar_mcs.phi"])
    assert loop.state_labels == ["fourbar_mcs_phi", "fourbar_mcs_phi_dot", "ctrl_xc"]


def test_names_are_identifiers():
    assert plant_name("fourbar", "mcs") == "fourbar_mcs"
    assert plant_name("my-model.v2", "ucs") == "my_model_v2_ucs"
    assert plant_name("2link", "rcs") == "_2link_rcs"
    assert plant_name("größe", "mcs") == "gr__e_mcs"
