"""Fault-injection vocabulary shared by the SITL and every tool that commands it.

MAV_CMD_INJECT_FAILURE (420) on the SITL's world endpoint (shared/DESIGN.md, docs/faults.md):

- param1 FAILURE_UNIT (MAVLink's numbers, plus project units for the Ch. 7 vanes and the
  attitude unit), param2 FAILURE_TYPE, param3 instance (0 = all), param4 instance bitmask
  (used when param3 is NaN) -- as the MAVLink spec.
- param5 = ``kind + 100 * axis``: the book's fault kind (§3.12, Chs. 5-7; 0 = derive from
  FAILURE_TYPE) and the axis (0 = all axes, 1..3 = x/y/z or roll/pitch/yaw or N/E/D).
- param6 magnitude in SI units of what the sensor measures (see :data:`MAGNITUDE_UNITS`);
  NaN or 0 takes the default of :data:`DEFAULT_MAGNITUDE`.
- param7 duration in seconds of simulation time (0 or NaN = until cleared).
"""

from enum import IntEnum


class Unit(IntEnum):
    """FAILURE_UNIT: MAVLink's values, and project values >= 200 for sensors MAVLink lacks."""
    GYRO = 0
    ACCEL = 1
    MAG = 2
    BARO = 3
    GPS = 4
    AIRSPEED = 8          # the three true-airspeed sensors TAS1..TAS3 (TAS1 is the pitot of HIL_SENSOR)
    MOTOR = 101
    SERVO = 102           # instance 1 left elevon, 2 right elevon, 3 rudder (channel index + 1)
    AOA = 200             # project: angle-of-attack vanes AoA1..AoA3 (Ch. 7)
    AOS = 201             # project: sideslip vanes AoS1..AoS2 (Ch. 7)
    ATTITUDE = 202        # project: attitude reference unit (phi, theta, psi)


class FailureType(IntEnum):
    """FAILURE_TYPE (common.xml)."""
    OK = 0
    OFF = 1
    STUCK = 2
    GARBAGE = 3
    WRONG = 4
    SLOW = 5
    DELAYED = 6
    INTERMITTENT = 7
    DRIFT = 8


class Kind(IntEnum):
    """The book's fault taxonomy (§3.12, Eq. 3.20-3.22; Chs. 5-7), as param5 carries it."""
    BIAS = 1                 # y = x + b
    DRIFT = 2                # y = x + c (t - tF)
    LOSS_OF_ACCURACY = 3     # y = x + b(t), |b| <= magnitude
    FREEZE = 4               # y = x(tF)
    CALIBRATION = 5          # y = k x, k = magnitude
    NOISE_INCREMENT = 6      # y = x + sigma_mult * v (Eq. 3.22), sigma_mult = magnitude
    ZERO = 7                 # y = 0 (Ch. 5 "fault of zero output")
    SPIKE = 8                # one abnormal sample y = x + magnitude (Ch. 5 "instantaneous abnormal")
    DROPOUT = 9              # no data
    INTERMITTENT = 10        # each sample dropped with probability magnitude
    LOSS_OF_EFFECTIVENESS = 11   # actuator: effect scaled by magnitude (Ch. 6)
    STUCK = 12               # actuator: surface held at its position (or at magnitude, rad)
    MOTOR_OFF = 13           # actuator: no thrust


SENSOR_UNITS = (Unit.GYRO, Unit.ACCEL, Unit.MAG, Unit.BARO, Unit.GPS, Unit.AIRSPEED,
                Unit.AOA, Unit.AOS, Unit.ATTITUDE)
ACTUATOR_UNITS = (Unit.MOTOR, Unit.SERVO)
SENSOR_KINDS = (Kind.BIAS, Kind.DRIFT, Kind.LOSS_OF_ACCURACY, Kind.FREEZE, Kind.CALIBRATION,
                Kind.NOISE_INCREMENT, Kind.ZERO, Kind.SPIKE, Kind.DROPOUT, Kind.INTERMITTENT)
ACTUATOR_KINDS = {Unit.SERVO: (Kind.LOSS_OF_EFFECTIVENESS, Kind.STUCK),
                  Unit.MOTOR: (Kind.LOSS_OF_EFFECTIVENESS, Kind.MOTOR_OFF)}

#: Instances each unit has (1-based; 0 in a command means all of them).
INSTANCES = {Unit.GYRO: 1, Unit.ACCEL: 1, Unit.MAG: 1, Unit.BARO: 1, Unit.GPS: 1,
             Unit.AIRSPEED: 3, Unit.AOA: 3, Unit.AOS: 2, Unit.ATTITUDE: 1,
             Unit.MOTOR: 1, Unit.SERVO: 3}
#: Axes each unit's readings have (faults with axis 0 hit all of them).
AXES = {Unit.GYRO: 3, Unit.ACCEL: 3, Unit.MAG: 3, Unit.BARO: 1, Unit.GPS: 3,
        Unit.AIRSPEED: 1, Unit.AOA: 1, Unit.AOS: 1, Unit.ATTITUDE: 3, Unit.MOTOR: 1, Unit.SERVO: 1}
MAGNITUDE_UNITS = {Unit.GYRO: "rad/s", Unit.ACCEL: "m/s^2", Unit.MAG: "gauss", Unit.BARO: "Pa",
                   Unit.GPS: "m", Unit.AIRSPEED: "m/s", Unit.AOA: "rad", Unit.AOS: "rad",
                   Unit.ATTITUDE: "rad", Unit.MOTOR: "1", Unit.SERVO: "rad"}



def magnitude_text(unit: Unit, kind: Kind, magnitude: float) -> str:
    """A fault's magnitude as a person reads it: with its unit (:data:`MAGNITUDE_UNITS`; per second
    for a drift, a factor for a scale, a probability for an intermittent sensor), or nothing for
    the kinds that have none (a freeze, a zero output, a dropout, the motor off)."""
    if kind in (Kind.FREEZE, Kind.ZERO, Kind.DROPOUT, Kind.MOTOR_OFF) or magnitude != magnitude:
        return ""
    if kind in (Kind.CALIBRATION, Kind.NOISE_INCREMENT, Kind.LOSS_OF_EFFECTIVENESS):
        return f" x{magnitude:g}"
    if kind == Kind.INTERMITTENT:
        return f" p={magnitude:g}"
    u = MAGNITUDE_UNITS.get(unit, "")
    if kind == Kind.DRIFT:
        u = f"({u})/s" if "/" in u else f"{u}/s"
    return f" {magnitude:g} {u}"


#: What each sensor can physically output, +- this, in MAGNITUDE_UNITS: a bias, spike or loss of
#: accuracy larger than the range is not a reading any sensor gives (MEMS gyro 2000 deg/s,
#: accelerometer 16 g, magnetometer 16 gauss, barometer 300-1100 hPa, a GPS fix within 100 km,
#: pitot 100 m/s, vanes and attitude a half turn), and a drift faster than the range per second
#: saturates within a second. Faults beyond are refused with this reason.
SENSOR_RANGE = {Unit.GYRO: 35.0, Unit.ACCEL: 160.0, Unit.MAG: 16.0, Unit.BARO: 80_000.0, Unit.GPS: 100_000.0,
                Unit.AIRSPEED: 100.0, Unit.AOA: 3.1416, Unit.AOS: 3.1416, Unit.ATTITUDE: 3.1416}

#: FAILURE_TYPE -> the kind it means when param5 names none.
TYPE_TO_KIND = {FailureType.OFF: Kind.DROPOUT, FailureType.STUCK: Kind.FREEZE,
                FailureType.GARBAGE: Kind.LOSS_OF_ACCURACY, FailureType.WRONG: Kind.BIAS,
                FailureType.DRIFT: Kind.DRIFT, FailureType.INTERMITTENT: Kind.INTERMITTENT}
ACTUATOR_TYPE_TO_KIND = {Unit.SERVO: {FailureType.STUCK: Kind.STUCK,
                                      FailureType.OFF: Kind.LOSS_OF_EFFECTIVENESS,
                                      FailureType.WRONG: Kind.LOSS_OF_EFFECTIVENESS},
                         Unit.MOTOR: {FailureType.OFF: Kind.MOTOR_OFF,
                                      FailureType.WRONG: Kind.LOSS_OF_EFFECTIVENESS}}

#: Default magnitudes, SI (used when param6 is 0 or NaN). Ratios for calibration/noise/intermittent.
DEFAULT_MAGNITUDE = {
    Kind.BIAS: {Unit.GYRO: 0.05, Unit.ACCEL: 0.5, Unit.MAG: 0.1, Unit.BARO: 100.0, Unit.GPS: 20.0,
                Unit.AIRSPEED: 5.144, Unit.AOA: 0.0873, Unit.AOS: 0.0873, Unit.ATTITUDE: 0.2},
    Kind.DRIFT: {Unit.GYRO: 0.005, Unit.ACCEL: 0.05, Unit.MAG: 0.01, Unit.BARO: 5.0, Unit.GPS: 1.0,
                 Unit.AIRSPEED: 0.2, Unit.AOA: 0.005, Unit.AOS: 0.005, Unit.ATTITUDE: 0.01},
    Kind.LOSS_OF_ACCURACY: {Unit.GYRO: 0.2, Unit.ACCEL: 2.0, Unit.MAG: 0.2, Unit.BARO: 200.0,
                            Unit.GPS: 30.0, Unit.AIRSPEED: 5.0, Unit.AOA: 0.2, Unit.AOS: 0.2,
                            Unit.ATTITUDE: 0.3},
    Kind.CALIBRATION: 0.8, Kind.NOISE_INCREMENT: 10.0, Kind.INTERMITTENT: 0.5,
    Kind.SPIKE: {Unit.GYRO: 1.0, Unit.ACCEL: 20.0, Unit.MAG: 1.0, Unit.BARO: 500.0, Unit.GPS: 50.0,
                 Unit.AIRSPEED: 10.0, Unit.AOA: 0.5, Unit.AOS: 0.5, Unit.ATTITUDE: 0.5},
    Kind.LOSS_OF_EFFECTIVENESS: 0.0,
}

#: Axis names accepted in files and on the command line.
AXIS_NAMES = {"all": 0, "x": 1, "y": 2, "z": 3, "roll": 1, "pitch": 2, "yaw": 3,
              "n": 1, "e": 2, "d": 3, "north": 1, "east": 2, "down": 3}


def encode_kind_axis(kind: int, axis: int) -> float:
    """param5 of MAV_CMD_INJECT_FAILURE: ``kind + 100 * axis``."""
    return float(int(kind) + 100 * int(axis))


def decode_kind_axis(param5: float) -> tuple[int, int]:
    """Inverse of :func:`encode_kind_axis`; NaN means (0, 0)."""
    if param5 != param5:
        return 0, 0
    value = int(round(param5))
    return value % 100, value // 100


def unit_from_name(name: str) -> Unit:
    """'gyro', 'AOA', 'attitude', '8' ... -> Unit; ValueError names the choices."""
    key = str(name).strip().upper()
    if key.lstrip("-").isdigit():
        return Unit(int(key))
    aliases = {"TAS": "AIRSPEED", "AOA_VANE": "AOA", "AOS_VANE": "AOS", "ATT": "ATTITUDE",
               "ELEVON": "SERVO", "ACCELEROMETER": "ACCEL", "MAGNETOMETER": "MAG",
               "BAROMETER": "BARO"}
    key = aliases.get(key, key)
    try:
        return Unit[key]
    except KeyError:
        raise ValueError(f"unknown fault unit {name!r}; choose from "
                         f"{', '.join(u.name.lower() for u in Unit)}") from None


def kind_from_name(name: str) -> Kind:
    """'bias', 'noise_increment', 'stuck' ... -> Kind; ValueError names the choices."""
    key = str(name).strip().upper().replace("-", "_").replace(" ", "_")
    if key.isdigit():
        return Kind(int(key))
    aliases = {"FROZEN": "FREEZE", "SCALE": "CALIBRATION", "NOISE": "NOISE_INCREMENT",
               "ZERO_OUTPUT": "ZERO", "ABNORMAL": "SPIKE", "OFF": "DROPOUT",
               "LOE": "LOSS_OF_EFFECTIVENESS", "EFFECTIVENESS": "LOSS_OF_EFFECTIVENESS"}
    key = aliases.get(key, key)
    try:
        return Kind[key]
    except KeyError:
        raise ValueError(f"unknown fault kind {name!r}; choose from "
                         f"{', '.join(k.name.lower() for k in Kind)}") from None
