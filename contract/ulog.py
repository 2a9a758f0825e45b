"""A ULog writer that writes while the flight is flown (docs.px4.io, "ULog File Format").

ULog is what PX4 logs in, and what pyulog, PlotJuggler and PX4 Flight Review open. A file is a
header, then definitions -- the flag bits, information ('I'), message formats ('F', nested types
and fixed arrays as PX4 writes them), parameters ('P') -- then data: the subscriptions ('A', one
``msg_id`` per topic instance), samples ('D'), logging messages ('L') and changed parameters.

Why not pyulog's ``write_ulog``: it writes a whole file from memory at the end; a flight record
must be written while it is flown (a killed autopilot keeps what it flushed). Every topic's row
is packed with one precompiled :class:`struct.Struct` into a buffer written out every
:data:`FLUSH_BYTES`.

A topic is declared as ``(field, type)`` pairs; a type is a ULog base type (``float``,
``uint8_t``, ``bool``, ``double``, ...), ``float[4]`` an array of one, or the name of a nested
format declared with :meth:`ULogWriter.nested`. Values are given flat, in field order (an array's
elements, a nested format's fields, in turn).
"""

from __future__ import annotations

import struct
from pathlib import Path

__all__ = ["FLUSH_BYTES", "ULogWriter", "Topic"]

FLUSH_BYTES = 1 << 18

_PY = {"uint8_t": "B", "int8_t": "b", "bool": "?", "char": "c", "int16_t": "h", "uint16_t": "H",
       "int32_t": "i", "uint32_t": "I", "uint64_t": "Q", "int64_t": "q", "float": "f", "double": "d"}
_MAGIC = b"ULog\x01\x12\x35" + b"\x01"          # file magic and format version 1
_HDR = struct.Struct("<HB")                    # message size (after this header), type


def _message(kind: bytes, payload: bytes) -> bytes:
    return _HDR.pack(len(payload), kind[0]) + payload


def _clamped(v):
    if isinstance(v, float) and abs(v) > 3.4028234663852886e38:
        return float("inf") if v > 0 else float("-inf")
    return v


def _split(ftype: str) -> tuple[str, int]:
    """``float[4]`` -> (``float``, 4); ``float`` -> (``float``, 1)."""
    if ftype.endswith("]"):
        base, n = ftype[:-1].split("[")
        return base, int(n)
    return ftype, 1


class Topic:
    """A subscription of the file: write a sample with :meth:`ULogWriter.write`."""

    __slots__ = ("name", "msg_id", "fields", "struct", "size")

    def __init__(self, name: str, msg_id: int, fields: list[tuple[str, str]], codes: str):
        self.name, self.msg_id, self.fields = name, msg_id, fields
        self.struct = struct.Struct("<HBHQ" + codes)
        self.size = self.struct.size - _HDR.size


class ULogWriter:
    """Definitions first (:meth:`info`, :meth:`nested`, :meth:`parameter`, :meth:`topic`), then
    samples (:meth:`write`), logging messages (:meth:`log`) and changed parameters; the
    definitions end at the first sample or message."""

    def __init__(self, path):
        self.path = Path(path)
        self.f = open(self.path, "wb")
        self._head = bytearray(_MAGIC + struct.pack("<Q", 0))
        self._head += _message(b"B", bytes(8) + bytes(8) + bytes(24))   # flag bits: nothing incompatible
        self._buf = bytearray()
        self._nested: dict[str, str] = {}          # nested format name -> its struct codes
        self._topics: list[Topic] = []
        self._subscriptions = bytearray()
        self._open = True                          # still in the definitions section
        self.samples = 0

    # -- definitions --------------------------------------------------------------------------
    def info(self, key: str, value) -> None:
        """An information message: a str (``char[n]``), an int (``uint32_t``) or a float."""
        if isinstance(value, str):
            raw = value.encode()
            key_type, data = f"char[{len(raw)}]", raw
        elif isinstance(value, int):
            key_type, data = "uint32_t", struct.pack("<I", value)
        else:
            key_type, data = "double", struct.pack("<d", float(value))
        k = f"{key_type} {key}".encode()
        self._definition(_message(b"I", bytes([len(k)]) + k + data))

    def parameter(self, name: str, value, is_int: bool = False) -> None:
        """A parameter ('P'): in the definitions its value at the start, afterwards a change
        (pyulog's ``changed_parameters``, stamped with the last sample's time)."""
        key_type, data = ("int32_t", struct.pack("<i", int(value))) if is_int else ("float", struct.pack("<f", value))
        k = f"{key_type} {name}".encode()
        msg = _message(b"P", bytes([len(k)]) + k + data)
        if self._open:
            self._head += msg
        else:
            self._append(msg)

    def nested(self, name: str, fields: list[tuple[str, str]]) -> None:
        """A format other formats use as a field type (PX4's ``position_setpoint``)."""
        self._definition(_message(b"F", self._format(name, fields).encode()))
        self._nested[name] = self._codes(fields)

    def topic(self, name: str, fields: list[tuple[str, str]], multi_id: int = 0) -> Topic:
        """A logged topic (its format, unless an earlier instance declared it, and its
        subscription); ``timestamp`` is implicit."""
        if not any(t.name == name for t in self._topics):
            self._definition(_message(b"F", self._format(name, fields).encode()))
        t = Topic(name, len(self._topics), fields, self._codes(fields))
        self._topics.append(t)
        # (a subscription belongs to the data section: the definitions end at the first one)
        self._subscriptions += _message(b"A", struct.pack("<BH", multi_id, t.msg_id) + name.encode())
        return t

    def _format(self, name, fields) -> str:
        return f"{name}:uint64_t timestamp;" + "".join(f"{t} {n};" for n, t in fields)

    def _codes(self, fields) -> str:
        out = ""
        for _, ftype in fields:
            base, n = _split(ftype)
            if base == "char":                  # a string, given as bytes
                out += f"{n}s"
            elif base in _PY:
                out += _PY[base] * n
            else:                               # a nested format: its timestamp and fields
                out += ("Q" + self._nested[base]) * n
        return out

    def _definition(self, msg: bytes) -> None:
        if not self._open:
            raise RuntimeError("ULog definitions come before the first sample")
        self._head += msg

    def _begin_data(self) -> None:
        self.f.write(self._head + self._subscriptions)
        self._head = bytearray()
        self._open = False

    # -- data ---------------------------------------------------------------------------------
    def write(self, topic: Topic, time_usec: int, values) -> None:
        """A sample of ``topic`` at ``time_usec`` (the ULog timestamp), ``values`` flat in field
        order."""
        if self._open:
            self._begin_data()
        try:
            self._buf += topic.struct.pack(topic.size, 68, topic.msg_id, time_usec, *values)     # 68 = 'D'
        except (OverflowError, struct.error):
            # a value beyond a float's range (an estimate blown up): logged as +-inf, as a
            # float32 field would hold it, rather than the record lost
            self._buf += topic.struct.pack(topic.size, 68, topic.msg_id, time_usec, *map(_clamped, values))
        self.samples += 1
        if len(self._buf) >= FLUSH_BYTES:
            self.flush()

    def log(self, time_usec: int, severity: int, text: str) -> None:
        """A logging message ('L'): the level is the MAVLink severity (both are syslog's)."""
        body = text.encode("utf-8", "replace")[:1000]
        self._append(_message(b"L", struct.pack("<BQ", 48 + max(0, min(7, int(severity))), time_usec) + body))

    def _append(self, msg: bytes) -> None:
        if self._open:
            self._begin_data()
        self._buf += msg

    def flush(self) -> None:
        if self._open:
            self._begin_data()
        if self._buf:
            self.f.write(self._buf)
            self._buf.clear()
        self.f.flush()

    def close(self) -> None:
        if not self.f.closed:
            self.flush()
            self.f.close()
