"""The compiled kernels are the Python they are written in: the same flight, the same filter
steps, with numba (the default) and without it (ZAGI_JIT=0), in two processes."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from zagi_airframe import jit

ROOT = Path(__file__).resolve().parents[1]

PROGRAM = """
import json
import numpy as np
from contract.channels import mix
from sitl import World
from autopilot.estimation import AirDataFDI, make_filter
from zagi_airframe import jit
from zagi_lab import book_model as bm, bookcases as bc
w = World(sensors="default", turbulence="light", seed=3)
lim = w.af.max_deflection
w.set_controls([*mix(w.trim.elevator / lim, 0.1), 0.0, w.trim.throttle], True)
for _ in range(300):
    frame = w.sample()
    w.step()
F, B = bm.discrete()
rng = np.random.default_rng(1)
out = {"jit": jit.ENABLED, "x": list(w.x),
       "sensors": [*frame.acc, *frame.gyro, *frame.mag, frame.abs_pressure_hpa, frame.diff_pressure_hpa,
                   frame.pressure_alt, frame.temperature_c, *frame.tas, *frame.aoa, *frame.aos, *frame.attitude]}
for kind in ("okf", "rkf_multiple", "rakf"):
    f = make_filter(kind, F, B, np.eye(9), bc.Q_BOOK, np.diag(bm.SIGMA ** 2), np.zeros(9), np.eye(9),
                    window=bc.WINDOW)
    for z in rng.standard_normal((60, 9)) * bm.SIGMA:
        r = f.step(z, bm.U_BOOK)
    out[kind] = [float(r.beta)] + r.x.tolist() + r.P.ravel().tolist()
fdi = AirDataFDI(0.2, 0.0087, 0.0087, 0.1, 0.01, sigma_attitude=(0.0087, 0.0087, 0.0175))
for i in range(40):
    r = fdi.step(10 + 0.2 * rng.standard_normal(3), 0.2 + 0.0087 * rng.standard_normal(3),
                 0.0087 * rng.standard_normal(2), np.array([9.8, 0.3, 0.0]), np.eye(3))
out["fdi"] = r.wind.tolist() + r.wind_P.ravel().tolist() + list(r.set_beta)
from zagi_airframe.aerodynamics import coefficients
from autopilot.navigation.book_filter import rk4_jacobians
f, g = rk4_jacobians(coefficients(w.af), np.array([17.0, 1.0, 0.1, 0.05, 100.0, 0.02, 0.1, -0.1, 0.2]),
                     np.array([-0.05, 0.5, 0.02, 0.0]), np.full(9, 1e-4), np.full(4, 1e-3), 0.1)
out["jacobians"] = f.ravel().tolist() + g.ravel().tolist()
from autopilot.navigation.book_filter import rk4_step9
out["book_model"] = rk4_step9(coefficients(w.af), np.array([17.0, 1.0, 0.1, 0.05, 100.0, 0.02, 0.1, -0.1, 0.2]),
                              np.array([-0.05, 0.5, 0.02, 0.0]), 0.1, 0.3).tolist()
from autopilot.estimation.aid_checks import HeadingCheck, NoiseCheck
hc = NoiseCheck({"a": 0.01, "b": 0.01, "psi": 0.02}, window=20, warmup=2, angles=("psi",))
for i in range(200):
    y = 0.01 * rng.standard_normal(3) * (5.0 if i > 120 else 1.0)
    hc.step((float(y[0]), float(y[1]), float(3.1 + y[2])), np.ones(3, dtype=np.bool_), 0.01 * i)
out["noise"] = hc.base.tolist() + hc._state.ravel().tolist()
hk = HeadingCheck()
for i in range(60):
    psi = 0.02 * i
    hk.step(0.2 * i, 0.02, psi + 0.01 * rng.standard_normal() + (0.3 if i > 40 else 0.0), psi - 0.01,
            (15.0 * np.cos(psi) + 1.0, 15.0 * np.sin(psi)), (15.0, 0.2))
out["heading"] = hk.x.ravel().tolist() + hk.P.ravel().tolist() + hk._totals.ravel().tolist() + hk._scale.tolist()
print(json.dumps(out))
"""


def _run(jit_on: bool) -> dict:
    env = dict(os.environ, ZAGI_JIT="1" if jit_on else "0")
    p = subprocess.run([sys.executable, "-c", PROGRAM], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not jit.ENABLED, reason="numba is not installed: nothing is compiled")
def test_compiled_and_python_kernels_give_the_same_numbers():
    compiled, python = _run(True), _run(False)
    assert compiled["jit"] and not python["jit"]
    for key in ("x", "sensors", "okf", "rkf_multiple", "rakf", "fdi", "jacobians", "book_model", "noise", "heading"):
        np.testing.assert_allclose(compiled[key], python[key], rtol=1e-9, atol=1e-12, err_msg=key)


def test_the_warm_up_loads_the_noise_check_for_the_navigation_filters_channels():
    """The noise check's frame is a tuple of the navigation filter's channels: a type of its own
    to the compiled kernel, which the warm-up loads before the first flight needs it."""
    from autopilot.estimation import NOISE_CHANNELS
    from autopilot.navigation.nav_filter import NavFilter
    from autopilot.params import ParamStore
    assert len(NavFilter(ParamStore())._noise_floors()) == NOISE_CHANNELS
