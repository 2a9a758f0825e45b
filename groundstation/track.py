"""Flight-quality figures from a truth record and the mission flown (pure functions).

Cross-track error is the distance of the true position from the planned leg the aircraft is on
(the leg of the segment it is closest to, in order, so crossing legs do not confuse it);
altitude error on level legs is measured against the leg's altitude; airspeed error against the
commanded cruise speed.
"""

from __future__ import annotations

import csv
import math

from contract import geodesy
from contract import mission as mi


def mission_polyline(items, home):
    """(n, e, h) of the waypoint-like items, in order (NED about home, h above home)."""
    pts = []
    for it in items:
        if it.command in (mi.NAV_WAYPOINT, mi.NAV_LOITER_TIME, mi.NAV_LOITER_TURNS, mi.NAV_LOITER_UNLIM):
            n, e, _ = geodesy.geodetic_to_ned(it.lat, it.lon, home[2], home)
            h = it.z if it.frame in mi.RELATIVE_FRAMES else it.z - home[2]
            pts.append((n, e, h))
    return pts


def read_truth(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return [{k: float(v) for k, v in r.items()} for r in rows]


def segment_distance(pn, pe, a, b):
    """Signed cross-track distance from the segment a->b (+ right of it) and the fraction along."""
    dn, de = b[0] - a[0], b[1] - a[1]
    length2 = dn * dn + de * de
    if length2 < 1e-9:
        return math.hypot(pn - a[0], pe - a[1]), 0.0
    s = ((pn - a[0]) * dn + (pe - a[1]) * de) / length2
    cross = ((pe - a[1]) * dn - (pn - a[0]) * de) / math.sqrt(length2)
    return cross, s


def flight_figures(truth, points, start=(0.0, 0.0), cruise: float = 10.0, t_from: float = 0.0,
                   t_to: float | None = None) -> dict:
    """Cross-track RMS and max over the mission, altitude RMS and airspeed error on level legs.

    ``truth`` rows need t, pn, pe, pd, airspeed; ``points`` from :func:`mission_polyline`;
    ``start`` is where the first leg begins. Rows advance to the next leg when the aircraft passes
    it or once, in its last fifth, the next leg is the nearer: a leg is judged until the aircraft
turns onto the next.
    """
    legs = [((start[0], start[1], points[0][2]), points[0])] + list(zip(points[:-1], points[1:]))
    k = 0
    xt, herr, verr = [], [], []
    for r in truth:
        if r["t"] < t_from or (t_to is not None and r["t"] > t_to):
            continue
        if r.get("state", 1) != 1:
            continue
        while k < len(legs) - 1:
            cross, s = segment_distance(r["pn"], r["pe"], legs[k][0], legs[k][1])
            nxt, _ = segment_distance(r["pn"], r["pe"], legs[k + 1][0], legs[k + 1][1])
            if s < 1.0 and not (s > 0.8 and abs(nxt) < abs(cross)):
                break
            k += 1                            # past the leg, or already turning onto the next
        a, b = legs[k]
        cross, s = segment_distance(r["pn"], r["pe"], a, b)
        if s > 1.05 and k == len(legs) - 1:
            break                             # past the last waypoint: done
        xt.append(cross)
        level = abs(a[2] - b[2]) < 0.5
        if level and 0.15 < s < 0.9:          # on a level leg, away from the turns
            herr.append(-r["pd"] - b[2])
            verr.append(r["airspeed"] - cruise)
    rms = lambda v: math.sqrt(sum(x * x for x in v) / len(v)) if v else float("nan")
    return {"crosstrack_rms": rms(xt), "crosstrack_max": max((abs(x) for x in xt), default=float("nan")),
            "altitude_rms": rms(herr), "airspeed_err_max": max((abs(x) for x in verr), default=float("nan")),
            "airspeed_err_rms": rms(verr), "samples": len(xt), "legs": len(legs)}
