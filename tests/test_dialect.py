"""The committed dialect module is what mavgen makes of contract/dialect/zagi.xml."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

from contract.dialect import zagi

ROOT = Path(__file__).resolve().parents[1]
PROJECT_IDS = (52500, 52501, 52502, 52503)
WIRE = ("HEARTBEAT", "HIL_SENSOR", "HIL_GPS", "HIL_ACTUATOR_CONTROLS", "HIL_STATE_QUATERNION",
        "COMMAND_LONG", "COMMAND_INT", "COMMAND_ACK", "STATUSTEXT")


def _signature(cls):
    return (cls.msgname, cls.id, tuple(cls.fieldnames), tuple(cls.fieldtypes),
            tuple(cls.array_lengths), cls.crc_extra, tuple(cls.fieldunits_by_name.items()))


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    out = tmp_path_factory.mktemp("dialect") / "zagi_regen.py"
    subprocess.run([sys.executable, str(ROOT / "scripts" / "generate_dialect.py"), "--out", str(out)],
                   check=True, capture_output=True)
    spec = importlib.util.spec_from_file_location("zagi_regen", out)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_project_messages_match_the_xml(regenerated):
    for mid in PROJECT_IDS:
        assert _signature(zagi.mavlink_map[mid]) == _signature(regenerated.mavlink_map[mid])


def test_every_message_matches_a_fresh_generation(regenerated):
    # any difference means zagi.xml or pymavlink's common.xml changed: run scripts/generate_dialect.py
    assert set(zagi.mavlink_map) == set(regenerated.mavlink_map)
    for mid, cls in regenerated.mavlink_map.items():
        assert _signature(zagi.mavlink_map[mid]) == _signature(cls), cls.msgname


def test_wire_messages_agree_with_pymavlink_common():
    from pymavlink.dialects.v20 import common
    by_name = {c.msgname: c for c in common.mavlink_map.values()}
    ours = {c.msgname: c for c in zagi.mavlink_map.values()}
    for name in WIRE:
        assert _signature(ours[name]) == _signature(by_name[name]), name


def test_project_ids_do_not_clash_with_common():
    from pymavlink.dialects.v20 import common
    assert not set(PROJECT_IDS) & set(common.mavlink_map)


def test_round_trip_of_a_project_message():
    from contract.dialect import new_mavlink
    tx, rx = new_mavlink(1, 200), new_mavlink(1, 1)
    data = tx.zagi_air_data_encode(123, [0.1, 0.2, 0.3], [0.01, 0.02], [10.0, 10.1, 9.9], 0xFF).pack(tx)
    (m,) = rx.parse_buffer(data)
    assert m.get_type() == "ZAGI_AIR_DATA" and m.time_usec == 123
    assert m.tas == pytest.approx([10.0, 10.1, 9.9]) and m.valid == 0xFF


def test_long_statustext_is_chunked():
    from contract.dialect import new_mavlink, statustext_messages
    tx, rx = new_mavlink(1, 200), new_mavlink(1, 1)
    text = "inject failure: aoa has instances 1..3 (0 = all), not 7 - and then some more words"
    msgs = statustext_messages(tx, 4, text)
    assert len(msgs) == 2 and msgs[0].id == msgs[1].id != 0
    parsed = [rx.parse_buffer(m.pack(tx))[0] for m in msgs]
    assert "".join(p.text for p in parsed) == text


def test_integer_parameters_travel_bytewise():
    """MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE: the float's four bytes are the integer's."""
    import math
    import struct

    from contract.dialect import param_from_wire, param_to_wire, zagi
    int32, real32 = zagi.MAV_PARAM_TYPE_INT32, zagi.MAV_PARAM_TYPE_REAL32
    for v in (0, 1, 3, 9, 1077936128 % 1000, -5, 2 ** 31 - 1):
        w = param_to_wire(v, int32)
        assert struct.pack("<f", w) == struct.pack("<i", v) and param_from_wire(w, int32) == v
    assert param_to_wire(3, real32) == 3.0 and param_from_wire(0.25, real32) == 0.25
    assert param_from_wire(3.0, int32) == 1077936128            # a C-cast 3 read bytewise: what MAVSDK saw
    assert math.isnan(param_from_wire(1e300, int32))


def _random_message(cls, rng, zero_tail: bool):
    """An instance of ``cls`` with random values its wire types hold (the last fields zero
    with ``zero_tail``: MAVLink 2 cuts trailing zeros)."""
    import struct as st
    ints = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-2 ** 15, 2 ** 15 - 1), "uint16_t": (0, 2 ** 16 - 1),
            "int32_t": (-2 ** 31, 2 ** 31 - 1), "uint32_t": (0, 2 ** 32 - 1), "int64_t": (-2 ** 63, 2 ** 63 - 1),
            "uint64_t": (0, 2 ** 64 - 1)}

    def one(ftype):
        if ftype in ("float", "double"):
            v = float(rng.normal() * 10.0 ** int(rng.integers(-3, 6)))
            return st.unpack("<f", st.pack("<f", v))[0] if ftype == "float" else v
        lo, hi = ints[ftype]
        return int(rng.integers(lo, hi, endpoint=True, dtype="int64" if hi < 2 ** 63 else "uint64"))

    args = []
    n = len(cls.fieldnames)
    alens = dict(zip(cls.ordered_fieldnames, cls.array_lengths))     # (wire order)
    for k, (name, ftype) in enumerate(zip(cls.fieldnames, cls.fieldtypes)):
        alen = alens[name]
        zero = zero_tail and k >= n // 2
        if ftype == "char":
            args.append(b"" if zero else b"zagi"[:max(alen, 1)])
        elif alen:
            args.append([0 if zero else one(ftype) for _ in range(alen)])
        else:
            args.append(type(one(ftype))(0) if zero else one(ftype))
    return cls(*args)


def test_carried_values_are_what_the_wire_gives():
    """lean.carry (the batch engine's link) gives the values a packet gives: doubles rounded to
    float32, arrays cut to their length, zeros where MAVLink 2 cut them."""
    import numpy as np

    from contract.dialect import lean, new_mavlink
    rng = np.random.default_rng(3)
    mav = new_mavlink(1, 1)
    for cls in (zagi.MAVLink_hil_sensor_message, zagi.MAVLink_hil_actuator_controls_message,
                zagi.MAVLink_hil_gps_message):
        for _ in range(20):
            args = []
            for name, ftype, alen in zip(cls.fieldnames, cls.fieldtypes,
                                         [dict(zip(cls.ordered_fieldnames, cls.array_lengths))[n] for n in cls.fieldnames]):
                draw = (lambda: float(rng.normal() * 100)) if ftype in ("float", "double") else (lambda: int(rng.integers(0, 200)))
                args.append([draw() for _ in range(alen)] if alen else draw())
            (wire,) = lean.records(lean.pack_args(mav, cls, args))
            assert lean.carry(mav, cls, args)[:-1] == wire[:-1], cls.msgname
        args[-1] = 0 if not isinstance(args[-1], list) else [0] * len(args[-1])
        (wire,) = lean.records(lean.pack_args(mav, cls, args))
        assert lean.carry(mav, cls, args)[:-1] == wire[:-1]


def test_lean_pack_and_decode_are_pymavlinks_over_every_message_type():
    """contract.dialect.lean packs the bytes pymavlink packs (from the message or from its
    constructor's arguments) and decodes the object pymavlink
    decodes, for every message type it takes (all but those with strings), random values, with
    and without trailing zeros; a bad CRC, a signed packet, a string message are left to pymavlink."""
    import numpy as np

    from contract.dialect import lean, new_mavlink, parse_datagram
    rng = np.random.default_rng(7)
    a, b, rx = new_mavlink(7, 9), new_mavlink(7, 9), new_mavlink(255, 0)
    covered = 0
    for cls in zagi.mavlink_map.values():
        for zero_tail in (False, True):
            msg = _random_message(cls, rng, zero_tail)
            theirs = bytes(msg.pack(a))
            ours = lean.pack(b, msg)
            from_args = lean.pack_args(b, cls, [getattr(msg, n) for n in cls.fieldnames]) if ours else None
            a.seq = b.seq = (a.seq + 1) % 256
            if any(t.startswith("char") for t in cls.fieldtypes):
                assert ours is None
                continue
            covered += 1
            assert ours == theirs, cls.msgname
            assert from_args == theirs, cls.msgname
            got = lean.decode(ours, 0, len(ours))
            ref = rx.decode(bytearray(ours))
            assert type(got) is type(ref) and got.to_dict() == ref.to_dict(), cls.msgname
            assert (got.get_msgbuf(), got.get_crc(), got.get_seq(), got.get_srcSystem(), got.get_srcComponent()) == (
                ref.get_msgbuf(), ref.get_crc(), ref.get_seq(), ref.get_srcSystem(), ref.get_srcComponent())
            (rec,) = lean.records(ours) or [None]                         # the record: the same fields
            assert rec is not None and {n: getattr(rec, n) for n in cls.fieldnames} == {
                n: getattr(ref, n) for n in cls.fieldnames}, cls.msgname
            assert (rec.get_msgId(), rec.get_type(), rec.get_srcSystem(), rec.get_srcComponent(), rec.get_msgbuf()) == (
                ref.get_msgId(), ref.get_type(), ref.get_srcSystem(), ref.get_srcComponent(), bytes(ref.get_msgbuf()))
            carried = lean.carry(b, cls, [getattr(msg, n) for n in cls.fieldnames])     # without the packet
            assert carried[:-1] == rec[:-1] and carried.get_msgId() == rec.get_msgId(), cls.msgname
            bad = bytearray(ours)
            bad[-1] ^= 0xFF
            assert lean.decode(bytes(bad), 0, len(bad)) is None
            assert lean.records(bytes(bad)) is None and lean.records(ours[:-1]) is None
            assert [m.get_type() for m in parse_datagram(rx, bytes(bad))] == ["BAD_DATA"]
    assert covered > 200
    signer = new_mavlink(7, 9)
    signer.signing.secret_key, signer.signing.sign_outgoing, signer.signing.link_id = bytes(32), True, 1
    assert lean.pack(signer, zagi.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)) is None
    signed = zagi.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(signer)
    assert lean.decode(signed, 0, len(signed)) is None
    assert lean.records(bytes(signed)) is None
    plain = lean.pack(new_mavlink(7, 9), zagi.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    assert len(lean.records(plain + plain)) == 2
    assert lean.records(plain + bytes(signed)) is None          # one packet it does not take: none
