"""Every fault kind shows in the sensor stream or the motion, OK clears it, bad faults are refused."""

import math

import numpy as np
import pytest

from contract.faults import (FailureType, Kind, Unit, decode_kind_axis, encode_kind_axis)
from sitl import World
from sitl.faults import FaultError, load_fault_file, make_fault
from sitl.world_link import ACCEPTED, DENIED, UNSUPPORTED, interpret_inject_failure


def run(world, seconds):
    frames = []
    while world.t < seconds - 1e-9:
        frames.append(world.sample())
        world.step()
    return frames


def pitch(frames):
    return np.array([f.attitude[1] for f in frames])


@pytest.fixture
def world():
    return World(sensors="ideal")        # frozen at trim: readings equal truth without faults


def test_bias_drift_and_calibration_on_the_attitude_unit(world):
    theta = world.truth().theta
    world.faults.add(make_fault("attitude", 1, "bias", 0.2, "pitch", start=1.0, duration=1.0))
    f = run(world, 3.0)
    p = pitch(f)
    assert np.allclose(p[:100], theta) and np.allclose(p[100:200], theta + 0.2) and np.allclose(p[200:], theta)
    assert np.allclose([x.attitude[0] for x in f], 0.0)          # roll untouched: axis 2 only
    world.faults.add(make_fault("attitude", 1, "drift", 0.1, "pitch", start=world.t))
    t0 = world.t
    f = run(world, t0 + 2.0)
    assert pitch(f)[-1] - theta == pytest.approx(0.1 * (f[-1].time_usec * 1e-6 - t0), abs=1e-9)
    world.faults.clear()
    world.faults.add(make_fault("attitude", 1, "calibration", 0.5, "pitch", start=world.t))
    assert pitch(run(world, world.t + 0.1)) == pytest.approx(0.5 * theta)


def test_freeze_zero_spike_and_dropout_on_airspeed():
    w = World(sensors="default")
    w.faults.add(make_fault("airspeed", 1, "freeze", start=0.5))
    f = run(w, 1.5)
    frozen = [x.tas[0] for x in f[51:]]
    assert len(set(frozen)) == 1                         # TAS1 holds one value
    assert len(set(x.tas[1] for x in f[51:])) > 50       # TAS2 still noisy
    w.faults.clear(Unit.AIRSPEED)
    w.faults.add(make_fault("airspeed", 2, "zero", start=w.t))
    assert all(x.tas[1] == 0.0 for x in run(w, w.t + 0.2))
    w.faults.clear()
    w.faults.add(make_fault("airspeed", 3, "spike", 10.0, start=w.t, period=0.5))
    f = run(w, w.t + 1.2)
    spikes = [i for i, x in enumerate(f) if x.tas[2] > 15]
    assert spikes == [0, 50, 100]                        # once every 0.5 s
    w.faults.clear()
    w.faults.add(make_fault("airspeed", 1, "dropout", start=w.t))
    f = run(w, w.t + 0.2)
    assert all(not (x.airdata_valid & (1 << 5)) and not (x.fields_updated & 0x400) for x in f)


def test_noise_increment_and_loss_of_accuracy():
    w = World(sensors="default")
    base = np.array([x.gyro[1] for x in run(w, 20.0)])
    w.faults.add(make_fault("gyro", 1, "noise_increment", 10.0, "y", start=w.t))
    inc = np.array([x.gyro[1] for x in run(w, 40.0)])
    assert inc.std() / base.std() == pytest.approx(10.0, rel=0.1)       # Eq. 3.22
    w.faults.clear()
    w.faults.add(make_fault("aoa", 3, "loss_of_accuracy", 0.2, start=w.t))
    truth = w.truth().alpha
    f = run(w, 60.0)
    err = np.array([x.aoa[2] for x in f]) - truth
    assert np.abs(err).max() <= 0.2 + 5 * 0.0087 and err.std() > 0.1   # bounded, large


def test_intermittent_and_gps_dropout():
    w = World(sensors="default")
    w.faults.add(make_fault("aos", 1, "intermittent", 0.5))
    f = run(w, 20.0)
    lost = np.mean([not (x.airdata_valid & (1 << 3)) for x in f])
    assert lost == pytest.approx(0.5, abs=0.05)
    w.faults.add(make_fault("gps", 1, "dropout", start=w.t))
    assert all(x.gps is None for x in run(w, w.t + 2.0))


def test_ok_clears_through_the_command(world):
    params = (float(Unit.ATTITUDE), float(FailureType.WRONG), 1, 0, encode_kind_axis(Kind.BIAS, 2), 0.2, 0)
    result, text, faults, clear = interpret_inject_failure(world, params)
    assert result == ACCEPTED and len(faults) == 1 and faults[0].axis == 2
    world.faults.add(faults)
    assert pitch(run(world, 0.1))[-1] == pytest.approx(world.truth().theta + 0.2)
    result, text, faults, clear = interpret_inject_failure(
        world, (float(Unit.ATTITUDE), float(FailureType.OK), 0, 0, 0, 0, 0))
    assert result == ACCEPTED and clear[0] == Unit.ATTITUDE
    world.faults.clear(*clear)
    assert pitch(run(world, 0.2))[-1] == pytest.approx(world.truth().theta)


def test_standard_types_map_to_the_book_kinds(world):
    cases = {FailureType.OFF: Kind.DROPOUT, FailureType.STUCK: Kind.FREEZE,
             FailureType.GARBAGE: Kind.LOSS_OF_ACCURACY, FailureType.WRONG: Kind.BIAS,
             FailureType.DRIFT: Kind.DRIFT, FailureType.INTERMITTENT: Kind.INTERMITTENT}
    for ftype, kind in cases.items():
        res, _, faults, _ = interpret_inject_failure(world, (0.0, float(ftype), 0, 0, 0, math.nan, 0))
        assert res == ACCEPTED and faults[0].kind == kind
    res, _, faults, _ = interpret_inject_failure(world, (102.0, float(FailureType.STUCK), 1, 0, 0, 0, 0))
    assert res == ACCEPTED and faults[0].kind == Kind.STUCK
    res, _, faults, _ = interpret_inject_failure(world, (101.0, float(FailureType.OFF), 1, 0, 0, 0, 0))
    assert res == ACCEPTED and faults[0].kind == Kind.MOTOR_OFF


def test_instance_mask_when_param3_is_nan(world):
    res, _, faults, _ = interpret_inject_failure(world, (200.0, 4.0, math.nan, 0b101, 0, 0.0873, 0))
    assert res == ACCEPTED and sorted(f.instance for f in faults) == [1, 3]


@pytest.mark.parametrize("params,result,reason", [
    ((55.0, 4.0, 1, 0, 0, 0, 0), UNSUPPORTED, "not simulated"),           # no such unit
    ((0.0, 5.0, 1, 0, 0, 0, 0), UNSUPPORTED, "SLOW"),                       # type not simulated
    ((0.0, 4.0, 2, 0, 0, 0, 0), DENIED, "instance"),                        # one gyro only
    ((200.0, 4.0, math.nan, 8, 0, 0, 0), DENIED, "mask"),
    ((0.0, 4.0, 1, 0, 4.0 + 100 * 7, 0, 0), DENIED, "axes"),               # axis 7
    ((0.0, 4.0, 1, 0, 5.0, 50.0, 0), DENIED, "calibration"),               # scale 50
    ((0.0, 4.0, 1, 0, 11.0, 0.5, 0), DENIED, "actuator"),                  # LOE on a sensor
    ((102.0, 4.0, 1, 0, 1.0, 0.1, 0), DENIED, "servo takes"),             # bias on a servo
    ((0.0, 4.0, 1, 0, 1.0, math.inf, 0), DENIED, "finite"),
    ((0.0, 4.0, 1, 0, 99.0, 0.1, 0), DENIED, "kind 99"),
    ((0.5, 4.0, 1, 0, 1.0, 0.1, 0), DENIED, "whole numbers"),             # unit 0.5 is not the gyro
    ((0.0, 4.5, 1, 0, 1.0, 0.1, 0), DENIED, "whole numbers"),
    ((0.0, 4.0, math.inf, 0, 1.0, 0.1, 0), DENIED, "instance inf"),       # was FAILED "internal error"
    ((0.0, 4.0, -math.inf, 0, 1.0, 0.1, 0), DENIED, "instance -inf"),
    ((200.0, 4.0, math.nan, 2.5, 1.0, 0.1, 0), DENIED, "mask"),
    ((0.0, 4.0, 1, 0, 1.0, 1e30, 0), DENIED, "beyond what a gyro can output"),    # used to be accepted
    ((1.0, 4.0, 1, 0, 1.0, 1e30, 0), DENIED, "beyond what a accel can output"),
    ((3.0, 4.0, 1, 0, 1.0, 1e30, 0), DENIED, "beyond what a baro can output"),
    ((0.0, 4.0, 1, 0, 2.0, 1e36, 0), DENIED, "drift"),
    ((202.0, 4.0, 1, 0, 1.0, 6.8e37, 0), DENIED, "attitude can output"),
    ((8.0, 4.0, 1, 0, 8.0, 1e9, 0), DENIED, "airspeed can output"),
])
def test_bad_commands_are_refused_and_change_nothing(world, params, result, reason):
    before = list(world.faults.faults)
    res, text, faults, clear = interpret_inject_failure(world, params)
    assert res == result and reason in text and faults is None and clear is None
    assert world.faults.faults == before


def test_stuck_elevon_and_loss_of_effectiveness_move_pitch_and_roll():
    w = World(sensors="ideal")
    tr, lim = w.trim, w.af.max_deflection
    ch = [tr.elevator / lim, tr.elevator / lim, 0.0, tr.throttle]
    w.set_controls(ch, True)
    w.faults.add(make_fault("servo", 1, "stuck", 0.3))          # left elevon stuck at 0.3 rad
    run(w, 0.05)
    left, right, _ = w.actuators.surfaces
    assert left == 0.3 and right == pytest.approx(tr.elevator, abs=1e-6)
    de, _, da, _ = w.actuators.effective
    assert de == pytest.approx((0.3 + right) / 2) and da == pytest.approx((0.3 - right) / 2)
    run(w, 1.0)
    assert abs(w.truth().phi) > 0.05                             # the stuck elevon rolls the wing
    w2 = World(sensors="ideal")
    w2.set_controls(ch, True)
    w2.faults.add(make_fault("servo", 0, "loss_of_effectiveness", 0.3))
    run(w2, 0.05)
    assert w2.actuators.effective[0] == pytest.approx(0.3 * tr.elevator, rel=1e-3)


def test_motor_off_glides_down():
    w = World(sensors="ideal")
    tr, lim = w.trim, w.af.max_deflection
    w.set_controls([tr.elevator / lim, tr.elevator / lim, 0.0, tr.throttle], True)
    w.faults.add(make_fault("motor", 1, "motor_off"))
    run(w, 10.0)
    assert w.actuators.thrust_scale == 0.0
    assert -w.truth().pd < 100.0 - 5.0            # sinks without thrust


def test_duration_expires_and_is_reported(world):
    world.faults.add(make_fault("baro", 1, "bias", 50.0, start=0.0, duration=0.5))
    run(world, 1.0)
    assert world.faults.faults == [] and any("fault ended" in e for e in world.events)


def test_kind_axis_encoding_round_trips():
    assert decode_kind_axis(encode_kind_axis(Kind.BIAS, 2)) == (1, 2)
    assert decode_kind_axis(float("nan")) == (0, 0)


def test_fault_file(tmp_path):
    p = tmp_path / "f.toml"
    p.write_text('[[fault]]\nunit = "attitude"\naxis = "pitch"\nkind = "bias"\nmagnitude = 0.2\n'
                 'start = 30.0\nduration = 30.0\n\n[[fault]]\nunit = "aoa"\ninstance = 0\nkind = "freeze"\n')
    faults = load_fault_file(p)
    assert len(faults) == 4 and faults[0].axis == 2 and faults[0].end == 60.0
    p.write_text('[[fault]]\nunit = "attitude"\nkind = "bias"\nmagntude = 0.2\n')
    with pytest.raises(FaultError, match=r"fault #1: unknown key\(s\) magntude"):
        load_fault_file(p)
    p.write_text('[[fault]]\nunit = "warp drive"\nkind = "bias"\n')
    with pytest.raises(FaultError, match="unknown fault unit"):
        load_fault_file(p)
    p.write_text('[[fault]\n')
    with pytest.raises(FaultError, match=str(p)):
        load_fault_file(p)


def test_the_announcement_gives_each_magnitude_its_unit(world):
    """What the SITL says of an injected fault (its STATUSTEXT) carries the magnitude's unit: a
    barometer's bias is in pascals, not the metres one might think."""
    cases = [((Unit.BARO, FailureType.WRONG, 1, math.nan, encode_kind_axis(Kind.BIAS, 0), 8.0, 0.0), "baro1 bias 8 Pa"),
             ((Unit.GYRO, FailureType.WRONG, 1, math.nan, encode_kind_axis(Kind.DRIFT, 1), 0.01, 0.0),
              "gyro1 axis 1 drift 0.01 (rad/s)/s"),
             ((Unit.GYRO, FailureType.WRONG, 1, math.nan, encode_kind_axis(Kind.NOISE_INCREMENT, 0), 10.0, 0.0),
              "gyro1 noise_increment x10"),
             ((Unit.ATTITUDE, FailureType.STUCK, 1, math.nan, 0.0, math.nan, 5.0), "attitude1 freeze from"),
             ((Unit.MOTOR, FailureType.WRONG, 1, math.nan, encode_kind_axis(Kind.LOSS_OF_EFFECTIVENESS, 0), 0.4, 0.0),
              "motor1 loss_of_effectiveness x0.4")]
    for params, text in cases:
        result, message, _, _ = interpret_inject_failure(world, params)
        assert result == ACCEPTED and text in message, message
