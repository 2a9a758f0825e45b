"""The RAKF-bank's propulsion check (autopilot/estimation/propulsion_check.py): on synthetic
series, and in closed-loop flights on the in-process SITL -- a motor at half thrust is named the
throttle, an accelerometer with a bias is not."""

import math
import random

import pytest

from autopilot.estimation.propulsion_check import PropulsionCheck
from autopilot.navigation.book_filter import effective_throttle
from zagi_airframe import DEFAULT_AIRFRAME, load_airframe
from zagi_airframe.aerodynamics import coefficients, thrust_c

THRUST = 1.8          # m/s^2, the model's T / m in cruise


def _feed(check, steps, effectiveness, rng, airspeed_agrees=True, noise=0.03, thrust=THRUST, offset=0.0):
    """Steps of a motor giving ``effectiveness`` of the model's thrust: the accelerometer's
    residual is the missing thrust, the airspeed's rate error the same deficit (or none: an
    accelerometer's own bias)."""
    events = []
    for k in range(steps):
        deficit = (effectiveness - 1.0) * thrust
        res = deficit + offset + rng.gauss(0.0, noise)
        air = ((deficit if airspeed_agrees else 0.0) + rng.gauss(0.0, 1.5)) * 0.1   # m/s a 0.1-s step
        st, ev = check.step(res, thrust, air)
        if ev:
            events.append((k, ev[0], round(ev[1], 2)))
    return check.status, events


def test_noise_and_gust_sized_residuals_are_no_fault():
    rng = random.Random(1)
    st, events = _feed(PropulsionCheck(), 6000, 1.0, rng, noise=0.08)     # 10 min; 4x flight's noise
    assert events == [] and not st.failed and abs(st.effectiveness - 1.0) < 0.1


def test_half_thrust_is_named_within_the_window_and_confirmation_and_clears_when_it_returns():
    rng = random.Random(2)
    check = PropulsionCheck(window=10, deficit=2.0, recover=50)
    _feed(check, 300, 1.0, rng)
    st, events = _feed(check, 40, 0.5, rng)
    # eta falls past 1 - loss in four steps, then 0.9 m/s^2 x 0.1 s a step must sum to 2 m/s
    assert events and events[0][1] is True and 20 <= events[0][0] < 30 and st.failed
    assert st.effectiveness == pytest.approx(0.5, abs=0.05)
    st, events = _feed(check, 49, 1.0, rng)
    assert st.failed and events == []                            # restored needs 50 steps
    st, events = _feed(check, 20, 1.0, rng)
    assert not st.failed and events[0][1] is False


def test_an_accelerometer_bias_makes_no_airspeed_go_missing_so_it_is_no_motor_fault():
    rng = random.Random(3)
    check = PropulsionCheck()
    _feed(check, 300, 1.0, rng)
    st, events = _feed(check, 600, 0.4, rng, airspeed_agrees=False)
    assert events == [] and not st.failed


def test_a_model_offset_is_learnt_as_the_baseline_and_no_thrust_means_no_verdict():
    rng = random.Random(4)
    check = PropulsionCheck()
    st, events = _feed(check, 1000, 1.0, rng, offset=-0.25)          # the model's drag 0.25 m/s^2 low
    assert events == [] and st.baseline == pytest.approx(-0.25, abs=0.02)
    st, events = _feed(check, 300, 0.0, rng, thrust=0.0)              # a glide: nothing to see
    assert events == [] and not st.failed


def test_the_effective_throttle_gives_that_fraction_of_the_models_thrust():
    c = coefficients(load_airframe(DEFAULT_AIRFRAME))
    for va, dt in ((10.0, 0.66), (12.0, 0.9)):
        full = thrust_c(c, va, dt)
        assert full > 0
        for eta in (0.0, 0.5, 1.0):
            assert thrust_c(c, va, effective_throttle(c, va, dt, eta)) == pytest.approx(eta * full, abs=1e-9)
    assert effective_throttle(c, 10.0, 0.05, 0.5) == 0.05            # no thrust to scale


def _bank_flight(fault):
    """A rectangle with the RAKF-bank (EST_TYPE 5) and ``fault`` from 20 s; the autopilot's
    events, timed."""
    from contract.modes import Mode
    from sitl.faults import make_fault
    from zagi_lab import Bench
    from test_autopilot_core import wp
    bench = Bench(sensors="default", params={"EST_TYPE": 5})
    bench.world.faults.add(make_fault(*fault, start=20.0))
    bench.core.set_mission([wp(0, 400, 0), wp(1, 400, 400), wp(2, 0, 400), wp(3, 0, 0)])
    bench.step()
    bench.core.arm(True)
    bench.core.set_mode(Mode.MISSION)
    events = []
    while bench.world.t < 40.0 and bench.world.landed is None:
        bench.step()
        events += [(bench.world.t, text) for _, text in bench.core.events[len(events):]]
    return bench, events


def test_in_flight_half_thrust_is_named_the_throttle_and_an_accelerometer_bias_is_not():
    bench, events = _bank_flight(("motor", 1, "loss_of_effectiveness", 0.5))
    named = [(t, text) for t, text in events if "detected: throttle" in text]
    assert named and 20.0 < named[0][0] < 24.0 and "thrust 5" in named[0][1], events
    st = bench.core.estimator.status
    assert st.verdict == "actuator" and st.channel == "throttle"
    bench, events = _bank_flight(("accel", 1, "bias", 1.0, "x"))
    assert not any("throttle" in text for _, text in events), events


def test_est_thr_loss_set_in_flight_takes_effect_at_the_next_filter_step():
    """The bank's check follows EST_THR_LOSS (it was read once, when the filter was built):
    changed in place, 0 turns it off, from 0 it starts afresh."""
    from zagi_lab import Bench
    b = Bench(params={"EST_TYPE": 5})
    b.step()
    b.core.arm(True)
    b.run(3.0)
    book = b.core.estimator.book
    check = book.propulsion
    assert check is not None and check.loss == 0.2
    b.core.params.set("EST_THR_LOSS", 0.35)
    b.run(0.2)
    assert book.propulsion is check and check.loss == 0.35
    b.core.params.set("EST_THR_LOSS", 0.0)
    b.run(0.2)
    assert book.propulsion is None
    b.core.params.set("EST_THR_LOSS", 0.3)
    b.run(0.2)
    assert book.propulsion is not None and book.propulsion is not check and book.propulsion.loss == 0.3
