"""Chapter 7 air-data FDI on the SITL's own sensors: the book's three bias cases from 80 s."""

import math

import numpy as np
import pytest

from autopilot.estimation import AirDataFDI
from contract.channels import mix
from sitl import World
from sitl.faults import make_fault

WIND = np.array([2.0, -3.0, 0.0])


def c_bn(phi, th, psi):
    cph, sph, cth, sth, cps, sps = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
    return np.array([[cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps],
                     [cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps],
                     [-sth, sph * cth, cph * cth]])


def fly(fault=None, isolate=True, seed=0, until=110.0, turbulence="none", div=1, start=80.0):
    """Trim flight in WIND; the FDI gets every ``div``-th 100 Hz frame (10: the autopilot's 10 Hz)."""
    w = World(sensors="default", wind_ned=tuple(WIND), seed=seed, turbulence=turbulence)
    tr, lim = w.trim, w.af.max_deflection
    w.set_controls([*mix(tr.elevator / lim, 0), 0, tr.throttle], True)
    cfg = w.sensor_cfg
    fdi = AirDataFDI(cfg["airspeed"]["sigma"], cfg["aoa"]["sigma"], cfg["aos"]["sigma"], 0.1, 0.01 * div,
                     isolate=isolate, sigma_attitude=cfg["attitude"]["sigma"])
    if fault:
        w.faults.add(make_fault(fault[0], fault[1], "bias", fault[2], start=start))
    v_gps, rows, events, k = None, [], [], 0
    while w.t < until:
        f = w.sample()
        t = w.truth()
        if f.gps:
            v_gps = np.array([f.gps["vn"], f.gps["ve"], f.gps["vd"]])
        if k % div == 0:
            r = fdi.step(f.tas, f.aoa, f.aos, v_gps if v_gps is not None else np.zeros(3), c_bn(*f.attitude),
                         f.airdata_valid)
            events += [(w.t, *e) for e in r.events]
            rows.append((w.t, r.wind.copy(), r.airspeed, r.alpha, r.beta, t.va, t.alpha, t.beta))
        k += 1
        w.step()
    return rows, events, cfg


def errors(rows, t0):
    late = [r for r in rows if r[0] > t0]
    return (np.mean([np.linalg.norm(r[1] - WIND) for r in late]), np.mean([abs(r[2] - r[5]) for r in late]),
            np.mean([abs(r[3] - r[6]) for r in late]), np.mean([abs(r[4] - r[7]) for r in late]))


def test_no_false_isolation_without_faults():
    rows, events, _ = fly(None, until=80.0)
    assert events == []
    wind_err, *_ = errors(rows, 20.0)
    assert wind_err < 0.5


@pytest.mark.parametrize("fault,sensor,twin,index", [
    (("airspeed", 1, 5.144), "TAS1", "TAS2", 1),              # +10 kn
    (("aoa", 3, math.radians(5)), "AOA3", "AOA1", 2),          # +5 deg
    (("aos", 1, math.radians(5)), "AOS1", "AOS2", 3),          # +5 deg
])
def test_the_books_three_bias_cases(fault, sensor, twin, index):
    rows, events, cfg = fly(fault)
    isolated = [e for e in events if e[1] == "isolated"]
    assert isolated and isolated[0][2] == sensor and isolated[0][3] == twin
    assert 80.0 <= isolated[0][0] <= 82.0                          # within 2 s
    err = errors(rows, 82.0)
    sigma = {1: cfg["airspeed"]["sigma"], 2: cfg["aoa"]["sigma"], 3: cfg["aos"]["sigma"]}[index]
    assert err[0] <= 0.5                                           # wind error
    assert err[index] <= 2 * sigma                                 # fused air data near the healthy sensors
    rows_no, _, _ = fly(fault, isolate=False)
    err_no = errors(rows_no, 82.0)
    assert err_no[index] > 3 * err[index]                          # without isolation it is pulled away


def test_gusts_are_not_sensor_faults():
    """Light turbulence moves every local filter's innovation (the book's beta exceeds its
    threshold most of the time at 10 Hz), but the sensors agree with their twins: no isolation."""
    for seed in (0, 1):
        _, events, _ = fly(None, seed=seed, until=120.0, turbulence="light", div=10)
        assert events == []


@pytest.mark.parametrize("fault,sensor,twin", [
    (("airspeed", 2, 5.144), "TAS2", "TAS1"),      # a faulty twin must not get TAS1 or TAS3 isolated
    (("aoa", 3, math.radians(5)), "AOA3", "AOA1"),
])
def test_isolation_in_turbulence_at_10_hz(fault, sensor, twin):
    _, events, _ = fly(fault, until=70.0, turbulence="light", div=10, start=60.0)
    assert [e[1:] for e in events] == [("isolated", sensor, twin)]
    assert 60.0 <= events[0][0] <= 62.0


def test_confirmation_needs_every_twin_to_disagree():
    fdi = AirDataFDI(0.2, 0.0087, 0.0087, 0.05, 0.1, window=5)
    rng = np.random.default_rng(0)
    for _ in range(5):
        tas = 12.0 + 0.2 * rng.standard_normal(3)
        tas[1] += 3.0                                      # TAS2 off by 3 m/s = 10 sigma of a pair
        fdi._twin_consistency({"tas": tas, "aoa": np.zeros(3), "aos": np.zeros(2)}, fdi._valid(0xFF))
    assert fdi.disagrees_with_twins(("tas", 1))
    assert not fdi.disagrees_with_twins(("tas", 0)) and not fdi.disagrees_with_twins(("tas", 2))
