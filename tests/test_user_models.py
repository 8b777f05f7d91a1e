"""A user's own models by name: ``module:function``, ``file.py:function``, modules, and entry points.

The entry points are real: a distribution (``*.dist-info`` with METADATA and entry_points.txt) written to a
temporary directory put on sys.path, found by importlib.metadata as an installed package would be.
"""

import json
import math
import sys
import textwrap
import warnings

import pytest

import linexport as lx
from linexport import models
from linexport.cli import main

#: A point mass m on a rod of length L, in Cartesian coordinates (x, y), ``copies`` times side by side:
#: each hangs at (0, -L) with eigenvalues +-i sqrt(g/L).  ``copies`` is a structural option (an int default),
#: ``L`` a keyword argument passed to the function, ``m`` and ``g`` parameters of the mechanism.
PENDULUM = '''
import casadi as ca
import linexport as lx


def build(copies: int = 1, L: float = 0.5):
    """Point-mass pendulums in Cartesian coordinates."""
    n = 2 * copies
    q, qd, p, F = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("p", 2), ca.SX.sym("F")
    m, g = p[0], p[1]
    f = ca.vertcat(F, *[v for i in range(copies) for v in (0, -m * g)][1:])  # F pushes the first mass
    phi = [q[2 * i] ** 2 + q[2 * i + 1] ** 2 - L**2 for i in range(copies)]
    return lx.mechanism(
        "pendulum", q=q, qd=qd, u=F, p=p, M=m * ca.SX.eye(n), f=f, phi=phi, inputs=["F"], outputs={"x0": q[0]},
        coordinates=[c + str(i) for i in range(copies) for c in ("x", "y")], q_guess=[0.1, -0.4] * copies,
        parameters=[lx.Parameter("m", 2.0, "mass [kg]", lower=0.0, positive=True),
                    lx.Parameter("g", 9.81, "gravity [m/s^2]")],
        structure={"copies": copies},
    )


def not_a_mechanism():
    return 42


ANSWER = 42
'''

#: The gallery protocol in a user's module: the pendulum above, with its parameters declared.
PROTOCOL = PENDULUM + '''

DESCRIPTION = "pendulums, by the gallery protocol"
STRUCTURE = {"copies": (int, 1, "how many pendulums")}
PARAMETERS = (lx.Parameter("L", 0.5, "rod length [m]", lower=0.0, positive=True),)
_build = build


def build(copies=1, **params):
    return _build(copies, **params)


def guess(mech, values):
    return mech.guess({"x0": 0.0, "y0": -1.0, **values})
'''


def run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture
def clean_modules():
    """Forget the modules a test imported (each test writes its own under the same names)."""
    before = set(sys.modules)
    yield
    for key in set(sys.modules) - before:
        del sys.modules[key]


@pytest.fixture
def pendulum_file(tmp_path, clean_modules):
    path = tmp_path / "pendulum_model.py"
    path.write_text(PENDULUM)
    return path


@pytest.fixture
def installed(tmp_path, monkeypatch, clean_modules):
    """install(dist, entry_points, modules): a distribution on sys.path with these entry points and modules."""
    site = tmp_path / "site"

    def install(dist, points, files=None):
        info = site / f"{dist}-1.0.dist-info"
        info.mkdir(parents=True)
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 1.0\n")
        lines = "".join(f"{name} = {value}\n" for name, value in points.items())
        (info / "entry_points.txt").write_text(f"[{models.ENTRY_POINT_GROUP}]\n{lines}")
        for name, text in (files or {}).items():
            (site / name).write_text(text)

    monkeypatch.syspath_prepend(str(site))
    return install


def frequencies(doc):
    """|Im s| of every result's eigenvalues, by method."""
    return {r["method"]: sorted(abs(im) for _, im in r["eigenvalues"]) for r in doc["results"]}


def test_file_function_linearizes_to_the_closed_form(capsys, pendulum_file):
    """-p L= goes to the function, -p g= and m= to the mechanism (with_parameters): s = +-i sqrt(g/L)."""
    code, out, err = run(capsys, "linearize", f"{pendulum_file}:build", "-p", "L=2", "-p", "g=4", "-p", "m=3",
                         "--method", "all", "--json")
    assert code == 0 and err == ""
    doc = json.loads(out)
    assert doc["model"] == "pendulum" and doc["parameters"] == {"copies": 1, "m": 3.0, "g": 4.0}
    assert doc["equilibrium"]["q0"] == pytest.approx([0.0, -2.0], abs=1e-12)
    for method, tol in (("mcs", 1e-12), ("rcs", 1e-12), ("ucs", 1e-6)):
        assert frequencies(doc)[method] == pytest.approx([math.sqrt(2.0)] * 2, rel=tol), method
    assert all(abs(re) < 1e-9 for r in doc["results"] for re, _ in r["eigenvalues"])


def test_structural_option_of_a_function(capsys, pendulum_file):
    code, out, _ = run(capsys, "linearize", f"{pendulum_file}:build", "-p", "copies=3", "--method", "mcs", "--json")
    (res,) = json.loads(out)["results"]
    assert code == 0 and (res["n"], res["m"], res["dof"]) == (6, 3, 3)
    assert frequencies(json.loads(out))["mcs"] == pytest.approx([math.sqrt(9.81 / 0.5)] * 6, rel=1e-12)
    code, _, err = run(capsys, "linearize", f"{pendulum_file}:build", "-p", "copies=1.5")
    assert code == 1 and "copies must be an integer, received 1.5" in err


def test_resolve_describes_a_function(pendulum_file):
    model = models.resolve(f"{pendulum_file}:build")
    assert (model.source, model.origin, model.description) == (
        "module:function", f"{pendulum_file}:build", "Point-mass pendulums in Cartesian coordinates.")
    assert dict(model.structure) == {"copies": (int, 1, "structural option (an integer keyword argument)")}
    assert model.keywords == ("L",) and model.parameters is None and model.guesser is None
    mech = models.build(f"{pendulum_file}:build", copies=2, g=1.0)
    assert mech.n == 4 and mech.parameter_dict == {"copies": 2, "m": 2.0, "g": 1.0}
    assert models.guess(f"{pendulum_file}:build", mech, {"y1": -3.0}).tolist() == [0.1, -0.4, 0.1, -3.0]


def test_unknown_parameter_lists_what_is_known(capsys, pendulum_file):
    code, out, err = run(capsys, "linearize", f"{pendulum_file}:build", "-p", "mass=2")
    assert code == 1 and out == "" and len(err.strip().splitlines()) == 1
    assert "model 'pendulum_model.py:build' has no parameter 'mass'; expected one of L, copies, g, m" in err.replace(
        str(pendulum_file.parent) + "/", "")


def test_dotted_module_function_in_every_command(capsys, tmp_path, monkeypatch, clean_modules):
    (tmp_path / "mypkg").mkdir()
    (tmp_path / "mypkg" / "__init__.py").write_text("")
    (tmp_path / "mypkg" / "pend.py").write_text(PENDULUM)
    monkeypatch.syspath_prepend(str(tmp_path))
    code, out, _ = run(capsys, "linearize", "mypkg.pend:build", "-p", "g=16", "-p", "L=4", "--method", "rcs",
                       "--json")
    assert code == 0 and frequencies(json.loads(out))["rcs"] == pytest.approx([2.0, 2.0], rel=1e-12)
    code, out, _ = run(capsys, "export", "mypkg.pend:build", "-p", "g=16", "-p", "L=4", "-o", str(tmp_path / "p.npz"))
    assert code == 0 and out.strip().endswith("p.npz")
    plant = lx.load(tmp_path / "p.npz")
    assert sorted(abs(plant.poles().imag)) == pytest.approx([2.0, 2.0], rel=1e-12)
    code, out, _ = run(capsys, "stress", "mypkg.pend:build", "--samples", "1", "--json")
    res = json.loads(out)
    assert res["model"] == "pendulum" and code == (1 if res["failures"] else 0)
    assert [r["verdict"] for r in res["rows"] if r["case"] in ("methods", "redundant", "fuzz")] == ["ok"] * 6


def test_module_with_the_gallery_protocol(capsys, tmp_path, monkeypatch, clean_modules):
    """``pkg.mod`` (and a file without :function) is used like a gallery module, its guess included."""
    (tmp_path / "protopkg").mkdir()
    (tmp_path / "protopkg" / "__init__.py").write_text("")
    (tmp_path / "protopkg" / "model.py").write_text(PROTOCOL)
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in ("protopkg.model", str(tmp_path / "protopkg" / "model.py")):
        model = models.resolve(name)
        assert model.description == "pendulums, by the gallery protocol" and model.keywords == ("L",)
        assert model.guess(model.build(), {}).tolist() == [0.0, -1.0]
        with pytest.raises(lx.ParameterError, match="has no parameter 'g'; expected one of L, copies"):
            model.build(g=1.0)  # declared PARAMETERS are the whole list, checked before building
    code, out, _ = run(capsys, "linearize", "protopkg.model", "-p", "L=1", "--method", "mcs", "--json")
    assert code == 0 and json.loads(out)["equilibrium"]["q0"] == pytest.approx([0.0, -1.0], abs=1e-12)


def test_entry_point_model(capsys, installed):
    installed("lxdemo", {"demo_pendulum": "lxdemo_models:build"}, {"lxdemo_models.py": PENDULUM})
    model = models.resolve("demo_pendulum")
    assert (model.name, model.source, model.origin) == ("demo_pendulum", "entry point lxdemo", "lxdemo_models:build")
    code, out, _ = run(capsys, "linearize", "demo_pendulum", "-p", "L=1", "-p", "g=9", "--method", "mcs", "--json")
    assert code == 0 and frequencies(json.loads(out))["mcs"] == pytest.approx([3.0, 3.0], rel=1e-12)
    code, out, _ = run(capsys, "models")
    assert code == 0 and out.index("fourbar:") < out.index("flexible_pendulum:") < out.index("demo_pendulum:")
    assert ("demo_pendulum: Point-mass pendulums in Cartesian coordinates. (entry point lxdemo: lxdemo_models:build)"
            in out)
    assert "keyword arguments L; parameters: those of the mechanism it returns" in out
    assert "module:function or path/to/file.py:function" in out


def test_entry_point_module(capsys, installed):
    installed("lxproto", {"proto": "lxproto_models"}, {"lxproto_models.py": PROTOCOL})
    code, out, _ = run(capsys, "models", "--json")
    (entry,) = [m for m in json.loads(out)["models"] if m["name"] == "proto"]
    assert entry["source"] == "entry point lxproto" and entry["parameters"][0]["name"] == "L"
    assert entry["structure"] == [{"name": "copies", "type": "int", "default": 1, "description": "how many pendulums"}]
    assert models.resolve("proto").guesser is not None


def test_broken_entry_point_is_listed_with_its_error(capsys, installed):
    installed("lxbroken", {"broken": "lxbroken_missing:build", "fine": "lxbroken_fine:build"},
              {"lxbroken_fine.py": PENDULUM})
    code, out, _ = run(capsys, "models")
    assert code == 0 and "fourbar:" in out and "fine: Point-mass pendulums" in out
    assert "broken: unavailable: model 'broken' (entry point lxbroken): cannot load lxbroken_missing:build " \
           "(ModuleNotFoundError: No module named 'lxbroken_missing')" in out
    code, out, _ = run(capsys, "models", "--json")
    assert [u["name"] for u in json.loads(out)["unavailable"]] == ["broken"]
    code, _, err = run(capsys, "linearize", "broken")
    assert code == 1 and "cannot load lxbroken_missing:build" in err and "Traceback" not in err


def test_gallery_wins_a_name_clash_with_a_warning(capsys, installed):
    installed("lxclash", {"fourbar": "lxclash_models:build"}, {"lxclash_models.py": PENDULUM})
    with pytest.warns(lx.ModelClashWarning, match="'fourbar'.*entry point lxclash.*taken by the gallery model"):
        model = models.resolve("fourbar")
    assert model.source == "gallery"
    with pytest.warns(lx.ModelClashWarning):
        unused = [e for e in models.catalog() if isinstance(e, models.Unavailable)]
    assert [(e.name, e.source) for e in unused] == [("fourbar", "entry point lxclash")]
    code, out, err = run(capsys, "linearize", "fourbar", "--method", "mcs", "--json")
    assert code == 0 and json.loads(out)["model"] == "fourbar"
    assert err.startswith("linexport: note: model 'fourbar': the entry point lxclash") and "Traceback" not in err
    code, out, _ = run(capsys, "models")
    assert "fourbar: unavailable: the entry point lxclash (lxclash_models:build) is not used" in out


def test_first_entry_point_of_a_name_wins(installed):
    installed("lxone", {"twin": "lxone_models:build"}, {"lxone_models.py": PENDULUM})
    installed("lxtwo", {"twin": "lxtwo_models:build"}, {"lxtwo_models.py": PENDULUM})
    with pytest.warns(lx.ModelClashWarning, match="taken by the entry point"):
        model = models.resolve("twin")
    assert model.source in ("entry point lxone", "entry point lxtwo")


@pytest.mark.parametrize("target, match", [
    ("{file}:nothing", "has no attribute 'nothing'; expected a function returning a linexport.Mechanism "
                       "(its functions: build, not_a_mechanism)"),
    ("{file}:ANSWER", "is of type int; expected a function returning a linexport.Mechanism, or a module"),
    ("{file}:not_a_mechanism", "returned int; expected a linexport.Mechanism"),
    ("{file}:", "received nothing after the colon"),
    ("{file}", "has no STRUCTURE, PARAMETERS; expected module:function"),
    ("{dir}/missing.py:build", "no file"),
    ("no_such_module_lx:build", "cannot import module 'no_such_module_lx' (ModuleNotFoundError"),
    ("no_such_model", "unknown model 'no_such_model'; expected a gallery model (fourbar, flexible_pendulum, pendulum"),
])
def test_bad_targets_are_one_line_model_errors(capsys, pendulum_file, target, match):
    target = target.format(file=pendulum_file, dir=pendulum_file.parent)
    with pytest.raises(lx.ModelError, match=match.replace("(", r"\(").replace(")", r"\)")):
        models.resolve(target).build()
    code, out, err = run(capsys, "linearize", target)
    assert code == 1 and out == "" and len(err.strip().splitlines()) == 1
    assert err.startswith("linexport: error:") and "Traceback" not in err and "internal error" not in err


def test_user_code_failures_name_the_model(tmp_path, clean_modules):
    (tmp_path / "raising.py").write_text("def build(k: float = 1.0):\n    return 1 / 0\n")
    (tmp_path / "syntax.py").write_text("def build(:\n")
    with pytest.raises(lx.ModelError, match=r"raising.py:build' failed with ZeroDivisionError"):
        models.resolve(f"{tmp_path / 'raising.py'}:build").build()
    with pytest.raises(lx.ModelError, match=r"cannot run .*syntax.py \(SyntaxError"):
        models.resolve(f"{tmp_path / 'syntax.py'}:build")


def test_a_file_without_the_colon_is_the_gallery_protocol(tmp_path, clean_modules):
    path = tmp_path / "plain.py"
    path.write_text(textwrap.dedent('''
        import linexport as lx
        STRUCTURE = {}
        PARAMETERS = ()
        def build():
            raise lx.ParameterError("from the user's build")
    '''))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = models.resolve(str(path))
    assert model.source == "module:function" and model.description == ""
    with pytest.raises(lx.ParameterError, match="from the user's build"):  # linexport's own errors pass as they are
        model.build()


def test_other_warnings_of_a_users_module_still_show(capsys, tmp_path, clean_modules):
    """The command line turns clash warnings into notes; a warning of the user's own code is left as it is."""
    path = tmp_path / "noisy.py"
    path.write_text("import warnings\nwarnings.warn('old API in use', UserWarning)\n" + PENDULUM)
    with pytest.warns(UserWarning, match="old API in use"):
        code, _, err = run(capsys, "linearize", f"{path}:build", "--method", "mcs")
    assert code == 0 and "note" not in err
