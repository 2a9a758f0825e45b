"""Telemetry logs (``.tlog``): every MAVLink packet of a link, each prefixed by its time.

The time is an 8-byte big-endian count of microseconds since the Unix epoch -- the format
QGroundControl, MAVProxy and MAVExplorer replay. A writer given a ``clock`` stamps with it: the
autopilot stamps with the Unix time of its start plus the *simulation* time, so a replay plays at
the flight's pace however much faster than real time it was flown.
"""

from __future__ import annotations

import struct
import time
from pathlib import Path

__all__ = ["TlogWriter", "read_tlog", "tlog_records"]

_TS = struct.Struct(">Q")


class TlogWriter:
    def __init__(self, path: Path, clock=None):
        self.path = Path(path)
        self.clock = clock or time.time          #: seconds since the Unix epoch, for each record
        self.f = open(self.path, "wb")

    def write(self, data: bytes, t: float | None = None) -> None:
        self.f.write(_TS.pack(int((self.clock() if t is None else t) * 1e6)) + data)

    def close(self):
        self.f.close()


def read_tlog(path):
    """Yield (timestamp in s, message) from a .tlog; stops at the first damaged record."""
    for _, ts, m in tlog_records(path):
        yield ts, m


def tlog_records(path):
    """Yield (byte offset, timestamp in s, message); after the last good record, a damaged or
    cut-off one yields (offset, None, None) once and ends the file."""
    from .dialect import new_mavlink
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


