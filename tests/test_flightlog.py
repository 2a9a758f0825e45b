"""The flight record in ULog: what the writer writes, PX4's own reader (pyulog) reads back --
rows, timestamps, integer and float columns, events -- and the CSV export holds the same rows."""

import csv
import io
import math

import numpy as np
import pytest

from contract.flightlog import (CSV_COLUMNS, FIELDS, MODE_CODES, FlightLogWriter, export_csv, load_events,
                                load_flight)


def _row(k):
    ints = [MODE_CODES["mission"], 1, 2, k % 7]
    floats = [0.001 * k + i for i in range(len(FIELDS) - 4)]
    return ints + floats


def _record(path, rows: int):
    w = FlightLogWriter(path)
    for k in range(rows):
        w.write(10_000 * k, _row(k))
    w.close()
    return path


def test_rows_and_events_come_back_through_pyulog(tmp_path):
    path = tmp_path / "flight.ulg"
    w = FlightLogWriter(path, version="test")
    for k in range(5000):                       # more than one flush buffer
        w.write(10_000 * (k + 1), _row(k))
        if k == 1234:
            w.event(10_000 * (k + 1), 2, "RAKF: sensor fault detected (worst channel q)")
    w.close()
    d = load_flight(tmp_path)                   # the run folder, or the file itself
    assert len(d["t"]) == 5000 and d["t"][0] == 0.01 and d["t"][-1] == 50.0
    assert (d["mode"] == MODE_CODES["mission"]).all() and (d["armed"] == 1).all()
    assert d["mission_seq"][8] == 1 and d["est_fault"][0] == 2
    assert d["phi"][100] == pytest.approx(0.1, rel=1e-6) and d["est_threshold"][-1] == pytest.approx(
        4.999 + len(FIELDS) - 5, rel=1e-6)
    assert load_events(path) == [(12.35, 2, "RAKF: sensor fault detected (worst channel q)")]


def test_csv_export_has_every_column_and_row(tmp_path):
    path = _record(tmp_path / "flight.ulg", 30)
    buf = io.StringIO()
    assert export_csv(path, buf) == 30
    rows = list(csv.DictReader(io.StringIO(buf.getvalue())))
    assert list(rows[0]) == CSV_COLUMNS and len(rows) == 30
    assert rows[3]["mode"] == "mission" and rows[3]["t"] == "0.03" and rows[3]["mission_seq"] == "3"
    assert math.isclose(float(rows[29]["theta"]), 1.029, rel_tol=1e-6)


def test_an_empty_record_loads_as_empty_columns_and_a_cut_one_keeps_its_whole_rows(tmp_path):
    empty = tmp_path / "empty.ulg"
    FlightLogWriter(empty).close()
    assert all(len(v) == 0 for v in load_flight(empty).values())
    cut = _record(tmp_path / "cut.ulg", 100)
    data = cut.read_bytes()
    cut.write_bytes(data[:-40])                 # a process killed in the middle of a write
    d = load_flight(cut)
    assert len(d["t"]) == 99 and np.all(np.diff(d["t"]) > 0)


def test_the_autopilots_record_has_every_step_armed_and_ten_a_second_disarmed(tmp_path):
    """PX4 logs from arming; the wait on the ground is kept, thinned to 10 Hz: at 50x real time a
    ground station's few wall seconds of connecting were a minute and a half of 100 Hz rows."""
    from autopilot.logs import FlightRecord
    from zagi_lab import Bench
    bench = Bench(sensors="default")
    rec = FlightRecord(tmp_path / "flight.ulg")
    for _ in range(200):                                  # 2 s on the ground, disarmed
        bench.step()
        rec.write(bench.core, bench.world.time_usec)
    assert bench.core.arm(True)[0]
    for _ in range(100):                                  # 1 s armed
        bench.step()
        rec.write(bench.core, bench.world.time_usec)
    rec.close()
    d = load_flight(tmp_path / "flight.ulg")
    armed = d["armed"] == 1
    assert armed.sum() == 100 and (~armed).sum() == 20
    assert np.allclose(np.diff(d["t"][~armed]), 0.1) and np.allclose(np.diff(d["t"][armed]), 0.01)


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
