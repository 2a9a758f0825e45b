"""Dryden turbulence: standard deviations as configured, independent of the step; steady wind."""

import numpy as np
import pytest

from sitl import World
from sitl.wind import TURBULENCE, Wind


def gust_sigmas(ts, va, seconds, seed=1):
    w = Wind((0, 0, 0), "light", np.random.default_rng(seed))
    n = int(seconds / ts)
    out = np.empty((n, 3))
    for i in range(n):
        out[i] = w.step(ts, va)
    return out[int(20 / ts):].std(axis=0)      # drop the start-up transient


@pytest.mark.parametrize("ts", [0.005, 0.02])
def test_dryden_sigma_matches_the_preset_whatever_the_step(ts):
    # Va 50 m/s shortens the correlation times (L/Va = 4, 4, 1 s) so 4000 s give ~4 % accuracy
    su, sv, sw = TURBULENCE["light"][:3]
    s = gust_sigmas(ts, 50.0, 4000.0)
    assert s[0] == pytest.approx(su, rel=0.12)
    assert s[1] == pytest.approx(sv, rel=0.12)
    assert s[2] == pytest.approx(sw, rel=0.08)


def test_no_turbulence_is_calm_and_bad_wind_is_refused():
    w = Wind((1.0, 2.0, 0.0), "none")
    assert w.step(0.01, 10.0) == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="turbulence"):
        Wind((0, 0, 0), "hurricane")
    with pytest.raises(ValueError, match="finite"):
        Wind((0, float("nan"), 0))


def test_steady_wind_drifts_the_aircraft_downwind():
    w = World(sensors="ideal", wind_ned=(0.0, 4.0, 0.0))
    tr, lim = w.trim, w.af.max_deflection
    w.set_controls([tr.elevator / lim, tr.elevator / lim, 0.0, tr.throttle], True)
    while w.t < 10.0:
        w.step()
    t = w.truth()
    # released at trim relative to the air: it keeps heading north and drifts 4 m/s east
    assert t.pe == pytest.approx(40.0, rel=0.05)
    assert t.va == pytest.approx(10.0, abs=0.1) and abs(t.psi) < 0.01
