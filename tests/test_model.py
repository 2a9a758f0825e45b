"""The nonlinear Zagi model: trim, sign conventions, hold at trim, stall, ground, actuators."""

import math

import numpy as np
import pytest

from contract.channels import mix, unmix
from sitl import World
from zagi_airframe import load_airframe, trim
from zagi_airframe.aerodynamics import forces_moments, lift_drag, stall_blend
from zagi_airframe.airframe import AIRFRAME_DIR
from zagi_airframe.dynamics import derivative, euler_to_quaternion, quaternion_to_euler
from zagi_airframe.trim import TrimError, trim_residual

BOOK = load_airframe("book")


def trim_channels(world):
    tr, lim = world.trim, world.af.max_deflection
    left, right = mix(tr.elevator / lim, tr.aileron / lim)
    return [left, right, tr.rudder / lim, tr.throttle]


@pytest.mark.parametrize("va", [8.0, 10.0, 12.0, 15.0])
def test_level_trim_residual_below_1e6(va):
    tr = trim(va)
    assert tr.residual < 1e-6
    d = trim_residual(tr)
    assert np.max(np.abs(d[3:])[[0, 1, 2, 3, 4, 5, 6, 8]]) < 1e-6   # u,v,w,phi,theta,p,q,r rates
    assert abs(d[2]) < 1e-6                                        # level: no climb


def test_trim_matches_the_independent_calculation_in_notes():
    # NOTES.md: Va 8 -> alpha 20.3 deg, de 0.269, dt 0.593; 10 -> 11.44, 0.152, 0.663; 12 -> 6.50, 0.086, 0.742
    for va, alpha, de, dt in ((8, 20.3, 0.269, 0.593), (10, 11.44, 0.152, 0.663), (12, 6.50, 0.086, 0.742)):
        tr = trim(va)
        assert math.degrees(tr.alpha) == pytest.approx(alpha, abs=0.1)
        assert tr.elevator == pytest.approx(de, abs=0.002)
        assert tr.throttle == pytest.approx(dt, abs=0.002)


def test_climbing_and_turning_trims():
    climb = trim(10.0, math.radians(5))
    assert climb.residual < 1e-6 and climb.throttle > trim(10.0).throttle
    d = trim_residual(climb)
    assert -d[2] == pytest.approx(10.0 * math.sin(math.radians(5)), abs=1e-6)
    turn = trim(10.0, 0.0, 80.0)
    assert turn.residual < 1e-6
    assert turn.phi == pytest.approx(math.atan(100 / (9.81 * 80)), abs=0.02)   # coordinated bank
    assert turn.r > 0 and turn.beta == 0.0
    left = trim(10.0, 0.0, -80.0)
    assert left.phi == pytest.approx(-turn.phi, abs=1e-9)


def test_trim_refuses_impossible_conditions():
    with pytest.raises(TrimError, match="airspeed"):
        trim(0.5)
    with pytest.raises(TrimError):
        trim(40.0)                  # needs throttle > 1
    with pytest.raises(TrimError, match="radius"):
        trim(10.0, 0.0, 1.0)
    with pytest.raises(TrimError, match="number"):
        trim(float("nan"))


def test_sign_conventions_follow_the_book():
    # Eq. 2.38: M_de > 0 (positive elevator pitches up), L_da > 0, N_dr < 0
    tr = trim(10.0)
    e = euler_to_quaternion(0.0, tr.theta, 0.0)
    x = [0, 0, -100, tr.u, tr.v, tr.w, *e, 0, 0, 0]
    base = derivative(BOOK, x, tr.elevator, tr.throttle, 0.0, 0.0)
    up = derivative(BOOK, x, tr.elevator + 0.05, tr.throttle, 0.0, 0.0)
    roll = derivative(BOOK, x, tr.elevator, tr.throttle, 0.05, 0.0)
    yaw = derivative(BOOK, x, tr.elevator, tr.throttle, 0.0, 0.05)
    assert up[11] - base[11] > 0          # qdot
    assert roll[10] - base[10] > 0        # pdot
    assert yaw[12] - base[12] < 0         # rdot (N_dr = -2.1272 in Eq. 2.38b)
    assert max(abs(v) for v in base[3:6] + base[10:13]) < 1e-9


def test_elevon_mix_and_unmix_are_inverse_and_couple_pitch_and_roll():
    assert unmix(*mix(0.3, -0.1)) == pytest.approx((0.3, -0.1))
    # a left elevon alone moves both delta_e and delta_a (DESIGN.md)
    de, da = unmix(0.4, 0.0)
    assert de == pytest.approx(0.2) and da == pytest.approx(0.2)


def test_stall_blend_is_continuous_and_reaches_flat_plate():
    assert 0.0 < stall_blend(BOOK, 0.2) < 2e-6           # e^(-M (alpha0 - alpha)) at trim
    assert stall_blend(BOOK, -0.2) == pytest.approx(stall_blend(BOOK, 0.2))   # symmetric
    assert stall_blend(BOOK, 1.2) == pytest.approx(1.0, abs=1e-6)
    assert stall_blend(BOOK, BOOK.alpha0) == pytest.approx(0.5, abs=1e-6)
    alphas = np.linspace(-1.5, 1.5, 3001)
    cl = np.array([lift_drag(BOOK, a)[0] for a in alphas])
    assert np.max(np.abs(np.diff(cl))) < 0.05          # no jumps
    cl90, cd90 = lift_drag(BOOK, math.pi / 2)
    assert cl90 == pytest.approx(0.0, abs=1e-6) and cd90 == pytest.approx(2.0, abs=1e-6)
    # below stall CL, CD are Table 2.2's linear coefficients
    assert lift_drag(BOOK, 0.1) == pytest.approx((0.28 + 0.345, 0.03 + 0.03), rel=1e-6)


def test_quaternion_euler_round_trip():
    for angles in ((0.1, -0.2, 2.5), (-1.0, 0.7, -3.0), (0.0, 1.2, 0.3)):
        assert quaternion_to_euler(*euler_to_quaternion(*angles)) == pytest.approx(angles, abs=1e-12)


def test_holds_trim_for_20_s_within_1_m_and_0p1_m_s():
    w = World(sensors="ideal")
    w.set_controls(trim_channels(w), True)
    h0 = -w.x[2]
    hs, vas = [], []
    while w.t < 20.0:
        w.step()
        tr = w.truth()
        hs.append(-tr.pd)
        vas.append(tr.va)
    assert max(abs(h - h0) for h in hs) < 1.0
    assert max(abs(v - 10.0) for v in vas) < 0.1
    q = w.x[6:10]
    assert sum(v * v for v in q) == pytest.approx(1.0, abs=1e-12)


def test_airborne_start_is_frozen_until_armed():
    w = World(sensors="ideal")
    x0 = tuple(w.x)
    for _ in range(200):
        w.set_controls([0.0, 0.0, 0.0, 0.0], False)
        w.step()
    assert w.x == x0 and w.frozen and w.t == pytest.approx(2.0)
    w.set_controls(trim_channels(w), True)
    w.step()
    assert not w.frozen and w.x != x0


def test_hand_launch_waits_for_arm_and_throttle_then_flies():
    w = World(sensors="ideal", start="ground")
    assert -w.x[2] == pytest.approx(1.8)
    w.set_controls([0, 0, 0, 1.0], False)     # throttle but disarmed: held
    w.step()
    assert w.frozen
    w.set_controls([0, 0, 0, 0.3], True)      # armed, throttle below 0.5: held
    w.step()
    assert w.frozen
    assert w.truth().fz == pytest.approx(-9.81, abs=1e-6) or w.truth().fz < -9.0
    w.set_controls(trim_channels(w)[:3] + [0.9], True)
    assert not w.frozen
    assert math.sqrt(sum(v * v for v in w.x[3:6])) == pytest.approx(10.0, abs=1e-9)


def test_ground_contact_reports_touchdown_and_holds():
    w = World(sensors="ideal", altitude=20.0)
    ch = trim_channels(w)
    w.set_controls([ch[0] - 0.3, ch[1] - 0.3, 0.0, 0.0], True)     # nose down, motor idle
    while w.landed is None and w.t < 60:
        w.step()
    assert w.landed is not None
    assert w.landed["speed"] > 1.0 and "pitch" in w.landed
    for _ in range(100):
        w.step()
    assert w.x[2] == 0.0 and tuple(w.x[3:6]) == (0.0, 0.0, 0.0)
    assert any("touchdown" in e for e in w.events)


@pytest.mark.parametrize("turbulence", ["none", "moderate"])
def test_compiled_substeps_fly_the_same_numbers_as_the_loop(turbulence):
    """World.step's sub-steps in one compiled call (no fault, in flight) against its loop: the
    same state, actuators, gusts and touchdown, bit for bit, across gust blocks and commands."""
    worlds = [World(sensors="ideal", turbulence=turbulence, seed=4, altitude=30.0) for _ in range(2)]
    worlds[1]._fly_compiled = lambda t: False            # the loop, every period
    ch = trim_channels(worlds[0])
    for k in range(2500):
        if k % 100 == 0:                                  # a new command now and then; then nose down
            dive = 0.25 if k >= 1200 else 0.0
            cmd = [ch[0] - dive + 0.05 * math.sin(k), ch[1] - dive - 0.05 * math.sin(k), 0.1, ch[3] * (k < 1200)]
        for w in worlds:
            w.set_controls(cmd, True)
            w.step()
        a, b = worlds
        assert a.x == b.x and a.actuators.state == b.actuators.state, k
        assert a.actuators.effective == b.actuators.effective and a.wind.gust_body == b.wind.gust_body, k
    assert a.landed is not None and a.landed == b.landed and a.events == b.events


def test_actuator_lag_time_constant_and_limits():
    w = World(sensors="ideal")
    a = w.actuators
    a.state = [0.0, 0.0, 0.0, 0.0]
    a.set_channels(0.5, 0.5, 0.0, 1.0, armed=True)     # delta_e = 0.5 of max, throttle 1
    target = 0.5 * BOOK.max_deflection
    t = 0.0
    while t < 0.1 - 1e-12:                               # one elevator time constant
        a.step(0.005, t, w.faults)
        t += 0.005
    assert a.state[0] / target == pytest.approx(1 - math.exp(-1), abs=0.02)
    while t < 0.5 - 1e-12:                               # one throttle time constant
        a.step(0.005, t, w.faults)
        t += 0.005
    assert a.state[1] == pytest.approx(1 - math.exp(-1), abs=0.02)
    a.set_channels(5.0, -5.0, 0.0, 0.0, armed=True)     # beyond full scale: clipped
    for _ in range(400):
        a.step(0.005, t, w.faults)
    assert max(abs(s) for s in a.surfaces) <= BOOK.max_deflection + 1e-12
    a.set_channels(1.0, 1.0, 1.0, 1.0, armed=False)     # disarmed: neutral and throttle 0
    assert a.command == [0.0, 0.0, 0.0, 0.0]


def test_rate_limit_bounds_surface_speed():
    w = World(sensors="ideal", airframe=load_airframe("book").replace(rate_limit=1.0))
    a = w.actuators
    a.state = [0.0, 0.0, 0.0, 0.0]
    a.set_channels(1.0, 1.0, 0.0, 0.0, armed=True)
    a.step(0.01, 0.0, w.faults)
    assert a.state[0] == pytest.approx(0.01, abs=1e-12)   # 1 rad/s * 0.01 s


def test_airframes_load_and_refuse_bad_files(tmp_path):
    e1 = load_airframe("zagi-e1")
    assert e1.has_rudder is False and e1.Cm_de > 0
    assert trim(12.0, airframe=e1).residual < 1e-6
    bad = tmp_path / "bad.toml"
    bad.write_text((AIRFRAME_DIR / "book.toml").read_text().replace("mass = 1.56", "mass = -1"))
    with pytest.raises(ValueError, match="mass must be positive"):
        load_airframe(bad)
    bad.write_text("[mass]\nmass = 1\n")
    with pytest.raises(ValueError, match="lacks Jx"):
        load_airframe(bad)
    with pytest.raises(ValueError, match="no airframe"):
        load_airframe("nonesuch")
    with pytest.raises(AttributeError):
        BOOK.mass = 2.0


def test_motor_off_removes_thrust():
    tr = trim(10.0)
    with_motor = forces_moments(BOOK, tr.u, 0, tr.w, 0, 0, 0, tr.elevator, tr.throttle, 0, 0)[0]
    no_motor = forces_moments(BOOK, tr.u, 0, tr.w, 0, 0, 0, tr.elevator, tr.throttle, 0, 0, 0.0)[0]
    assert with_motor - no_motor == pytest.approx(
        0.5 * 1.2682 * 0.0314 * ((20 * tr.throttle) ** 2 - 100), rel=1e-9)
