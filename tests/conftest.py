"""Shared test options.

``--bounds off`` runs the suite with ``lx.linearize``'s default ``bounds=False`` (the paper tables' timing
path: no eigenvectors, so other LAPACK calls and other rounding), except in tests marked ``uses_bounds``,
which read the error bounds.  The README's two commands run the default, ``--bounds on``.
"""

import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


def pytest_addoption(parser):
    parser.addoption("--bounds", choices=("on", "off"), default="on",
                     help="the default of lx.linearize(bounds=...) in tests not marked uses_bounds")


def pytest_configure(config):
    config.addinivalue_line("markers", "uses_bounds: reads error bounds (keeps bounds=True under --bounds off)")


@pytest.fixture(autouse=True)
def _bounds_default(request, monkeypatch):
    if request.config.getoption("--bounds") == "off" and request.node.get_closest_marker("uses_bounds") is None:
        from linexport.linearize import linearize

        monkeypatch.setitem(linearize.__kwdefaults__, "bounds", False)
