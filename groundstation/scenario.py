"""Scenario files: a mission flown with faults on a timeline, and the expectations it must meet.

Pure functions and small classes, no I/O beyond reading the file: :func:`load_scenario` turns a
TOML file into a checked :class:`Scenario` (or raises :class:`ScenarioError` naming the file,
the entry and the reason -- nothing is half-read); :func:`evaluate` turns the records of a
flight (truth, autopilot record, events) into one :class:`Check` per expectation.
``groundstation.runner`` flies them. The format is in ``docs/scenarios.md``.

Times in a scenario are seconds of simulation time after the mission start.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from contract import geodesy
from contract import mission as mi
from contract.datafile import tomllib
from contract.faults import AXIS_NAMES, INSTANCES, Kind, Unit, kind_from_name, unit_from_name
from contract.geodesy import DEFAULT_HOME
from contract.modes import MODE_NAMES, Mode
from contract.severity import SEV_CRITICAL


__all__ = ["Action", "Check", "Expectation", "Scenario", "ScenarioError", "apply_override", "evaluate",
           "is_detection", "load_scenario", "parse_scenario", "scenario_param"]


class ScenarioError(ValueError):
    """A scenario that cannot be flown; the message names the place."""


MODES = MODE_NAMES
ACTIONS = ("fault", "clear", "mode", "param", "wind")
CHECKS = {
    # check: (the limit's key, what is measured)
    "mission_complete": ("by", "mission completion time after the start, s"),
    "crosstrack_rms": ("max", "cross-track RMS on truth, m"),
    "crosstrack_max": ("max", "largest cross-track error on truth, m"),
    "altitude_rms": ("max", "altitude RMS on level legs (truth), m"),
    "airspeed_err_max": ("max", "largest airspeed error on level legs (truth), m/s"),
    "altitude_min": ("min", "lowest true height above home in flight, m"),
    "detected": ("within", "delay from the fault to its first detection, s"),
    "no_false_alarm": ("before", "fault detections before this time"),
    "touchdown": ("within", "time from the start to touchdown, s (max_sink m/s, max_bank deg: how hard; "
                            "max_distance m: from the landing site the autopilot announced)"),
    "landed": ("within", "time from the start to the autopilot's 'landed' (at rest, disarmed), s"),
    "event": ("within", "time from the start to the first autopilot event (STATUSTEXT) containing 'text', s"),
    "no_event": ("before", "autopilot events containing 'text' before this time from the start (none may come)"),
    "estimate_rms": ("max", "RMS of the autopilot's estimate against truth"),
}
ESTIMATES = {"h": ("h", lambda r: -r["pd"]), "airspeed": ("airspeed", lambda r: r["airspeed"]),
             "roll": ("phi", lambda r: r["roll"]), "pitch": ("theta", lambda r: r["pitch"])}
SIM_KEYS = {"seed", "airframe", "model", "sensors", "wind", "turbulence", "start", "home"}
TOP_KEYS = {"name", "description", "sim", "params", "mission", "fence", "rally", "timeline", "expect", "duration",
            "timeout"}


@dataclass
class Action:
    """One timeline entry: do ``kind`` (fault, clear, mode, param, wind) at ``at`` s or on
    reaching mission item ``at_item``."""
    kind: str
    at: float | None = None
    at_item: int | None = None
    id: str = ""
    unit: Unit | None = None
    instance: int = 1
    axis: int = 0
    fault_kind: Kind | None = None
    magnitude: float = math.nan
    duration: float = 0.0
    mode: Mode | None = None
    name: str = ""
    value: float = math.nan
    wind: tuple = ()

    def describe(self) -> str:
        when = f"t={self.at:g} s" if self.at is not None else f"item {self.at_item}"
        if self.kind == "fault":
            mag = "" if math.isnan(self.magnitude) else f" {self.magnitude:g}"
            return (f"{when}: fault {self.id}: {self.unit.name.lower()}{self.instance} "
                    f"{self.fault_kind.name.lower()}{mag}")
        if self.kind == "clear":
            return f"{when}: clear {self.unit.name.lower() if self.unit is not None else 'all faults'}"
        if self.kind == "mode":
            return f"{when}: mode {self.mode.value}"
        if self.kind == "param":
            return f"{when}: {self.name} = {self.value:g}"
        return f"{when}: wind {','.join(f'{v:g}' for v in self.wind)} m/s"


@dataclass
class Expectation:
    check: str
    limit: float
    fault: str = ""            # detected: the fault's id
    as_: str = ""              # detected: "sensor", "actuator", "sensor:theta", "actuator:left elevon" or an air-data sensor (TAS1, AoA3)
    state: str = ""            # estimate_rms: h, airspeed, roll, pitch
    text: str = ""             # event: a part of the event's text
    max_sink: float = math.inf # touchdown: the sink rate it may hit the ground with, m/s
    max_bank: float = math.inf # touchdown: the bank it may hit the ground with, deg
    max_distance: float = math.inf  # touchdown: how far from the site the autopilot chose, m
    t_from: float | None = None
    t_to: float | None = None

    def label(self) -> str:
        key = CHECKS[self.check][0]
        hard = "".join(f", {k} {v:g}" for k, v in (("max_sink", self.max_sink), ("max_bank", self.max_bank),
                                                     ("max_distance", self.max_distance)) if math.isfinite(v))
        extra = {"detected": f" {self.fault}" + (f" as {self.as_}" if self.as_ else ""),
                 "estimate_rms": f" {self.state}", "event": f" '{self.text}'", "no_event": f" '{self.text}'",
                 "touchdown": hard}.get(self.check, "")
        window = ""
        if self.t_from is not None or self.t_to is not None:
            window = f" [{self.t_from if self.t_from is not None else 0:g}, " \
                     f"{self.t_to if self.t_to is not None else 'end'}]"
        return f"{self.check}{extra}{window} ({key} {self.limit:g})"


@dataclass
class Scenario:
    name: str
    path: Path | None = None
    description: str = ""
    seed: int = 0
    airframe: str = "book"
    model: str | None = None               # the autopilot's airframe model; None: the airframe flown
    sensors: str = "default"
    wind: tuple = (0.0, 0.0, 0.0)
    turbulence: str = "none"
    start: str = "air"
    home: tuple = DEFAULT_HOME
    params: dict = field(default_factory=dict)
    items: list = field(default_factory=list)
    fence: list = field(default_factory=list)    # FENCE plan items ([fence])
    rally: list = field(default_factory=list)    # RALLY plan items ([rally])
    timeline: list = field(default_factory=list)
    expect: list = field(default_factory=list)
    duration: float | None = None          # stop this long after the start even if not complete
    timeout: float = 900.0

    def fault_actions(self) -> dict:
        return {a.id: a for a in self.timeline if a.kind == "fault"}


def _number(value, where: str, lo=-math.inf, hi=math.inf, integer=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{where}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or not lo <= v <= hi:
        raise ScenarioError(f"{where}: {value!r} not in {lo:g}..{hi:g}")
    if integer and v != int(v):
        raise ScenarioError(f"{where}: expected a whole number, got {value!r}")
    return v


def _triple(value, where: str) -> tuple:
    if not isinstance(value, list) or len(value) != 3:
        raise ScenarioError(f"{where}: expected three numbers [N, E, D], got {value!r}")
    return tuple(_number(v, where, -30, 30) for v in value)


def _unknown(table: dict, allowed, where: str) -> None:
    extra = sorted(set(table) - set(allowed))
    if extra:
        raise ScenarioError(f"{where}: unknown key {extra[0]!r}; allowed: {', '.join(sorted(allowed))}")


def _param(name: str, value, where: str) -> float:
    """An autopilot parameter value checked against autopilot/parameters.toml."""
    from autopilot import ParamError
    specs = _param_specs()
    if name not in specs:
        raise ScenarioError(f"{where}: unknown autopilot parameter {name!r} (zagi-gcs param list shows them)")
    try:
        return specs[name].check(_number(value, f"{where}.{name}"))
    except ParamError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


_PARAM_SPECS: dict = {}


def _param_specs() -> dict:
    """autopilot/parameters.toml, read once."""
    if not _PARAM_SPECS:
        from autopilot import load_param_table
        _PARAM_SPECS.update(load_param_table())
    return _PARAM_SPECS


def scenario_param(sc: "Scenario", name: str) -> float:
    """The value autopilot parameter ``name`` flies with in ``sc``: its own, else the default."""
    return float(sc.params[name]) if name in sc.params else float(_param_specs()[name].default)


def safe_name(value, where: str) -> str:
    """A name that becomes a folder or file name (a run folder, a campaign row): no path separator,
    no NUL or control character, not starting with '.', at most 64 characters -- so no name from a
    file can lead a write outside the run folder."""
    name = str(value)
    if (not name or len(name) > 64 or name[0] == "." or any(c in name for c in "/\\")
            or any(ord(c) < 32 or ord(c) == 127 for c in name)):
        raise ScenarioError(f"{where}: {name[:80]!r} is not a usable name (no '/', '\\', control characters "
                            f"or leading '.'; at most 64 characters)")
    return name


def _beside(value, base: Path, where: str) -> Path:
    """The path of a file a scenario names, which must lie in the scenario file's folder or below
    it (an explicit path elsewhere is for the command line, not for a file someone sent you)."""
    text = str(value)
    if "\0" in text or len(text) > 255 or Path(text).is_absolute():
        raise ScenarioError(f"{where}: {text[:80]!r}: give a path relative to the scenario's folder")
    root = Path(base).resolve()
    target = (root / text).resolve()
    if target != root and root not in target.parents:
        raise ScenarioError(f"{where}: {text!r} leads outside the scenario's folder {root}")
    return target


def _name_or_beside(value, base: Path, where: str) -> str:
    """An airframe or sensor preset: a shipped name as it is, or a .toml path beside the scenario."""
    text = str(value)
    if "/" in text or "\\" in text or text.endswith(".toml") or "\0" in text:
        return str(_beside(text, base, where))
    return safe_name(text, where)


def _read_beside(value, base: Path, where: str, reader, error):
    """Read a file a scenario names (see :func:`_beside`)."""
    target = _beside(value, base, where)
    try:
        return reader(target)
    except error as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def _mission(table, base: Path, where: str, home) -> list:
    from .missionfile import MissionFileError, read_mission
    if not isinstance(table, dict):
        raise ScenarioError(f"{where}: expected a table with 'file', 'waypoints' or 'local'")
    _unknown(table, {"file", "waypoints", "local", "speed"}, where)
    if sum(k in table for k in ("file", "waypoints", "local")) != 1:
        raise ScenarioError(f"{where}: give exactly one of 'file', 'waypoints' (lat, lon, alt) "
                            f"or 'local' (north, east, height in m from home)")
    if "file" in table:
        return _read_beside(table["file"], base, f"{where}.file", read_mission, MissionFileError)
    key = "waypoints" if "waypoints" in table else "local"
    rows = table[key]
    if not isinstance(rows, list) or not rows:
        raise ScenarioError(f"{where}.{key}: expected a list of [a, b, alt] rows")
    items = []
    if "speed" in table:
        speed = _number(table["speed"], f"{where}.speed", 5, 20)
        items.append(mi.MissionItem(0, mi.FRAME_MISSION, mi.DO_CHANGE_SPEED, 0.0, speed, -1.0, 0.0, 0, 0, 0.0))
    for i, row in enumerate(rows):
        w = f"{where}.{key}[{i}]"
        if not isinstance(row, list) or len(row) != 3:
            raise ScenarioError(f"{w}: expected [{'lat, lon' if key == 'waypoints' else 'north, east'}, alt]")
        a, b, h = (_number(v, w) for v in row)
        if key == "local":
            a, b, _ = geodesy.ned_to_geodetic(a, b, 0.0, home)
        elif not (-90 <= a <= 90 and -180 <= b <= 180):
            raise ScenarioError(f"{w}: latitude/longitude out of range")
        items.append(mi.MissionItem(len(items), mi.FRAME_GLOBAL_RELATIVE_ALT_INT, mi.NAV_WAYPOINT, 0.0, 0.0, 0.0,
                                    0.0, int(round(a * 1e7)), int(round(b * 1e7)), h))
    return items


def _local_place(row, where: str, home, n: int) -> tuple:
    if not isinstance(row, list) or len(row) != n:
        raise ScenarioError(f"{where}: expected {n} numbers [north, east{', radius or height' if n == 3 else ''}] "
                            f"(m from home), got {row!r}")
    vals = [_number(v, where, -100_000, 100_000) for v in row]
    lat, lon, _ = geodesy.ned_to_geodetic(vals[0], vals[1], 0.0, home)
    return int(round(lat * 1e7)), int(round(lon * 1e7)), vals[2:]


def _fence(table, base: Path, home) -> list:
    """``[fence]``: ``inclusion`` / ``exclusion`` polygons (lists of [north, east] m from home),
    ``inclusion_circles`` / ``exclusion_circles`` ([north, east, radius]), or ``file``: the
    geoFence of a .plan beside the scenario."""
    from .missionfile import MissionFileError, read_plan_fence_rally
    if not isinstance(table, dict):
        raise ScenarioError("fence: expected a table")
    _unknown(table, {"file", "inclusion", "exclusion", "inclusion_circles", "exclusion_circles"}, "fence")
    if "file" in table:
        if len(table) > 1:
            raise ScenarioError("fence: give 'file' alone, or the zones")
        return _read_beside(table["file"], base, "fence.file", lambda p: read_plan_fence_rally(p)[0], MissionFileError)
    items = []
    for key, cmd in (("inclusion", mi.FENCE_POLYGON_INCLUSION), ("exclusion", mi.FENCE_POLYGON_EXCLUSION)):
        polys = table.get(key, [])
        if polys and not isinstance(polys[0][0], list):
            polys = [polys]                     # one polygon given directly
        for k, poly in enumerate(polys):
            if not isinstance(poly, list) or len(poly) < 3:
                raise ScenarioError(f"fence.{key}[{k}]: a polygon needs at least 3 [north, east] vertices")
            for j, v in enumerate(poly):
                x, y, _ = _local_place(v, f"fence.{key}[{k}][{j}]", home, 2)
                items.append(mi.MissionItem(len(items), mi.FRAME_GLOBAL, cmd, float(len(poly)), x=x, y=y))
    for key, cmd in (("inclusion_circles", mi.FENCE_CIRCLE_INCLUSION), ("exclusion_circles", mi.FENCE_CIRCLE_EXCLUSION)):
        for k, c in enumerate(table.get(key, [])):
            x, y, (r,) = _local_place(c, f"fence.{key}[{k}]", home, 3)
            items.append(mi.MissionItem(len(items), mi.FRAME_GLOBAL, cmd, r, x=x, y=y))
    code, why = mi.check_fence(items)
    if code != mi.ACCEPTED:
        raise ScenarioError(f"fence: {why}")
    return items


def _rally(table, base: Path, home) -> list:
    """``[rally]``: ``local`` = [[north, east, height], ...] (m from home), or ``file``: a .plan's rallyPoints."""
    from .missionfile import MissionFileError, read_plan_fence_rally
    if not isinstance(table, dict):
        raise ScenarioError("rally: expected a table")
    _unknown(table, {"file", "local"}, "rally")
    if "file" in table:
        return _read_beside(table["file"], base, "rally.file", lambda p: read_plan_fence_rally(p)[1], MissionFileError)
    items = []
    for k, row in enumerate(table.get("local", [])):
        x, y, (h,) = _local_place(row, f"rally.local[{k}]", home, 3)
        items.append(mi.MissionItem(len(items), mi.FRAME_GLOBAL_RELATIVE_ALT, mi.RALLY_POINT, x=x, y=y, z=h))
    return items


def _action(entry, i: int, n_items: int) -> Action:
    where = f"timeline[{i}]"
    if not isinstance(entry, dict):
        raise ScenarioError(f"{where}: expected a table")
    kind = entry.get("action")
    if kind not in ACTIONS:
        raise ScenarioError(f"{where}.action: {kind!r}; choose from {', '.join(ACTIONS)}")
    common = {"action", "at", "at_item", "id"}
    per = {"fault": {"unit", "instance", "axis", "kind", "magnitude", "duration"}, "clear": {"unit", "instance"},
           "mode": {"mode"}, "param": {"name", "value"}, "wind": {"wind"}}
    _unknown(entry, common | per[kind], where)
    if ("at" in entry) == ("at_item" in entry):
        raise ScenarioError(f"{where}: give exactly one of 'at' (s after the start) or 'at_item' (mission item)")
    a = Action(kind)
    if "at" in entry:
        a.at = _number(entry["at"], f"{where}.at", 0, 1e5)
    else:
        a.at_item = int(_number(entry["at_item"], f"{where}.at_item", 0, max(0, n_items - 1), integer=True))
    try:
        if kind in ("fault", "clear"):
            if kind == "fault" or "unit" in entry:
                if "unit" not in entry:
                    raise ScenarioError(f"{where}: a fault needs 'unit'")
                a.unit = unit_from_name(entry["unit"])
            n_inst = INSTANCES[a.unit] if a.unit is not None else 3
            a.instance = int(_number(entry.get("instance", 1 if kind == "fault" else 0), f"{where}.instance",
                                     0, n_inst, integer=True))
        if kind == "fault":
            if "kind" not in entry:
                raise ScenarioError(f"{where}: a fault needs 'kind' (bias, freeze, zero, noise, loe, stuck, ...)")
            a.fault_kind = kind_from_name(entry["kind"])
            axis = entry.get("axis", 0)
            a.axis = AXIS_NAMES[axis.lower()] if isinstance(axis, str) and axis.lower() in AXIS_NAMES else \
                int(_number(axis, f"{where}.axis", 0, 3, integer=True))
            if "magnitude" in entry:
                a.magnitude = _number(entry["magnitude"], f"{where}.magnitude")
            a.duration = _number(entry.get("duration", 0.0), f"{where}.duration", 0, 1e5)
            a.id = str(entry.get("id", f"{a.unit.name.lower()}-{a.fault_kind.name.lower()}"))
    except ValueError as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError(f"{where}: {exc}") from None
    if kind == "mode":
        if str(entry.get("mode", "")).lower() not in MODES:
            raise ScenarioError(f"{where}.mode: {entry.get('mode')!r}; choose from {', '.join(MODES)}")
        a.mode = MODES[entry["mode"].lower()]
    elif kind == "param":
        a.name = str(entry.get("name", ""))
        a.value = _param(a.name, entry.get("value"), where)
    elif kind == "wind":
        a.wind = _triple(entry.get("wind"), f"{where}.wind")
    if not a.id:
        a.id = f"{kind}{i}"
    return a


def _expectation(entry, i: int, fault_ids) -> Expectation:
    where = f"expect[{i}]"
    if not isinstance(entry, dict):
        raise ScenarioError(f"{where}: expected a table")
    check = entry.get("check")
    if check not in CHECKS:
        raise ScenarioError(f"{where}.check: {check!r}; choose from {', '.join(CHECKS)}")
    key = CHECKS[check][0]
    allowed = {"check", key, "from", "to"} | {"detected": {"fault", "as"}, "estimate_rms": {"state"},
                                              "event": {"text"}, "no_event": {"text"}, "touchdown": {"max_sink", "max_bank", "max_distance"}}.get(check, set())
    _unknown(entry, allowed, where)
    if key not in entry:
        raise ScenarioError(f"{where}: '{check}' needs '{key}'")
    e = Expectation(check, _number(entry[key], f"{where}.{key}"))
    e.t_from = _number(entry["from"], f"{where}.from", 0) if "from" in entry else None
    e.t_to = _number(entry["to"], f"{where}.to", 0) if "to" in entry else None
    if check == "detected":
        e.fault = str(entry.get("fault", ""))
        if e.fault not in fault_ids:
            raise ScenarioError(f"{where}.fault: {e.fault!r} is no fault of the timeline "
                                f"({', '.join(fault_ids) or 'there are none'})")
        e.as_ = str(entry.get("as", ""))
    if check == "touchdown":
        if "max_sink" in entry:
            e.max_sink = _number(entry["max_sink"], f"{where}.max_sink", 0, 100)
        if "max_bank" in entry:
            e.max_bank = _number(entry["max_bank"], f"{where}.max_bank", 0, 180)
        if "max_distance" in entry:
            e.max_distance = _number(entry["max_distance"], f"{where}.max_distance", 0)
    if check in ("event", "no_event"):
        e.text = str(entry.get("text", ""))
        if not e.text:
            raise ScenarioError(f"{where}: '{check}' needs 'text', a part of the event to look for")
    if check == "estimate_rms":
        e.state = str(entry.get("state", ""))
        if e.state not in ESTIMATES:
            raise ScenarioError(f"{where}.state: {e.state!r}; choose from {', '.join(ESTIMATES)}")
    return e


def parse_scenario(doc: dict, name: str, base: Path, path: Path | None = None) -> Scenario:
    """Check a scenario given as a dict (the TOML document)."""
    _unknown(doc, TOP_KEYS, "scenario")
    sc = Scenario(name=safe_name(doc.get("name", name), "name"), path=path, description=str(doc.get("description", "")))
    sim = doc.get("sim", {})
    if not isinstance(sim, dict):
        raise ScenarioError("sim: expected a table")
    _unknown(sim, SIM_KEYS, "sim")
    sc.seed = int(_number(sim.get("seed", 0), "sim.seed", 0, 2**31, integer=True))
    sc.airframe = _name_or_beside(sim.get("airframe", "book"), base, "sim.airframe")
    sc.model = _name_or_beside(sim["model"], base, "sim.model") if "model" in sim else None
    sc.sensors = _name_or_beside(sim.get("sensors", "default"), base, "sim.sensors")
    sc.wind = _triple(sim.get("wind", [0.0, 0.0, 0.0]), "sim.wind")
    sc.turbulence = str(sim.get("turbulence", "none"))
    if sc.turbulence not in ("none", "light", "moderate"):
        raise ScenarioError(f"sim.turbulence: {sc.turbulence!r}; choose from none, light, moderate")
    sc.start = str(sim.get("start", "air"))
    if sc.start not in ("air", "ground"):
        raise ScenarioError(f"sim.start: {sc.start!r}; choose from air, ground")
    if "home" in sim:
        try:
            sc.home = geodesy.validate_home(tuple(_number(v, "sim.home") for v in sim["home"]))
        except (ValueError, TypeError) as exc:
            raise ScenarioError(f"sim.home: {exc}") from None
    params = doc.get("params", {})
    if not isinstance(params, dict):
        raise ScenarioError("params: expected a table of NAME = value")
    for k, v in params.items():
        sc.params[k] = _param(k, v, "params")
    if "mission" not in doc:
        raise ScenarioError("mission: missing; give [mission] with file, waypoints or local")
    sc.items = _mission(doc["mission"], base, "mission", sc.home)
    result, why = mi.check_mission(sc.items)
    if result != mi.ACCEPTED:
        raise ScenarioError(f"mission: {why}")
    if "fence" in doc:
        sc.fence = _fence(doc["fence"], base, sc.home)
    if "rally" in doc:
        sc.rally = _rally(doc["rally"], base, sc.home)
    timeline = doc.get("timeline", [])
    if not isinstance(timeline, list):
        raise ScenarioError("timeline: expected [[timeline]] entries")
    sc.timeline = [_action(e, i, len(sc.items)) for i, e in enumerate(timeline)]
    ids = [a.id for a in sc.timeline if a.kind == "fault"]
    if len(set(ids)) != len(ids):
        raise ScenarioError("timeline: two faults share an id; give each an 'id'")
    expect = doc.get("expect", [])
    if not isinstance(expect, list):
        raise ScenarioError("expect: expected [[expect]] entries")
    sc.expect = [_expectation(e, i, ids) for i, e in enumerate(expect)]
    if "duration" in doc:
        sc.duration = _number(doc["duration"], "duration", 1, 1e5)
    by = [e.limit for e in sc.expect if e.check in ("mission_complete", "touchdown", "landed")]
    sc.timeout = _number(doc.get("timeout", max(by) + 30 if by else 900.0), "timeout", 1, 1e5)
    return sc


def load_scenario(path, overrides: dict | None = None) -> Scenario:
    """Read and check a scenario file. ``overrides`` are dotted keys (``sim.seed``,
    ``params.EST_TYPE``) applied before checking, as a campaign's ``--vary`` gives them."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot read: {exc.strerror}") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: {exc}") from None
    for key, value in (overrides or {}).items():
        apply_override(doc, key, value)
    try:
        return parse_scenario(doc, p.stem, p.parent, p)
    except ScenarioError as exc:
        raise ScenarioError(f"{p}: {exc}") from None


def apply_override(doc: dict, key: str, value) -> None:
    """Set a dotted key (``params.EST_TYPE``) in a scenario document."""
    parts = key.split(".")
    if len(parts) == 1 and parts[0] in ("duration", "timeout"):
        doc[parts[0]] = value
        return
    if len(parts) != 2 or parts[0] not in ("sim", "params"):
        raise ScenarioError(f"--vary {key}: give sim.KEY or params.NAME (or duration, timeout)")
    doc.setdefault(parts[0], {})[parts[1]] = value


# -- evaluation ---------------------------------------------------------------------------------
@dataclass
class Check:
    label: str
    limit: float
    measured: float
    passed: bool
    note: str = ""


def is_detection(text: str) -> bool:
    """An autopilot event that reports a detected fault (book filter or Ch. 7 FDI)."""
    return "fault detected" in text or "faulty, isolated" in text


def _matches(text: str, as_: str) -> bool:
    """Whether a detection report says what ``as`` expects: "sensor" / "actuator" (the verdict),
    "sensor:theta" / "actuator:right elevon" (the verdict and the channel the RAKF names), or an
    air-data sensor the Ch. 7 FDI isolates ("TAS1", "AoA3"); alternatives joined by "|" (every
    sensor of a fault that breaks them all: "TAS1|TAS2|TAS3")."""
    if not as_:
        return True
    if "|" in as_:
        return any(_matches(text, one.strip()) for one in as_.split("|"))
    text = text.lower()
    kind, _, channel = as_.lower().partition(":")
    if kind in ("sensor", "actuator"):
        if f"{kind} fault detected" not in text:
            return False
        return not channel or f"detected: {channel.strip()}" in text or f"worst channel {channel.strip()})" in text
    return f"{as_.lower()} faulty" in text


def evaluate(sc: Scenario, t0: float, truth: list, flight: dict, events: list, applied: dict,
             complete_at: float | None, touchdown_at: float | None, figures: dict) -> list[Check]:
    """One :class:`Check` per expectation.

    ``t0`` is the simulation time of the mission start; ``truth`` rows and the ``flight``
    record's columns carry simulation time ``t``; ``events`` are (t, severity, text) of the autopilot; ``applied`` maps
    a fault id to the simulation time it was injected; ``figures`` come from
    :func:`groundstation.track.flight_figures` over the mission.
    """
    out = []
    detections = [(t - t0, text) for t, sev, text in events if sev <= SEV_CRITICAL and is_detection(text)]
    first_fault = min((t - t0 for t in applied.values()), default=math.inf)
    for e in sc.expect:
        note = ""
        if e.check == "mission_complete":
            m = complete_at - t0 if complete_at is not None else math.inf
            ok = m <= e.limit
            note = "" if complete_at is not None else "not completed"
        elif e.check in ("crosstrack_rms", "crosstrack_max", "altitude_rms", "airspeed_err_max"):
            m = figures.get(e.check, math.nan)
            ok = math.isfinite(m) and m <= e.limit
        elif e.check == "altitude_min":
            lo, hi = (e.t_from or 0.0) + t0, (e.t_to + t0 if e.t_to is not None else math.inf)
            hs = [-r["pd"] for r in truth if lo <= r["t"] <= hi and r.get("state", 1) == 1]
            m = min(hs) if hs else math.nan
            ok = math.isfinite(m) and m >= e.limit
        elif e.check == "detected":
            if e.fault not in applied:
                m, ok, note = math.inf, False, "fault never injected"
            else:
                tf = applied[e.fault] - t0
                hits = [(t, text) for t, text in detections if t >= tf - 1e-9]
                first = hits[0] if hits else None
                m = first[0] - tf if first else math.inf
                ok = first is not None and m <= e.limit
                if first and e.as_:
                    # detected *as* that channel: the delay is to the first report that names it
                    # (not to the first report, which may name another)
                    good = [(t, text) for t, text in hits if _matches(text, e.as_)]
                    m = good[0][0] - tf if good else math.inf
                    ok = m <= e.limit
                    note = good[0][1] if good else f"never named so; first: {first[1]}"
                    if good and good[0] != first:
                        note += f" (first report {first[0] - tf:.1f} s: {first[1]})"
                elif first:
                    note = first[1]
                else:
                    note = "not detected"
        elif e.check == "no_false_alarm":
            until = e.limit if math.isfinite(e.limit) else first_fault
            false = [(t, text) for t, text in detections if t < min(until, first_fault)]
            m = float(len(false))
            ok = not false
            note = false[0][1] if false else ""
        elif e.check == "touchdown":
            m = touchdown_at - t0 if touchdown_at is not None else math.inf
            ok = m <= e.limit
            note = "" if touchdown_at is not None else "no touchdown reported"
            if touchdown_at is not None:
                sink, bank = touchdown_state(truth)
                note = f"sink {sink:.1f} m/s, bank {bank:.0f} deg"
                if sink > e.max_sink or bank > e.max_bank:
                    ok = False
                    note += " (harder than a belly landing allows here)"
                if math.isfinite(e.max_distance):
                    off = landing_miss(sc, truth, events)
                    note += f", {off:.0f} m from the site chosen" if math.isfinite(off) else ", no landing site announced"
                    ok = ok and off <= e.max_distance
        elif e.check == "event":
            at = next((t for t, _, text in events if e.text.lower() in text.lower() and t >= t0 + (e.t_from or 0.0)),
                      None)
            m = at - t0 if at is not None else math.inf
            ok = m <= e.limit
            note = next((text for t, _, text in events if t == at and e.text.lower() in text.lower()), "") \
                if at is not None else f"no event containing {e.text!r}"
        elif e.check == "no_event":
            hits = [text for t, _, text in events if e.text.lower() in text.lower() and t - t0 < e.limit]
            m, ok = float(len(hits)), not hits
            note = hits[0] if hits else ""
        elif e.check == "landed":
            at = next((t for t, _, text in events if text == "landed"), None)
            disarmed = at is not None and any(text == "disarmed" and t >= at for t, _, text in events)
            m = at - t0 if at is not None else math.inf
            ok = m <= e.limit and disarmed
            note = "" if at is not None else "the autopilot never reported 'landed'"
            if at is not None and not disarmed:
                note = "landed but not disarmed"
        elif e.check == "estimate_rms":
            m = estimate_rms(flight, truth, e.state, (e.t_from or 0.0) + t0,
                             (e.t_to + t0) if e.t_to is not None else (complete_at or math.inf))
            ok = math.isfinite(m) and m <= e.limit
        out.append(Check(e.label(), e.limit, m, bool(ok), note))
    return out


def landing_miss(sc: "Scenario", truth: list, events: list) -> float:
    """How far (m) the touchdown (truth) is from the landing site the autopilot announced ("gliding
    to home", "gliding to rally point K"); NaN without an announcement or a touchdown."""
    site = None
    for _, _, text in events:
        m = re.search(r"gliding to (home|rally point (\d+))", text)
        if m:
            if m[1] == "home":
                site = (0.0, 0.0)
            elif 0 < int(m[2]) <= len(sc.rally):
                q = sc.rally[int(m[2]) - 1]
                n, e, _ = geodesy.geodetic_to_ned(q.x * 1e-7, q.y * 1e-7, sc.home[2], sc.home)
                site = (n, e)
    down = next((r for r in truth if r.get("state") == 2), None)
    if site is None or down is None:
        return math.nan
    return math.hypot(down["pn"] - site[0], down["pe"] - site[1])


def touchdown_state(truth: list) -> tuple[float, float]:
    """How the aircraft met the ground, on truth: the sink rate (m/s, down) and the bank (deg) of
    the last row in the air before the first on the ground."""
    last = None
    for r in truth:
        if r.get("state", 1) == 2:
            break
        if r.get("state", 1) == 1:
            last = r
    if last is None:
        return math.nan, math.nan
    return float(last["vd"]), abs(math.degrees(float(last.get("roll", 0.0))))


def estimate_rms(flight: dict, truth: list, state: str, t_from: float, t_to: float) -> float:
    """RMS of the autopilot's estimate of ``state`` against truth (truth rows, nearest earlier
    autopilot row; angles wrapped). ``flight``: the record's columns
    (:func:`contract.flightlog.load_flight`)."""
    import numpy as np
    col, true = ESTIMATES[state]
    ft = flight.get("t", np.zeros(0)) if flight else np.zeros(0)
    acc, n = 0.0, 0
    for r in truth:
        if not (t_from <= r["t"] <= t_to) or r.get("state", 1) != 1:
            continue
        j = int(np.searchsorted(ft, r["t"] + 1e-9, side="right")) - 1
        if j < 0:
            continue
        d = float(flight[col][j]) - true(r)
        if state in ("roll", "pitch"):
            d = math.atan2(math.sin(d), math.cos(d))
        acc += d * d
        n += 1
    return math.sqrt(acc / n) if n else math.nan
