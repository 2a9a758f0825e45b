"""Logs of a run: the GCS link as a .tlog, and the per-step flight record as CSV.

.tlog: each packet prefixed by its wall-clock time as an 8-byte big-endian count of
microseconds since the Unix epoch -- the format QGroundControl, MAVProxy and MAVExplorer replay.
"""

from __future__ import annotations

import csv
import math
import struct
import time
from pathlib import Path

_TS = struct.Struct(">Q")


class TlogWriter:
    def __init__(self, path: Path):
        self.path = Path(path)
        self.f = open(self.path, "wb")

    def write(self, data: bytes, t: float | None = None) -> None:
        self.f.write(_TS.pack(int((time.time() if t is None else t) * 1e6)) + data)

    def close(self):
        self.f.close()


def read_tlog(path):
    """Yield (timestamp in s, message) from a .tlog; stops at the first damaged record."""
    for _, ts, m in tlog_records(path):
        yield ts, m


def tlog_records(path):
    """Yield (byte offset, timestamp in s, message); after the last good record, a damaged or
    cut-off one yields (offset, None, None) once and ends the file."""
    from contract.dialect import new_mavlink
    data = Path(path).read_bytes()
    mav = new_mavlink(255, 190)
    i = 0
    while i < len(data):
        start = i
        if i + 10 > len(data):
            yield start, None, None
            return
        ts = _TS.unpack_from(data, i)[0] * 1e-6
        i += 8
        magic, plen = data[i], data[i + 1]
        if magic == 0xFD:
            size = 12 + plen + (13 if data[i + 2] & 1 else 0)
        elif magic == 0xFE:
            size = 8 + plen
        else:
            yield start, None, None
            return
        if i + size > len(data):
            yield start, None, None
            return
        try:
            msgs = mav.parse_buffer(data[i:i + size]) or []
        except Exception:
            msgs = []
        i += size
        good = [m for m in msgs if m.get_type() != "BAD_DATA"]
        if not good:
            yield start, None, None
            return
        for m in good:
            yield start, ts, m


FIELDS = ["t", "mode", "armed", "phi", "theta", "psi", "p", "q", "r", "pn", "pe", "h", "vn", "ve", "vd",
          "airspeed", "alpha", "beta", "wind_n", "wind_e", "cmd_h", "cmd_airspeed", "cmd_chi", "phi_ref",
          "theta_ref", "crosstrack", "mission_seq", "elevator", "throttle", "aileron", "rudder",
          "ch_left", "ch_right", "ch_rudder", "ch_throttle", "est_beta", "est_threshold", "est_fault"]
FAULT_CODES = {"none": 0, "sensor": 1, "actuator": 2}


class FlightRecord:
    """One CSV row per control step: estimates, commands, actuator outputs."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.f = open(self.path, "w", newline="")
        self.w = csv.writer(self.f)
        self.w.writerow(FIELDS)

    def write(self, core) -> None:
        n, c, s = core.nav, core.command, core.surfaces
        ctrl = core.controller
        r = getattr(core.estimator, "result", None)          # the book filter's last step (EST_TYPE 0-3)
        est = (r.beta, r.threshold, FAULT_CODES.get(r.fault, -1)) if r is not None else (math.nan, math.nan, -1)
        row = [n.t, core.mode.value, int(core.armed), n.phi, n.theta, n.psi, n.p, n.q, n.r, n.pn, n.pe, n.h,
               n.vn, n.ve, n.vd, n.airspeed, n.alpha, n.beta, n.wind_n, n.wind_e, c.h, c.airspeed, c.chi,
               getattr(ctrl, "phi_ref", math.nan), getattr(ctrl, "theta_ref", math.nan), core.crosstrack,
               core.executor.current, s.elevator, s.throttle, s.aileron, s.rudder, *core.channels, *est]
        self.w.writerow(row)          # floats as repr: exact, and about three times faster than formatting

    def close(self):
        self.f.close()


class EventLog:
    """events.csv: every STATUSTEXT event of the core with its simulation time (t, severity, text),
    flushed line by line, so scripts can time detections exactly."""

    def __init__(self, path: Path):
        self.f = open(path, "w", newline="")
        self.w = csv.writer(self.f)
        self.w.writerow(["t", "severity", "text"])
        self.f.flush()

    def write(self, t: float, severity: int, text: str) -> None:
        self.w.writerow([repr(float(t)), int(severity), text])
        self.f.flush()

    def close(self):
        self.f.close()
