"""HIL messages -> :class:`~autopilot.navigation.Measurements` (a pure function).

One datagram carries HIL_SENSOR and, for the same ``time_usec``, ZAGI_AIR_DATA,
ZAGI_ATTITUDE_UNIT and maybe HIL_GPS. Fields flagged valid but not finite, or beyond what the
sensor can output (its range, :data:`contract.faults.SENSOR_RANGE`, with 10 % margin), are treated
as not valid (and reported), so neither a NaN nor a 3.4e38 ever reaches the estimator.
"""

from __future__ import annotations

import math
import struct

from contract.dialect import zagi
from contract.faults import SENSOR_RANGE, Unit
from contract.hil import ABS_PRESSURE, ACC_BITS, DIFF_PRESSURE, GYRO_BITS, MAG_BITS

from .navigation import Measurements


def _finite(*vals) -> bool:
    return all(math.isfinite(v) for v in vals)


_MARGIN = 1.1
_GYRO, _ACC, _MAG = (SENSOR_RANGE[u] * _MARGIN for u in (Unit.GYRO, Unit.ACCEL, Unit.MAG))
_TAS, _ANGLE = SENSOR_RANGE[Unit.AIRSPEED] * _MARGIN, SENSOR_RANGE[Unit.AOA] * _MARGIN
_YAW = 2 * math.pi * _MARGIN           # attitude units report yaw in 0..2 pi or -pi..pi
_PRESSURE_HPA = (10.0, 1200.0)         # 30 km up to a deep mine
_GPS_ALT_MM = (-1_000_000, 100_000_000)
_AIR_LIMITS = (_ANGLE,) * 5 + (_TAS,) * 3    # ZAGI_AIR_DATA's valid bits in order: AoA 1-3, AoS 1-2, TAS 1-3


_F1 = struct.Struct("<f")


def _f32(x: float) -> float:
    """``x`` rounded to float32: a value converted to SI units is kept as the flight record's
    float32 field holds it, so that a replay reads back the very frame the estimator had."""
    try:
        return _F1.unpack(_F1.pack(x))[0]
    except OverflowError:                  # beyond float32: what the wire would have made of it
        return math.copysign(math.inf, x)


def _within(limit: float, *vals) -> bool:
    """Finite and at most ``limit`` in magnitude (NaN fails the comparison, inf exceeds it)."""
    for v in vals:
        if not abs(v) <= limit:
            return False
    return True


def measurements_from_messages(msgs):
    """Returns ``(measurements, time_usec, had_non_finite, hil_gps_message)``; ``(None, None,
    False, None)`` without a HIL_SENSOR."""
    sensor = None
    air = att = gps = None
    for m in msgs:
        mid = m.get_msgId()
        if mid == zagi.MAVLINK_MSG_ID_HIL_SENSOR:
            sensor = m
        elif mid == zagi.MAVLINK_MSG_ID_ZAGI_AIR_DATA:
            air = m
        elif mid == zagi.MAVLINK_MSG_ID_ZAGI_ATTITUDE_UNIT:
            att = m
        elif mid == zagi.MAVLINK_MSG_ID_HIL_GPS:
            gps = m
    if sensor is None:
        return None, None, False, None
    s, f = sensor, sensor.fields_updated
    # (_within written out: three a frame, 100 times a second)
    gyro_ok = bool(f & GYRO_BITS) and abs(s.xgyro) <= _GYRO and abs(s.ygyro) <= _GYRO and abs(s.zgyro) <= _GYRO
    acc_ok = bool(f & ACC_BITS) and abs(s.xacc) <= _ACC and abs(s.yacc) <= _ACC and abs(s.zacc) <= _ACC
    mag_ok = bool(f & MAG_BITS) and abs(s.xmag) <= _MAG and abs(s.ymag) <= _MAG and abs(s.zmag) <= _MAG
    baro_ok = (bool(f & ABS_PRESSURE) and _finite(s.abs_pressure, s.temperature)
               and _PRESSURE_HPA[0] <= s.abs_pressure <= _PRESSURE_HPA[1])
    nan = ((bool(f & GYRO_BITS) and not gyro_ok) or (bool(f & ACC_BITS) and not acc_ok)
           or (bool(f & MAG_BITS) and not mag_ok) or (bool(f & ABS_PRESSURE) and not baro_ok))
    meas = Measurements(t=s.time_usec * 1e-6, gyro=(s.xgyro, s.ygyro, s.zgyro) if gyro_ok else (0.0, 0.0, 0.0),
                        acc=(s.xacc, s.yacc, s.zacc) if acc_ok else (0.0, 0.0, 0.0),
                        mag=(s.xmag, s.ymag, s.zmag), pressure=_f32(s.abs_pressure * 100.0),
                        temperature=s.temperature, gyro_ok=gyro_ok, acc_ok=acc_ok, mag_ok=mag_ok,
                        baro_ok=baro_ok, diff_pressure=_f32(s.diff_pressure * 100.0), diff_ok=bool(f & DIFF_PRESSURE))
    if air is not None and air.time_usec == s.time_usec:
        valid = air.valid
        aoa, aos, tas = tuple(air.aoa), tuple(air.aos), tuple(air.tas)
        (a0, a1, a2), (b0, b1), (v0, v1, v2) = aoa, aos, tas
        if not (abs(a0) <= _ANGLE and abs(a1) <= _ANGLE and abs(a2) <= _ANGLE and abs(b0) <= _ANGLE
                and abs(b1) <= _ANGLE and abs(v0) <= _TAS and abs(v1) <= _TAS and abs(v2) <= _TAS):
            # (every reading within its range, the usual frame: nothing to clear)
            for bit, v in enumerate(aoa + aos + tas):   # AOA_BIT 0, AOS_BIT 3, TAS_BIT 5: the valid bits in order
                if valid & (1 << bit) and not _within(_AIR_LIMITS[bit], v):
                    valid &= ~(1 << bit)
                    nan = True
        meas.aoa, meas.aos, meas.tas, meas.airdata_valid = aoa, aos, tas, valid
    if att is not None and att.time_usec == s.time_usec:
        ok = bool(att.valid) and _within(_ANGLE, att.roll, att.pitch) and _within(_YAW, att.yaw)
        nan = nan or (bool(att.valid) and not ok)
        meas.attitude, meas.attitude_ok = (att.roll, att.pitch, att.yaw), ok
    if gps is not None:
        if (gps.fix_type >= 2 and abs(gps.lat) <= 900_000_000 and abs(gps.lon) <= 1_800_000_000
                and _GPS_ALT_MM[0] <= gps.alt <= _GPS_ALT_MM[1]):
            meas.gps = {"lat": gps.lat * 1e-7, "lon": gps.lon * 1e-7, "alt": gps.alt * 1e-3,
                        "vn": _f32(gps.vn * 0.01), "ve": _f32(gps.ve * 0.01), "vd": _f32(gps.vd * 0.01),
                        "fix_type": gps.fix_type, "eph": gps.eph, "epv": gps.epv,
                        "satellites": gps.satellites_visible, "cog": gps.cog}
        else:
            gps = None
    return meas, s.time_usec, nan, gps
