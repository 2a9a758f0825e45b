"""The flight record in ULog: what the writer writes, PX4's own reader (pyulog) reads back --
PX4's topics with PX4's field names, arrays, nested types, parameters, events -- the columns
:func:`load_flight` makes of them, the CSV export, and the size of a flight's record."""

import csv
import io
import math
import struct

from pathlib import Path

import numpy as np
import pytest
from pyulog import ULog

from contract.flightlog import (CSV_COLUMNS, FIELDS, MODE_CODES, POSITION_SETPOINT, TOPICS, export_csv, load_events,
                                load_flight)
from contract.ulog import ULogWriter

ROOT = Path(__file__).resolve().parents[1]


def _f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


def _values(name, k):
    """A row of topic ``name`` whose values follow ``k`` (bools and ints small, floats 0.001 k)."""
    out = []
    for _, ftype in TOPICS[name][0]:
        base, n = (ftype[:-1].split("[") if ftype.endswith("]") else (ftype, 1))
        n = int(n)
        if base == "char":
            out.append(b"x" * n)
        elif base == "position_setpoint":
            for _ in range(n):
                out += [k, True, 0, 47.0, 8.0, 100.0, 40.0, 10.0]
        elif base == "bool":
            out += [True] * n
        elif base in ("uint8_t", "int8_t", "int16_t", "uint16_t", "uint32_t", "uint64_t"):
            out += [k % 7] * n
        else:
            out += [0.001 * k + i for i in range(n)]
    return out


def _size(ftype: str) -> int:
    base, n = (ftype[:-1].split("[") if ftype.endswith("]") else (ftype, 1))
    one = {"bool": 1, "char": 1, "uint8_t": 1, "int8_t": 1, "int16_t": 2, "uint16_t": 2, "uint32_t": 4, "int32_t": 4,
           "uint64_t": 8, "float": 4, "double": 8}
    if base == "position_setpoint":
        return int(n) * (8 + sum(_size(f) for _, f in POSITION_SETPOINT))
    return int(n) * one[base]


def _record(path, rows: int):
    """A synthetic record: every topic of the flight record, one sample each 10 ms."""
    w = ULogWriter(path)
    w.nested("position_setpoint", POSITION_SETPOINT)
    topics = [w.topic(name, fields) for name, (fields, _) in TOPICS.items()]
    for k in range(rows):
        for t in topics:
            w.write(t, 10_000 * (k + 1), _values(t.name, k))
    w.close()
    return path


def test_the_writer_speaks_ulog_as_pyulog_reads_it(tmp_path):
    """Information, parameters (at the start and changed), arrays, a nested type, strings,
    logging messages -- across more than one flush buffer -- come back through pyulog."""
    path = tmp_path / "x.ulg"
    w = ULogWriter(path)
    w.info("sys_name", "zagi-autopilot")
    w.info("ver_data_format", 2)
    w.parameter("EST_TYPE", 5, is_int=True)
    w.parameter("NAV_CRUISE_SPD", 10.5)
    w.nested("position_setpoint", POSITION_SETPOINT)
    a = w.topic("vehicle_attitude", [("q", "float[4]")])
    t = w.topic("position_setpoint_triplet", TOPICS["position_setpoint_triplet"][0])
    e = w.topic("zagi_estimator_event", TOPICS["zagi_estimator_event"][0])
    for k in range(30000):                       # 1 MB: several flushes
        w.write(a, 10_000 * (k + 1), (1.0, 0.001 * k, 0.0, -0.5))
        if k == 1234:
            w.log(10_000 * (k + 1), 2, "RAKF-bank: sensor fault detected: theta")
            w.parameter("NAV_CRUISE_SPD", 12.0)
            w.write(t, 10_000 * (k + 1), _values("position_setpoint_triplet", 3))
            w.write(e, 10_000 * (k + 1), (4, b"EST_TYPE", 3.0, 0.0, 0.0))
    w.close()
    u = ULog(str(path))
    assert u.msg_info_dict["sys_name"] == "zagi-autopilot" and u.msg_info_dict["ver_data_format"] == 2
    assert u.initial_parameters["EST_TYPE"] == 5 and u.initial_parameters["NAV_CRUISE_SPD"] == 10.5
    assert u.changed_parameters[-1][1:] == ("NAV_CRUISE_SPD", 12.0)
    d = {x.name: x.data for x in u.data_list}
    assert len(d["vehicle_attitude"]["timestamp"]) == 30000 and d["vehicle_attitude"]["q[1]"][-1] == pytest.approx(29.999)
    tr = d["position_setpoint_triplet"]
    assert tr["current.lat"][0] == 47.0 and tr["next.loiter_radius"][0] == 40.0 and tr["previous.valid"][0] == 1
    ev = d["zagi_estimator_event"]
    assert bytes(ev[f"name[{i}]"][0] for i in range(8)) == b"EST_TYPE" and ev["value[0]"][0] == 3.0
    assert [(m.timestamp, m.log_level, m.message) for m in u.logged_messages] == [
        (12_350_000, 48 + 2, "RAKF-bank: sensor fault detected: theta")]


def test_the_record_columns_come_back_from_the_px4_topics(tmp_path):
    _record(tmp_path / "flight.ulg", 5000)
    d = load_flight(tmp_path)                   # the run folder, or the file itself
    assert len(d["t"]) == 5000 and d["t"][0] == 0.01 and d["t"][-1] == 50.0
    assert set(d) == {"t", *FIELDS}
    k = 100
    assert d["pn"][k] == _f32(0.001 * k + 0) and d["h"][k] == -_f32(0.001 * k + 0)   # h = -z
    assert d["mission_seq"][8] == 1 and d["est_fault"][3] == 3 and d["ch_right"][k] == _f32(0.001 * k + 1)
    assert load_events(tmp_path / "flight.ulg") == []


def test_csv_export_has_every_column_and_row(tmp_path):
    path = _record(tmp_path / "flight.ulg", 30)
    buf = io.StringIO()
    assert export_csv(path, buf) == 30
    rows = list(csv.DictReader(io.StringIO(buf.getvalue())))
    assert list(rows[0]) == CSV_COLUMNS and len(rows) == 30
    assert rows[3]["t"] == "0.04" and rows[3]["mission_seq"] == "3"
    assert math.isclose(float(rows[29]["vn"]), 0.029, rel_tol=1e-6)


def test_an_empty_record_loads_as_empty_columns_and_a_cut_one_keeps_its_whole_rows(tmp_path):
    empty = tmp_path / "empty.ulg"
    ULogWriter(empty).close()
    assert all(len(v) == 0 for v in load_flight(empty).values())
    cut = _record(tmp_path / "cut.ulg", 100)
    data = cut.read_bytes()
    block = len(_record(tmp_path / "more.ulg", 101).read_bytes()) - len(data)   # one row of every topic
    start = len(data) - block
    # a process killed in the middle of writing the last row's vehicle_local_position sample
    offset = 0
    for name, (fields, _) in TOPICS.items():
        size = 13 + sum(_size(f) for _, f in fields)
        if name == "vehicle_local_position":
            break
        offset += size
    cut.write_bytes(data[:start + offset + 20])
    d = load_flight(cut)
    assert len(d["t"]) == 99 and np.all(np.diff(d["t"]) > 0)


def _fly(tmp_path, profile: int, armed_s: float):
    from autopilot.logs import FlightRecord
    from contract.modes import Mode
    from groundstation.missionfile import read_mission
    from zagi_lab import Bench
    bench = Bench(sensors="default", params={"SDLOG_PROFILE": profile})
    rec = FlightRecord(tmp_path / "flight.ulg", version="test")
    bench.core.set_mission(read_mission(ROOT / "examples" / "ten_minutes.plan"))
    for _ in range(200):                                  # 2 s on the ground, disarmed
        bench.step()
        rec.write(bench.core, bench.world.time_usec)
    assert bench.core.arm(True)[0] and bench.core.set_mode(Mode.MISSION)[0]
    frames = int(round(armed_s * 100))
    for _ in range(frames):
        bench.step()
        rec.write(bench.core, bench.world.time_usec)
    bench.core.events.append((2, "a test event"))
    rec.event(bench.world.time_usec, 2, "a test event")
    rec.close()
    return tmp_path / "flight.ulg", frames


def test_the_autopilots_record_has_px4s_topics_for_flight_review_and_plotjuggler(tmp_path):
    """The topics and fields Flight Review's plots read (its configured_plots.py) are there, with
    PX4's names, and what they hold is the flight's (the quaternion is the estimate's attitude)."""
    path, _ = _fly(tmp_path, 1, 10.0)
    u = ULog(str(path))
    d = {x.name: x.data for x in u.data_list}
    need = {
        "vehicle_attitude": [f"q[{i}]" for i in range(4)],
        "vehicle_attitude_setpoint": [f"q_d[{i}]" for i in range(4)],
        "vehicle_local_position": ["x", "y", "z", "vx", "vy", "vz"],
        "vehicle_global_position": ["lat", "lon", "alt", "vel_n", "vel_e"],
        "vehicle_air_data": ["baro_alt_meter"],
        "vehicle_gps_position": ["latitude_deg", "longitude_deg", "altitude_msl_m", "fix_type", "eph", "epv",
                                 "satellites_used", "vel_m_s"],
        "airspeed_validated": ["true_airspeed_m_s"],
        "actuator_outputs": ["noutputs", "output[0]", "output[3]"],
        "estimator_status": ["health_flags", "timeout_flags", "innovation_check_flags"],
        "sensor_combined": [f"accelerometer_m_s2[{i}]" for i in range(3)] + [f"gyro_rad[{i}]" for i in range(3)],
        "vehicle_status": ["nav_state", "arming_state"],
        "position_setpoint_triplet": ["current.lat", "current.lon", "current.alt"],
    }
    for topic, fields in need.items():
        assert topic in d, topic
        missing = [f for f in fields if f not in d[topic]]
        assert not missing, (topic, missing)
    assert u.msg_info_dict["ver_data_format"] >= 2 and u.msg_info_dict["ver_sw"] == "test"
    assert u.initial_parameters["EST_TYPE"] == 5
    q = d["vehicle_attitude"]
    assert np.allclose(q["q[0]"] ** 2 + q["q[1]"] ** 2 + q["q[2]"] ** 2 + q["q[3]"] ** 2, 1.0, atol=1e-5)
    st = d["vehicle_status"]
    assert st["arming_state"][0] == 1 and st["arming_state"][-1] == 2 and st["nav_state"][-1] == 3   # AUTO_MISSION
    assert d["actuator_outputs"]["noutputs"][-1] == 4
    gps = d["vehicle_gps_position"]
    assert 47.3 < gps["latitude_deg"][-1] < 47.5 and gps["fix_type"][-1] == 3
    assert (d["vehicle_local_position"]["z"][-1] < -50)                 # 100 m up: z down
    assert load_events(path)[-1][1:] == (2, "a test event")


def test_the_record_is_dense_armed_thin_disarmed_and_within_ten_megabytes_for_ten_minutes(tmp_path):
    """PX4 logs from arming; the wait on the ground is kept, thinned to 10 Hz. The default profile's
    bytes per armed frame, for the 10-minute mission's 60 000 frames, stay within 10 MB."""
    path, frames = _fly(tmp_path, 1, 30.0)
    d = load_flight(path)
    armed = d["armed"] == 1
    # 2 s on the ground: the first frame, then every 100 ms; armed: at arming, then every 40 ms
    assert abs(armed.sum() - frames // 4) <= 1 and (~armed).sum() == 21
    assert np.allclose(np.diff(d["t"][~armed][1:]), 0.1) and np.allclose(np.diff(d["t"][armed][1:]), 0.04)
    assert (np.round(d["t"][armed][1:] * 1e6).astype(int) % 40_000 == 0).all()     # on truth.csv's 25 Hz rows
    size = path.stat().st_size
    assert size / frames * 60_000 < 10e6, size / frames


def test_zagi_gcs_stops_quietly_when_its_reader_goes_away(tmp_path):
    """``zagi-gcs log export F -o - | head -1``: the pipe closes after the first line; the command
    ends with 141 (128 + SIGPIPE) and no traceback, as a Unix tool does."""
    import subprocess
    import sys
    path = _record(tmp_path / "flight.ulg", 20000)
    cmd = [sys.executable, "-c", "import sys; from groundstation.cli import main; sys.exit(main())",
           "log", "export", str(path), "-o", "-"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert p.stdout.readline().startswith(b"t,")
    p.stdout.close()                              # the reader has gone
    err = p.stderr.read().decode()
    assert p.wait(timeout=60) == 141 and "Traceback" not in err, err
