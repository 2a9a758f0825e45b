"""pymavlink's ``MAVLink.decode`` and ``MAVLink_message.pack`` of one unsigned MAVLink 2 packet,
without their per-packet generality.

The lockstep carries five packets a frame each way and back; pymavlink spends about 5 us
decoding and 3 us packing each, most of it in branches for MAVLink 1, signing and the message
layout that do not change from packet to packet. Here the layout of each message type is worked
out once (a :class:`_Layout` from the generated class's ``unpacker``, ``orders`` and ``lengths``)
and a packet is: header bytes, the CRC (pymavlink's own ``x25crc``, with the type's CRC_EXTRA),
one ``struct`` call, the message object. The result is pymavlink's: the same message object
(class, fields, ``_header``, ``_msgbuf``, ``_crc``) from :func:`decode`, the same bytes from
:func:`pack` (``tests/test_dialect.py`` compares both over every message type of the dialect).

Anything these do not cover -- a signed packet, MAVLink 1, a message with a ``char`` field (its
strings), an unknown id -- returns ``None`` and the caller takes pymavlink's path.

:func:`records` reads a datagram of such packets into *records*: named tuples with the
message's fields (the values pymavlink's object holds) and its ``get_msgId``, ``get_type``,
``get_srcSystem``, ``get_srcComponent``, ``get_msgbuf`` -- what the lockstep's readers use, at
half the cost of the objects (the HIL links, :class:`contract.endpoint.MavEndpoint` ``records=True``).
"""

from __future__ import annotations

import struct
from collections import namedtuple
from operator import attrgetter, itemgetter

from . import zagi

__all__ = ["carry", "cut", "decode", "pack", "pack_args", "records"]

if zagi.mcrf4xx is not None:             # fastcrc, as the generated module uses it when installed
    def _crc(body: bytes, extra: bytes) -> int:
        """CRC-16/MCRF4XX of ``body`` then ``extra`` (the type's CRC_EXTRA)."""
        return zagi.mcrf4xx(extra, zagi.mcrf4xx(body, 0xFFFF))
else:
    def _crc(body: bytes, extra: bytes) -> int:
        return zagi.x25crc(body + extra).crc


_HEADER = struct.Struct("<BBBBBBBHB")       # magic, len, incompat, compat, seq, sys, comp, msgid (24 bit)
_CRC = struct.Struct("<H")


class _Layout:
    """How one message type's fields lie on the wire."""

    __slots__ = ("cls", "msgid", "size", "unpack", "pack", "extra", "build", "wire", "values", "from_args",
                 "pick", "record")

    def __init__(self, cls):
        self.cls = cls
        self.msgid = cls.id
        self.size = cls.unpacker.size
        self.unpack = cls.unpacker.unpack
        self.pack = cls.unpacker.pack
        self.extra = bytes((cls.crc_extra,))
        lengths, orders = cls.lengths, cls.orders
        # decode: the wire tuple -> the constructor's arguments (fieldnames order), as pymavlink
        # does it: a field of length L > 1 becomes a list of L values
        spans = []
        for order in orders:
            start = sum(lengths[:order])
            spans.append((start, lengths[order]))
        if all(n == 1 for _, n in spans):
            idx = [s for s, _ in spans]
            if idx == list(range(len(idx))):
                self.build = None               # the wire order is the constructor's
            else:
                self.build = lambda t, idx=idx: [t[i] for i in idx]
        else:
            self.build = lambda t, spans=spans: [t[s] if n == 1 else list(t[s:s + n]) for s, n in spans]
        # pack: (attribute, length) in wire order (ordered_fieldnames); 0 = a scalar
        self.wire = tuple((name, n if cls.array_lengths[i] and n > 1 else 0)
                          for i, (name, n) in enumerate(zip(cls.ordered_fieldnames, lengths)))
        # ... in one call where there is no array (most messages)
        self.values = attrgetter(*cls.ordered_fieldnames) if not any(n for _, n in self.wire) else None
        # the constructor's arguments (fieldnames order) -> the wire's: (argument index, length)
        index = {name: k for k, name in enumerate(cls.fieldnames)}
        self.from_args = tuple((index[name], n) for name, n in self.wire)
        # ... in one call where there is no array
        self.pick = (itemgetter(*(k for k, _ in self.from_args))
                     if len(self.from_args) > 1 and not any(n for _, n in self.from_args) else None)
        self.record = _record_class(cls)


def _record_class(cls):
    """The record type of a message class: its fields, then the packet's source and bytes."""
    base = namedtuple(cls.__name__ + "_record", list(cls.fieldnames) + ["src_system__", "src_component__",
                                                                        "msgbuf__"])
    msgid, name = cls.id, cls.msgname
    return type(base.__name__, (base,), {
        "__slots__": (),
        "get_msgId": lambda self: msgid,
        "get_type": lambda self: name,
        "get_srcSystem": lambda self: self.src_system__,
        "get_srcComponent": lambda self: self.src_component__,
        "get_msgbuf": lambda self: self.msgbuf__,
        "get_signed": lambda self: False,
    })


def _layouts() -> dict:
    out = {}
    for msgid, cls in zagi.mavlink_map.items():
        if any(t.startswith("char") for t in cls.fieldtypes):
            continue                            # strings: pymavlink's path
        out[msgid] = _Layout(cls)
    return out


_LAYOUTS = _layouts()
_BY_CLASS = {lay.cls: lay for lay in _LAYOUTS.values()}


def _fields(data, i: int, size: int):
    """``(layout, constructor arguments, crc)`` of the unsigned MAVLink 2 packet
    ``data[i:i + size]``, or None where :func:`decode` is None."""
    if data[i + 2]:                             # incompat flags (signed): pymavlink's path
        return None
    msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
    lay = _LAYOUTS.get(msgid)
    if lay is None:
        return None
    end = i + size - 2
    crc = data[end] | data[end + 1] << 8
    if _crc(data[i + 1:end], lay.extra) != crc:
        return None                             # pymavlink raises the error, the robust parser counts it
    mlen = data[i + 1]
    payload = data[i + 10:end]
    if mlen < lay.size:
        payload += bytes(lay.size - mlen)       # MAVLink 2 cuts trailing zeros
    elif mlen > lay.size:
        payload = payload[:lay.size]
    t = lay.unpack(payload)
    return lay, (t if lay.build is None else lay.build(t)), crc


def decode(data, i: int, size: int):
    """The message of the unsigned MAVLink 2 packet ``data[i:i + size]``, as ``mav.decode``
    makes it; ``None`` if it is not one this module decodes (the caller asks pymavlink)."""
    got = _fields(data, i, size)
    if got is None:
        return None
    lay, args, crc = got
    mlen = data[i + 1]
    msgid = lay.msgid
    m = lay.cls(*args)
    buf = bytearray(data[i:i + size])
    m._msgbuf = buf
    m._payload = buf[6:-2]                      # (pymavlink's slice, kept as it is)
    m._crc = crc
    m._header = zagi.MAVLink_header(msgid, 0, data[i + 3], mlen, data[i + 4], data[i + 5], data[i + 6])
    return m


def cut(data) -> list | None:
    """``(start, size)`` of each packet of a datagram of whole MAVLink 1 and 2 packets, by their
    headers' lengths; None if it is anything else (a bad prefix, a cut packet, unknown
    incompat flags)."""
    out = []
    i, n = 0, len(data)
    while i < n:
        magic = data[i]
        if magic == 0xFD and i + 3 <= n and not data[i + 2] & ~1:
            size = 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)
        elif magic == 0xFE and i + 2 <= n:
            size = 8 + data[i + 1]
        else:
            return None
        if i + size > n:
            return None
        out.append((i, size))
        i += size
    return out


def records(data) -> list | None:
    """The records (see the module's docstring) of a datagram of whole unsigned MAVLink 2
    packets this module decodes; None if it is anything else (the caller takes pymavlink's path)."""
    spans = cut(data)
    if spans is None:
        return None
    out = []
    for i, size in spans:
        got = _fields(data, i, size) if data[i] == 0xFD else None
        if got is None:
            return None
        lay, args, _ = got
        out.append(lay.record._make((*args, data[i + 5], data[i + 6], data[i:i + size])))
    return out


def _wire_values(fields, get):
    """The flat wire values of ``fields`` ((key, length) pairs in wire order; length 0 a scalar,
    else an array's first L values) read by ``get(key)``; None if an array is shorter than its
    length (pymavlink raises IndexError there: its path says so)."""
    values = []
    for key, n in fields:
        v = get(key)
        if n:
            if len(v) < n:
                return None
            values.extend(v[:n])
        else:
            values.append(v)
    return values


def pack_args(mav, cls, args):
    """The packet of ``cls(*args)`` (the arguments of its constructor, as the dialect's
    ``*_encode`` takes them) without making the message object; ``None`` where :func:`pack`
    would be None or an array is short. Raises ``struct.error`` as :func:`pack` does."""
    lay = _BY_CLASS.get(cls)
    if lay is None or mav.signing.sign_outgoing:
        return None
    values = _args_on_wire(lay, args)
    return None if values is None else _packet(mav, lay, lay.pack(*values))


def _args_on_wire(lay: _Layout, args):
    """The constructor's arguments ``args`` as the wire's flat values, in its order; None if an
    array is short."""
    return lay.pick(args) if lay.pick is not None else _wire_values(lay.from_args, args.__getitem__)


def carry(mav, cls, args):
    """The record (:func:`records`) a receiver reads of ``cls(*args)`` sent from ``mav``'s
    endpoint, without the packet: the arguments through the wire's ``struct`` and back -- the
    values the link carries (float32, integer widths; the trailing zeros MAVLink 2 cuts are
    zeros again), without the header and CRC, which carry no value (an in-process link:
    :mod:`groundstation.batch`). ``msgbuf__`` is None. ``None`` where :func:`pack_args` is; raises
    ``struct.error`` as it does."""
    lay = _BY_CLASS.get(cls)
    if lay is None or mav.signing.sign_outgoing:
        return None
    values = _args_on_wire(lay, args)
    if values is None:
        return None
    t = lay.unpack(lay.pack(*values))
    return lay.record._make((*(t if lay.build is None else lay.build(t)), mav.srcSystem, mav.srcComponent, None))


def _packet(mav, lay: _Layout, payload: bytes) -> bytes:
    payload = payload.rstrip(b"\0") or b"\0"       # MAVLink 2 cuts trailing zeros (keeps one byte)
    msgid = lay.msgid
    body = _HEADER.pack(0xFD, len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent, msgid & 0xFFFF,
                        msgid >> 16) + payload
    return body + _CRC.pack(_crc(body[1:], lay.extra))


def pack(mav, msg):
    """The packet pymavlink's ``msg.pack(mav)`` makes for an unsigned link; ``None`` if this
    module does not pack it (signing on, a string field). Raises as ``msg.pack`` does on a value
    its wire type cannot hold (``struct.error``)."""
    lay = _BY_CLASS.get(type(msg))
    if lay is None or mav.signing.sign_outgoing:
        return None
    if lay.values is None:
        values = _wire_values(lay.wire, lambda name: getattr(msg, name))
        if values is None:
            return None
        payload = lay.pack(*values)
    elif len(lay.wire) > 1:
        payload = lay.pack(*lay.values(msg))
    else:
        payload = lay.pack(lay.values(msg))         # attrgetter of one name: the value itself
    out = _packet(mav, lay, payload)
    msg._msgbuf = bytearray(out)                # what pymavlink's pack leaves on the message
    msg._payload = out[10:-2]
    msg._crc = out[-2] | out[-1] << 8
    msg._header = zagi.MAVLink_header(lay.msgid, 0, 0, out[1], mav.seq, mav.srcSystem, mav.srcComponent)
    return out
