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
NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF = 20, 22
DO_JUMP, DO_CHANGE_SPEED = 177, 178
NAV_COMMANDS = (NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME,
                NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF)
DO_COMMANDS = (DO_JUMP, DO_CHANGE_SPEED)
SUPPORTED = NAV_COMMANDS + DO_COMMANDS
COMMAND_NAMES = {NAV_WAYPOINT: "NAV_WAYPOINT", NAV_LOITER_UNLIM: "NAV_LOITER_UNLIM",
                 NAV_LOITER_TURNS: "NAV_LOITER_TURNS", NAV_LOITER_TIME: "NAV_LOITER_TIME",
                 NAV_RETURN_TO_LAUNCH: "NAV_RETURN_TO_LAUNCH", NAV_TAKEOFF: "NAV_TAKEOFF",
                 DO_JUMP: "DO_JUMP", DO_CHANGE_SPEED: "DO_CHANGE_SPEED"}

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
               DO_JUMP: {3, 4, 7}}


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
    if item.command in NAV_COMMANDS and item.command != NAV_RETURN_TO_LAUNCH:
        if item.frame not in GLOBAL_FRAMES:
            return UNSUPPORTED_FRAME, f"item {item.seq}: frame {item.frame} not supported (use a global frame)"
        if not -900_000_000 <= item.x <= 900_000_000 or (item.x == 0 and item.y == 0 and item.command != NAV_TAKEOFF):
            return INVALID_PARAM5_X, f"item {item.seq}: latitude {item.x * 1e-7:g} out of range"
        if not -1_800_000_000 <= item.y <= 1_800_000_000:
            return INVALID_PARAM6_Y, f"item {item.seq}: longitude {item.y * 1e-7:g} out of range"
        if not -500.0 <= item.z <= 10_000.0:
            return INVALID_PARAM7, f"item {item.seq}: altitude {item.z:g} m out of range"
    if item.command == NAV_WAYPOINT:
        if not 0 <= item.param1 <= 86400:
            return INVALID_PARAM1, f"item {item.seq}: hold time {item.param1:g} s not in 0..86400"
        if not 0 <= item.param2 <= 5000:
            return INVALID_PARAM2, f"item {item.seq}: acceptance radius {item.param2:g} m not in 0..5000"
        if abs(item.param3) > 5000:
            return INVALID_PARAM3, f"item {item.seq}: pass radius {item.param3:g} m beyond 5000 m"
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


def check_mission(items: list[MissionItem]) -> tuple[int, str]:
    """Check a whole mission: sequence numbers, size, every item."""
    if len(items) > MAX_ITEMS:
        return NO_SPACE, f"{len(items)} items; at most {MAX_ITEMS}"
    for i, item in enumerate(items):
        if item.seq != i:
            return INVALID_SEQUENCE, f"item {i} carries seq {item.seq}"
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
