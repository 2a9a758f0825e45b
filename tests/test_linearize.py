"""Linearisation against an independent sympy implementation of the same equations."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from reference_model import linear_blocks
from zagi_airframe import linearize, load_airframe

#: one worker computes the module's shared linearisation (each worker would otherwise do it again)
pytestmark = pytest.mark.xdist_group("linearize")


@pytest.fixture(scope="module")
def book_10():
    return linearize(10.0)


@pytest.fixture(scope="module")
def reference(book_10):
    return linear_blocks(dict(load_airframe("book").values), book_10.trim)


def test_trim_is_an_equilibrium_of_the_reference_model(reference):
    xdot = reference[0]
    # u v w p q r phi theta psi h: all zero in level trim
    assert np.max(np.abs(xdot)) < 1e-6


@pytest.mark.parametrize("name,idx", [("A_lon", 1), ("B_lon", 2), ("A_lat", 3), ("B_lat", 4)])
def test_every_entry_above_0p05_within_2_percent(book_10, reference, name, idx):
    ours = getattr(book_10, name)
    ref = reference[idx]
    assert ours.shape == ref.shape
    big = np.abs(ref) > 0.05
    rel = np.abs(ours[big] - ref[big]) / np.abs(ref[big])
    assert rel.max() < 0.02, f"{name}: worst relative error {rel.max():.4f}"
    # and the small ones are small in ours too
    assert np.all(np.abs(ours[~big]) < 0.06)


def test_modes_are_the_five_of_tables_8_1_8_2(book_10):
    names = [m["name"] for m in book_10.modes]
    assert names == ["short period", "phugoid", "roll", "spiral", "dutch roll"]
    m = {x["name"]: x for x in book_10.modes}
    # NOTES.md, model at Va 10 level: sp -4.70 +- 5.94j, ph -0.18 +- 1.06j, roll -3.78,
    # spiral +0.068, Dutch roll -2.23 +- 6.04j
    assert m["short period"]["roots"][1] == pytest.approx([-4.70, 5.94], abs=0.02)
    assert m["phugoid"]["roots"][1] == pytest.approx([-0.18, 1.06], abs=0.02)
    assert m["roll"]["roots"][0][0] == pytest.approx(-3.78, abs=0.02)
    assert m["spiral"]["roots"][0][0] == pytest.approx(0.068, abs=0.005)
    assert m["dutch roll"]["roots"][1] == pytest.approx([-2.23, 6.04], abs=0.02)
    assert 0 < m["short period"]["zeta"] < 1 and m["spiral"]["time_constant"] < 0


def test_statespace_objects_from_python_control(book_10):
    import control
    lon, lat = book_10.lon, book_10.lat
    assert isinstance(lon, control.StateSpace) and lon.nstates == 5 and lon.ninputs == 2
    assert isinstance(lat, control.StateSpace) and lat.nstates == 5 and lat.ninputs == 2
    assert np.allclose(np.sort_complex(lon.poles()), np.sort_complex(np.linalg.eigvals(book_10.A_lon)))


def test_beta_form_matches_the_v_form(book_10):
    a, b = book_10.lateral_beta_form()
    va = book_10.trim.Va
    assert a[1, 0] == pytest.approx(book_10.A_lat[1, 0] * va)   # L_beta = L_v * Va
    assert a[0, 3] == pytest.approx(9.81 * math.cos(book_10.trim.theta) / va, rel=1e-4)


def test_cli_linearize_json_has_the_documented_keys():
    out = subprocess.run([sys.executable, "-m", "sitl.cli", "linearize", "--airspeed", "10", "--json"],
                         capture_output=True, text=True, check=True).stdout
    d = json.loads(out)
    for key in ("trim", "A_lon", "B_lon", "A_lat", "B_lat", "modes"):
        assert key in d
    assert np.array(d["A_lon"]).shape == (5, 5) and np.array(d["B_lat"]).shape == (5, 2)
    assert {m["name"] for m in d["modes"]} == {"short period", "phugoid", "roll", "spiral", "dutch roll"}
    assert set(d["modes"][0]) == {"name", "roots", "wn", "zeta", "time_constant"}


def test_cli_trim_refuses_with_a_one_line_reason():
    p = subprocess.run([sys.executable, "-m", "sitl.cli", "trim", "--airspeed", "40"],
                       capture_output=True, text=True)
    assert p.returncode == 2
    assert p.stderr.startswith("zagi-sitl trim: no trim at Va=40") and p.stderr.count("\n") == 1
