"""The controller families of Chs. 9-11: LQR/LQG gains from the SITL's linearisation, the fuzzy
surface against direct Mamdani inference, bumpless switching in flight, LQG against LQR in
noise, and every family flying the baseline mission on a real stack."""

import random
import sys
from pathlib import Path

import numpy as np
import pytest

from autopilot.control import Command, make_controller
from autopilot.control.fuzzy import GRID, RULES, infer, lookup, surface
from autopilot.control.lqr import design
from autopilot.params import ParamStore
from zagi_airframe import load_airframe

ROOT = Path(__file__).resolve().parents[1]


def test_fuzzy_surface_matches_direct_inference():
    rng = random.Random(0)
    worst = max(abs(lookup(e, de) - infer(e, de))
                for e, de in ((rng.uniform(-1, 1), rng.uniform(-1, 1)) for _ in range(400)))
    assert worst < 0.01                                  # 81 x 81 grid, bilinear
    s = surface()
    assert s.shape == (len(GRID), len(GRID)) and len(RULES) == 5 and all(len(r) == 5 for r in RULES)
    assert np.allclose(s, -s[::-1, ::-1], atol=1e-9)      # Table 11.1 is odd-symmetric
    assert abs(infer(0.0, 0.0)) < 1e-12 and infer(1.0, 1.0) > 0.85 and infer(0.5, 0.0) > infer(0.2, 0.0) > 0


def _closed_loop_eigs(g, lon=True):
    a, b = (g["A_lon"], g["B_lon"]) if lon else (g["A_lat"], g["B_lat"])
    taus = g["tau_lon"] if lon else g["tau_lat"]
    if lon:
        a6 = np.zeros((6, 6))
        a6[0, 1] = -1.0
        a6[1:, 1:] = a
        a, b = a6, np.vstack([np.zeros((1, 2)), b])
    n, m = b.shape
    lag = np.diag([1 / t for t in taus])
    aa = np.zeros((n + m, n + m))
    aa[:n, :n], aa[:n, n:], aa[n:, n:] = a, b, -lag
    bb = np.vstack([np.zeros((n, m)), lag])
    return np.linalg.eigvals(aa - bb @ (g["K_lon"] if lon else g["K_lat"]))


def test_the_elevons_are_allocated_around_a_failed_one_roll_first():
    """control.mixer.allocate: a healthy estimate is the normal mix; around a stuck elevon the
    other gives the commanded roll exactly and the pitch what is left; a half-effective one is
    asked for twice its share, both then exact; every command within the limit."""
    from autopilot.control import Surfaces
    from autopilot.control.mixer import allocate
    from contract.channels import unmix
    s = Surfaces(elevator=0.15, throttle=0.7, aileron=-0.04, rudder=0.01)
    assert allocate(s, None, 0.52) is s
    same = allocate(s, ("right elevon", 1.0, 0.0), 0.52)
    assert (same.elevator, same.aileron) == pytest.approx((0.15, -0.04)) and same.throttle == 0.7
    for name, stuck in (("right elevon", 0.09), ("left elevon", -0.2)):
        a = allocate(s, (name, 0.0, stuck), 0.52)
        left, right = a.elevator + a.aileron, a.elevator - a.aileron
        actual = (left, stuck) if name == "right elevon" else (stuck, right)
        de, da = unmix(*actual)
        assert da == pytest.approx(-0.04) and de == pytest.approx(stuck - 0.04 * (1 if name == "right elevon" else -1))
    half = allocate(s, ("left elevon", 0.5, 0.0), 0.52)
    left, right = half.elevator + half.aileron, half.elevator - half.aileron
    assert left == pytest.approx(2 * (0.15 - 0.04)) and unmix(0.5 * left, right) == pytest.approx((0.15, -0.04))
    big = allocate(Surfaces(elevator=0.4, aileron=0.3), ("right elevon", 0.25, 0.0), 0.52)
    assert max(abs(big.elevator + big.aileron), abs(big.elevator - big.aileron)) <= 0.52 + 1e-12


def test_with_a_working_rudder_a_stuck_elevon_is_flown_pitch_first_and_the_rudder_takes_the_roll():
    """control.mixer.allocate with the book Zagi's lateral trim: the healthy elevon gives the
    elevator exactly, the roll left over balanced by the rudder (A da + R dr = 0, the steady
    moment balance of mixer.lateral_trim); what the rudder cannot reach goes back to the elevon;
    a rudder stuck hard over is balanced by the aileron; a model without a rudder keeps roll first."""
    from autopilot.control import Surfaces
    from autopilot.control.mixer import allocate, lateral_trim
    from contract.channels import unmix
    from zagi_airframe import load_airframe
    af = load_airframe("book")
    lat = lateral_trim(af)
    a_ = af.Cl_da * af.Cn_beta - af.Cn_da * af.Cl_beta
    r_ = af.Cl_dr * af.Cn_beta - af.Cn_dr * af.Cl_beta
    s = Surfaces(elevator=0.05, throttle=0.6, aileron=0.0, rudder=0.0)
    for name, stuck in (("left elevon", 0.45), ("right elevon", 0.45), ("left elevon", -0.35)):
        out = allocate(s, {name: (0.0, stuck)}, 0.52, lat)
        left, right = out.elevator + out.aileron, out.elevator - out.aileron
        actual = (stuck, right) if name == "left elevon" else (left, stuck)
        de, da = unmix(*actual)
        assert de == pytest.approx(0.05)                               # pitch first
        assert abs(da) > 0.3 and a_ * da + r_ * out.rudder == pytest.approx(0.0, abs=1e-12)
        assert abs(out.rudder) <= 0.52
    # stuck at the limit with a nose-down elevator: the rudder saturates, the elevon takes the rest
    out = allocate(Surfaces(elevator=-0.1), {"left elevon": (0.0, 0.52)}, 0.52, lat)
    de, da = unmix(0.52, out.elevator - out.aileron)
    assert out.rudder == pytest.approx(-0.52) and a_ * da + r_ * out.rudder == pytest.approx(0.0, abs=1e-12)
    assert de > -0.1
    # the rudder stuck hard over: the aileron balances it, the rudder is still asked for its share
    out = allocate(Surfaces(elevator=0.05, aileron=0.02, rudder=0.01), {"rudder": (0.0, 0.45)}, 0.52, lat)
    assert a_ * (out.aileron - 0.02) + r_ * (0.45 - 0.01) == pytest.approx(0.0, abs=1e-12)
    assert out.rudder == pytest.approx(0.01) and out.elevator == pytest.approx(0.05)
    # ... roll first where the elevons cannot give both: the elevator gets the travel left
    out = allocate(Surfaces(elevator=0.3, aileron=-0.1, rudder=0.0), {"rudder": (0.0, 0.45)}, 0.52, lat)
    assert a_ * (out.aileron + 0.1) + r_ * 0.45 == pytest.approx(0.0, abs=1e-12)
    assert abs(out.elevator) + abs(out.aileron) == pytest.approx(0.52) and 0.0 < out.elevator < 0.3
    # no rudder on the model: roll first, as without ``lateral``
    assert lateral_trim(load_airframe("zagi-e1")) is None
    assert allocate(s, {"left elevon": (0.0, 0.45)}, 0.52, None) == allocate(s, ("left elevon", 0.0, 0.45), 0.52)


def test_with_the_elevator_lost_the_pid_throttle_flies_the_height():
    """Command.elevator_lost: the speed loop's error takes the total energy's height part, so a
    height error moves the throttle (with the elevator fixed the speed trims itself)."""
    from autopilot.navigation import NavState
    p = ParamStore()
    out = {}
    for lost in (False, True):
        pid = make_controller(0, p, None)
        nav = NavState(h=90.0, airspeed=12.0, theta=0.1, u=12.0)
        out[lost] = pid.step(nav, Command(h=100.0, airspeed=12.0, elevator_lost=lost), 0.01).throttle
    assert out[True] > out[False] + 0.1


def test_with_an_actuator_named_failed_the_course_loop_integrates_its_error():
    """Command.course_trim: a course error that the bank asked for does not remove (a slip's
    straight flight needs a bank) is integrated (PID_PSI_I), and the bank limit is the turn's about
    it (a rudder hard over flies straight at 20 deg of bank, and must still turn both ways from
    there), within NAV_BANK_LIM; without the flag there is no integral, and the integrator starts
    from nothing again."""
    from autopilot.navigation import NavState
    p = ParamStore()
    pid = make_controller(0, p, None)
    nav = NavState(h=100.0, airspeed=10.0, u=10.0, chi=0.0)
    refs = {}
    for trim in (False, True, False):
        for _ in range(1000):                        # 10 s of a 0.1 rad course error
            pid.step(nav, Command(chi=0.1, course_trim=trim, bank_limit=0.4), 0.01)
        refs.setdefault(trim, []).append(pid.phi_ref)
    assert refs[False][0] == pytest.approx(p["PID_PSI_P"] * 0.1)
    assert refs[True][0] == pytest.approx(p["PID_PSI_P"] * 0.1 + p["PID_PSI_I"] * 0.1 * 10.0, rel=0.01)
    assert refs[False][1] == refs[False][0]
    for _ in range(10000):                           # the integral at its own limit, the turn's about it
        pid.step(nav, Command(chi=0.1, course_trim=True, bank_limit=0.4), 0.01)
    assert pid.phi_ref == pytest.approx(p["PID_PSI_P"] * 0.1 + pid.i_chi.limit)
    for _ in range(100):                             # a turn the other way from the trim
        pid.step(nav, Command(chi=-0.5, course_trim=True, bank_limit=0.2), 0.01)
    assert pid.phi_ref == pytest.approx(pid.i_chi.value - 0.2)
    for _ in range(100):                             # never beyond NAV_BANK_LIM
        pid.step(nav, Command(chi=1.5, course_trim=True, bank_limit=0.4), 0.01)
    assert pid.phi_ref == pytest.approx(p["NAV_BANK_LIM"])


def test_lqr_gains_come_from_the_linearisation_and_stabilise_it():
    p = ParamStore()
    af = load_airframe("book")
    g = design(p, af)
    assert max(_closed_loop_eigs(g).real) < -0.5 and max(_closed_loop_eigs(g, False).real) < -0.5
    p.set("NAV_CRUISE_SPD", 12.0)
    g12 = design(p, af)
    assert abs(g12["trim"].Va - 12.0) < 1e-9 and not np.allclose(g12["K_lon"], g["K_lon"])
    ctrl = make_controller(1, p, af)                       # and the family re-designs on a change
    p.set("NAV_CRUISE_SPD", 10.0)
    from autopilot.navigation.state import NavState
    nav = NavState(h=100.0, u=9.8, w=2.0, theta=0.2, airspeed=10.0)
    ctrl.step(nav, Command(), 0.01)
    assert abs(ctrl.tr.Va - 10.0) < 1e-9


def test_the_lqg_estimator_is_designed_again_when_a_sensor_noise_it_assumes_changes():
    p = ParamStore()
    af = load_airframe("book")
    ctrl = make_controller(2, p, af)
    from autopilot.navigation.state import NavState
    nav = NavState(h=100.0, u=9.8, w=2.0, theta=0.2, airspeed=10.0)
    ctrl.step(nav, Command(), 0.01)
    before = ctrl.kf_lon[2].copy()
    p.set("EST_BARO_SD", 4.0 * p["EST_BARO_SD"])       # a noisier barometer: h is weighted less
    ctrl.step(nav, Command(), 0.01)
    assert ctrl.kf_lon[2][4, 4] < before[4, 4]


@pytest.mark.parametrize("family", [0, 1, 2, 3], ids=["pid", "lqr", "lqg", "fuzzy"])
def test_with_the_elevator_lost_every_family_flies_the_height_with_the_throttle(family):
    """Command.elevator_lost (an elevon failed, the other gives the roll): the elevator is fixed
    and with it the speed, so the throttle must answer a height error -- more thrust when low,
    less when high, from where it was (no jump at the switch)."""
    from autopilot.navigation.state import NavState
    p = ParamStore()
    af = load_airframe("book")
    thr = {}
    for dh in (-10.0, 10.0):
        ctrl = make_controller(family, p, af)
        nav = NavState(h=100.0, u=9.95, w=0.9, theta=0.09, airspeed=10.0)
        cmd = Command(h=100.0, airspeed=10.0, chi=0.0)
        for _ in range(200):
            ctrl.step(nav, cmd, 0.01)
        before = ctrl.last.throttle
        first = ctrl.step(nav, Command(h=100.0, airspeed=10.0, chi=0.0, elevator_lost=True), 0.01).throttle
        assert abs(first - before) < 0.02, (family, before, first)
        lost = Command(h=100.0 + dh, airspeed=10.0, chi=0.0, elevator_lost=True)
        for _ in range(300):                          # 3 s with the aircraft 10 m off
            ctrl.step(nav, lost, 0.01)
        thr[dh] = ctrl.last.throttle - before
    assert thr[10.0] > 0.02 and thr[-10.0] < -0.02, (family, thr)


def _bench(ctrl_type=0, **kw):
    from zagi_lab import Bench
    b = Bench(params={"CTRL_TYPE": ctrl_type}, **kw)
    b.step()
    b.core.arm(True)
    b.core.setpoint = Command(h=100.0, airspeed=10.0, chi=0.0)
    return b


def test_switching_families_in_flight_is_bumpless():
    b = _bench()
    b.run(10.0)
    worst_h, jumps = 0.0, []
    for kind in (1, 2, 3, 0, 3, 1):
        before = b.core.surfaces
        b.params.set("CTRL_TYPE", kind)
        b.step()
        after = b.core.surfaces
        assert b.core.controller.name == {0: "pid", 1: "lqr", 2: "lqg", 3: "fuzzy"}[kind]
        jumps.append(max(abs(after.elevator - before.elevator), abs(after.aileron - before.aileron),
                         abs(after.throttle - before.throttle)))

        def watch(bb):
            nonlocal worst_h
            worst_h = max(worst_h, abs(-bb.world.truth().pd - 100.0))
        b.run(12.0, watch)
    assert max(jumps) < 0.05, jumps                      # no jump in the surfaces at the switch
    assert worst_h < 3.0, worst_h                        # a 20 m step is the normal transient


def test_lqg_holds_altitude_and_airspeed_better_than_lqr_in_noise():
    sys.path.insert(0, str(ROOT / "scripts"))
    from compare_controllers import hold_rms
    lqr, lqg = hold_rms(1, seconds=40.0), hold_rms(2, seconds=40.0)
    assert lqg["altitude_rms"] < lqr["altitude_rms"] and lqg["airspeed_rms"] < lqr["airspeed_rms"], (lqr, lqg)


@pytest.mark.parametrize("family", [1, 2, 3], ids=["lqr", "lqg", "fuzzy"])
def test_every_family_flies_the_baseline_mission(family, tmp_path):
    """By the batch engine: the flight the stack flies, record for record (tests/test_batch.py)."""
    from groundstation.runner import run_scenario
    from groundstation.scenario import load_scenario
    sc = load_scenario(ROOT / "scenarios" / "baseline.toml", {"params.CTRL_TYPE": family, "timeout": 200})
    r = run_scenario(sc, tmp_path, progress=False, report=False, engine="batch")
    assert r["error"] is None and r["complete_at"] is not None, r
    assert r["figures"]["crosstrack_rms"] < 10.0, r["figures"]


def test_slip_bank_is_the_nonlinear_models_straight_flight_with_the_rudder_held():
    """mixer.slip_bank (Eq. 2.24, Table 2.2) against the nonlinear model's steady straight level
    flight with the rudder fixed hard over (the aileron, sideslip, bank, pitch, elevator, throttle
    free); and the course loop turns about it (Command.bank_trim)."""
    import math
    from scipy.optimize import least_squares
    from autopilot.control.mixer import slip_bank
    from autopilot.navigation import NavState
    from zagi_airframe.dynamics import euler_derivative
    af = load_airframe("book")
    for va in (10.0, 12.0, 14.0):
        def fun(z):
            alpha, beta, phi, theta, de, dt, da = z
            u, v, w = va * math.cos(alpha) * math.cos(beta), va * math.sin(beta), va * math.sin(alpha) * math.cos(beta)
            d = euler_derivative(af, [0.0, 0.0, 0.0, u, v, w, phi, theta, 0.0, 0.0, 0.0, 0.0], (de, dt, da, 0.45))
            return [d[3], d[4], d[5], d[9], d[10], d[11], -d[2]]
        sol = least_squares(fun, [0.1, 0.1, 0.3, 0.1, 0.1, 0.8, -0.37], method="lm", xtol=1e-14, ftol=1e-14)
        assert max(abs(r) for r in sol.fun) < 1e-9
        assert slip_bank(af, 0.45, va) == pytest.approx(sol.x[2], abs=math.radians(0.5))
    assert slip_bank(load_airframe("zagi-e1"), 0.45, 12.0) == 0.0
    pid = make_controller(0, ParamStore(), None)
    nav = NavState(h=100.0, airspeed=12.0, u=12.0, chi=0.0)
    pid.step(nav, Command(chi=-0.02, course_trim=True, bank_trim=0.35, bank_limit=0.3), 0.01)
    assert pid.phi_ref == pytest.approx(0.35 + ParamStore()["PID_PSI_P"] * -0.02, abs=1e-3)
