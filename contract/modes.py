"""Flight modes and their HEARTBEAT encoding (shared/DESIGN.md, "Modes").

PX4's custom_mode layout, which MAVSDK and QGroundControl decode for any non-ArduPilot
autopilot: ``custom_mode = main << 16 | sub << 24`` with main 4 (AUTO) and sub 2 takeoff,
3 loiter (hold, and reposition with a target), 4 mission, 5 RTL, 6 land.
"""

from enum import Enum

from .dialect import zagi

MAIN_AUTO = 4
SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = 2, 3, 4, 5, 6

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = zagi.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
MAV_MODE_FLAG_SAFETY_ARMED = zagi.MAV_MODE_FLAG_SAFETY_ARMED
#: MAV_CMD_COMPONENT_ARM_DISARM param2 that forces it (disarm in flight): MAVLink's magic number
FORCE_ARM_DISARM = 21196


class Mode(Enum):
    TAKEOFF = "takeoff"
    HOLD = "hold"
    MISSION = "mission"
    RTL = "rtl"
    REPOSITION = "reposition"
    LAND = "land"


_SUB = {Mode.TAKEOFF: SUB_TAKEOFF, Mode.HOLD: SUB_LOITER, Mode.MISSION: SUB_MISSION,
        Mode.RTL: SUB_RTL, Mode.REPOSITION: SUB_LOITER, Mode.LAND: SUB_LAND}

#: the names ground-station commands and scenario files use (``loiter`` is ``hold``)
MODE_NAMES = {"takeoff": Mode.TAKEOFF, "hold": Mode.HOLD, "loiter": Mode.HOLD, "mission": Mode.MISSION,
              "rtl": Mode.RTL, "land": Mode.LAND}


def px4_mode(mode: Mode) -> tuple[int, int]:
    """(main, sub) of ``mode`` in PX4's encoding: MAV_CMD_DO_SET_MODE param2/param3."""
    return MAIN_AUTO, _SUB[mode]


def custom_mode(mode: Mode) -> int:
    """HEARTBEAT.custom_mode of ``mode``."""
    return (MAIN_AUTO << 16) | (_SUB[mode] << 24)


def base_mode(armed: bool) -> int:
    return MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)


def decode(custom: int) -> Mode | None:
    """custom_mode -> Mode (LOITER decodes as HOLD); None if not one of ours."""
    main, sub = (custom >> 16) & 0xFF, (custom >> 24) & 0xFF
    if main != MAIN_AUTO:
        return None
    for mode in (Mode.TAKEOFF, Mode.HOLD, Mode.MISSION, Mode.RTL, Mode.LAND):
        if _SUB[mode] == sub:
            return mode
    return None


#: PX4's main modes and AUTO sub-modes by number, to name what a ground station asked for
PX4_MAIN_NAMES = {1: "Manual", 2: "Altitude", 3: "Position", 4: "Auto", 5: "Acro", 6: "Offboard",
                  7: "Stabilized", 8: "Rattitude"}
PX4_AUTO_NAMES = {1: "Ready", 2: "Takeoff", 3: "Hold", 4: "Mission", 5: "Return", 6: "Land", 7: "Return to ground station",
                  8: "Follow", 9: "Precision land"}
#: the modes a pilot flies with sticks: there is no RC input here, so they are refused, with this reason
PILOT_MAINS = (1, 2, 3, 5, 7, 8)


def px4_mode_name(main: float, sub: float) -> str:
    """A PX4 mode as QGroundControl's menu names it ("Manual", "Mission", "Land", ...)."""
    try:
        main_i, sub_i = int(main), int(sub)
    except (OverflowError, ValueError):
        return f"main {main:g} sub {sub:g}"
    if main_i == MAIN_AUTO:
        return PX4_AUTO_NAMES.get(sub_i, f"Auto sub-mode {sub_i}")
    return PX4_MAIN_NAMES.get(main_i, f"main mode {main_i}")


def refusal(main: float, sub: float) -> str:
    """Why a PX4 mode this autopilot does not fly is refused (one line for STATUSTEXT)."""
    name = px4_mode_name(main, sub)
    try:
        pilot = int(main) in PILOT_MAINS
    except (OverflowError, ValueError):
        pilot = False
    if pilot:
        return (f"mode {name} refused: it is flown with a pilot's sticks and this autopilot has no RC "
                f"input; use Hold, Mission, Return, Land or Takeoff")
    return f"mode {name} not supported here; use Hold, Mission, Return, Land or Takeoff"


#: ArduPlane's custom mode numbers, which MAVProxy (and ArduPilot-minded tools) send as
#: MAV_CMD_DO_SET_MODE param2 with param3 0 to a vehicle that is not PX4: AUTO, RTL, LOITER, TAKEOFF
#: and GUIDED (here: hold, where a reposition takes it). No PX4 request has these mains with sub 0
#: that means anything here, so both are understood.
ARDUPLANE_MODES = {10: Mode.MISSION, 11: Mode.RTL, 12: Mode.HOLD, 13: Mode.TAKEOFF, 15: Mode.HOLD}


def from_set_mode(main: float, sub: float) -> Mode | None:
    """MAV_CMD_DO_SET_MODE param2/param3 -> Mode: PX4's encoding, or ArduPlane's number (sub 0)."""
    mode = from_px4(main, sub)
    if mode is None and sub == 0 and main == int(main):
        mode = ARDUPLANE_MODES.get(int(main))
    return mode


def from_px4(main: int, sub: int) -> Mode | None:
    """MAV_CMD_DO_SET_MODE param2/param3 (PX4 encoding) -> Mode."""
    if int(main) != MAIN_AUTO:
        return None
    return decode((MAIN_AUTO << 16) | (int(sub) << 24))
