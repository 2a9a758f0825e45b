"""Mission items as the MAVLink mission protocol carries them (MISSION_ITEM_INT), and the rules
both the autopilot (on upload) and the ground station (on reading a file) apply to them.

Coordinates are kept as MISSION_ITEM_INT does: ``x``/``y`` latitude/longitude in degE7 for global
frames, ``z`` altitude in metres. seq 0 is the first real item (no home item, as PX4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

# MAV_CMD
NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME = 16, 17, 18, 19
NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF = 20, 21, 22
NAV_DELAY = 93            # MAVSDK writes its loiter_time_s as a NAV_DELAY after the waypoint
DO_JUMP, DO_CHANGE_SPEED, DO_LAND_START = 177, 178, 189
NAV_COMMANDS = (NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME,
                NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF, NAV_DELAY)
#: NAV commands without a position of their own
UNPLACED_NAV = (NAV_RETURN_TO_LAUNCH, NAV_DELAY)
DO_COMMANDS = (DO_JUMP, DO_CHANGE_SPEED, DO_LAND_START)
SUPPORTED = NAV_COMMANDS + DO_COMMANDS
# mission types (MAV_MISSION_TYPE) and the items of the fence and rally plans
TYPE_MISSION, TYPE_FENCE, TYPE_RALLY, TYPE_ALL = 0, 1, 2, 255
TYPE_NAMES = {TYPE_MISSION: "mission", TYPE_FENCE: "fence", TYPE_RALLY: "rally"}
FENCE_RETURN_POINT, FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION = 5000, 5001, 5002
FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION = 5003, 5004
RALLY_POINT = 5100
FENCE_COMMANDS = (FENCE_RETURN_POINT, FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION,
                  FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION)
POSITION_COMMANDS = FENCE_COMMANDS + (RALLY_POINT,)     #: plan items that are a place (global frames)
COMMAND_NAMES = {NAV_WAYPOINT: "NAV_WAYPOINT", NAV_LOITER_UNLIM: "NAV_LOITER_UNLIM",
                 NAV_LOITER_TURNS: "NAV_LOITER_TURNS", NAV_LOITER_TIME: "NAV_LOITER_TIME",
                 NAV_RETURN_TO_LAUNCH: "NAV_RETURN_TO_LAUNCH", NAV_LAND: "NAV_LAND", NAV_TAKEOFF: "NAV_TAKEOFF",
                 NAV_DELAY: "NAV_DELAY", DO_JUMP: "DO_JUMP", DO_CHANGE_SPEED: "DO_CHANGE_SPEED", DO_LAND_START: "DO_LAND_START",
                 FENCE_RETURN_POINT: "NAV_FENCE_RETURN_POINT",
                 FENCE_POLYGON_INCLUSION: "NAV_FENCE_POLYGON_VERTEX_INCLUSION",
                 FENCE_POLYGON_EXCLUSION: "NAV_FENCE_POLYGON_VERTEX_EXCLUSION",
                 FENCE_CIRCLE_INCLUSION: "NAV_FENCE_CIRCLE_INCLUSION",
                 FENCE_CIRCLE_EXCLUSION: "NAV_FENCE_CIRCLE_EXCLUSION", RALLY_POINT: "NAV_RALLY_POINT"}

# MAV_FRAME
FRAME_GLOBAL, FRAME_MISSION, FRAME_GLOBAL_RELATIVE_ALT = 0, 2, 3
FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT = 5, 6
GLOBAL_FRAMES = (FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT)
RELATIVE_FRAMES = (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT)

MAX_ITEMS = 500


# MAV_MISSION_RESULT
ACCEPTED, ERROR, UNSUPPORTED_FRAME, UNSUPPORTED, NO_SPACE, INVALID = 0, 1, 2, 3, 4, 5
INVALID_PARAM1, INVALID_PARAM2, INVALID_PARAM3, INVALID_PARAM4 = 6, 7, 8, 9
INVALID_PARAM5_X, INVALID_PARAM6_Y, INVALID_PARAM7, INVALID_SEQUENCE = 10, 11, 12, 13
DENIED, OPERATION_CANCELLED = 14, 15


@dataclass(frozen=True)
class MissionItem:
    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0            # latitude degE7 (global frames)
    y: int = 0            # longitude degE7
    z: float = 0.0        # altitude, m (relative to home in the relative frames)
    current: int = 0
    autocontinue: int = 1

    @property
    def lat(self) -> float:
        return self.x * 1e-7

    @property
    def lon(self) -> float:
        return self.y * 1e-7

    @property
    def is_nav(self) -> bool:
        return self.command in NAV_COMMANDS

    def with_seq(self, seq: int) -> "MissionItem":
        return replace(self, seq=seq)

    @property
    def name(self) -> str:
        return COMMAND_NAMES.get(self.command, str(self.command))


#: the params (1-4, and 7 for z) in which NaN is allowed, per command: where mavlink.io says NaN
#: means "unchanged" or "the vehicle's default" (yaw of every NAV command, the takeoff pitch) or
#: where the command does not use the field -- as QGroundControl and MAVSDK write them (MAVSDK's
#: DO_CHANGE_SPEED carries z NaN, QGC's takeoff and loiters yaw NaN). The executor never reads them.
NAN_ALLOWED = {NAV_WAYPOINT: {4}, NAV_LOITER_UNLIM: {4}, NAV_LOITER_TURNS: {4}, NAV_LOITER_TIME: {4},
               NAV_TAKEOFF: {1, 4}, NAV_RETURN_TO_LAUNCH: {1, 2, 3, 4, 7}, DO_CHANGE_SPEED: {3, 4, 7},
               DO_JUMP: {3, 4, 7}, NAV_LAND: {1, 2, 3, 4, 7}, DO_LAND_START: {1, 2, 3, 4, 7},
               NAV_DELAY: {2, 3, 4, 7}}


def check_item(item: MissionItem, count: int) -> tuple[int, str]:
    """(MAV_MISSION_RESULT, reason) for one item of a mission of ``count`` items; ACCEPTED is 0."""
    floats = (item.param1, item.param2, item.param3, item.param4, item.z)
    nan_ok = NAN_ALLOWED.get(item.command, set())
    for i, v in enumerate(floats):
        if isinstance(v, float) and math.isnan(v) and (i + 1 if i < 4 else 7) not in nan_ok:
            code = (INVALID_PARAM1, INVALID_PARAM2, INVALID_PARAM3, INVALID_PARAM4, INVALID_PARAM7)[i]
            return code, f"item {item.seq}: param{i + 1 if i < 4 else 7} is NaN"
        if isinstance(v, float) and math.isinf(v):
            code = (INVALID_PARAM1, INVALID_PARAM2, INVALID_PARAM3, INVALID_PARAM4, INVALID_PARAM7)[i]
            return code, f"item {item.seq}: param{i + 1 if i < 4 else 7} is infinite"
    if item.command not in SUPPORTED:
        return UNSUPPORTED, f"item {item.seq}: command {item.command} not supported"
    if item.command in NAV_COMMANDS and item.command not in UNPLACED_NAV:
        if item.frame not in GLOBAL_FRAMES:
            return UNSUPPORTED_FRAME, f"item {item.seq}: frame {item.frame} not supported (use a global frame)"
        if not -900_000_000 <= item.x <= 900_000_000 or (item.x == 0 and item.y == 0
                                                           and item.command not in (NAV_TAKEOFF, NAV_LAND)):
            return INVALID_PARAM5_X, f"item {item.seq}: latitude {item.x * 1e-7:g} out of range"
        if not -1_800_000_000 <= item.y <= 1_800_000_000:
            return INVALID_PARAM6_Y, f"item {item.seq}: longitude {item.y * 1e-7:g} out of range"
        if not -500.0 <= item.z <= 10_000.0 and not (item.command == NAV_LAND and math.isnan(item.z)):
            return INVALID_PARAM7, f"item {item.seq}: altitude {item.z:g} m out of range"
    if item.command == NAV_WAYPOINT:
        if not 0 <= item.param1 <= 86400:
            return INVALID_PARAM1, f"item {item.seq}: hold time {item.param1:g} s not in 0..86400"
        if not 0 <= item.param2 <= 5000:
            return INVALID_PARAM2, f"item {item.seq}: acceptance radius {item.param2:g} m not in 0..5000"
        if abs(item.param3) > 5000:
            return INVALID_PARAM3, f"item {item.seq}: pass radius {item.param3:g} m beyond 5000 m"
    if item.command == NAV_DELAY and not 0 <= item.param1 <= 86400:
        return INVALID_PARAM1, (f"item {item.seq}: delay {item.param1:g} s not in 0..86400 (a time of day, "
                                f"param1 -1, is not supported)")
    if item.command == NAV_LOITER_TURNS and not 0 < item.param1 <= 1000:
        return INVALID_PARAM1, f"item {item.seq}: loiter turns {item.param1:g} not in (0, 1000]"
    if item.command == NAV_LOITER_TIME and not 0 <= item.param1 <= 86400:
        return INVALID_PARAM1, f"item {item.seq}: loiter time {item.param1:g} s not in 0..86400"
    if item.command in (NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME) and abs(item.param3) > 5000:
        return INVALID_PARAM3, f"item {item.seq}: loiter radius {item.param3:g} m beyond 5000 m"
    if item.command == DO_JUMP:
        if not (0 <= item.param1 < count and item.param1 == int(item.param1)):
            return INVALID_PARAM1, f"item {item.seq}: DO_JUMP target {item.param1:g} not an item of this mission"
        if not (-1 <= item.param2 <= 1000):
            return INVALID_PARAM2, f"item {item.seq}: DO_JUMP repeat {item.param2:g} not in -1..1000"
    if item.command == DO_CHANGE_SPEED and item.param2 != -1 and not (0 < item.param2 <= 40):
        return INVALID_PARAM2, f"item {item.seq}: speed {item.param2:g} m/s not in (0, 40] (or -1)"
    return ACCEPTED, ""


def has_home_line(items: list[MissionItem]) -> bool:
    """True when item 0 is a ``QGC WPL 110`` file's home line, as MAVProxy's ``wp load`` (and
    ArduPilot's convention) sends it: a NAV_WAYPOINT in the absolute frame marked current, ahead
    of items in a relative frame. It is kept (a download gives the file back) but not flown:
    flying it took the aircraft down to the file's ground level. QGroundControl's PX4 plugin and
    MAVSDK never send a home item."""
    if len(items) < 2:
        return False
    first = items[0]
    return (first.command == NAV_WAYPOINT and first.frame in (FRAME_GLOBAL, FRAME_GLOBAL_INT) and first.current == 1
            and any(it.frame in RELATIVE_FRAMES for it in items[1:] if it.is_nav))


def _check_size_and_sequence(items: list[MissionItem]) -> tuple[int, str]:
    """Every plan type: at most MAX_ITEMS, and item k carries seq k."""
    if len(items) > MAX_ITEMS:
        return NO_SPACE, f"{len(items)} items; at most {MAX_ITEMS}"
    for i, item in enumerate(items):
        if item.seq != i:
            return INVALID_SEQUENCE, f"item {i} carries seq {item.seq}"
    return ACCEPTED, ""


def check_mission(items: list[MissionItem]) -> tuple[int, str]:
    """Check a whole mission: sequence numbers, size, every item."""
    code, why = _check_size_and_sequence(items)
    if code != ACCEPTED:
        return code, why
    for item in items:
        res, why = check_item(item, len(items))
        if res != ACCEPTED:
            return res, why
    loop = _endless_jump_loop(items)
    if loop is not None:
        return INVALID_PARAM1, (f"item {loop}: DO_JUMP repeats forever through items that fly nowhere "
                                "(no NAV item in the loop)")
    return ACCEPTED, ""


def _endless_jump_loop(items: list[MissionItem]) -> int | None:
    """The seq of a DO_JUMP that repeats forever (-1) around a loop with no NAV item in it, whose
    execution would never reach a place to fly to; None if there is none. Finite repeats end, so
    only the endless jumps are followed."""
    for start in items:
        if start.command != DO_JUMP or int(start.param2) != -1:
            continue
        seen = set()
        k = start.seq
        while 0 <= k < len(items) and k not in seen:
            seen.add(k)
            it = items[k]
            if it.is_nav:
                break
            k = int(it.param1) if it.command == DO_JUMP and int(it.param2) == -1 else k + 1
        else:
            if 0 <= k < len(items):
                return start.seq
    return None


def _check_place(item: MissionItem) -> tuple[int, str]:
    if item.frame not in GLOBAL_FRAMES:
        return UNSUPPORTED_FRAME, f"item {item.seq}: frame {item.frame} not supported (use a global frame)"
    if not -900_000_000 <= item.x <= 900_000_000 or (item.x == 0 and item.y == 0):
        return INVALID_PARAM5_X, f"item {item.seq}: latitude {item.x * 1e-7:g} out of range"
    if not -1_800_000_000 <= item.y <= 1_800_000_000:
        return INVALID_PARAM6_Y, f"item {item.seq}: longitude {item.y * 1e-7:g} out of range"
    if item.command in (FENCE_RETURN_POINT, RALLY_POINT) and not -500.0 <= item.z <= 10_000.0:
        return INVALID_PARAM7, f"item {item.seq}: altitude {item.z:g} m out of range"
    return ACCEPTED, ""


def check_fence(items: list[MissionItem]) -> tuple[int, str]:
    """A fence plan (mavlink.io "Mission Protocol", fence): polygons as runs of vertices whose
    param1 is the vertex count (>= 3), circles with a radius (param1 > 0), at most one return point."""
    code, why = _check_size_and_sequence(items)
    if code != ACCEPTED:
        return code, why
    k, returns = 0, 0
    while k < len(items):
        it = items[k]
        if it.command not in FENCE_COMMANDS:
            return UNSUPPORTED, f"item {k}: command {it.command} is not a fence item"
        code, why = _check_place(it)
        if code != ACCEPTED:
            return code, why
        if it.command in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION):
            n = it.param1
            if not (math.isfinite(n) and n == int(n) and 3 <= n <= MAX_ITEMS):
                return INVALID_PARAM1, f"item {k}: polygon vertex count {n:g} (param1) must be a whole number >= 3"
            n = int(n)
            run = items[k:k + n]
            if len(run) < n or any(v.command != it.command or v.param1 != it.param1 for v in run):
                return INVALID_PARAM1, f"item {k}: a polygon of {n} vertices needs {n} consecutive vertices of the same kind"
            for v in run[1:]:
                code, why = _check_place(v)
                if code != ACCEPTED:
                    return code, why
            k += n
            continue
        if it.command in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION):
            if not (math.isfinite(it.param1) and 0 < it.param1 <= 100_000):
                return INVALID_PARAM1, f"item {k}: circle radius {it.param1:g} m (param1) not in (0, 100000]"
        if it.command == FENCE_RETURN_POINT:
            returns += 1
            if returns > 1:
                return INVALID, f"item {k}: more than one fence return point"
        k += 1
    return ACCEPTED, ""


def check_rally(items: list[MissionItem]) -> tuple[int, str]:
    """A rally plan: NAV_RALLY_POINT items in a global frame."""
    code, why = _check_size_and_sequence(items)
    if code != ACCEPTED:
        return code, why
    for k, it in enumerate(items):
        if it.command != RALLY_POINT:
            return UNSUPPORTED, f"item {k}: command {it.command} is not a rally point"
        code, why = _check_place(it)
        if code != ACCEPTED:
            return code, why
    return ACCEPTED, ""


def check_plan(mission_type: int, items: list[MissionItem]) -> tuple[int, str]:
    """Check a whole plan of ``mission_type`` (mission, fence or rally)."""
    if mission_type == TYPE_FENCE:
        return check_fence(items)
    if mission_type == TYPE_RALLY:
        return check_rally(items)
    return check_mission(items)


def check_plan_item(mission_type: int, item: MissionItem, count: int) -> tuple[int, str]:
    """The checks of one arriving item (the whole plan is checked when it is complete)."""
    if mission_type == TYPE_MISSION:
        return check_item(item, count)
    for i, v in enumerate((item.param1, item.param2, item.param3, item.param4, item.z)):
        if isinstance(v, float) and math.isinf(v):
            code = (INVALID_PARAM1, INVALID_PARAM2, INVALID_PARAM3, INVALID_PARAM4, INVALID_PARAM7)[i]
            return code, f"item {item.seq}: param{i + 1 if i < 4 else 7} is infinite"
    allowed = FENCE_COMMANDS if mission_type == TYPE_FENCE else (RALLY_POINT,)
    if item.command not in allowed:
        return UNSUPPORTED, f"item {item.seq}: command {item.command} not in a {TYPE_NAMES[mission_type]} plan"
    return _check_place(item)
