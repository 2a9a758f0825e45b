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


def fly(fault=None, isolate=True, seed=0, until=110.0):
    w = World(sensors="default", wind_ned=tuple(WIND), seed=seed)
    tr, lim = w.trim, w.af.max_deflection
    w.set_controls([*mix(tr.elevator / lim, 0), 0, tr.throttle], True)
    cfg = w.sensor_cfg
    fdi = AirDataFDI(cfg["airspeed"]["sigma"], cfg["aoa"]["sigma"], cfg["aos"]["sigma"], 0.1, 0.01,
                     isolate=isolate, sigma_attitude=cfg["attitude"]["sigma"])
    if fault:
        w.faults.add(make_fault(fault[0], fault[1], "bias", fault[2], start=80.0))
    v_gps, rows, events = None, [], []
    while w.t < until:
        f = w.sample()
        t = w.truth()
        if f.gps:
            v_gps = np.array([f.gps["vn"], f.gps["ve"], f.gps["vd"]])
        r = fdi.step(f.tas, f.aoa, f.aos, v_gps if v_gps is not None else np.zeros(3), c_bn(*f.attitude),
                     f.airdata_valid)
        events += [(w.t, *e) for e in r.events]
        rows.append((w.t, r.wind.copy(), r.airspeed, r.alpha, r.beta, t.va, t.alpha, t.beta))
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
