"""The common-mode airspeed check (autopilot/estimation/airspeed_check.py) on synthetic series."""

import random

from autopilot.estimation.airspeed_check import AirspeedCheck

DT = 0.01


def _fly(check, seconds, tas_fn, v_ground=(10.0, 0.0, 0.0), wind=(0.0, 0.0, 0.0), t0=0.0, gps_ok=True):
    events = []
    t = t0
    for _ in range(int(round(seconds / DT))):
        st, ev = check.step(t, tas_fn(t), v_ground, wind, gps_ok)
        if ev:
            events.append((round(t, 2), ev[0]))
        t += DT
    return st, events, t


def test_noisy_agreeing_sensors_never_fail_even_in_gusts():
    rng = random.Random(3)
    check = AirspeedCheck()
    # 4 m/s gusts for 1 s at a time: the integral leaks back between them
    st, events, _ = _fly(check, 300, lambda t: [10 + rng.gauss(0, 0.2) + (4.0 if int(t) % 5 == 0 else 0.0)
                                                for _ in range(3)])
    assert events == [] and not st.failed


def test_frozen_readings_fail_after_the_stuck_time_and_the_synthetic_airspeed_is_offered():
    rng = random.Random(4)
    check = AirspeedCheck(stuck_time=2.0)
    _, events, t = _fly(check, 10, lambda t: [10 + rng.gauss(0, 0.2) for _ in range(3)])
    frozen = [10.3, 9.9, 10.1]
    st, events, t = _fly(check, 5, lambda t: frozen, t0=t)
    assert events and events[0][1] is True and abs(events[0][0] - 12.0) < 0.05 and st.failed and st.stuck
    assert AirspeedCheck.synthetic((10.0, 4.0, 0.0), (0.0, 4.0, 0.0)) == 10.0


def test_a_common_bias_fails_by_the_innovation_integral_and_recovers_after_it_passes_long_enough():
    rng = random.Random(5)
    check = AirspeedCheck(innov_limit=5.0, integ_limit=10.0, recover_time=20.0)
    st, events, t = _fly(check, 12, lambda t: [16 + rng.gauss(0, 0.2) for _ in range(3)])   # +6 m/s, all three
    assert events[0][1] is True and abs(events[0][0] - 10.0) < 0.1          # 10 m at 1 m/s excess = 10 s
    st, events, t = _fly(check, 19, lambda t: [10 + rng.gauss(0, 0.2) for _ in range(3)], t0=t)
    assert st.failed and events == []                                         # not yet 20 s of passing
    st, events, t = _fly(check, 2, lambda t: [10 + rng.gauss(0, 0.2) for _ in range(3)], t0=t)
    assert not st.failed and events[0][1] is False


def test_no_check_without_gps_or_on_the_ground():
    check = AirspeedCheck()
    st, events, _ = _fly(check, 30, lambda t: [0.0, 0.0, 0.0], gps_ok=False)
    assert events == [] and not st.failed
    st, events, _ = _fly(check, 30, lambda t: [0.0, 0.0, 0.0], v_ground=(1.0, 0.0, 0.0))
    assert events == [] and not st.failed
