"""The real autopilot process on loopback, with pymavlink as the ground station: heartbeat and
capabilities, parameters, the mission protocol and its refusals, commands, a mission flown in
lockstep, link loss, bad input, logs."""

import math
import re
import socket
import time

import pytest

from autopilot.params import ParamStore
from contract import geodesy
from contract import mission as mi
from contract.dialect import new_mavlink, zagi
from contract.flightlog import load_flight
from contract.modes import Mode, custom_mode
from contract.ports import HIL_PORT, port
from contract.tlog import read_tlog
from groundstation.client import LinkError
from stack import Stack

HOME = (47.397742, 8.545594, 488.0)


def wp(seq, n, e, h=100.0, command=mi.NAV_WAYPOINT, **kw):
    lat, lon, _ = geodesy.ned_to_geodetic(n, e, 0, HOME)
    return mi.MissionItem(seq, mi.FRAME_GLOBAL_RELATIVE_ALT_INT, command, x=int(round(lat * 1e7)),
                          y=int(round(lon * 1e7)), z=h, **kw)


@pytest.fixture
def stack(instance, tmp_path):
    s = Stack(instance, tmp_path)
    yield s
    s.close()


@pytest.fixture
def lone(instance, tmp_path):
    """The autopilot without a SITL (GCS services only)."""
    s = Stack(instance, tmp_path, sitl=False)
    yield s
    s.close()


def test_heartbeat_and_autopilot_version(lone):
    c = lone.client
    hb = c.last["HEARTBEAT"]
    assert hb.type == zagi.MAV_TYPE_FIXED_WING and hb.autopilot == zagi.MAV_AUTOPILOT_PX4   # the default
    assert hb.get_srcComponent() == 1 and hb.base_mode & 1 and hb.custom_mode == custom_mode(Mode.HOLD)
    assert c.command(zagi.MAV_CMD_REQUEST_MESSAGE, zagi.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == zagi.MAV_RESULT_ACCEPTED
    av = c.last.get("AUTOPILOT_VERSION") or c.wait(lambda m: m.get_type() == "AUTOPILOT_VERSION", 2, "AUTOPILOT_VERSION")
    for cap in (zagi.MAV_PROTOCOL_CAPABILITY_MISSION_INT, zagi.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
                zagi.MAV_PROTOCOL_CAPABILITY_COMMAND_INT, zagi.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE):
        assert av.capabilities & cap
    assert not av.capabilities & zagi.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST     # one encoding, said once
    assert av.capabilities & zagi.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    assert av.capabilities & zagi.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    # QGroundControl's PX4 plugin warns below 1.4.1 (PX4FirmwarePlugin::_handleAutopilotVersion)
    major, minor, patch = (av.flight_sw_version >> 24) & 0xFF, (av.flight_sw_version >> 16) & 0xFF, (av.flight_sw_version >> 8) & 0xFF
    assert (major, minor, patch) >= (1, 4, 1)
    assert av.vendor_id and av.product_id and av.uid == 0x5A41_4749_0000_0000 + hb.get_srcSystem()


def test_protocol_version_and_a_quiet_refusal_at_connect(lone):
    """QGroundControl asks for PROTOCOL_VERSION (and drops to MAVLink 1 when refused) and probes
    messages an autopilot may not have: those get an ACK and no WARNING STATUSTEXT."""
    c = lone.client
    n = len(c.statustexts)
    assert c.command(zagi.MAV_CMD_REQUEST_MESSAGE, zagi.MAVLINK_MSG_ID_PROTOCOL_VERSION) == zagi.MAV_RESULT_ACCEPTED
    pv = c.last.get("PROTOCOL_VERSION") or c.wait(lambda m: m.get_type() == "PROTOCOL_VERSION", 2, "its answer")
    assert pv.version == 200 and pv.min_version <= 100 and pv.max_version >= 200
    assert c.command(zagi.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1) == zagi.MAV_RESULT_ACCEPTED
    for mid in (397, zagi.MAVLINK_MSG_ID_FLIGHT_INFORMATION,                 # 397 COMPONENT_METADATA
                zagi.MAVLINK_MSG_ID_STORAGE_INFORMATION, zagi.MAVLINK_MSG_ID_CAMERA_INFORMATION):
        assert c.command(zagi.MAV_CMD_REQUEST_MESSAGE, mid) == zagi.MAV_RESULT_DENIED
    c.recv(0.3)
    assert c.statustexts[n:] == []


def test_px4_presentation_is_the_default_and_generic_is_the_flags(instance, tmp_path):
    """The autopilot presents itself as PX4 by default (QGroundControl's PX4 plugin flies it);
    ``--autopilot-type generic`` -- the flag's non-default value -- changes what HEARTBEAT says."""
    for way in ("px4", "generic"):
        (tmp_path / way).mkdir()
    s = Stack(instance, tmp_path / "px4", sitl=False)
    try:
        assert s.client.last["HEARTBEAT"].autopilot == zagi.MAV_AUTOPILOT_PX4
    finally:
        s.close()
    s = Stack(instance, tmp_path / "generic", sitl=False, ap_args=("--autopilot-type", "generic"))
    try:
        assert s.client.last["HEARTBEAT"].autopilot == zagi.MAV_AUTOPILOT_GENERIC
    finally:
        s.close()


def test_parameters_list_set_and_refusals(lone, tmp_path):
    c = lone.client
    params = c.param_list()
    table = ParamStore()
    assert set(params) == set(table.names)
    assert c.param_set("PID_H_P", 0.2) == pytest.approx(0.2)
    assert c.param_get("PID_H_P") == pytest.approx(0.2)
    with pytest.raises(LinkError, match="out of range"):
        c.param_set("PID_H_P", 50.0)
    assert c.param_get("PID_H_P") == pytest.approx(0.2)          # unchanged
    with pytest.raises(LinkError, match="unknown parameter"):
        c.param_set("NO_SUCH_PARAM", 1.0)
    with pytest.raises(LinkError, match="unknown parameter"):
        c.param_get("NO_SUCH_PARAM")


def test_mission_upload_download_clear_and_set_current(lone):
    c = lone.client
    items = [wp(0, 300, 0), mi.MissionItem(1, mi.FRAME_MISSION, mi.DO_CHANGE_SPEED, param1=0, param2=11),
             wp(2, 300, 300), wp(3, 0, 300, command=mi.NAV_LOITER_TIME, param1=10, param3=50)]
    c.upload_mission(items)
    back = c.download_mission()
    key = lambda it: (it.seq, it.frame, it.command, it.param1, it.param2, it.param3, it.x, it.y, it.z)
    assert [key(i) for i in back] == [key(i) for i in items]
    c.send(c.mav.mission_set_current_encode(c.target, 1, 2))
    cur = c.wait(lambda m: m.get_type() == "MISSION_CURRENT" and m.seq == 2, 3, "MISSION_CURRENT 2")
    assert cur.total == 4
    c.clear_mission()
    assert c.download_mission() == []


@pytest.mark.parametrize("bad,code", [
    (mi.MissionItem(1, mi.FRAME_GLOBAL_RELATIVE_ALT, 31, x=473977420, y=85455940, z=0), mi.UNSUPPORTED),
    (mi.MissionItem(1, 1, mi.NAV_WAYPOINT, x=473977420, y=85455940, z=100), mi.UNSUPPORTED_FRAME),
    (mi.MissionItem(1, mi.FRAME_GLOBAL_RELATIVE_ALT, mi.NAV_WAYPOINT, x=999_000_000, y=85455940, z=100), mi.INVALID_PARAM5_X),
    (mi.MissionItem(1, mi.FRAME_GLOBAL_RELATIVE_ALT, mi.NAV_WAYPOINT, param1=float("nan"), x=473977420, y=85455940, z=100), mi.INVALID_PARAM1),
])
def test_a_bad_item_refuses_the_upload_and_keeps_the_old_mission(lone, bad, code):
    c = lone.client
    old = [wp(0, 300, 0), wp(1, 300, 300)]
    c.upload_mission(old)
    with pytest.raises(LinkError, match=zagi.enums["MAV_MISSION_RESULT"][code].name):
        c.upload_mission([wp(0, 100, 0), bad])
    assert [i.x for i in c.download_mission()] == [i.x for i in old]
    assert any("mission upload refused" in t for t in c.statustexts)


def test_out_of_order_and_duplicate_items_are_re_requested(lone):
    c = lone.client
    items = [wp(0, 300, 0), wp(1, 300, 300), wp(2, 0, 300)]
    c.send(c.mav.mission_count_encode(c.target, 1, 3, 0))
    req = c.wait(lambda m: m.get_type() == "MISSION_REQUEST_INT", 2, "request 0")
    assert req.seq == 0
    send = lambda it: c.send(c.mav.mission_item_int_encode(c.target, 1, it.seq, it.frame, it.command, 0, 1, 0, 0, 0, 0,
                                                           it.x, it.y, it.z, 0))
    send(items[2])                                           # out of order
    assert c.wait(lambda m: m.get_type() == "MISSION_REQUEST_INT", 2, "re-request").seq == 0
    send(items[0])
    assert c.wait(lambda m: m.get_type() == "MISSION_REQUEST_INT", 2, "request 1").seq == 1
    send(items[0])                                           # duplicate
    assert c.wait(lambda m: m.get_type() == "MISSION_REQUEST_INT", 2, "re-request 1").seq == 1
    send(items[1])
    c.wait(lambda m: m.get_type() == "MISSION_REQUEST_INT" and m.seq == 2, 2, "request 2")
    send(items[2])
    ack = c.wait(lambda m: m.get_type() == "MISSION_ACK", 2, "ack")
    assert ack.type == mi.ACCEPTED and len(c.download_mission()) == 3


def test_upload_limits_and_the_timeout(lone):
    c = lone.client
    c.send(c.mav.mission_count_encode(c.target, 1, mi.MAX_ITEMS + 1, 0))
    assert c.wait(lambda m: m.get_type() == "MISSION_ACK", 2, "ack").type == mi.NO_SPACE
    c.send(c.mav.mission_count_encode(c.target, 1, 2, 0))
    # never answer: the request is repeated (1.5 s), then the upload is cancelled
    reqs = []
    t_end = time.monotonic() + 60                 # (a guard: the loop ends at the vehicle's cancel)
    ack = None
    while time.monotonic() < t_end and ack is None:
        for m in c.recv(0.1):
            if m.get_type() == "MISSION_REQUEST_INT":
                reqs.append(time.monotonic())
            elif m.get_type() == "MISSION_ACK":
                ack = m
    # the spec's 1500 ms timeout and 5 retries: the first request and 5 more, each a timeout apart
    assert ack is not None and ack.type == mi.OPERATION_CANCELLED and len(reqs) == 6
    assert all(b - a > 1.3 for a, b in zip(reqs, reqs[1:]))


def test_commands_are_acknowledged_or_refused(lone):
    c = lone.client
    assert c.command(31000) == zagi.MAV_RESULT_UNSUPPORTED
    assert c.command(zagi.MAV_CMD_MISSION_START) == zagi.MAV_RESULT_DENIED       # no mission
    assert c.command(zagi.MAV_CMD_DO_SET_MODE, 1, 1, 0) == zagi.MAV_RESULT_DENIED  # manual: not ours
    assert c.command(zagi.MAV_CMD_COMPONENT_ARM_DISARM, 2) == zagi.MAV_RESULT_DENIED   # param1 not 0/1
    assert c.command(zagi.MAV_CMD_SET_MESSAGE_INTERVAL, zagi.MAVLINK_MSG_ID_ATTITUDE, 5) == zagi.MAV_RESULT_DENIED
    # addressed to another system: no answer at all
    c.send(c.mav.command_long_encode(42, 1, zagi.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    got = [m for m in c.recv(0.5) if m.get_type() == "COMMAND_ACK"]
    assert got == []


def test_flies_a_five_waypoint_mission_in_lockstep(stack):
    c = stack.client
    items = [wp(0, 300, 0), wp(1, 300, 300), wp(2, 0, 300), wp(3, 0, 0), wp(4, 300, 0)]
    c.upload_mission(items)
    stack.wait_position()
    c.arm(True)
    c.set_mode(Mode.MISSION)                                 # AUTO.MISSION via DO_SET_MODE (PX4 encoding)
    hb = c.wait(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == custom_mode(Mode.MISSION), 5, "mission mode")
    assert hb.base_mode & 128
    c.wait(lambda m: m.get_type() == "MISSION_CURRENT" and m.mission_state == 5, 120, "mission complete")
    assert c.reached == [0, 1, 2, 3, 4]
    sys_status = c.wait(lambda m: m.get_type() == "SYS_STATUS", 5, "SYS_STATUS")
    assert sys_status.onboard_control_sensors_health & zagi.MAV_SYS_STATUS_SENSOR_GPS
    for name in ("ATTITUDE", "GLOBAL_POSITION_INT", "VFR_HUD", "WIND_COV", "ESTIMATOR_STATUS",
                 "NAV_CONTROLLER_OUTPUT", "HOME_POSITION", "EXTENDED_SYS_STATE", "ALTITUDE", "GPS_RAW_INT"):
        assert name in c.last, name
    assert c.last["VFR_HUD"].airspeed == pytest.approx(10.0, abs=1.0)
    # at exit the autopilot says where its frames' time went (scripts/bench_stack.py reads it)
    stack.close()
    line = re.search(r"zagi-autopilot: (\d+) frames; per frame: reading ([\d.]+) us, decoding ([\d.]+) us, the step "
                     r"to the reply ([\d.]+) us; after the reply the filters' slow steps ([\d.]+) us, telemetry and "
                     r"the record ([\d.]+) us", stack.log())
    assert line is not None, stack.log()[-2000:]
    frames, *phases = (float(v) for v in line.groups())
    assert frames > 1000 and all(v > 0 for v in phases)


def test_sitl_loss_marks_sensors_unhealthy_and_the_gcs_side_keeps_serving(stack):
    c = stack.client
    stack.wait_position()
    c.wait(lambda m: m.get_type() == "SYS_STATUS" and m.onboard_control_sensors_health & 1, 10, "healthy gyro")
    stack.stop_sitl()
    c.wait(lambda m: m.get_type() == "STATUSTEXT" and "SITL link lost" in m.text, 10, "link-lost text")
    s = c.wait(lambda m: m.get_type() == "SYS_STATUS", 5, "SYS_STATUS")
    assert s.onboard_control_sensors_present & 1 and not s.onboard_control_sensors_health & 1
    assert c.param_get("PID_H_P") == pytest.approx(0.1794)       # still serving


def test_gcs_heartbeat_loss_in_flight_triggers_the_failsafe(stack):
    c = stack.client
    c.param_set("FS_GCS_TIMEOUT", 1.0)
    c.param_set("FS_GCS_ENABLE", 2)
    c.upload_mission([wp(0, 2000, 0)])
    stack.wait_position()
    c.arm(True)
    c.command_ok(zagi.MAV_CMD_MISSION_START, 0, 0)
    c.recv(0.5)
    c.send_heartbeats = False
    # a stranger (another system, GCS type) keeps sending heartbeats: it commanded nothing, so it
    # must not keep the failsafe away (supervision by identity)
    from contract.endpoint import MavEndpoint
    stranger = MavEndpoint(77, 190, connect=c.vehicle)
    t_end = time.monotonic() + 10
    try:
        while time.monotonic() < t_end:
            stranger.send(stranger.mav.heartbeat_encode(zagi.MAV_TYPE_GCS, zagi.MAV_AUTOPILOT_INVALID, 0, 0, 0))
            if any(m.get_type() == "HEARTBEAT" and m.custom_mode == custom_mode(Mode.RTL) for m in c.recv(0.2)):
                break
        else:
            raise AssertionError("no RTL failsafe while a stranger sent GCS heartbeats")
    finally:
        stranger.close()
    assert any("failsafe rtl" in t for t in c.statustexts)


def test_malformed_and_nan_input_is_survived(lone, instance):
    """Garbage on the GCS port, and NaN sensors from the SITL (here: this test's socket, the first
    to send HIL frames, so the one that holds the lockstep)."""
    c = lone.client
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.sendto(b"\xfd\x09garbage" * 5, c.vehicle)                      # GCS port
        mav = new_mavlink(1, 200)
        nan = mav.hil_sensor_encode(10**12, *([float("nan")] * 13), 0x1FFF, 0).pack(mav)
        s.sendto(nan, ("127.0.0.1", port(HIL_PORT, instance)))             # HIL port, NaN sensors
        c.wait(lambda m: m.get_type() == "STATUSTEXT" and "non-finite" in m.text, 5, "NaN report")
    finally:
        s.close()
    assert c.param_get("PID_H_P") == pytest.approx(0.1794), lone.log()
    att = c.last.get("ATTITUDE") or c.wait(lambda m: m.get_type() == "ATTITUDE", 5, "attitude")
    assert all(math.isfinite(v) for v in (att.roll, att.pitch, att.yaw))


def test_hil_frames_from_a_stranger_or_from_the_past_are_not_flown(stack, instance):
    """Only the SITL that holds the lockstep is flown: a third process's HIL frames, and old frames
    replayed, are dropped (a replay used to be stepped on and crashed the aircraft twice)."""
    c = stack.client
    stack.wait_position()
    c.param_get("PID_H_P")
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = new_mavlink(1, 200)
    try:
        for k in range(30):                                                 # plausible, but a stranger's
            frame = mav.hil_sensor_encode(10_000 * k, *([0.0] * 13), 0x1FFF, 0).pack(mav)
            s.sendto(frame, ("127.0.0.1", port(HIL_PORT, instance)))
    finally:
        s.close()
    t0 = c.wait(lambda m: m.get_type() == "ATTITUDE", 5, "attitude").time_boot_ms
    c.recv(1.0)
    t1 = c.wait(lambda m: m.get_type() == "ATTITUDE", 5, "attitude").time_boot_ms
    assert t1 > t0 and stack.ap.poll() is None                 # the SITL's clock went on, unbroken
    texts = " ".join(c.statustexts)
    assert "went backwards" not in texts and "new SITL" not in texts       # the old code stepped on them


def test_tlog_and_flight_record_are_written(instance, tmp_path):
    s = Stack(instance, tmp_path)
    try:
        s.wait_position()
        s.client.param_list()
        # 2 s of the SITL's time, not of the wall clock: the record then has 20 control steps
        # however loaded the machine is
        s.client.wait(lambda m: m.get_type() == "ATTITUDE" and m.time_boot_ms >= 2000, 30, "2 s of flight")
    finally:
        s.close()
    msgs = [m.get_type() for _, m in read_tlog(tmp_path / "gcs.tlog")]
    assert "HEARTBEAT" in msgs and "PARAM_VALUE" in msgs and "PARAM_REQUEST_LIST" in msgs
    flight = load_flight(tmp_path / "flight.ulg")        # ULog, read back by PX4's pyulog
    assert len(flight["t"]) > 10 and (flight["t"][1:] > flight["t"][:-1]).all()


def test_extreme_but_finite_hil_frames_do_not_end_the_autopilot(lone, instance):
    """Every float at 3.4e38 (finite, so it passes the NaN check) used to end the process in an
    encoder (struct.error packing GLOBAL_POSITION_INT); every field is now clamped to its wire type.
    This test's socket is the SITL here (the first to send HIL frames holds the lockstep)."""
    c = lone.client
    c.param_get("PID_H_P")
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = new_mavlink(1, 200)
    try:
        for k in range(40):
            usec = 10 ** 12 + k * 10_000
            frame = (mav.hil_sensor_encode(usec, *([3.4e38] * 13), 0x1FFF, 0).pack(mav)
                     + mav.hil_gps_encode(usec, 3, 900_000_000, 1_800_000_000, 2 ** 31 - 1, 65535, 65535, 65535,
                                          32767, 32767, 32767, 65535, 255, 0, 0).pack(mav))
            s.sendto(frame, ("127.0.0.1", port(HIL_PORT, instance)))
            time.sleep(0.01)
        replies = 0
        s.settimeout(0.5)
        try:
            while True:
                s.recv(65535)
                replies += 1
        except socket.timeout:
            pass
    finally:
        s.close()
    c.recv(1.0)
    assert replies >= 30, lone.log()                          # stepped and answered in lockstep
    assert lone.ap.poll() is None, lone.log()
    assert c.param_get("PID_H_P") == pytest.approx(0.1794), lone.log()
    assert "GLOBAL_POSITION_INT" in c.last or c.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT", 3, "position")


@pytest.mark.parametrize("main,sub,name", [(1, 0, "Manual"), (7, 0, "Stabilized"), (2, 0, "Altitude"),
                                           (3, 0, "Position"), (5, 0, "Acro"), (4, 6, "Land")])
def test_every_px4_mode_the_menu_offers_is_flown_or_refused_with_a_reason(lone, main, sub, name):
    """QGroundControl's PX4 fixed-wing menu: a mode this autopilot does not fly is answered, by
    COMMAND_ACK DENIED and a STATUSTEXT naming it (DO_SET_MODE), or by the STATUSTEXT (SET_MODE,
    which has no ACK); they used to be ignored in silence."""
    c = lone.client
    n = len(c.statustexts)
    assert c.command(zagi.MAV_CMD_DO_SET_MODE, 1, main, sub) == zagi.MAV_RESULT_DENIED
    c.recv(0.2)
    assert any(f"mode {name}" in t for t in c.statustexts[n:]), c.statustexts[n:]
    n = len(c.statustexts)
    c.send(c.mav.set_mode_encode(c.target, 1, (main << 16) | (sub << 24)))
    c.wait(lambda m: m.get_type() == "STATUSTEXT" and f"mode {name}" in m.text, 2, "the refusal of SET_MODE")


def test_inject_failure_through_the_autopilot_needs_sys_failure_en_and_reaches_the_sitl(stack):
    """MAV_CMD_INJECT_FAILURE sent to the autopilot (what MAVSDK's Failure plugin and QGC's
    console do): DENIED with a STATUSTEXT naming SYS_FAILURE_EN while it is 0; at 1 forwarded to
    the SITL, whose ACK and STATUSTEXT come back; a fault the SITL refuses is refused here too."""
    c = stack.client
    stack.wait_position(30)
    n = len(c.statustexts)
    assert c.command(zagi.MAV_CMD_INJECT_FAILURE, zagi.FAILURE_UNIT_SENSOR_AIRSPEED, zagi.FAILURE_TYPE_STUCK, 1) \
        == zagi.MAV_RESULT_DENIED
    c.recv(0.2)
    assert any("SYS_FAILURE_EN" in t for t in c.statustexts[n:])
    c.param_set("SYS_FAILURE_EN", 1)
    assert c.command(zagi.MAV_CMD_INJECT_FAILURE, zagi.FAILURE_UNIT_SENSOR_AIRSPEED, zagi.FAILURE_TYPE_STUCK, 1,
                     timeout=3.0) == zagi.MAV_RESULT_ACCEPTED
    c.recv(0.5)
    assert any(t.startswith("SITL: fault injected: airspeed1") for t in c.statustexts), c.statustexts[-5:]
    assert c.command(zagi.MAV_CMD_INJECT_FAILURE, zagi.FAILURE_UNIT_SENSOR_AIRSPEED, zagi.FAILURE_TYPE_STUCK, 9,
                     timeout=3.0) == zagi.MAV_RESULT_DENIED                    # no airspeed sensor 9
    assert c.command(zagi.MAV_CMD_INJECT_FAILURE, zagi.FAILURE_UNIT_SENSOR_AIRSPEED, zagi.FAILURE_TYPE_OK, 0,
                     timeout=3.0) == zagi.MAV_RESULT_ACCEPTED
