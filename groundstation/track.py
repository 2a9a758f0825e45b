"""Flight-quality figures from a truth record and the mission as it was flown (pure functions).

The legs are those the mission executor flew, read from the autopilot's flight record (its
``mode`` and ``mission_seq`` at every step): a leg runs from the waypoint reached last (or from
where the aircraft was when its item became current, if none was) to the current item, so a
DO_JUMP's laps, a loiter and a return are judged against what the executor asked for, not the
list of items in order. Cross-track error is the distance of the true position from that leg
(from the loiter circle once the aircraft is on it); altitude error on level legs is measured
against the leg's height; airspeed error against the commanded cruise speed. Steps outside
Mission mode (a hold or a return the user commanded) are not judged.
"""

from __future__ import annotations

import bisect
import math

from contract import geodesy
from contract import mission as mi
from contract.flightlog import MODE_CODES

__all__ = ["flight_figures", "mission_polyline", "segment_distance"]

#: items whose position the aircraft flies to (their leg ends there)
_PLACED = (mi.NAV_WAYPOINT, mi.NAV_LOITER_TIME, mi.NAV_LOITER_TURNS, mi.NAV_LOITER_UNLIM)
_LOITERS = (mi.NAV_LOITER_TIME, mi.NAV_LOITER_TURNS, mi.NAV_LOITER_UNLIM)
_MISSION = MODE_CODES["mission"]
#: a first leg begun this far (m) from its height is a climb or a descent, not a level leg
LEVEL_START_M = 5.0


def _local(item, home) -> tuple[float, float, float]:
    n, e, _ = geodesy.geodetic_to_ned(item.lat, item.lon, home[2], home)
    h = item.z if item.frame in mi.RELATIVE_FRAMES else item.z - home[2]
    return n, e, h


def mission_polyline(items, home):
    """(n, e, h) of the waypoint-like items in list order (NED about home, h above home): the
    plan as drawn (report plots), not as flown."""
    return [_local(it, home) for it in items if it.command in _PLACED]


def segment_distance(pn, pe, a, b):
    """Signed cross-track distance from the segment a->b (+ right of it) and the fraction along."""
    dn, de = b[0] - a[0], b[1] - a[1]
    length2 = dn * dn + de * de
    if length2 < 1e-9:
        return math.hypot(pn - a[0], pe - a[1]), 0.0
    s = ((pn - a[0]) * dn + (pe - a[1]) * de) / length2
    cross = ((pe - a[1]) * dn - (pn - a[0]) * de) / math.sqrt(length2)
    return cross, s


def _to_segment(pn, pe, a, b) -> float:
    """Distance from the point to the segment a->b (its ends included)."""
    dn, de = b[0] - a[0], b[1] - a[1]
    length2 = dn * dn + de * de
    s = 0.0 if length2 < 1e-9 else max(0.0, min(1.0, ((pn - a[0]) * dn + (pe - a[1]) * de) / length2))
    return math.hypot(pn - a[0] - s * dn, pe - a[1] - s * de)


def flight_figures(truth, items, home, flown, cruise: float = 10.0, t_from: float = 0.0,
                   t_to: float | None = None, loiter_radius: float = 40.0) -> dict:
    """Cross-track RMS and max over the legs flown, altitude RMS and airspeed error on level legs.

    ``truth`` rows need t, pn, pe, pd, airspeed (``state`` 1 while flying, if given); ``flown``
    the flight record's columns ``t``, ``mode`` and ``mission_seq``
    (:func:`contract.flightlog.load_flight`); ``loiter_radius`` is NAV_LOITER_RAD, the radius of
    a loiter item without one. Only rows between ``t_from`` and ``t_to`` are judged.
    """
    ft, modes, seqs = (list(map(float, flown[k])) for k in ("t", "mode", "mission_seq"))
    where = {k: _local(it, home) for k, it in enumerate(items) if it.command in _PLACED}
    xt, herr, verr = [], [], []
    cur, last, leg, before, legs, circling = None, None, None, None, 0, False
    for r in truth:
        if r["t"] < t_from or (t_to is not None and r["t"] > t_to) or r.get("state", 1) != 1:
            continue
        j = bisect.bisect_right(ft, r["t"] + 1e-9) - 1
        if j < 0 or int(modes[j]) != _MISSION:
            continue
        seq = int(seqs[j])
        if not 0 <= seq < len(items):
            continue
        if seq != cur:
            # the item changed: the leg that ended leaves its end point as the next one's start
            if cur is not None and cur in where:
                last = where[cur]
            elif cur is not None:                      # takeoff, delay, ...: from where it is now
                last = None
            cur, item = seq, items[seq]
            if seq in where:
                b = where[seq]
                # from where the aircraft is: at the leg's height (an air start) the leg is level;
                # far below it (a hand launch's climb to the first waypoint) it is not
                h = -r["pd"] if abs(-r["pd"] - b[2]) > LEVEL_START_M else b[2]
                a = last if last is not None else (r["pn"], r["pe"], h)
            elif item.command == mi.NAV_RETURN_TO_LAUNCH:
                b = (0.0, 0.0, None)
                a = last if last is not None else (r["pn"], r["pe"], None)
            else:
                b = a = None                           # no leg of its own (takeoff, land, delay)
            before = leg[:2] if leg is not None else None
            leg = (a, b, item) if b is not None else None
            legs += leg is not None
            circling = False
        if leg is None:
            continue
        a, b, item = leg
        if item.command in _LOITERS:
            radius = abs(item.param3) or loiter_radius
            dist = math.hypot(r["pn"] - b[0], r["pe"] - b[1])
            # on the circle from where the executor starts it (within 1.5 radii) to the item's end
            circling = circling or dist < 1.5 * radius
            if circling:
                xt.append(dist - radius)
                continue
        cross, s = segment_distance(r["pn"], r["pe"], a, b)
        # from the leg flown, or from the one before it while that is nearer: the executor turns
        # onto the next leg ahead of the corner (its fillet), on a path between the two
        near = _to_segment(r["pn"], r["pe"], a, b)
        if before is not None:
            near = min(near, _to_segment(r["pn"], r["pe"], *before))
        xt.append(math.copysign(near, cross))
        if a[2] is not None and b[2] is not None and abs(a[2] - b[2]) < 0.5 and 0.15 < s < 0.9:
            herr.append(-r["pd"] - b[2])               # on a level leg, away from the turns
            verr.append(r["airspeed"] - cruise)
    rms = lambda v: math.sqrt(sum(x * x for x in v) / len(v)) if v else float("nan")
    return {"crosstrack_rms": rms(xt), "crosstrack_max": max((abs(x) for x in xt), default=float("nan")),
            "altitude_rms": rms(herr), "airspeed_err_max": max((abs(x) for x in verr), default=float("nan")),
            "airspeed_err_rms": rms(verr), "samples": len(xt), "legs": legs}
