"""MAVLink 2 signing: what the key file means, what the endpoint lets through, and the real
processes refusing every unsigned or wrongly signed write while unsigned reads still work."""

import hashlib
import time

import pytest

from contract.dialect import zagi
from contract.endpoint import MavEndpoint
from contract.ports import AUTOPILOT_GCS_PORT, HOST, WORLD_PORT, port, vehicle_sysid
from contract.signing import SigningError, key_from_text, load_key, save_key
from groundstation.client import GcsClient

KEY = hashlib.sha256(b"zagi test key").digest()
OTHER = hashlib.sha256(b"not the key").digest()


def test_a_key_file_holds_hex_or_a_passphrase_like_mavproxy(tmp_path):
    assert key_from_text("ab" * 32) == bytes([0xAB]) * 32
    assert key_from_text("  my secret \n") == hashlib.sha256(b"my secret").digest()   # MAVProxy 'signing setup'
    f = tmp_path / "k"
    save_key(f, KEY)
    assert load_key(f) == KEY and (f.stat().st_mode & 0o777) == 0o600
    f.write_text("\n")
    with pytest.raises(SigningError, match=str(f)):
        load_key(f)
    with pytest.raises(SigningError, match="cannot read"):
        load_key(tmp_path / "missing")


def _pair(key_rx, key_tx):
    rx = MavEndpoint(1, 1)
    rx.set_signing(key_rx)
    tx = MavEndpoint(255, 190, connect=rx.address)
    tx.set_signing(key_tx)
    return rx, tx


def _got(rx, wait: float = 2.0):
    """What ``rx`` has been given: the first datagram's messages (waiting up to ``wait`` s for
    one: a loaded machine delays loopback delivery), or nothing if none came in that time."""
    end = time.monotonic() + wait
    while True:
        got = [m.get_type() for m, _ in rx.receive()]
        if got or time.monotonic() > end:
            return got
        time.sleep(0.005)


def test_the_endpoint_passes_signed_messages_and_unsigned_reads_and_holds_back_unsigned_writes():
    rx, tx = _pair(KEY, KEY)
    arm = tx.mav.command_long_encode(1, 1, zagi.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    tx.send(arm)
    assert _got(rx) == ["COMMAND_LONG"] and rx.unsigned == 0
    for key in (None, OTHER):                                  # unsigned, and signed with another key
        tx.set_signing(key)
        tx.send(arm)
        tx.send(tx.mav.param_request_list_encode(1, 1))        # a read: fine unsigned
        assert _got(rx) == ["PARAM_REQUEST_LIST"]
        assert [m.get_type() for m, _ in rx.take_refused()] == ["COMMAND_LONG"]
    assert rx.unsigned == 2
    rx.close(), tx.close()


def test_a_replayed_signed_packet_is_refused_and_a_forged_future_timestamp_locks_nobody_out():
    rx, tx = _pair(KEY, KEY)
    data = tx.pack(tx.mav.param_set_encode(1, 1, b"PID_H_P", 0.1, 9))
    tx.send_bytes(data)
    assert _got(rx) == ["PARAM_SET"]
    tx.send_bytes(data)                                        # the same bytes again: an old timestamp
    assert _got(rx, 0.3) == [] and rx.unsigned == 1
    # a forger signs with a wrong key and a timestamp far in the future on the real sender's stream
    forger = MavEndpoint(255, 190, connect=rx.address)
    forger.set_signing(OTHER, link_id=0)
    forger.mav.signing.timestamp = 2 ** 47
    forger.send(forger.mav.param_set_encode(1, 1, b"PID_H_P", 9.0, 9))
    assert _got(rx, 0.3) == []
    tx.send(tx.mav.param_set_encode(1, 1, b"PID_H_P", 0.2, 9))   # the real sender still gets through
    assert _got(rx) == ["PARAM_SET"]
    for e in (rx, tx, forger):
        e.close()


@pytest.fixture
def signed_stack(instance, tmp_path):
    from stack import Stack
    keyfile = tmp_path / "key"
    save_key(keyfile, KEY)
    st = Stack(instance, tmp_path, sitl_args=["--signing-key", keyfile], ap_args=["--signing-key", keyfile])
    signed = GcsClient(connect=(HOST, port(AUTOPILOT_GCS_PORT, instance)), signing_key=KEY)
    signed.wait_heartbeat(20)
    yield st, signed
    signed.close()
    st.close()


def _ack(c, cmd, timeout=3.0):
    return c.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd, timeout, f"ack of {cmd}").result


def test_with_signing_on_unsigned_and_wrongly_signed_writes_are_refused_and_signed_ones_work(signed_stack, instance):
    st, signed = signed_stack
    st.wait_position(30)                                       # the signed HIL link flies
    before = signed.param_get("PID_H_P")
    for key in (None, OTHER):
        c = GcsClient(connect=(HOST, port(AUTOPILOT_GCS_PORT, instance)), signing_key=key)
        try:
            c.wait_heartbeat(10)
            for cmd, p in ((zagi.MAV_CMD_COMPONENT_ARM_DISARM, (1,)), (zagi.MAV_CMD_COMPONENT_ARM_DISARM, (0,)),
                           (zagi.MAV_CMD_DO_SET_MODE, (1, 4 << 16)), (zagi.MAV_CMD_NAV_RETURN_TO_LAUNCH, ())):
                c.send(c.mav.command_long_encode(c.target, 1, cmd, 0, *p, *[0] * (7 - len(p))))
                assert _ack(c, cmd) == zagi.MAV_RESULT_DENIED
            c.send(c.mav.param_set_encode(c.target, 1, b"PID_H_P", before + 0.01, zagi.MAV_PARAM_TYPE_REAL32))
            c.send(c.mav.mission_count_encode(c.target, 1, 3, 0))
            ack = c.wait(lambda m: m.get_type() == "MISSION_ACK", 3.0, "mission ack")
            assert ack.type == zagi.MAV_MISSION_DENIED
            assert any("not validly signed" in t for t in c.statustexts)
            assert c.param_get("PID_H_P") == pytest.approx(before)   # an unsigned read still works
        finally:
            c.close()
        # faults on the SITL's world endpoint need the signature too
        w = MavEndpoint(255, 190, connect=(HOST, port(WORLD_PORT, instance)))
        w.set_signing(key, require=False)
        w.send(w.mav.command_long_encode(vehicle_sysid(instance), 200, zagi.MAV_CMD_INJECT_FAILURE, 0, zagi.FAILURE_UNIT_SENSOR_GYRO,
                                         zagi.FAILURE_TYPE_OFF, 0, 0, 0, 0, 0))
        deadline = time.monotonic() + 3
        result = None
        while result is None and time.monotonic() < deadline:
            for m, _ in w.receive(0.1):
                if m.get_type() == "COMMAND_ACK":
                    result = m.result
        w.close()
        assert result == zagi.MAV_RESULT_DENIED
    signed.recv(0.5)                                            # what queued up meanwhile
    signed.param_set("PID_H_P", before + 0.01, timeout=5)                # the signed client is obeyed
    assert signed.param_get("PID_H_P") == pytest.approx(before + 0.01, abs=1e-6)
    assert "internal error" not in st.log()


def test_setup_signing_is_refused_unless_the_operator_allowed_it(instance, tmp_path):
    """Without --signing-key a stranger's SETUP_SIGNING would lock every ground station out (the
    fuzzer found it): refused, and commands still work unsigned."""
    from stack import Stack
    st = Stack(instance, tmp_path, sitl=False)
    c = GcsClient(connect=(HOST, port(AUTOPILOT_GCS_PORT, instance)))
    try:
        c.wait_heartbeat(20)
        c.send(c.mav.setup_signing_encode(c.target, 1, list(KEY), 0))
        c.wait(lambda m: m.get_type() == "STATUSTEXT" and "SETUP_SIGNING refused" in m.text, 3.0, "the refusal")
        assert c.param_set("NAV_LOITER_RAD", 65.0, timeout=3) == 65.0
    finally:
        c.close()
        st.close()


def test_setup_signing_turns_signing_on_and_saves_the_key(instance, tmp_path):
    from stack import Stack
    keyfile = tmp_path / "key"                                  # does not exist yet: signing starts off
    st = Stack(instance, tmp_path, sitl=False, ap_args=["--signing-key", keyfile])
    c = GcsClient(connect=(HOST, port(AUTOPILOT_GCS_PORT, instance)))
    try:
        c.wait_heartbeat(20)
        c.send(c.mav.setup_signing_encode(c.target, 1, list(KEY), 0))
        c.wait(lambda m: m.get_type() == "STATUSTEXT" and "signing on" in m.text, 3.0, "signing on")
        assert load_key(keyfile) == KEY
        c.send(c.mav.command_long_encode(c.target, 1, zagi.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
        assert _ack(c, zagi.MAV_CMD_COMPONENT_ARM_DISARM) == zagi.MAV_RESULT_DENIED
        c.link.set_signing(KEY, link_id=1, require=False)                     # now sign: obeyed, and signing off works
        c.send(c.mav.setup_signing_encode(c.target, 1, [0] * 32, 0))
        c.wait(lambda m: m.get_type() == "STATUSTEXT" and "signing off" in m.text, 3.0, "signing off")
        assert not keyfile.exists()
    finally:
        c.close()
        st.close()


def test_zagi_gcs_signs_with_its_key_and_is_told_why_without_it(instance, tmp_path):
    import subprocess
    import sys
    from stack import Stack
    keyfile = tmp_path / "key"
    keyfile.write_text("correct horse battery staple\n")        # a passphrase, as MAVProxy takes it
    st = Stack(instance, tmp_path, sitl=False, ap_args=["--signing-key", keyfile])
    gcs = [sys.executable, "-m", "groundstation.cli", "--instance", str(instance), "--gcs",
           f"udpout:{HOST}:{port(AUTOPILOT_GCS_PORT, instance)}"]
    try:
        p = subprocess.run(gcs + ["param", "set", "NAV_LOITER_RAD", "70"], capture_output=True, text=True, timeout=60)
        assert p.returncode == 1 and "not validly signed" in p.stderr
        p = subprocess.run(gcs + ["--signing-key", str(keyfile), "param", "set", "NAV_LOITER_RAD", "70"],
                           capture_output=True, text=True, timeout=60)
        assert p.returncode == 0, p.stderr
        p = subprocess.run(gcs + ["param", "get", "NAV_LOITER_RAD"], capture_output=True, text=True, timeout=60)
        assert p.returncode == 0 and "70" in p.stdout                # an unsigned read works
    finally:
        st.close()
