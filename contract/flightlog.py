"""The flight record (``flight.ulg``): PX4's topics in PX4's ULog format.

ULog (docs.px4.io, "ULog File Format") is what PX4 logs in, and what pyulog, PlotJuggler and
PX4 Flight Review open. The autopilot writes it (:class:`autopilot.logs.FlightRecord`, through
:class:`contract.ulog.ULogWriter`); this module says what it holds and reads it back.

The record holds the PX4 topics of :data:`TOPICS`, with PX4's field names and units (SI; NED
about home for ``vehicle_local_position``), and ``zagi_*`` topics for what PX4 has no topic for
(the book filter's test, the guidance commands, the air-data vanes, the attitude unit, the
estimator's inputs). Each topic has an interval of simulation time (:data:`TOPICS`): a sample
when its interval has passed, aligned to multiples of it (the 40 ms topics fall on
``truth.csv``'s 25 Hz rows), every 100 ms while disarmed. The STATUSTEXT events are ULog logging
messages with their severity; the parameters at the start are ULog parameters; the information
holds ``sys_name`` = ``zagi-autopilot``, ``ver_sw``, ``ver_data_format`` 2 and ``zagi_model``.

Two profiles (parameter SDLOG_PROFILE, a bit mask as PX4's): bit 0 the default set (the sensor
topics at 10 Hz: a 10-minute flight is about 8 MB); bit 1 estimator replay -- every sensor frame
and the estimator's inputs (``zagi_estimator_input``, ``zagi_estimator_event``), what
``zagi-gcs replay`` re-runs the estimators on (about 25 MB for 10 minutes).

:func:`load_flight` reads the record into one numpy array per column of :data:`FIELDS` (the
columns earlier versions logged in one topic), :func:`load_topics` any topics as pyulog gives
them, :func:`load_events` the logging messages, :func:`export_csv` the columns as CSV.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["CSV_COLUMNS", "FAULT_CODES", "FIELDS", "MODE_CODES", "NAV_STATES", "PROFILE_DEFAULT",
           "PROFILE_REPLAY", "TOPICS", "export_csv", "load_events", "load_flight", "load_topics"]

#: SDLOG_PROFILE bits
PROFILE_DEFAULT, PROFILE_REPLAY = 1, 2

#: ``position_setpoint``, the nested type of ``position_setpoint_triplet`` (PX4's fields)
POSITION_SETPOINT = [("valid", "bool"), ("type", "uint8_t"), ("lat", "double"), ("lon", "double"),
                     ("alt", "float"), ("loiter_radius", "float"), ("cruising_speed", "float")]

#: topic -> (fields, interval in us of simulation time: 0 every frame, None when it changes --
#: at most once a second otherwise; the sensor topics: the default profile's interval, every
#: frame in the replay profile)
TOPICS = {
    # the estimate (written by the replay too)
    "vehicle_attitude": ([("q", "float[4]")], 20_000),
    "vehicle_angular_velocity": ([("xyz", "float[3]")], 20_000),
    "vehicle_local_position": ([("xy_valid", "bool"), ("z_valid", "bool"), ("v_xy_valid", "bool"),
                                ("v_z_valid", "bool"), ("x", "float"), ("y", "float"), ("z", "float"),
                                ("vx", "float"), ("vy", "float"), ("vz", "float"), ("heading", "float"),
                                ("eph", "float"), ("epv", "float"), ("ref_lat", "double"), ("ref_lon", "double"),
                                ("ref_alt", "float")], 40_000),
    "vehicle_global_position": ([("lat", "double"), ("lon", "double"), ("alt", "float"), ("vel_n", "float"),
                                 ("vel_e", "float"), ("vel_d", "float"), ("eph", "float"), ("epv", "float")],
                                100_000),
    "airspeed_validated": ([("indicated_airspeed_m_s", "float"), ("calibrated_airspeed_m_s", "float"),
                            ("true_airspeed_m_s", "float")], 40_000),
    "wind": ([("windspeed_north", "float"), ("windspeed_east", "float")], 100_000),
    "zagi_air_flow": ([("alpha", "float"), ("beta", "float")], 40_000),
    "estimator_status": ([("control_mode_flags", "uint64_t"), ("filter_fault_flags", "uint32_t"),
                          ("pos_horiz_accuracy", "float"), ("pos_vert_accuracy", "float"),
                          ("innovation_check_flags", "uint16_t"), ("mag_test_ratio", "float"),
                          ("vel_test_ratio", "float"), ("pos_test_ratio", "float"), ("hgt_test_ratio", "float"),
                          ("tas_test_ratio", "float"), ("beta_test_ratio", "float"),
                          ("solution_status_flags", "uint16_t"), ("gps_check_fail_flags", "uint16_t"),
                          ("health_flags", "uint8_t"), ("timeout_flags", "uint8_t")], 100_000),
    "zagi_book_filter": ([("beta", "float"), ("threshold", "float"), ("verdict", "int8_t"), ("channel", "int8_t"),
                          ("innovation", "float[9]"), ("scale", "float[9]")], 100_000),
    # what the autopilot commands
    "vehicle_attitude_setpoint": ([("roll_body", "float"), ("pitch_body", "float"), ("yaw_body", "float"),
                                   ("q_d", "float[4]"), ("thrust_body", "float[3]")], 40_000),
    "actuator_outputs": ([("noutputs", "uint32_t"), ("output", "float[8]")], 40_000),
    "zagi_control": ([("mode", "uint8_t"), ("armed", "bool"), ("mission_seq", "int16_t"), ("cmd_h", "float"),
                      ("cmd_airspeed", "float"), ("cmd_chi", "float"), ("crosstrack", "float"), ("elevator", "float"),
                      ("throttle", "float"), ("aileron", "float"), ("rudder", "float")], 40_000),
    "vehicle_status": ([("nav_state", "uint8_t"), ("arming_state", "uint8_t"), ("vehicle_type", "uint8_t"),
                        ("failsafe", "bool")], None),
    "position_setpoint_triplet": ([("previous", "position_setpoint"), ("current", "position_setpoint"),
                                   ("next", "position_setpoint")], None),
    "home_position": ([("lat", "double"), ("lon", "double"), ("alt", "float"), ("valid_hpos", "bool")], None),
    # the sensors, as the autopilot read them
    "sensor_combined": ([("gyro_rad", "float[3]"), ("accelerometer_m_s2", "float[3]")], 100_000),
    "vehicle_magnetometer": ([("magnetometer_ga", "float[3]")], 100_000),
    "vehicle_air_data": ([("baro_alt_meter", "float"), ("baro_temp_celcius", "float"), ("baro_pressure_pa", "float"),
                          ("rho", "float")], 100_000),
    "differential_pressure": ([("differential_pressure_pa", "float")], 100_000),
    "zagi_air_data": ([("aoa", "float[3]"), ("aos", "float[2]"), ("tas", "float[3]"), ("valid", "uint8_t")],
                      100_000),
    "zagi_attitude_unit": ([("roll", "float"), ("pitch", "float"), ("yaw", "float")], 100_000),
    "vehicle_gps_position": ([("latitude_deg", "double"), ("longitude_deg", "double"), ("altitude_msl_m", "double"),
                              ("fix_type", "uint8_t"), ("eph", "float"), ("epv", "float"),
                              ("satellites_used", "uint8_t"), ("vel_m_s", "float"), ("vel_n_m_s", "float"),
                              ("vel_e_m_s", "float"), ("vel_d_m_s", "float"), ("cog_rad", "float"),
                              ("vel_ned_valid", "bool")], 0),
    # the replay profile: what the estimator was given, every frame, and what was done to it
    "zagi_estimator_input": ([("valid", "uint8_t"), ("airdata_valid", "uint8_t"), ("inputs", "float[4]")], 0),
    "zagi_estimator_event": ([("event", "uint8_t"), ("name", "char[16]"), ("value", "double[3]")], 0),
}

#: the sensor topics (10 Hz in the default profile, every frame in the replay profile)
SENSOR_TOPICS = ("sensor_combined", "vehicle_magnetometer", "vehicle_air_data", "differential_pressure",
                 "zagi_air_data", "zagi_attitude_unit")
#: the topics the estimator writes (and the replay writes again)
ESTIMATE_TOPICS = ("vehicle_attitude", "vehicle_angular_velocity", "vehicle_local_position",
                   "vehicle_global_position", "airspeed_validated", "wind", "zagi_air_flow", "estimator_status",
                   "zagi_book_filter")
#: ``zagi_estimator_input.valid`` bits
VALID_BITS = ("gyro_ok", "acc_ok", "mag_ok", "baro_ok", "diff_ok", "attitude_ok", "gps")
#: ``zagi_estimator_event.event`` codes
EVENTS = {"restart": 1, "kind": 2, "home": 3, "param": 4, "hold": 5}

#: flight mode -> code in ``zagi_control.mode`` (the values of :class:`contract.modes.Mode`)
MODE_CODES = {"takeoff": 1, "hold": 2, "mission": 3, "rtl": 4, "reposition": 5, "land": 6}
#: flight mode -> PX4's ``vehicle_status.nav_state`` (NAVIGATION_STATE_AUTO_*)
NAV_STATES = {"takeoff": 17, "hold": 4, "mission": 3, "rtl": 5, "reposition": 4, "land": 18}
#: the book filter's verdict -> code in ``zagi_book_filter.verdict``
FAULT_CODES = {"none": 0, "sensor": 1, "actuator": 2}

#: the columns of :func:`load_flight`: (column, topic, field or a function of the topic's data)
_COLUMNS = [
    ("mode", "zagi_control", "mode"), ("armed", "zagi_control", "armed"),
    ("est_fault", "zagi_book_filter", "verdict"), ("mission_seq", "zagi_control", "mission_seq"),
    ("phi", "vehicle_attitude", "phi"), ("theta", "vehicle_attitude", "theta"), ("psi", "vehicle_attitude", "psi"),
    ("p", "vehicle_angular_velocity", "xyz[0]"), ("q", "vehicle_angular_velocity", "xyz[1]"),
    ("r", "vehicle_angular_velocity", "xyz[2]"),
    ("pn", "vehicle_local_position", "x"), ("pe", "vehicle_local_position", "y"),
    ("h", "vehicle_local_position", "-z"), ("vn", "vehicle_local_position", "vx"),
    ("ve", "vehicle_local_position", "vy"), ("vd", "vehicle_local_position", "vz"),
    ("airspeed", "airspeed_validated", "true_airspeed_m_s"), ("alpha", "zagi_air_flow", "alpha"),
    ("beta", "zagi_air_flow", "beta"), ("wind_n", "wind", "windspeed_north"), ("wind_e", "wind", "windspeed_east"),
    ("cmd_h", "zagi_control", "cmd_h"), ("cmd_airspeed", "zagi_control", "cmd_airspeed"),
    ("cmd_chi", "zagi_control", "cmd_chi"), ("phi_ref", "vehicle_attitude_setpoint", "roll_body"),
    ("theta_ref", "vehicle_attitude_setpoint", "pitch_body"), ("crosstrack", "zagi_control", "crosstrack"),
    ("elevator", "zagi_control", "elevator"), ("throttle", "zagi_control", "throttle"),
    ("aileron", "zagi_control", "aileron"), ("rudder", "zagi_control", "rudder"),
    ("ch_left", "actuator_outputs", "output[0]"), ("ch_right", "actuator_outputs", "output[1]"),
    ("ch_rudder", "actuator_outputs", "output[2]"), ("ch_throttle", "actuator_outputs", "output[3]"),
    ("est_beta", "zagi_book_filter", "beta"), ("est_threshold", "zagi_book_filter", "threshold"),
]
#: the columns of :func:`load_flight` besides ``t``
FIELDS = [c for c, _, _ in _COLUMNS]

#: the CSV's column order (that of the earlier ``flight.csv``)
CSV_COLUMNS = ["t", "mode", "armed", "phi", "theta", "psi", "p", "q", "r", "pn", "pe", "h", "vn", "ve", "vd",
               "airspeed", "alpha", "beta", "wind_n", "wind_e", "cmd_h", "cmd_airspeed", "cmd_chi", "phi_ref",
               "theta_ref", "crosstrack", "mission_seq", "elevator", "throttle", "aileron", "rudder",
               "ch_left", "ch_right", "ch_rudder", "ch_throttle", "est_beta", "est_threshold", "est_fault"]


def _open(path, topics=None):
    try:
        from pyulog import ULog
    except ImportError as exc:          # a dependency; only a broken install lacks it
        raise RuntimeError("reading a flight record needs pyulog: pip install pyulog") from exc
    p = Path(path)
    if p.is_dir():
        p = p / "flight.ulg"
    return ULog(str(p), None if topics is None else list(topics))


def load_topics(path, topics=None) -> dict:
    """``{topic: {field: array}}`` of the record ``path`` (a ``flight.ulg`` or its run folder),
    ``timestamp`` in us; only ``topics`` if given (first instance of each), as pyulog reads them."""
    ulog = _open(path, topics)
    out = {}
    for d in ulog.data_list:
        if d.multi_id == 0 and d.name not in out:
            out[d.name] = d.data
    return out


def quaternion_to_euler(q0, q1, q2, q3):
    """(phi, theta, psi) of PX4's body-to-NED quaternion (w, x, y, z), for arrays (Eq. 2.13's
    inverse; ``zagi_airframe.dynamics.quaternion_to_euler`` is the scalar one)."""
    import numpy as np
    phi = np.arctan2(2 * (q0 * q1 + q2 * q3), q0 ** 2 + q3 ** 2 - q1 ** 2 - q2 ** 2)
    theta = np.arcsin(np.clip(2 * (q0 * q2 - q1 * q3), -1.0, 1.0))
    psi = np.arctan2(2 * (q0 * q3 + q1 * q2), q0 ** 2 + q1 ** 2 - q2 ** 2 - q3 ** 2)
    return phi, theta, psi


def load_flight(path) -> dict:
    """The flight record ``path`` (a ``flight.ulg`` or the run folder holding it) as one numpy
    array per column of :data:`FIELDS`, on ``vehicle_local_position``'s samples (``t`` in s of
    simulation time; a slower topic's column holds its last sample; ``mode`` as its code in
    :data:`MODE_CODES`; the Euler angles from ``vehicle_attitude.q``). Empty arrays when nothing
    was flown."""
    import numpy as np
    data = load_topics(path, {topic for _, topic, _ in _COLUMNS} | {"vehicle_local_position"})
    base = data.get("vehicle_local_position")
    if base is None or not len(base["timestamp"]):
        out = {"t": np.zeros(0)}
        out.update({n: np.zeros(0) for n in FIELDS})
        return out
    t = base["timestamp"]
    out = {"t": t.astype(np.float64) / 1e6}
    att = data.get("vehicle_attitude")
    if att is not None:
        att = dict(att)
        att["phi"], att["theta"], att["psi"] = quaternion_to_euler(*(att[f"q[{i}]"].astype(np.float64)
                                                                     for i in range(4)))
        data["vehicle_attitude"] = att
    for col, topic, fld in _COLUMNS:
        d = data.get(topic)
        neg = fld.startswith("-")
        fld = fld.lstrip("-")
        if d is None or not len(d["timestamp"]):
            out[col] = np.full(len(t), np.nan)
            continue
        j = np.clip(np.searchsorted(d["timestamp"], t, side="right") - 1, 0, None)
        v = d[fld][j]
        out[col] = -v if neg else v
    return out


def load_events(path) -> list[tuple[float, int, str]]:
    """The events logged in the record: (t in s, MAVLink severity, text)."""
    ulog = _open(path, [])
    return [(m.timestamp * 1e-6, int(m.log_level) - 48 if m.log_level >= 48 else int(m.log_level), m.message)
            for m in ulog.logged_messages]


def export_csv(path, out) -> int:
    """Write the flight record ``path`` as CSV to ``out`` (a path or a text stream) in the
    columns of :data:`CSV_COLUMNS` (``mode`` by name). Returns the number of rows."""
    import csv

    import numpy as np
    cols = load_flight(path)
    names = {v: k for k, v in MODE_CODES.items()}
    n = len(cols["t"])
    own = not hasattr(out, "write")
    f = open(out, "w", newline="") if own else out
    try:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        text = {}
        for c in CSV_COLUMNS:
            v = cols[c]
            if c == "t":
                text[c] = [repr(x) for x in v.tolist()]
            elif c == "mode":
                text[c] = [names.get(int(x), str(x)) for x in v.tolist()]
            elif v.dtype.kind in "iub":
                text[c] = [str(int(x)) for x in v.tolist()]
            else:           # float32: 8 significant digits hold every value exactly enough
                text[c] = np.char.mod("%.8g", v).tolist()
        w.writerows(zip(*(text[c] for c in CSV_COLUMNS)))
    finally:
        if own:
            f.close()
    return n
