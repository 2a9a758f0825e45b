"""The real zagi-sitl process on loopback: rates, lockstep, bad datagrams, determinism, the
world endpoint (fault commands, truth stream). Driven step by step, so no test depends on how
fast this machine is."""

import hashlib
import math
import socket
import subprocess
import sys
import time

import pytest

from contract.channels import mix
from contract.dialect import new_mavlink, zagi
from contract.faults import FailureType, Kind, Unit, encode_kind_axis
from contract.ports import vehicle_sysid
from hil_peer import HilPeer, WorldClient, finish, start_sitl
from zagi_airframe import trim

TR = trim(10.0)
LIM = 0.5235988
TRIM_CH = [*mix(TR.elevator / LIM, 0.0), 0.0, TR.throttle]
HIL_SENSOR, HIL_GPS = zagi.MAVLINK_MSG_ID_HIL_SENSOR, zagi.MAVLINK_MSG_ID_HIL_GPS
AIR, ATT = zagi.MAVLINK_MSG_ID_ZAGI_AIR_DATA, zagi.MAVLINK_MSG_ID_ZAGI_ATTITUDE_UNIT


@pytest.fixture
def peer(instance):
    p = HilPeer(instance)
    yield p
    p.close()


def fly(peer, n, channels=TRIM_CH):
    """Answer n HIL_SENSOR; returns the list of (sensor, messages) per step."""
    return [peer.step(channels) for _ in range(n)]


def test_rates_units_and_fields(instance, peer):
    proc = start_sitl(instance, "--duration", 3, "--seed", 1)
    steps = fly(peer, 300)
    rc, summary, err = finish(proc)
    assert rc == 0, err
    times = [s.time_usec for s, _ in steps]
    assert times == [10_000 * i for i in range(300)]                 # 100 Hz of simulation time
    msgs = [m for _, ms in steps for m in ms]
    gps = [m for m in msgs if m.get_msgId() == HIL_GPS]
    assert [g.time_usec for g in gps] == [200_000 * i for i in range(15)]     # 5 Hz
    assert sum(m.get_msgId() == AIR for m in msgs) == 300 and sum(m.get_msgId() == ATT for m in msgs) == 300
    s = steps[0][0]
    assert s.fields_updated == 0x1FFF and s.id == 0
    assert s.zacc == pytest.approx(-9.81 * math.cos(TR.theta), abs=0.2)        # m/s^2
    assert 900 < s.abs_pressure < 1013.25                                       # hPa
    assert s.diff_pressure == pytest.approx(0.5 * 1.2682 * 100 / 100, rel=0.1)  # hPa
    g = gps[0]
    assert g.fix_type == 3 and abs(g.lat - 473977420) < 2000 and g.alt == pytest.approx(588_000, abs=30_000)
    assert g.vel < 50 and g.eph > 0                     # frame 0: still held at trim (wind tunnel)
    assert gps[5].vel == pytest.approx(1000, abs=30)     # 1 s later: flying at 10 m/s
    assert summary["link"]["replies"] == 300 and summary["lockstep"] is True
    assert summary["sim_time"] == pytest.approx(3.0)


def test_lockstep_waits_for_the_reply(instance, peer):
    proc = start_sitl(instance, "--duration", 2)
    fly(peer, 50)
    # stop answering: the SITL must not advance; it resends the same frame every 0.5 s
    seen = []
    t_end = time.monotonic() + 1.3
    while time.monotonic() < t_end:
        try:
            for m in peer.receive(timeout=0.5):
                if m.get_msgId() == HIL_SENSOR:
                    seen.append(m.time_usec)
        except TimeoutError:
            pass
    assert seen and set(seen) == {50 * 10_000}
    peer.reply(50 * 10_000, TRIM_CH)                 # answer the waiting frame
    # a resend of frame 50 may already be on its way: skip it without answering it again
    while True:
        sensors = [m for m in peer.receive() if m.get_msgId() == HIL_SENSOR]
        if sensors and sensors[0].time_usec != 50 * 10_000:
            break
    peer.reply(sensors[0].time_usec, TRIM_CH)
    steps = [(sensors[0], [])] + fly(peer, 148)
    assert steps[0][0].time_usec == 51 * 10_000 and steps[-1][0].time_usec == 199 * 10_000
    rc, summary, _ = finish(proc)
    assert rc == 0 and summary["link"]["resent"] >= 2


def test_bad_datagrams_are_counted_and_dropped(instance, peer):
    proc = start_sitl(instance, "--duration", 1)
    s, _ = peer.step(TRIM_CH)
    s, _ = peer.step(TRIM_CH)
    mav = new_mavlink(1, 1)
    good = mav.hil_actuator_controls_encode(s.time_usec + 10_000, [0.1] * 16, 128, 1).pack(mav)
    peer.send_raw(b"\x00garbage that is not mavlink\xff" * 3)       # foreign bytes
    peer.send_raw(good[:20])                                         # truncated
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    peer.send_raw(bytes(bad_crc))                                    # CRC error
    peer.send_raw(mav.heartbeat_encode(1, 0, 0, 0, 0).pack(mav))      # a message not for this link
    nan = mav.hil_actuator_controls_encode(s.time_usec + 10_000, [float("nan")] * 16, 128, 1).pack(mav)
    # next frame: answer it with NaN controls first (rejected, last valid command holds) ...
    sensor = None
    while sensor is None:
        for m in peer.receive():
            if m.get_msgId() == HIL_SENSOR:
                sensor = m
    peer.send_raw(nan)
    steps = fly(peer, 97)
    rc, summary, err = finish(proc)
    assert rc == 0, err
    link = summary["link"]
    assert link["bad"] >= 3 and link["foreign"] >= 1 and link["rejected"] == 1
    assert steps[-1][0].time_usec == 99 * 10_000          # it kept going
    assert "rejected NaN/inf actuator command" in err


def _stream(instance, seed, n=300):
    peer = HilPeer(instance)
    proc = start_sitl(instance, "--duration", n / 100, "--seed", seed, "--turbulence", "light")
    try:
        fly(peer, n, [c * 1.02 for c in TRIM_CH])
        finish(proc)
        return hashlib.sha256(b"".join(peer.raw)).hexdigest()
    finally:
        peer.close()


def test_same_seed_gives_a_byte_identical_stream(instance):
    a = _stream(instance, 7)
    b = _stream(instance, 7)
    c = _stream(instance, 8)
    assert a == b and a != c


def test_world_endpoint_faults_and_truth(instance, peer):
    proc = start_sitl(instance, "--duration", 20, "--sensors", "ideal", "--truth-rate", 50)
    world = WorldClient(instance)
    try:
        fly(peer, 5)
        world.heartbeat()
        fly(peer, 20)
        # ZAGI_FAULT_STATUS comes at 1 Hz of simulation time: the first after the subscription
        # within a simulated second of it (on a loaded machine the heartbeats may land after
        # the first tick: fly on until it has come, not a fixed 0.2 s)
        for _ in range(150):
            world.poll()
            if world.of_type("ZAGI_FAULT_STATUS"):
                break
            fly(peer, 1)
        before = [m.pitch for _, ms in fly(peer, 5) for m in ms if m.get_msgId() == ATT][-1]
        world.poll()
        assert world.of_type("HIL_STATE_QUATERNION") and world.of_type("ZAGI_WORLD_STATE")
        assert world.of_type("HEARTBEAT")[0].get_srcComponent() == 200
        empty = world.of_type("ZAGI_FAULT_STATUS")[-1]
        assert empty.count == 0
        # attitude-unit pitch bias 0.2 rad
        world.inject(float(Unit.ATTITUDE), float(FailureType.WRONG), 1, 0,
                     encode_kind_axis(Kind.BIAS, 2), 0.2, 0)
        pitch = []
        for _ in range(40):
            s, msgs = peer.step(TRIM_CH)
            pitch += [m.pitch for m in msgs if m.get_msgId() == ATT]
        world.poll()
        acks = world.of_type("COMMAND_ACK")
        assert acks and acks[-1].command == 420 and acks[-1].result == zagi.MAV_RESULT_ACCEPTED
        assert pitch[-1] - before == pytest.approx(0.2, abs=0.02)
        listed = [m for m in world.of_type("ZAGI_FAULT_STATUS") if m.count == 1]
        assert listed and listed[-1].unit == 202 and listed[-1].kind == 1 and listed[-1].axis == 2
        # FAILURE_TYPE OK clears it
        world.inject(float(Unit.ATTITUDE), float(FailureType.OK), 0)
        pitch = []
        for _ in range(40):
            s, msgs = peer.step(TRIM_CH)
            pitch += [m.pitch for m in msgs if m.get_msgId() == ATT]
        assert pitch[-1] == pytest.approx(before, abs=0.05)
        # refused: instance out of range (DENIED + STATUSTEXT), unknown command (UNSUPPORTED),
        # another system's command (no answer at all)
        world.poll()
        assert (420, zagi.MAV_RESULT_ACCEPTED) == tuple((a.command, a.result) for a in world.of_type("COMMAND_ACK"))[-1]
        world.messages.clear()
        world.inject(float(Unit.AOA), float(FailureType.WRONG), 7)
        world.send(world.mav.command_long_encode(vehicle_sysid(instance), 200, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        world.inject(float(Unit.AOA), float(FailureType.WRONG), 1, target=(42, 200))
        fly(peer, 30)
        world.poll()
        results = [(a.command, a.result) for a in world.of_type("COMMAND_ACK")]
        assert (420, zagi.MAV_RESULT_DENIED) in results and (400, zagi.MAV_RESULT_UNSUPPORTED) in results
        assert len(results) == 2
        texts = "".join(m.text for m in world.of_type("STATUSTEXT"))
        assert "instance 7 not in 0..3" in texts
        world.send_raw(b"\x01\x02 not mavlink")
        fly(peer, 10)
    finally:
        world.close()
        proc.terminate()
        rc, summary, _ = finish(proc)
    assert summary is not None and summary["world_bad_datagrams"] >= 1


def test_realtime_paces_to_the_wall_clock(instance, peer):
    proc = start_sitl(instance, "--realtime", "--speedup", 10, "--duration", 1)
    n = 0
    try:
        while True:
            for m in peer.receive(timeout=5):
                if m.get_msgId() == HIL_SENSOR:
                    n += 1
                    peer.reply(m.time_usec, TRIM_CH)
    except (TimeoutError, OSError):
        pass
    rc, summary, _ = finish(proc)
    assert rc == 0 and n == 100
    assert summary["wall_time"] >= 0.09          # 1 s at 10x cannot take less than 0.1 s


def test_sitl_free_wheels_before_the_autopilot_answers(instance, peer):
    proc = start_sitl(instance, "--duration", 0.1)
    # never answer: frames keep coming, slowly (0.1 s of wall clock each), and the process ends
    times = []
    try:
        while True:
            # the first frame waits for the process to start (slow on a loaded machine), the next
            # ones come 0.1 s apart until the SITL ends
            for m in peer.receive(timeout=3 if times else 60):
                if m.get_msgId() == HIL_SENSOR:
                    times.append(m.time_usec)
    except (TimeoutError, OSError):
        pass
    rc, summary, _ = finish(proc)
    assert rc == 0 and summary["lockstep"] is False
    assert times == sorted(set(times)) and len(times) == 10


def test_port_in_use_is_a_clear_error(instance):
    import socket
    from contract.ports import WORLD_PORT, port
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port(WORLD_PORT, instance)))
    try:
        p = subprocess.run([sys.executable, "-m", "sitl.cli", "run", "--instance", str(instance),
                            "--duration", "0.1"], capture_output=True, text=True, timeout=30)
    finally:
        s.close()
    assert p.returncode == 2 and "try --instance N" in p.stderr


def test_only_its_autopilot_commands_the_aircraft(instance, peer):
    """A third process that answers the SITL's frames first is not flown (it used to be, on 192 of
    3,722 frames): the SITL takes HIL_ACTUATOR_CONTROLS from the autopilot's port only."""
    proc = start_sitl(instance, "--duration", 0.5)
    s, _ = peer.step(TRIM_CH)
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = new_mavlink(1, 1)
    try:
        sensor = None
        while sensor is None:
            for m in peer.receive():
                if m.get_msgId() == HIL_SENSOR:
                    sensor = m
        for _ in range(5):                          # full throttle, before the autopilot answers
            stranger.sendto(mav.hil_actuator_controls_encode(sensor.time_usec, [1.0] * 16, 128, 1).pack(mav),
                            peer.addr)
        time.sleep(0.05)
        peer.reply(sensor.time_usec, TRIM_CH)
        fly(peer, 48)
    finally:
        stranger.close()
    rc, summary, err = finish(proc)
    assert rc == 0, err
    assert summary["link"]["foreign"] >= 5 and summary["link"]["replies"] == 50
