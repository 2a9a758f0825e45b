"""What survives a restart of the autopilot (PX4's dataman): the mission, home, and the flight it
was flying -- armed, mode, mission progress -- in one JSON file of a state folder
(``zagi-autopilot --state DIR``), written atomically whenever it changes.

At start the mission and home are loaded at once (a restarted autopilot has its mission, like PX4
after a reboot). The flight itself is resumed only when it is *the same flight*: the first HIL
frame continues the saved simulation time (a restarted SITL begins again at 0) and the aircraft is
flying. Then the autopilot arms, takes the saved mode and mission item, and says so; otherwise it
says why it did not. An unreadable state file is refused loudly (the autopilot does not start),
never taken as empty.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, fields
from pathlib import Path

from contract import mission as mi
from contract.datafile import write_atomic
from contract.modes import Mode

__all__ = ["STATE_FILE", "StateError", "signature", "snapshot", "load", "save", "restore", "resume"]

STATE_FILE = "vehicle.json"
VERSION = 1
_ITEM_FIELDS = tuple(f.name for f in fields(mi.MissionItem))


class StateError(ValueError):
    """A state file that cannot be used; the message names it and says what to do."""


def signature(core) -> tuple:
    """Cheap to compute each step: it changes whenever what :func:`snapshot` saves changes
    (but for the time)."""
    ex = core.executor
    return (core.armed, core.mode, id(ex), ex.current, ex.complete, core.mission_started, core.nav.home,
            core.home_fixed, ex.speed, tuple(ex.jump_counts.items()), id(core._reposition),
            id(core.fence_items), id(core.rally_items))


def snapshot(core, time_usec: int) -> dict:
    """Everything :func:`resume` needs, as plain data; ``time_usec`` is the simulation time now."""
    ex = core.executor
    rep = core._reposition
    return {
        "version": VERSION,
        "time_usec": int(time_usec),
        "armed": bool(core.armed),
        "mode": core.mode.value,
        "home": list(core.nav.home) if core.nav.home is not None else None,
        "home_fixed": bool(core.home_fixed),
        "mission": [asdict(it) for it in ex.items],
        "fence": [asdict(it) for it in core.fence_items],
        "rally": [asdict(it) for it in core.rally_items],
        "mission_started": bool(core.mission_started),
        "current": int(ex.current),
        "complete": bool(ex.complete),
        "jump_counts": {str(k): v for k, v in ex.jump_counts.items()},
        "speed": ex.speed,
        "reposition": None if rep is None else [rep.n, rep.e, rep.h, rep.radius],
    }


def save(folder: Path, snap: dict) -> None:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_atomic(folder / STATE_FILE, json.dumps(snap, indent=1) + "\n")


def load(folder: Path) -> dict | None:
    """The saved state, None if there is none; :class:`StateError` if the file is unusable."""
    path = Path(folder) / STATE_FILE
    if not path.exists():
        return None
    try:
        snap = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(snap, dict) or snap.get("version") != VERSION:
            raise ValueError(f"not a version-{VERSION} state")
        for key, mtype in (("mission", mi.TYPE_MISSION), ("fence", mi.TYPE_FENCE), ("rally", mi.TYPE_RALLY)):
            # a state saved before fences and rally points existed has neither
            snap[key] = [mi.MissionItem(**{k: it[k] for k in _ITEM_FIELDS}) for it in snap.get(key, [])]
            res, why = mi.check_plan(mtype, snap[key])
            if res != mi.ACCEPTED:
                raise ValueError(f"saved {key}: {why}")
        Mode(snap["mode"])
        if snap["home"] is not None and not (len(snap["home"]) == 3 and all(math.isfinite(v) for v in snap["home"])):
            raise ValueError("home is not three finite numbers")
        int(snap["time_usec"]), int(snap["current"])
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
        raise StateError(f"state file {path}: {exc}; move it away to start without the saved state") from None
    return snap


def restore(core, snap: dict) -> dict:
    """Give ``core`` the saved mission, fence, rally points and home (at start, before any
    flight); returns the plans by mission type."""
    items = snap["mission"]
    core.set_mission(items)
    core.set_fence(snap["fence"])
    core.set_rally(snap["rally"])
    if snap["home"] is not None:
        core.estimator.set_home(snap["home"])
        core.home_fixed = bool(snap["home_fixed"])
    return {mi.TYPE_MISSION: items, mi.TYPE_FENCE: list(snap["fence"]), mi.TYPE_RALLY: list(snap["rally"])}


def resume(core, snap: dict, time_usec: int) -> tuple[bool, str]:
    """Resume the saved flight if the frame at ``time_usec`` continues it and the aircraft flies;
    returns (resumed, what to tell the operator)."""
    if not snap["armed"]:
        return False, ""
    if time_usec < snap["time_usec"]:
        return False, ("saved flight not resumed: the simulation time went back "
                       f"({time_usec / 1e6:.1f} s < {snap['time_usec'] / 1e6:.1f} s): a new flight")
    if not core.in_flight():
        return False, "saved flight not resumed: the aircraft is not flying"
    ok, why = core.arm(True)
    if not ok:
        return False, f"saved flight not resumed: {why}"
    ex = core.executor
    if ex.items and 0 <= snap["current"] < len(ex.items):
        ex.set_current(snap["current"])
        ex.complete = bool(snap["complete"])
    ex.jump_counts = {int(k): int(v) for k, v in snap["jump_counts"].items()}
    ex.speed = snap["speed"]
    core.mission_started = bool(snap["mission_started"])
    mode = Mode(snap["mode"])
    if mode == Mode.REPOSITION and snap["reposition"]:
        from .guidance.mission import Target
        n, e, h, r = snap["reposition"]
        core._reposition = Target("orbit", n, e, h, radius=r)
    ok, _ = core.set_mode(mode)
    if not ok:
        core.set_mode(Mode.HOLD)
    where = f", mission item {ex.current}" if core.mode == Mode.MISSION else ""
    return True, f"resumed the saved flight after a restart: armed, mode {core.mode.value}{where}"
