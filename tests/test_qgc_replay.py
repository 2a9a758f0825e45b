"""A replay of what QGroundControl sends, read from its source (mavlink/qgroundcontrol), decoded
the way QGroundControl decodes it -- with pymavlink's own ``common`` dialect, not the project's:

- connect (src/Vehicle/InitialConnectStateMachine.cc): REQUEST_MESSAGE AUTOPILOT_VERSION, then
  PROTOCOL_VERSION, COMPONENT_METADATA / COMPONENT_INFORMATION (ComponentInformationManager),
  AVAILABLE_MODES (StandardModes), PARAM_REQUEST_LIST (ParameterManager), then the mission, the
  geofence and the rally points downloaded (PlanManager, one mission_type each), HOME_POSITION;
- fly (src/FirmwarePlugin/PX4/PX4FirmwarePlugin.cc): a .plan uploaded without a home item
  (sendHomePositionToVehicle is false for PX4), fence and rally by their mission types; startMission =
  DO_SET_MODE Mission, then arm; pauseVehicle = DO_REPOSITION(-1, CHANGE_MODE, 0, NaN x4);
  guidedModeChangeAltitude = the pause, then DO_REPOSITION with only the AMSL altitude; resume =
  Mission again; guidedModeRTL / guidedModeLand = DO_SET_MODE Return / Land.

QGroundControl's rules, as its source has them: a parameter's value is the float field's four
bytes read as the parameter's type (ParameterManager, PARAM_ENCODE_BYTEWISE, which PX4
advertises); PX4's custom_mode is {uint16 reserved; uint8 main_mode; uint8 sub_mode}
(px4_custom_mode.h, PX4FirmwarePlugin). Each request is expected to get the answer PX4 gives:
REQUEST_MESSAGE of a message the vehicle does not send is DENIED (mavlink_receiver.cpp,
handle_request_message_command), the others ACCEPTED with the message sent.

Against ``zagi-autopilot`` with no flags (the PX4 flavour) and its SITL: nothing at connect is a
WARNING, the plan reads back item for item, and the flight ends landed and disarmed.
"""

import json
import math
import socket
import struct
import threading
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mav

from autopilot.params import ParamStore
from contract.geodesy import DEFAULT_HOME
from contract.ports import AUTOPILOT_GCS_PORT, HOST, port
from stack import Stack

PLAN = Path(__file__).with_name("data") / "qgc_fixed_wing.plan"
NAN = math.nan
CHANGE_MODE = 1                                   # MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
# px4_custom_mode.h: PX4_CUSTOM_MAIN_MODE_AUTO and its sub modes
PX4_AUTO, PX4_LOITER, PX4_MISSION, PX4_RTL, PX4_LAND = 4, 3, 4, 5, 6
SIM_LIMIT = 900.0                                 # s of simulated flight the whole sequence may take
WALL_GUARD = 600.0                                # wall-clock s for any one wait: far above it


class ProtocolVersion:
    """PROTOCOL_VERSION (300), which pymavlink's dialects leave out (work in progress in MAVLink's
    minimal.xml; QGroundControl has it): its fields as minimal.xml orders them on the wire
    (version, min_version, max_version: uint16; the hashes after), trailing zeros cut (MAVLink 2)."""

    def __init__(self, frame: bytes):
        payload = frame[10:10 + frame[1]].ljust(22, b"\0")
        self.version, self.min_version, self.max_version = struct.unpack("<HHH", payload[:6])
        self._sys, self._comp = frame[5], frame[6]

    def get_type(self):
        return "PROTOCOL_VERSION"

    def get_srcSystem(self):
        return self._sys

    def get_srcComponent(self):
        return self._comp


class Qgc:
    """A ground station as small as QGroundControl's wire behaviour: HEARTBEAT at 1 Hz, every
    message the vehicle sends decoded by pymavlink's common dialect on a reader thread."""

    def __init__(self, address):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.settimeout(0.2)
        self.address = address
        self.mav = mav.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.decoder = mav.MAVLink(None)
        self.decoder.robust_parsing = True
        self.msgs, self.new = [], threading.Condition()
        self.sysid = None                 # the vehicle's, from its first HEARTBEAT (QGC's rule too)
        self.running = True
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()
        self.beat = threading.Thread(target=self._heartbeat, daemon=True)
        self.beat.start()

    def _read(self):
        while self.running:
            try:
                data = self.sock.recv(65536)
            except OSError:
                continue
            got = [ProtocolVersion(bytes(m.get_msgbuf())) if m.get_type() == "UNKNOWN_300" else m
                   for m in (self.decoder.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]
            for m in got:
                if self.sysid is None and m.get_type() == "HEARTBEAT" and m.autopilot != mav.MAV_AUTOPILOT_INVALID:
                    self.sysid = m.get_srcSystem()
            with self.new:
                self.msgs.extend(got)
                self.new.notify_all()

    def _heartbeat(self):
        while self.running:
            self.send(self.mav.heartbeat_encode(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0))
            time.sleep(1.0)

    def send(self, msg):
        self.sock.sendto(msg.pack(self.mav), self.address)

    def mark(self) -> int:
        with self.new:
            return len(self.msgs)

    def wait(self, pred, what, since=None, timeout=WALL_GUARD):
        """The first message from ``since`` (an index, default now) that ``pred`` accepts."""
        i = self.mark() if since is None else since
        t_end = time.monotonic() + timeout
        with self.new:
            while True:
                while i < len(self.msgs):
                    m = self.msgs[i]
                    i += 1
                    if m.get_srcSystem() == self.sysid and pred(m):
                        self.at = i                 # where the next wait may start
                        return m
                left = t_end - time.monotonic()
                assert left > 0, f"no {what} in {timeout:.0f} s"
                self.new.wait(min(left, 0.5))

    def of(self, name):
        with self.new:
            return [m for m in self.msgs if m.get_type() == name and m.get_srcSystem() == self.sysid]

    def command(self, cmd, *params, retries=3):
        """COMMAND_LONG to the vehicle's autopilot and its COMMAND_ACK's result (QGC resends on silence)."""
        p = (list(params) + [0.0] * 7)[:7]
        for attempt in range(retries):
            n = self.mark()
            self.send(self.mav.command_long_encode(self.sysid, 1, cmd, attempt, *p))
            try:
                return self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd,
                                 f"COMMAND_ACK {cmd}", n, timeout=10.0).result
            except AssertionError:
                continue
        raise AssertionError(f"command {cmd}: no COMMAND_ACK after {retries} tries")

    def params(self) -> dict:
        """PARAM_REQUEST_LIST; each PARAM_VALUE decoded bytewise by its type, as QGC does."""
        n = self.mark()
        self.send(self.mav.param_request_list_encode(self.sysid, 1))
        first = self.wait(lambda m: m.get_type() == "PARAM_VALUE", "PARAM_VALUE", n, timeout=10.0)
        t_end = time.monotonic() + 30.0
        while time.monotonic() < t_end:
            got = {m.param_id: m for m in self.of("PARAM_VALUE")}
            if len(got) >= first.param_count:
                break
            time.sleep(0.2)
        out = {}
        for name, m in got.items():
            raw = struct.pack("<f", m.param_value)
            out[name] = {mav.MAV_PARAM_TYPE_INT32: lambda b: struct.unpack("<i", b)[0],
                         mav.MAV_PARAM_TYPE_UINT8: lambda b: b[0],
                         mav.MAV_PARAM_TYPE_INT8: lambda b: struct.unpack("<b", b[:1])[0],
                         mav.MAV_PARAM_TYPE_UINT16: lambda b: struct.unpack("<H", b[:2])[0],
                         mav.MAV_PARAM_TYPE_INT16: lambda b: struct.unpack("<h", b[:2])[0],
                         mav.MAV_PARAM_TYPE_UINT32: lambda b: struct.unpack("<I", b)[0],
                         }.get(m.param_type, lambda b: struct.unpack("<f", b)[0])(raw)
        return out

    def upload(self, items, mission_type):
        """The mission protocol as PlanManager runs it: COUNT, an ITEM_INT per REQUEST_INT, the ACK."""
        n = self.mark()
        self.send(self.mav.mission_count_encode(self.sysid, 1, len(items), mission_type))
        i = n
        while True:
            m = self.wait(lambda m: m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")
                          and m.mission_type == mission_type, "a mission request", i, timeout=15.0)
            i = self.at
            if m.get_type() == "MISSION_ACK":
                assert m.type == mav.MAV_MISSION_ACCEPTED, m
                return
            self.send(items[m.seq])

    def download(self, mission_type):
        n = self.mark()
        self.send(self.mav.mission_request_list_encode(self.sysid, 1, mission_type))
        count = self.wait(lambda m: m.get_type() == "MISSION_COUNT" and m.mission_type == mission_type,
                          "MISSION_COUNT", n, timeout=10.0).count
        items = []
        for seq in range(count):
            n = self.mark()
            self.send(self.mav.mission_request_int_encode(self.sysid, 1, seq, mission_type))
            items.append(self.wait(lambda m, seq=seq: m.get_type() == "MISSION_ITEM_INT" and m.seq == seq
                                   and m.mission_type == mission_type, f"item {seq}", n, timeout=10.0))
        self.send(self.mav.mission_ack_encode(self.sysid, 1, mav.MAV_MISSION_ACCEPTED, mission_type))
        return items

    def close(self):
        self.running = False
        self.reader.join(2)
        self.beat.join(2)
        self.sock.close()


def plan_items(q, doc):
    """The MISSION_ITEM_INTs QGC's PlanManager sends for a .plan: JSON null is NaN, degE7."""
    def item(seq, frame, cmd, p, lat, lon, alt, mtype, current=0):
        return q.mav.mission_item_int_encode(q.sysid, 1, seq, frame, cmd, current, 1, *p, round(lat * 1e7),
                                             round(lon * 1e7), alt, mtype)
    mission = []
    for k, it in enumerate(doc["mission"]["items"]):
        p = [NAN if v is None else float(v) for v in it["params"]]
        mission.append(item(k, it["frame"], it["command"], p[:4], p[4], p[5], p[6], mav.MAV_MISSION_TYPE_MISSION,
                            int(k == 0)))
    fence = []
    for poly in doc["geoFence"]["polygons"]:
        cmd = (mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION if poly["inclusion"]
               else mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
        for lat, lon in poly["polygon"]:
            fence.append(item(len(fence), mav.MAV_FRAME_GLOBAL, cmd, [float(len(poly["polygon"])), 0, 0, 0], lat, lon,
                              0.0, mav.MAV_MISSION_TYPE_FENCE))
    for c in doc["geoFence"]["circles"]:
        cmd = mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION if c["inclusion"] else mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
        lat, lon = c["circle"]["center"]
        fence.append(item(len(fence), mav.MAV_FRAME_GLOBAL, cmd, [float(c["circle"]["radius"]), 0, 0, 0], lat, lon,
                          0.0, mav.MAV_MISSION_TYPE_FENCE))
    rally = [item(k, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_CMD_NAV_RALLY_POINT, [0, 0, 0, 0], lat, lon, alt,
                  mav.MAV_MISSION_TYPE_RALLY) for k, (lat, lon, alt) in enumerate(doc["rallyPoints"]["points"])]
    return mission, fence, rally


def px4_mode(hb):
    """(main_mode, sub_mode) of a HEARTBEAT's custom_mode, PX4's layout."""
    return (hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF


def test_qgroundcontrols_connect_and_fly_sequence(instance, tmp_path):
    st = Stack(instance, tmp_path)
    q = Qgc((HOST, port(AUTOPILOT_GCS_PORT, instance)))

    def vehicle(m):
        return m.get_srcComponent() == 1
    try:
        t_end = time.monotonic() + 30.0
        while q.sysid is None and time.monotonic() < t_end:
            time.sleep(0.1)
        hb = q.wait(lambda m: m.get_type() == "HEARTBEAT" and vehicle(m), "HEARTBEAT", 0, timeout=30.0)
        assert hb.autopilot == mav.MAV_AUTOPILOT_PX4 and hb.type == mav.MAV_TYPE_FIXED_WING
        # -- connect
        n = q.mark()
        assert q.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == mav.MAV_RESULT_ACCEPTED
        av = q.wait(lambda m: m.get_type() == "AUTOPILOT_VERSION", "AUTOPILOT_VERSION", n, timeout=10.0)
        for cap in (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2, mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
                    mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT, mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
                    mav.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY, mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE):
            assert av.capabilities & cap, cap
        n = q.mark()
        assert q.command(mav.MAV_CMD_REQUEST_MESSAGE, 300) == mav.MAV_RESULT_ACCEPTED       # PROTOCOL_VERSION
        pv = q.wait(lambda m: m.get_type() == "PROTOCOL_VERSION", "PROTOCOL_VERSION", n, timeout=10.0)
        assert pv.max_version >= 200                       # else QGC drops to MAVLink 1 for the session
        for msg_id in (397, 395, 435):                     # component metadata/information, available modes:
            assert q.command(mav.MAV_CMD_REQUEST_MESSAGE, msg_id) == mav.MAV_RESULT_DENIED   # not sent: DENIED
        params = q.params()
        assert set(params) == set(ParamStore().names)
        assert params["EST_TYPE"] == 5 and params["SYS_FAILURE_EN"] == 0 and params["RTL_RETURN_ALT"] == 60.0
        assert isinstance(params["EST_TYPE"], int)         # an INT32 read bytewise, not a float's value
        for mtype in (mav.MAV_MISSION_TYPE_MISSION, mav.MAV_MISSION_TYPE_FENCE, mav.MAV_MISSION_TYPE_RALLY):
            assert q.download(mtype) == []
        n = q.mark()
        assert q.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_HOME_POSITION) == mav.MAV_RESULT_ACCEPTED
        home = q.wait(lambda m: m.get_type() == "HOME_POSITION", "HOME_POSITION", n, timeout=10.0)
        assert abs(home.latitude * 1e-7 - DEFAULT_HOME[0]) < 1e-5 and abs(home.longitude * 1e-7 - DEFAULT_HOME[1]) < 1e-5
        assert abs(home.altitude * 1e-3 - DEFAULT_HOME[2]) < 5.0
        warnings = [m.text for m in q.of("STATUSTEXT") if m.severity <= mav.MAV_SEVERITY_WARNING]
        assert not warnings, warnings                      # a quiet connect
        # -- the plan, and the fence read back item for item
        mission, fence, rally = plan_items(q, json.loads(PLAN.read_text()))
        q.upload(mission, mav.MAV_MISSION_TYPE_MISSION)
        q.upload(fence, mav.MAV_MISSION_TYPE_FENCE)
        q.upload(rally, mav.MAV_MISSION_TYPE_RALLY)
        back = q.download(mav.MAV_MISSION_TYPE_FENCE)
        assert len(back) == len(fence) == 5
        for sent, got in zip(fence, back):
            assert (got.command, got.frame, got.x, got.y, got.param1) == \
                   (sent.command, sent.frame, sent.x, sent.y, sent.param1)
        assert [(m.x, m.y, m.z) for m in q.download(mav.MAV_MISSION_TYPE_RALLY)] == [(m.x, m.y, m.z) for m in rally]
        assert [m.command for m in q.download(mav.MAV_MISSION_TYPE_MISSION)] == [m.command for m in mission]
        # -- startMission: Mission mode, then arm
        assert q.command(mav.MAV_CMD_DO_SET_MODE, 1, PX4_AUTO, PX4_MISSION) == mav.MAV_RESULT_ACCEPTED
        assert q.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
        q.wait(lambda m: m.get_type() == "MISSION_ITEM_REACHED" and m.seq >= 3, "item 3 reached")
        # -- pause, change altitude, resume
        assert q.command(mav.MAV_CMD_DO_REPOSITION, -1, CHANGE_MODE, 0, NAN, NAN, NAN, NAN) == mav.MAV_RESULT_ACCEPTED
        n = q.mark()
        q.wait(lambda m: m.get_type() == "HEARTBEAT" and vehicle(m) and px4_mode(m) == (PX4_AUTO, PX4_LOITER),
               "Hold", n, timeout=10.0)
        assert q.command(mav.MAV_CMD_DO_REPOSITION, -1, CHANGE_MODE, 0, NAN, NAN, NAN, NAN) == mav.MAV_RESULT_ACCEPTED
        assert q.command(mav.MAV_CMD_DO_REPOSITION, -1, CHANGE_MODE, 0, NAN, NAN, NAN,
                         DEFAULT_HOME[2] + 100.0) == mav.MAV_RESULT_ACCEPTED
        n = q.mark()
        q.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT" and abs(m.relative_alt / 1000 - 100) < 3,
               "the new altitude", n)
        assert q.command(mav.MAV_CMD_DO_SET_MODE, 1, PX4_AUTO, PX4_MISSION) == mav.MAV_RESULT_ACCEPTED
        q.wait(lambda m: m.get_type() == "MISSION_CURRENT" and m.mission_state == mav.MISSION_STATE_COMPLETE,
               "the mission to complete")
        # -- RTL, then land: glide, belly landing, disarmed at rest
        for sub in (PX4_RTL, PX4_LAND):
            assert q.command(mav.MAV_CMD_DO_SET_MODE, 1, PX4_AUTO, sub) == mav.MAV_RESULT_ACCEPTED
            n = q.mark()
            q.wait(lambda m, sub=sub: m.get_type() == "HEARTBEAT" and vehicle(m) and px4_mode(m) == (PX4_AUTO, sub),
                   f"sub mode {sub}", n, timeout=10.0)
        n = q.mark()
        q.wait(lambda m: m.get_type() == "HEARTBEAT" and vehicle(m)
               and not m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED, "landed and disarmed", n)
        state = q.wait(lambda m: m.get_type() == "EXTENDED_SYS_STATE", "EXTENDED_SYS_STATE", q.at)
        assert state.landed_state == mav.MAV_LANDED_STATE_ON_GROUND
        pos = q.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT", "position")
        assert pos.relative_alt / 1000 < 2.0
        assert pos.time_boot_ms / 1000 < SIM_LIMIT                      # the flight's limit, in simulated time
        texts = [m.text for m in q.of("STATUSTEXT")]
        assert "landed" in texts, "; ".join(texts)
        assert not any("geofence breached" in t for t in texts), "; ".join(texts)
    finally:
        q.close()
        st.close()
