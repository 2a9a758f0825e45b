"""Mission files: QGroundControl ``.plan`` (JSON), ``QGC WPL 110`` and plain CSV.

All three read into a list of :class:`contract.mission.MissionItem` (seq 0 = first real item)
or raise :class:`MissionFileError` with ``file:line:column: reason``. ``write_plan`` and
``write_wpl`` write them back.

- ``.plan``: ``mission.items`` of type ``SimpleItem`` (command, frame, params[7], autoContinue,
  doJumpId); complex items (surveys, ...) are refused. The MAVLink ``params`` are p1..p4,
  latitude, longitude, altitude. A DO_JUMP's params[0] is the ``doJumpId`` of its target, as
  QGroundControl writes it (home = 0, the first item 1; ``MissionController::_loadJsonMissionFileV2``
  resolves it, and for a PX4 vehicle ``PlanManager::writeMissionItems`` sends no home item and
  lowers every seq and jump target by one): here it becomes the target's index in the list.
- ``QGC WPL 110``: tab-separated INDEX CURRENT_WP COORD_FRAME COMMAND P1 P2 P3 P4 LAT LON ALT
  AUTOCONTINUE. A first line with index 0 and CURRENT_WP 1 is the home position (the common
  convention of QGC and MAVProxy exports) and is skipped; a DO_JUMP's P1 counts the lines with the
  home line as 0 (as MAVProxy's ``wp load`` and Mission Planner read it), so it is lowered by one
  with it.

Writing does the reverse, so a mission read, uploaded, downloaded and written gives the same file.
- CSV: ``lat, lon, alt[, speed]`` per line (an optional header line), altitude relative to home;
  a speed column inserts DO_CHANGE_SPEED where the speed changes.
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import replace
from pathlib import Path

from contract import mission as mi


class MissionFileError(ValueError):
    """A mission file that cannot be read; the message names the place."""


def _item(seq, frame, command, params, autocontinue=1, where=""):
    p = [float("nan") if v is None else float(v) for v in params]
    if len(p) != 7:
        raise MissionFileError(f"{where}: expected 7 params, got {len(p)}")
    lat, lon = p[4], p[5]
    if command in mi.NAV_COMMANDS:
        if not (math.isfinite(lat) and math.isfinite(lon)):
            if command not in mi.UNPLACED_NAV + (mi.NAV_TAKEOFF, mi.NAV_LAND):   # no position of their own
                raise MissionFileError(f"{where}: latitude/longitude missing")
            lat = lon = 0.0
        if not (-90 <= lat <= 90):
            raise MissionFileError(f"{where}: latitude {lat:g} out of range")
        if not (-180 <= lon <= 180):
            raise MissionFileError(f"{where}: longitude {lon:g} out of range")
        x, y = int(round(lat * 1e7)), int(round(lon * 1e7))
    else:
        x, y = 0, 0
    z = p[6] if math.isfinite(p[6]) else 0.0
    return mi.MissionItem(seq, int(frame), int(command), *(0.0 if math.isnan(v) else v for v in p[:4]),
                          x, y, z, 0, int(autocontinue))


def read_plan(path) -> list[mi.MissionItem]:
    p = Path(path)
    text = _read(p)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{p}:{exc.lineno}:{exc.colno}: {exc.msg}") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionFileError(f"{p}:1:1: not a QGroundControl plan (fileType is not 'Plan')")
    items_json = doc.get("mission", {}).get("items")
    if not isinstance(items_json, list):
        raise MissionFileError(f"{p}:1:1: no mission.items list")
    lines = text.splitlines()
    items, wheres, jump_ids = [], [], {}
    for i, it in enumerate(items_json):
        where = f"{p}:{_find_line(lines, i)}:1: item {i}"
        if not isinstance(it, dict):
            raise MissionFileError(f"{where}: not an object")
        if it.get("type") != "SimpleItem":
            raise MissionFileError(f"{where}: {it.get('type')!r} items (surveys, patterns) are not supported")
        for key in ("command", "frame", "params"):
            if key not in it:
                raise MissionFileError(f"{where}: lacks {key!r}")
        jid = it.get("doJumpId", i + 1)           # QGC numbers its items so (home = 0)
        if isinstance(jid, bool) or not isinstance(jid, int):
            raise MissionFileError(f"{where}: doJumpId {jid!r} is not a whole number")
        if jid in jump_ids:
            raise MissionFileError(f"{where}: doJumpId {jid} is also item {jump_ids[jid]}'s")
        jump_ids[jid] = len(items)
        items.append(_item(len(items), it["frame"], it["command"], it["params"],
                           1 if it.get("autoContinue", True) else 0, where))
        wheres.append(where)
    for k, (it, where) in enumerate(zip(items, wheres)):
        if it.command == mi.DO_JUMP:
            target = it.param1
            if target != int(target) or int(target) not in jump_ids:
                raise MissionFileError(f"{where}: DO_JUMP to doJumpId {target:g}, which no item of the plan has")
            items[k] = replace(it, param1=float(jump_ids[int(target)]))
    return items


def _latlon(v, where: str, n: int = 2) -> list[float]:
    if not (isinstance(v, list) and len(v) >= n and all(isinstance(x, (int, float)) and math.isfinite(x) for x in v[:n])):
        raise MissionFileError(f"{where}: expected [lat, lon{', alt' if n == 3 else ''}] numbers, got {v!r}")
    return [float(x) for x in v[:n]]


def _e7(deg: float) -> int:
    return int(round(deg * 1e7))


def read_plan_fence_rally(path) -> tuple[list[mi.MissionItem], list[mi.MissionItem]]:
    """The ``geoFence`` (polygons, circles, breach return point) and ``rallyPoints`` of a
    QGroundControl .plan as the items of the FENCE and RALLY mission types (what QGC uploads).
    A plan without them gives two empty lists."""
    p = Path(path)
    try:
        doc = json.loads(_read(p))
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{p}:{exc.lineno}:{exc.colno}: {exc.msg}") from None
    fence: list[mi.MissionItem] = []
    gf = doc.get("geoFence") or {}
    for k, poly in enumerate(gf.get("polygons") or []):
        where = f"{p}: geoFence.polygons[{k}]"
        if not isinstance(poly, dict) or not isinstance(poly.get("polygon"), list) or len(poly["polygon"]) < 3:
            raise MissionFileError(f"{where}: a polygon needs 'polygon' with at least 3 [lat, lon] vertices")
        cmd = mi.FENCE_POLYGON_INCLUSION if poly.get("inclusion", True) else mi.FENCE_POLYGON_EXCLUSION
        n = len(poly["polygon"])
        for j, v in enumerate(poly["polygon"]):
            lat, lon = _latlon(v, f"{where}.polygon[{j}]")
            fence.append(mi.MissionItem(len(fence), mi.FRAME_GLOBAL, cmd, float(n), x=_e7(lat), y=_e7(lon)))
    for k, circ in enumerate(gf.get("circles") or []):
        where = f"{p}: geoFence.circles[{k}]"
        c = circ.get("circle") if isinstance(circ, dict) else None
        if not isinstance(c, dict) or "center" not in c or not isinstance(c.get("radius"), (int, float)):
            raise MissionFileError(f"{where}: a circle needs 'circle': {{'center': [lat, lon], 'radius': m}}")
        lat, lon = _latlon(c["center"], f"{where}.circle.center")
        cmd = mi.FENCE_CIRCLE_INCLUSION if circ.get("inclusion", True) else mi.FENCE_CIRCLE_EXCLUSION
        fence.append(mi.MissionItem(len(fence), mi.FRAME_GLOBAL, cmd, float(c["radius"]), x=_e7(lat), y=_e7(lon)))
    if gf.get("breachReturn"):
        lat, lon, alt = _latlon(gf["breachReturn"], f"{p}: geoFence.breachReturn", 3)
        fence.append(mi.MissionItem(len(fence), mi.FRAME_GLOBAL_RELATIVE_ALT, mi.FENCE_RETURN_POINT,
                                    x=_e7(lat), y=_e7(lon), z=alt))
    rally: list[mi.MissionItem] = []
    rp = doc.get("rallyPoints") or {}
    for k, pt in enumerate(rp.get("points") or []):
        where = f"{p}: rallyPoints.points[{k}]"
        frame = mi.FRAME_GLOBAL_RELATIVE_ALT              # version 2: [lat, lon, alt above home]
        if isinstance(pt, dict):                          # version 3: {"coordinate": [...], "frame": N}
            frame = int(pt.get("frame", frame))
            pt = pt.get("coordinate")
        lat, lon, alt = _latlon(pt, where, 3)
        rally.append(mi.MissionItem(len(rally), frame, mi.RALLY_POINT, x=_e7(lat), y=_e7(lon), z=alt))
    for mtype, items in ((mi.TYPE_FENCE, fence), (mi.TYPE_RALLY, rally)):
        code, why = mi.check_plan(mtype, items)
        if code != mi.ACCEPTED:
            raise MissionFileError(f"{p}: {mi.TYPE_NAMES[mtype]}: {why}")
    return fence, rally


def _find_line(lines, index):
    """Best-effort line of the index-th mission item (the index-th '"type"' key after "items")."""
    count = -1
    started = False
    for n, line in enumerate(lines, 1):
        if '"items"' in line:
            started = True
        if started and '"type"' in line and ("SimpleItem" in line or "ComplexItem" in line or "Item" in line):
            count += 1
            if count == index:
                return n
    return 1


def read_wpl(path) -> list[mi.MissionItem]:
    p = Path(path)
    lines = _read(p).splitlines()
    if not lines or not lines[0].startswith("QGC WPL"):
        raise MissionFileError(f"{p}:1:1: first line must be 'QGC WPL 110'")
    if lines[0].split()[-1] != "110":
        raise MissionFileError(f"{p}:1:9: version {lines[0].split()[-1]!r} not supported (110)")
    items, line_of = [], []
    home = False
    for n, line in enumerate(lines[1:], 2):
        if not line.strip():
            continue
        fields = line.split("\t") if "\t" in line else line.split()
        if len(fields) != 12:
            raise MissionFileError(f"{p}:{n}:1: expected 12 fields, got {len(fields)}")
        vals = _numbers(fields, f"{p}:{n}", finite=False)
        index, current, frame, command = (int(v) for v in vals[:4])
        if not items and not home and index == 0 and current == 1:
            home = True                                # home line: not an item of the mission
            continue
        items.append(_item(len(items), frame, command, vals[4:11], int(vals[11]), f"{p}:{n}:1"))
        line_of.append(n)
    if home:
        # the file's jump targets count the home line as 0: the items are one lower now
        for k, (it, n) in enumerate(zip(items, line_of)):
            if it.command == mi.DO_JUMP:
                if it.param1 < 1:
                    raise MissionFileError(f"{p}:{n}:5: DO_JUMP to line {it.param1:g}, the home line, "
                                           "which is no mission item")
                items[k] = replace(it, param1=it.param1 - 1.0)
    return items


def _numbers(fields, where: str, finite: bool) -> list[float]:
    """The fields of one line as floats; the error names the line and column (field number)."""
    vals = []
    for col, f in enumerate(fields, 1):
        try:
            v = float(f)
        except ValueError:
            raise MissionFileError(f"{where}:{col}: {f!r} is not a number") from None
        if finite and not math.isfinite(v):
            raise MissionFileError(f"{where}:{col}: {f!r} is not finite")
        vals.append(v)
    return vals


def read_csv(path) -> list[mi.MissionItem]:
    p = Path(path)
    items = []
    speed = None
    for n, line in enumerate(_read(p).splitlines(), 1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        fields = [f.strip() for f in text.split(",")]
        if n == 1 and fields and fields[0].lower().startswith("lat"):
            continue
        if len(fields) not in (3, 4):
            raise MissionFileError(f"{p}:{n}:1: expected lat, lon, alt[, speed], got {len(fields)} fields")
        vals = _numbers(fields, f"{p}:{n}", finite=True)
        if len(vals) == 4 and vals[3] != speed:
            speed = vals[3]
            if not 0 < speed <= 40:
                raise MissionFileError(f"{p}:{n}:4: speed {speed:g} m/s not in (0, 40]")
            items.append(_item(len(items), mi.FRAME_MISSION, mi.DO_CHANGE_SPEED,
                               [0, speed, -1, 0, 0, 0, 0], 1, f"{p}:{n}:4"))
        items.append(_item(len(items), mi.FRAME_GLOBAL_RELATIVE_ALT, mi.NAV_WAYPOINT,
                           [0, 0, 0, float("nan"), vals[0], vals[1], vals[2]], 1, f"{p}:{n}:1"))
    if not items:
        raise MissionFileError(f"{p}:1:1: no waypoints")
    return items


def _read(p: Path) -> str:
    try:
        return p.read_text()
    except FileNotFoundError:
        raise MissionFileError(f"{p}: no such file") from None
    except UnicodeDecodeError as exc:
        raise MissionFileError(f"{p}:1:{exc.start + 1}: not a text file") from None
    except OSError as exc:
        raise MissionFileError(f"{p}: {exc.strerror}") from None


def read_mission(path) -> list[mi.MissionItem]:
    """Read a .plan, QGC WPL 110 or CSV mission (by content, then by extension)."""
    p = Path(path)
    text = _read(p)
    head = text.lstrip()[:20]
    if head.startswith("{"):
        items = read_plan(p)
    elif head.startswith("QGC WPL"):
        items = read_wpl(p)
    else:
        items = read_csv(p)
    code, why = mi.check_mission(items)
    if code != mi.ACCEPTED:
        raise MissionFileError(f"{p}: {why}")
    return items


def _fence_json(fence) -> dict:
    polygons, circles, ret = [], [], None
    k = 0
    while k < len(fence):
        it = fence[k]
        if it.command in (mi.FENCE_POLYGON_INCLUSION, mi.FENCE_POLYGON_EXCLUSION):
            n = int(it.param1)
            polygons.append({"inclusion": it.command == mi.FENCE_POLYGON_INCLUSION, "version": 1,
                             "polygon": [[v.lat, v.lon] for v in fence[k:k + n]]})
            k += n
            continue
        if it.command in (mi.FENCE_CIRCLE_INCLUSION, mi.FENCE_CIRCLE_EXCLUSION):
            circles.append({"inclusion": it.command == mi.FENCE_CIRCLE_INCLUSION, "version": 1,
                            "circle": {"center": [it.lat, it.lon], "radius": it.param1}})
        elif it.command == mi.FENCE_RETURN_POINT:
            ret = [it.lat, it.lon, it.z]
        k += 1
    out = {"version": 2, "circles": circles, "polygons": polygons}
    if ret:
        out["breachReturn"] = ret
    return out


def _home_and_items(items, home):
    """A mission's home (the given one, or a home line's) and the items after any home line,
    with the index the first of them has in ``items`` (1 after a home line, else 0)."""
    items = list(items)
    if mi.has_home_line(items):
        first = items[0]
        return (home or (first.lat, first.lon, first.z)), items[1:], 1
    return home, items, 0


def write_plan(items, path, home=None, cruise_speed=10.0, fence=(), rally=()) -> None:
    """Write ``items`` (and a fence and rally points) as a QGroundControl .plan: a home line goes
    to ``plannedHomePosition``; DO_JUMP targets become their items' ``doJumpId`` (index + 1)."""
    home, items, offset = _home_and_items(items, home)
    out = []
    for i, it in enumerate(items):
        lat = it.lat if it.is_nav else 0.0
        lon = it.lon if it.is_nav else 0.0
        p1 = it.param1 - offset + 1 if it.command == mi.DO_JUMP else it.param1
        params = [None if isinstance(v, float) and math.isnan(v) else _as_sent(v)
                  for v in (p1, it.param2, it.param3, it.param4)] + [lat, lon, _as_sent(it.z)]
        out.append({"type": "SimpleItem", "command": it.command, "frame": it.frame, "params": params,
                    "autoContinue": bool(it.autocontinue), "doJumpId": i + 1, "AMSLAltAboveTerrain": None,
                    "Altitude": _as_sent(it.z), "AltitudeMode": 1})
    doc = {"fileType": "Plan", "version": 1, "groundStation": "zagi-gcs",
           "mission": {"version": 2, "firmwareType": 0, "vehicleType": 1, "cruiseSpeed": cruise_speed,
                       "hoverSpeed": 5, "items": out,
                       # at HOME_POSITION's resolution (degE7, mm): a home read back from the vehicle is the same
                       "plannedHomePosition": [round(home[0], 7), round(home[1], 7), round(home[2], 3)] if home
                       else [0, 0, 0]},
           "geoFence": _fence_json(list(fence)),
           "rallyPoints": {"version": 2, "points": [[r.lat, r.lon, r.z] for r in rally]}}
    Path(path).write_text(json.dumps(doc, indent=4))


def _as_sent(v):
    """A parameter as MISSION_ITEM_INT carries it (float32), as the shortest decimal that gives
    that float32: a mission written, uploaded, downloaded and written again reads the same."""
    if v is None or not math.isfinite(v):
        return v
    f32 = _F32.unpack(_F32.pack(v))[0]
    for digits in range(1, 10):
        short = float(f"{f32:.{digits}g}")
        if _F32.unpack(_F32.pack(short))[0] == f32:
            return int(short) if short == int(short) else short
    return f32


_F32 = struct.Struct("<f")


def _wpl_number(v: float) -> str:
    """A parameter as the files have it: a whole number without a point, else its shortest form."""
    return str(_as_sent(float(v)))


def write_wpl(items, path, home=None) -> None:
    """Write ``items`` as QGC WPL 110: line 0 the home (``home``, a home line of ``items``, or
    zeros), then the items from 1, DO_JUMP targets counted so (one above their index here)."""
    home, items, offset = _home_and_items(items, home)
    lines = ["QGC WPL 110"]
    h = home or (0.0, 0.0, 0.0)
    lines.append("\t".join(map(str, [0, 1, 0, 16, 0, 0, 0, 0, f"{h[0]:.7f}", f"{h[1]:.7f}", f"{h[2]:.2f}", 1])))
    for i, it in enumerate(items, 1):
        p1 = it.param1 - offset + 1 if it.command == mi.DO_JUMP else it.param1
        lines.append("\t".join(map(str, [i, 0, it.frame, it.command, *map(_wpl_number, (p1, it.param2, it.param3, it.param4)),
                                         f"{it.lat:.7f}", f"{it.lon:.7f}", f"{it.z:.2f}", it.autocontinue])))
    Path(path).write_text("\n".join(lines) + "\n")
