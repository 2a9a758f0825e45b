"""The heading check (autopilot.estimation.aid_checks.HeadingCheck) on a synthetic turning flight:
three heading sources -- the attitude unit's psi, the magnetometer's, GPS velocity less the wind --
and the gyros' heading change; one of them goes wrong and the check names that one."""

import math
import re

import numpy as np
import pytest

from autopilot.estimation.aid_checks import HeadingCheck

WIND = (3.0, -2.0)
AIRSPEED = 10.0
RATE = 0.05          # rad/s: a slow turn, so GPS course sees every heading


def fly(fault_source: str | None, offset: float = 0.3, t_fault: float = 60.0, duration: float = 120.0, seed: int = 0):
    """The check's events over ``duration`` s at 10 Hz (GPS at 5 Hz); ``fault_source``'s reading
    is ``offset`` rad off from ``t_fault``."""
    rng = np.random.default_rng(seed)
    hc = HeadingCheck()
    events, psi = [], 0.4
    for k in range(int(duration * 10)):
        t = k * 0.1
        dpsi = RATE * 0.1
        psi += dpsi
        bad = fault_source is not None and t >= t_fault
        psi_att = psi + rng.normal(0.0, 0.0175) + (offset if bad and fault_source == "attitude psi" else 0.0)
        psi_mag = psi + rng.normal(0.0, 0.015) + (offset if bad and fault_source == "magnetometer" else 0.0)
        v_gps = None
        if k % 2 == 0:
            v_gps = (WIND[0] + AIRSPEED * math.cos(psi) + rng.normal(0.0, 0.2),
                     WIND[1] + AIRSPEED * math.sin(psi) + rng.normal(0.0, 0.2))
        ev = hc.step(t, dpsi + rng.normal(0.0, 1e-3), psi_att, psi_mag, v_gps, (AIRSPEED, 0.0), WIND)
        if ev is not None:
            events.append((t, ev))
    return hc, events


def test_three_agreeing_headings_raise_nothing():
    for seed in range(3):
        hc, events = fly(None, seed=seed)
        assert events == [] and not hc.status.failed


@pytest.mark.parametrize("source, channel", [("magnetometer", "magnetometer"), ("attitude psi", "psi")])
def test_the_source_that_disagrees_is_named_as_its_own_channel(source, channel):
    hc, events = fly(source)
    assert events, "the fault was not reported"
    t, (failed, text) = events[0]
    assert failed and t >= 60.0 and t < 70.0
    assert text.startswith(f"heading: sensor fault detected: {channel} (")
    assert hc.status.culprit == source
    # the heading flown on is the one without the faulty source
    assert abs(math.remainder(hc.psi - (0.4 + RATE * 119.9), 2 * math.pi)) < 0.05


def test_two_headings_apart_with_nothing_to_tell_them_apart_name_neither():
    """GPS velocity that says nothing of the heading (no air velocity: the fixes are the wind
    alone), and the attitude unit's psi and the magnetometer drifting apart (0.005 rad/s: slower
    than the gyros' heading can tell): the heading sources disagree (the alarm), but doing
    without either explains the window, so neither is named."""
    rng = np.random.default_rng(1)
    hc = HeadingCheck()
    psi, events = 0.4, []
    for k in range(1200):
        t = k * 0.1
        psi += RATE * 0.1
        bad = 0.005 * max(0.0, t - 60.0)
        v_gps = (WIND[0] + rng.normal(0.0, 0.2), WIND[1] + rng.normal(0.0, 0.2)) if k % 2 == 0 else None
        ev = hc.step(t, RATE * 0.1 + rng.normal(0.0, 1e-3), psi + rng.normal(0.0, 0.0175),
                     psi + bad + rng.normal(0.0, 0.015), v_gps, (0.0, 0.0), WIND)
        if ev is not None:
            events.append((t, ev))
    assert hc.status.test_ratio > 1.0            # the disagreement is seen
    assert events == [] and not hc.status.failed


def noise_flight(change, seconds: float = 40.0, seed: int = 0):
    """The noise check's events on two white-noise channels at 100 Hz (sigma 0.01, a slow
    sinusoidal motion on top); ``change(k, y)`` alters the readings of frame k."""
    from autopilot.estimation.aid_checks import NoiseCheck
    rng = np.random.default_rng(seed)
    nc = NoiseCheck({"p": 0.01, "q": 0.01})
    events = []
    for k in range(int(seconds * 100)):
        t = k * 0.01
        y = [0.3 * math.sin(0.5 * t) + rng.normal(0.0, 0.01), 0.2 * math.cos(0.7 * t) + rng.normal(0.0, 0.01)]
        change(k, y)
        events += [(t, failed, text) for failed, _, text in nc.step(y, (True, True), t)]
    return nc, events


def test_one_abnormal_sample_is_reported_on_its_channel_and_cleared_and_a_step_is_not():
    def spike(k, y):
        if k == 2000:
            y[1] += 0.5
    nc, events = noise_flight(spike)
    assert [(round(t, 2), failed) for t, failed, _ in events] == [(20.01, True), (22.01, False)]
    assert events[0][2] == "noise: sensor fault detected: q (an abnormal sample, 0.50 off)"
    assert not nc.failed                           # not held faulty for one sample
    for seed in range(3):                          # nothing in fault-free readings, nor at a step
        assert noise_flight(lambda k, y: None, seed=seed)[1] == []
        assert noise_flight(lambda k, y: y.__setitem__(0, y[0] + (0.5 if k >= 2000 else 0.0)), seed=seed)[1] == []


def gps_height_flight(fault, seconds: float = 120.0, seed: int = 0):
    """The GPS height check's events at 5 Hz on a climb, a level leg and a descent: the GPS
    height with a slow receiver error, the dead-reckoned height with a slow walk of its own;
    ``fault(t, h)`` is what the GPS says instead of ``h``."""
    from autopilot.estimation.aid_checks import GpsHeightCheck
    rng = np.random.default_rng(seed)
    hc = GpsHeightCheck()
    gm = walk = 0.0
    events = []
    for k in range(int(seconds * 5)):
        t = k * 0.2
        h = 100.0 + 2.0 * min(t, 20.0) - 3.0 * max(0.0, t - 80.0)
        gm = 0.9998 * gm + rng.normal(0.0, 0.05)
        walk += rng.normal(0.0, 0.02)
        ev = hc.step(t, fault(t, h + 3.0 + gm), h + walk - 40.0)
        if ev is not None:
            events.append((round(t, 1), ev))
    return hc, events


def test_gps_height_is_checked_against_the_dead_reckoned_height():
    for seed in range(3):
        assert gps_height_flight(lambda t, h: h, seed=seed)[1] == []
    hc, events = gps_height_flight(lambda t, h: h + (20.0 if t >= 50.0 else 0.0))
    (t, (failed, text)), = events
    assert failed and 50.0 < t <= 50.6 and text.startswith("GPS: sensor fault detected: GPS position (height +")
    # a drift of 1 m/s is named within a quarter of a minute; a height frozen once the descent starts
    _, events = gps_height_flight(lambda t, h: h + (t - 50.0 if t >= 50.0 else 0.0))
    assert events and events[0][1][0] and 50.0 < events[0][0] < 65.0
    # a height frozen on the level leg: 26 fixes alike name it at once (the gate would wait for
    # the descent), and it stays named through the descent
    hc, events = gps_height_flight(lambda t, h: 143.0 if t >= 70.0 else h)
    (t, (failed, text)), = events
    assert failed and 74.9 < t < 75.3 and "height frozen: 26 fixes alike" in text and hc.status.failed
    # one abnormal fix: reported when the next is back, cleared after five seconds without another
    _, events = gps_height_flight(lambda t, h: h + (50.0 if abs(t - 60.0) < 0.05 else 0.0))
    assert [(t, e[0]) for t, e in events] == [(60.2, True), (65.2, False)]
    assert events[0][1][1] == "GPS: sensor fault detected: GPS position (an abnormal fix, 50 m off); not used"


def accel_flight(bias: float, axis: int = 0, seconds: float = 120.0, seed: int = 0):
    """The attitude check's events on GPS fixes at 5 Hz whose inertial residual is white noise
    (0.6 m/s^2 per fix, as a turbulent flight's) plus an accelerometer bias from 40 s; roll and
    pitch agree with the gyros throughout."""
    from autopilot.estimation.aid_checks import AttitudeCheck
    rng = np.random.default_rng(seed)
    ac = AttitudeCheck()
    events = []
    for k in range(int(seconds * 5)):
        t = k * 0.2
        for j in range(20):                       # the frames between fixes
            ev = ac.frame(t + 0.01 * j, 0.01, rng.normal(0.0, 0.0087 * 0.1), rng.normal(0.0, 0.0087 * 0.1))
            if ev is not None:
                events.append((round(t, 1), ev))
        res = rng.normal(0.0, 0.6, 3)
        if t >= 40.0:
            res[axis] -= bias                     # residual = GPS velocity's change less the accelerometers'
        ev = ac.fix(t, 0.2, list(res))
        if ev is not None:
            events.append((round(t, 1), ev))
    return events


def test_an_accelerometer_bias_below_the_fast_gate_is_found_by_the_slow_mean():
    for seed in range(3):
        assert accel_flight(0.0, seed=seed) == []
    for axis, name in ((0, "accelerometer x"), (1, "accelerometer y")):
        events = accel_flight(0.3, axis)
        assert events, f"{name}: not named"
        t, (failed, what, text) = events[0]
        assert failed and what == name and 40.0 < t < 100.0 and "over 20 s" in text


@pytest.mark.parametrize("gyro", ["p", "q", "r"])
def test_a_gyro_bias_is_named_by_the_euler_rate_column_that_explains_roll_pitch_and_heading(gyro):
    """A rate-gyro bias b leaves the complementary pulls at rho = -att_tau E b (Eq. 2.26b's
    Euler-rate matrix E): banked and pitched, a yaw-rate bias moves roll by tan(theta) only and
    the heading at full size. The three pulls name the gyro, and its bias, whichever it is."""
    from autopilot.estimation.aid_checks import AttitudeCheck
    phi, theta, b = 0.35, 0.08, 0.05
    sph, cph, tth, cth = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    E = np.array([[1.0, sph * tth, cph * tth], [0.0, cph, -sph], [0.0, sph / cth, cph / cth]])
    rho = -1.0 * E[:, "pqr".index(gyro)] * b
    rng = np.random.default_rng(1)
    ac = AttitudeCheck(att_tau=1.0)
    events = []
    for k in range(2000):
        t = 0.01 * k
        noise = rng.normal(0.0, 0.0087, 3)
        on = t >= 5.0
        ev = ac.frame(t, 0.01, rho[0] * on + noise[0], rho[1] * on + noise[1], rho[2] * on + noise[2],
                      (phi, theta))
        if ev is not None:
            events.append(ev)
    (failed, what, text), = events
    assert failed and what == gyro, text
    assert f"biased by about +{b:.3f} rad/s" in text


def turning_flight(dpsi: float = 0.0, bias: float = 0.0, seconds: float = 120.0, seed: int = 0):
    """The attitude check on a flight of straight legs and turns (20 s straight, 8 s turning at
    0.3 rad/s, 3.6 m/s^2 towards the centre), from 40 s with a heading error ``dpsi`` (rad: the prediction turns the
    acceleration by it) or an accelerometer x bias ``bias``; GPS velocity noisy as a gusty fix."""
    from autopilot.estimation.aid_checks import AttitudeCheck
    rng = np.random.default_rng(seed)
    ac = AttitudeCheck()
    events = []
    for k in range(int(seconds * 5)):
        t = k * 0.2
        for j in range(20):
            ev = ac.frame(t + 0.01 * j, 0.01, rng.normal(0.0, 0.0087 * 0.1), rng.normal(0.0, 0.0087 * 0.1))
            if ev is not None:
                events.append((round(t, 1), ev))
        turning = t % 28.0 < 8.0                   # a mission's legs: 20 s straight, 8 s turning
        psi = 0.3 * (8.0 * (t // 28.0) + min(t % 28.0, 8.0))
        a = 3.6 if turning else 0.0
        a_n, a_e = -a * math.sin(psi), a * math.cos(psi)         # towards the centre: body y
        c, s = math.cos(psi), math.sin(psi)
        reg = [c * a_e + s * -a_n, -s * a_e + c * -a_n, 0.0]      # C^T (a_e, -a_n, 0), level flight
        res = rng.normal(0.0, 0.3, 3)
        if t >= 40.0:
            res += dpsi * np.array(reg)
            res[0] -= bias
        ev = ac.fix(t, 0.2, list(res), reg)
        if ev is not None:
            events.append((round(t, 1), ev))
    return events


def test_an_inertial_residual_that_turns_with_the_acceleration_names_the_heading_not_an_accelerometer():
    assert turning_flight() == []
    events = turning_flight(dpsi=0.15)
    assert events and events[0][1][1] == "psi", events
    said = re.search(r"heading about ([+-]\d+) deg off", events[0][1][2])
    assert said and 4 <= int(said[1]) <= 10            # 8.6 deg: named before the mean has settled
    events = turning_flight(bias=0.5)
    assert events and events[0][1][1] == "accelerometer x", events


def gps_drift_flight(drift: float, seed: int = 0, seconds: float = 150.0):
    """The GPS position check on 5 Hz fixes of a flight at 12 m/s north: the fix drifting by
    ``drift`` m/s north from 50 s, which the inertial prediction follows (its innovations stay
    small: a filter that fuses the fixes), GPS velocity true plus white noise."""
    from autopilot.estimation.aid_checks import GpsPositionCheck
    rng = np.random.default_rng(seed)
    gc = GpsPositionCheck()
    events, gm = [], np.zeros(2)
    for k in range(int(seconds * 5)):
        t = k * 0.2
        gm = 0.9998 * gm + rng.normal(0.0, 0.03, 2)
        pos = np.array([12.0 * t, 0.0]) + gm
        if t >= 50.0:
            pos[0] += drift * (t - 50.0)
        vel = np.array([12.0, 0.0]) + rng.normal(0.0, 0.05, 2)
        use, ev = gc.step(tuple(rng.normal(0.0, 1.0, 2)), (4.0, 4.0), t, tuple(pos), tuple(vel))
        if ev is not None:
            events.append((round(t, 1), ev))
    return gc, events


def test_a_gps_drift_the_inertial_prediction_follows_is_found_against_gps_velocity():
    for seed in range(3):
        assert gps_drift_flight(0.0, seed)[1] == []
    gc, events = gps_drift_flight(1.0)
    (t, (failed, text)), = events                       # named, and held while it drifts
    assert failed and 50.0 < t < 65.0 and gc.status.failed
    assert text.startswith("GPS: sensor fault detected: GPS position (north +")


def test_a_reading_that_does_not_move_is_named_frozen_and_cleared_when_it_moves_again():
    """Noise never repeats a reading bit for bit: 2 windows of one value name the channel frozen
    (not a quiet one: a channel ten times less noisy than its floor is not); moving again for 5
    windows clears it."""
    from autopilot.estimation.aid_checks import NoiseCheck
    rng = np.random.default_rng(2)
    nc = NoiseCheck({"a": 0.1, "b": 0.1})
    events = []
    for k in range(6000):
        t = 0.01 * k
        a = 1.0 + rng.normal(0.0, 0.1)
        b = rng.normal(0.0, 0.01)                     # quiet, not frozen
        if 20.0 <= t < 40.0:
            a = 1.25
        for failed, name, text in nc.step([a, b], [True, True], t):
            events.append((round(t, 1), failed, name, text))
    (t0, f0, n0, text), (t1, f1, n1, _) = events
    assert (f0, n0, f1, n1) == (True, "a", False, "a") and 20.0 < t0 <= 22.1 and 40.0 < t1 <= 45.1
    assert text == "noise: sensor fault detected: a (frozen: 200 readings alike)"


def test_a_gps_outage_starts_the_dead_reckoning_again_and_names_nothing():
    """30 s without fixes, the aircraft turning from north to east 2 s into them: the velocities either side
    of the gap say nothing of the way between, and the first fixes after it are no drift."""
    from autopilot.estimation.aid_checks import GpsPositionCheck
    rng = np.random.default_rng(0)
    gc = GpsPositionCheck()
    events = []
    for k in range(int(150 * 5)):
        t = k * 0.2
        if 60.0 <= t < 90.0:
            continue                               # the outage
        north = t < 62.0                           # (early in the gap: no trapezoid gets it)
        pos = (12.0 * min(t, 62.0), 12.0 * max(0.0, t - 62.0)) + rng.normal(0.0, 0.1, 2)
        vel = ((12.0, 0.0) if north else (0.0, 12.0)) + rng.normal(0.0, 0.05, 2)
        _, ev = gc.step(tuple(rng.normal(0.0, 1.0, 2)), (4.0, 4.0), t, tuple(pos), tuple(vel))
        if ev is not None:
            events.append((round(t, 1), ev))
    assert events == [] and not gc.status.failed
