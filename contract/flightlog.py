"""The flight record (``flight.ulg``): one row per control step in PX4's ULog format.

ULog (docs.px4.io, "ULog File Format") is what PX4 logs in, and what pyulog, PlotJuggler and
PX4 Flight Review open. The autopilot writes it; :func:`load_flight` reads it back (through
pyulog, the PX4 project's own reader) into one numpy array per column, and :func:`export_csv`
turns it into the CSV of earlier versions (``zagi-gcs log export --csv``).

The file holds

- one logged message, ``zagi_flight``, with the columns of :data:`FIELDS` (estimates, commands,
  surface and channel outputs, the book filter's last test), stamped with the simulation time in
  microseconds (the ULog ``timestamp``);
- the core's events (every STATUSTEXT it raised) as ULog logging messages, with their severity;
- the information ``sys_name`` = ``zagi-autopilot`` and ``ver_sw``.

Why not numpy's own format: a log that the field's tools open is worth the 150 lines. Why not
pyulog's ``write_ulog``: it writes a whole file from memory at the end; a flight record must be
written while it is flown (a killed autopilot keeps what it flushed). A row is packed with one
precompiled :class:`struct.Struct` into a buffer that is written out every :data:`FLUSH_BYTES`;
the autopilot does this after it has answered the SITL, off the lockstep's critical path.
A 10-minute flight at 100 Hz is 60 000 rows of 150 bytes: 9.0 MB (the CSV was 41 MB).
"""

from __future__ import annotations

import struct
from pathlib import Path

__all__ = ["FIELDS", "MODE_CODES", "FAULT_CODES", "FlightLogWriter", "load_flight", "load_events",
           "export_csv", "MESSAGE"]

#: the logged message's name
MESSAGE = "zagi_flight"

#: (column, ULog type) in row order; ``t`` is the ULog timestamp (microseconds of simulation time)
FIELDS = [("mode", "uint8_t"), ("armed", "uint8_t"), ("est_fault", "int8_t"), ("mission_seq", "int16_t"),
          *[(name, "float") for name in (
              "phi", "theta", "psi", "p", "q", "r", "pn", "pe", "h", "vn", "ve", "vd", "airspeed", "alpha",
              "beta", "wind_n", "wind_e", "cmd_h", "cmd_airspeed", "cmd_chi", "phi_ref", "theta_ref",
              "crosstrack", "elevator", "throttle", "aileron", "rudder", "ch_left", "ch_right", "ch_rudder",
              "ch_throttle", "est_beta", "est_threshold")]]

#: the CSV's column order (that of the earlier ``flight.csv``)
CSV_COLUMNS = ["t", "mode", "armed", "phi", "theta", "psi", "p", "q", "r", "pn", "pe", "h", "vn", "ve", "vd",
               "airspeed", "alpha", "beta", "wind_n", "wind_e", "cmd_h", "cmd_airspeed", "cmd_chi", "phi_ref",
               "theta_ref", "crosstrack", "mission_seq", "elevator", "throttle", "aileron", "rudder",
               "ch_left", "ch_right", "ch_rudder", "ch_throttle", "est_beta", "est_threshold", "est_fault"]

#: flight mode -> code in the ``mode`` column (the values of :class:`contract.modes.Mode`)
MODE_CODES = {"takeoff": 1, "hold": 2, "mission": 3, "rtl": 4, "reposition": 5, "land": 6}
#: the book filter's verdict -> code in the ``est_fault`` column
FAULT_CODES = {"none": 0, "sensor": 1, "actuator": 2}

FLUSH_BYTES = 1 << 18

_PY = {"uint8_t": "B", "int8_t": "b", "int16_t": "h", "uint16_t": "H", "int32_t": "i", "uint32_t": "I",
       "uint64_t": "Q", "int64_t": "q", "float": "f", "double": "d"}
_MAGIC = b"ULog\x01\x12\x35" + b"\x01"          # file magic and format version 1
_HDR = struct.Struct("<HB")                    # message size (after this header), type
_MSG_ID = 0


def _message(kind: bytes, payload: bytes) -> bytes:
    return _HDR.pack(len(payload), kind[0]) + payload


def _info(key_type: str, key: str, value: bytes) -> bytes:
    k = f"{key_type} {key}".encode()
    return _message(b"I", bytes([len(k)]) + k + value)


class FlightLogWriter:
    """Write a ULog flight record row by row: ``write(time_usec, values)`` with ``values`` in
    :data:`FIELDS` order; ``event(time_usec, severity, text)`` for a logging message."""

    def __init__(self, path, sys_name: str = "zagi-autopilot", version: str = ""):
        self.path = Path(path)
        self._row = struct.Struct("<HB H Q" + "".join(_PY[t] for _, t in FIELDS))
        self._size = self._row.size - _HDR.size
        self._buf = bytearray()
        self.f = open(self.path, "wb")
        fmt = f"{MESSAGE}:uint64_t timestamp;" + "".join(f"{t} {n};" for n, t in FIELDS)
        head = bytearray(_MAGIC + struct.pack("<Q", 0))
        head += _message(b"B", bytes(8) + bytes(8) + bytes(24))      # flag bits: nothing incompatible
        head += _info("char[%d]" % len(sys_name), "sys_name", sys_name.encode())
        if version:
            head += _info("char[%d]" % len(version), "ver_sw", version.encode())
        head += _message(b"F", fmt.encode())
        head += _message(b"A", struct.pack("<BH", 0, _MSG_ID) + MESSAGE.encode())
        self.f.write(head)
        self.rows = 0

    def write(self, time_usec: int, values) -> None:
        self._buf += self._row.pack(self._size, 68, _MSG_ID, time_usec, *values)     # 68 = 'D'
        self.rows += 1
        if len(self._buf) >= FLUSH_BYTES:
            self.flush()

    def event(self, time_usec: int, severity: int, text: str) -> None:
        """A ULog logging message ('L'): the level is the MAVLink severity (both are syslog's)."""
        body = text.encode("utf-8", "replace")[:1000]
        self._buf += _message(b"L", struct.pack("<BQ", 48 + max(0, min(7, int(severity))), time_usec) + body)

    def flush(self) -> None:
        if self._buf:
            self.f.write(self._buf)
            self._buf.clear()
        self.f.flush()

    def close(self) -> None:
        if not self.f.closed:
            self.flush()
            self.f.close()


def _open(path):
    try:
        from pyulog import ULog
    except ImportError as exc:          # a dependency; only a broken install lacks it
        raise RuntimeError("reading a flight record needs pyulog: pip install pyulog") from exc
    p = Path(path)
    if p.is_dir():
        p = p / "flight.ulg"
    return ULog(str(p), [MESSAGE])


def load_flight(path) -> dict:
    """The flight record ``path`` (a ``flight.ulg`` or the run folder holding it) as one numpy
    array per column: ``t`` in seconds of simulation time, then every column of :data:`FIELDS`
    (``mode`` as its code in :data:`MODE_CODES`). Empty arrays when nothing was flown."""
    import numpy as np
    ulog = _open(path)
    data = next((d.data for d in ulog.data_list if d.name == MESSAGE), None)
    if data is None:
        out = {"t": np.zeros(0)}
        out.update({n: np.zeros(0) for n, _ in FIELDS})
        return out
    out = {"t": data["timestamp"].astype(np.float64) / 1e6}
    for n, _ in FIELDS:
        out[n] = data[n]
    return out


def load_events(path) -> list[tuple[float, int, str]]:
    """The events logged in the record: (t in s, MAVLink severity, text)."""
    ulog = _open(path)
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
                text[c] = [str(x) for x in v.tolist()]
            else:           # float32: 8 significant digits hold every value exactly enough
                text[c] = np.char.mod("%.8g", v).tolist()
        w.writerows(zip(*(text[c] for c in CSV_COLUMNS)))
    finally:
        if own:
            f.close()
    return n
