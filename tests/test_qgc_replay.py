"""A replay of what QGroundControl sends, read from its source (mavlink/qgroundcontrol):

- connect (src/Vehicle/InitialConnectStateMachine.cc): REQUEST_MESSAGE AUTOPILOT_VERSION, then
  PROTOCOL_VERSION, COMPONENT_METADATA / COMPONENT_INFORMATION (ComponentInformationManager),
  AVAILABLE_MODES (StandardModes), PARAM_REQUEST_LIST (ParameterManager), then the mission, the
  geofence and the rally points downloaded (PlanManager, one mission_type each), HOME_POSITION;
- fly (src/FirmwarePlugin/PX4/PX4FirmwarePlugin.cc): a .plan uploaded without a home item
  (sendHomePositionToVehicle is false for PX4), fence and rally by their mission types; startMission =
  DO_SET_MODE Mission, then arm; pauseVehicle = DO_REPOSITION(-1, CHANGE_MODE, 0, NaN x4);
  guidedModeChangeAltitude = the pause, then DO_REPOSITION with only the AMSL altitude; resume =
  Mission again; guidedModeRTL / guidedModeLand = DO_SET_MODE Return / Land.

Against ``zagi-autopilot`` with no flags (the PX4 flavour) and its SITL: every command is
acknowledged ACCEPTED, nothing at connect is a WARNING, integer parameters read right, and the
flight ends landed and disarmed.
"""

import json
import math
from pathlib import Path

import pytest

from autopilot.params import ParamStore
from contract import mission as mi
from contract.dialect import zagi
from contract.modes import MAIN_AUTO, SUB_LAND, SUB_LOITER, SUB_MISSION, SUB_RTL
from contract.ports import AUTOPILOT_GCS_PORT, HOST, port
from contract.severity import SEV_WARNING
from groundstation.client import GcsClient
from stack import Stack

PLAN = Path(__file__).with_name("data") / "qgc_fixed_wing.plan"
HOME_AMSL = 488.0
NAN = math.nan
ACCEPTED = zagi.MAV_RESULT_ACCEPTED
CHANGE_MODE = 1                                   # MAV_DO_REPOSITION_FLAGS_CHANGE_MODE


def plan_items(doc):
    """The items QGC's PlanManager sends for a .plan: JSON null is NaN, positions in degE7."""
    mission = []
    for k, it in enumerate(doc["mission"]["items"]):
        p = [NAN if v is None else float(v) for v in it["params"]]
        mission.append(mi.MissionItem(k, it["frame"], it["command"], *p[:4], x=round(p[4] * 1e7),
                                      y=round(p[5] * 1e7), z=p[6], current=int(k == 0)))
    fence = []
    for poly in doc["geoFence"]["polygons"]:
        cmd = mi.FENCE_POLYGON_INCLUSION if poly["inclusion"] else mi.FENCE_POLYGON_EXCLUSION
        for lat, lon in poly["polygon"]:
            fence.append(mi.MissionItem(len(fence), mi.FRAME_GLOBAL, cmd, float(len(poly["polygon"])), 0.0,
                                        x=round(lat * 1e7), y=round(lon * 1e7)))
    for c in doc["geoFence"]["circles"]:
        cmd = mi.FENCE_CIRCLE_INCLUSION if c["inclusion"] else mi.FENCE_CIRCLE_EXCLUSION
        lat, lon = c["circle"]["center"]
        fence.append(mi.MissionItem(len(fence), mi.FRAME_GLOBAL, cmd, float(c["circle"]["radius"]), 0.0,
                                    x=round(lat * 1e7), y=round(lon * 1e7)))
    rally = [mi.MissionItem(k, mi.FRAME_GLOBAL_RELATIVE_ALT, mi.RALLY_POINT, x=round(lat * 1e7), y=round(lon * 1e7),
                            z=alt) for k, (lat, lon, alt) in enumerate(doc["rallyPoints"]["points"])]
    return mission, fence, rally


def mode_is(c, sub):
    hb = c.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1, 3, "HEARTBEAT")
    return ((hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF) == (MAIN_AUTO, sub)


def test_qgroundcontrols_connect_and_fly_sequence(instance, tmp_path):
    st = Stack(instance, tmp_path)
    qgc = GcsClient(connect=(HOST, port(AUTOPILOT_GCS_PORT, instance)))
    try:
        hb = qgc.wait_heartbeat(10)
        assert hb.autopilot == zagi.MAV_AUTOPILOT_PX4 and hb.type == zagi.MAV_TYPE_FIXED_WING
        # -- connect
        assert qgc.command(zagi.MAV_CMD_REQUEST_MESSAGE, zagi.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACCEPTED
        av = qgc.last.get("AUTOPILOT_VERSION") or qgc.wait(lambda m: m.get_type() == "AUTOPILOT_VERSION", 2, "version")
        for cap in (zagi.MAV_PROTOCOL_CAPABILITY_MAVLINK2, zagi.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
                    zagi.MAV_PROTOCOL_CAPABILITY_COMMAND_INT, zagi.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
                    zagi.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY, zagi.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE):
            assert av.capabilities & cap
        assert qgc.command(zagi.MAV_CMD_REQUEST_MESSAGE, zagi.MAVLINK_MSG_ID_PROTOCOL_VERSION) == ACCEPTED
        pv = qgc.last.get("PROTOCOL_VERSION") or qgc.wait(lambda m: m.get_type() == "PROTOCOL_VERSION", 2, "protocol")
        assert pv.max_version >= 200                       # else QGC drops to MAVLink 1 for the session
        for msg_id in (397, 395, 435):                     # component metadata/information, available modes
            assert qgc.command(zagi.MAV_CMD_REQUEST_MESSAGE, msg_id) in (
                ACCEPTED, zagi.MAV_RESULT_DENIED, zagi.MAV_RESULT_UNSUPPORTED)
        params = qgc.param_list(10.0)
        store = ParamStore()
        assert set(params) == set(store.names)
        assert params["EST_TYPE"] == 5 and params["SYS_FAILURE_EN"] == 0 and params["RTL_RETURN_ALT"] == 60.0
        for mtype in (mi.TYPE_MISSION, mi.TYPE_FENCE, mi.TYPE_RALLY):
            assert qgc.download_mission(mission_type=mtype) == []
        assert qgc.command(zagi.MAV_CMD_REQUEST_MESSAGE, zagi.MAVLINK_MSG_ID_HOME_POSITION) == ACCEPTED
        qgc.recv(0.3)
        assert not [s for s in qgc.severities if s <= SEV_WARNING], qgc.statustexts   # a quiet connect
        # -- the plan
        mission, fence, rally = plan_items(json.loads(PLAN.read_text()))
        qgc.upload_mission(mission)
        qgc.upload_mission(fence, mission_type=mi.TYPE_FENCE)
        qgc.upload_mission(rally, mission_type=mi.TYPE_RALLY)
        assert len(qgc.download_mission(mission_type=mi.TYPE_FENCE)) == len(fence) == 5
        # -- startMission: Mission mode, then arm
        assert qgc.command(zagi.MAV_CMD_DO_SET_MODE, 1, MAIN_AUTO, SUB_MISSION) == ACCEPTED
        assert qgc.command(zagi.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        qgc.wait(lambda m: m.get_type() == "MISSION_ITEM_REACHED" and m.seq >= 3, 120, "item 3 reached")
        # -- pause, change altitude, resume
        assert qgc.command(zagi.MAV_CMD_DO_REPOSITION, -1, CHANGE_MODE, 0, NAN, NAN, NAN, NAN) == ACCEPTED
        assert mode_is(qgc, SUB_LOITER)
        assert qgc.command(zagi.MAV_CMD_DO_REPOSITION, -1, CHANGE_MODE, 0, NAN, NAN, NAN, NAN) == ACCEPTED
        assert qgc.command(zagi.MAV_CMD_DO_REPOSITION, -1, CHANGE_MODE, 0, NAN, NAN, NAN,
                           HOME_AMSL + 100.0) == ACCEPTED
        qgc.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT" and abs(m.relative_alt / 1000 - 100) < 3, 90,
                 "the new altitude")
        assert qgc.command(zagi.MAV_CMD_DO_SET_MODE, 1, MAIN_AUTO, SUB_MISSION) == ACCEPTED
        qgc.wait(lambda m: m.get_type() == "MISSION_CURRENT" and m.mission_state == 5, 240, "the mission to complete")
        # -- RTL, then land: glide, belly landing, disarmed at rest
        assert qgc.command(zagi.MAV_CMD_DO_SET_MODE, 1, MAIN_AUTO, SUB_RTL) == ACCEPTED
        assert mode_is(qgc, SUB_RTL)
        assert qgc.command(zagi.MAV_CMD_DO_SET_MODE, 1, MAIN_AUTO, SUB_LAND) == ACCEPTED
        assert mode_is(qgc, SUB_LAND)
        qgc.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1 and not m.base_mode & 128,
                 300, "landed and disarmed")
        state = qgc.wait(lambda m: m.get_type() == "EXTENDED_SYS_STATE", 5, "EXTENDED_SYS_STATE")
        assert state.landed_state == zagi.MAV_LANDED_STATE_ON_GROUND
        pos = qgc.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT", 5, "position")
        assert pos.relative_alt / 1000 < 2.0
        assert "landed" in qgc.statustexts, "; ".join(qgc.statustexts)
        assert not any("geofence breached" in t for t in qgc.statustexts), "; ".join(qgc.statustexts)
    finally:
        qgc.close()
        st.close()
