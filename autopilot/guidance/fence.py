"""The geofence and the rally points: plans of the mission protocol's FENCE and RALLY types.

A fence is inclusion and exclusion zones -- polygons and circles, in local north/east metres
about home. The aircraft is inside the fence when it is in at least one inclusion zone (or
there is none) and in no exclusion zone; PX4 reads several inclusion zones the same way (their
union). Rally points are where RTL goes when one is nearer than home (PX4's RTL_TYPE 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from contract import geodesy
from contract import mission as mi

__all__ = ["Geofence", "RallyPoint", "fence_from_items", "rally_from_items", "point_in_polygon"]


def point_in_polygon(n: float, e: float, poly: list[tuple[float, float]]) -> bool:
    """Even-odd ray test of (n, e) against the polygon's (n, e) vertices."""
    inside = False
    j = len(poly) - 1
    for i in range(len(poly)):
        ni, ei = poly[i]
        nj, ej = poly[j]
        if (ei > e) != (ej > e) and n < (nj - ni) * (e - ei) / (ej - ei) + ni:
            inside = not inside
        j = i
    return inside


@dataclass
class Zone:
    inclusion: bool
    polygon: list[tuple[float, float]] | None = None      # (n, e) vertices, m
    centre: tuple[float, float] | None = None             # circle centre (n, e), m
    radius: float = 0.0

    def contains(self, n: float, e: float) -> bool:
        if self.polygon is not None:
            return point_in_polygon(n, e, self.polygon)
        return math.hypot(n - self.centre[0], e - self.centre[1]) <= self.radius

    def describe(self) -> str:
        kind = "inclusion" if self.inclusion else "exclusion"
        if self.polygon is not None:
            return f"{kind} polygon of {len(self.polygon)} vertices"
        return f"{kind} circle of {self.radius:.0f} m"


@dataclass
class Geofence:
    zones: list[Zone] = field(default_factory=list)
    return_point: tuple[float, float, float] | None = None   # (n, e, h about home)

    def __bool__(self) -> bool:
        return bool(self.zones)

    def breach(self, n: float, e: float) -> str | None:
        """Why (n, e) is outside the fence, or None when it is inside."""
        inclusions = [z for z in self.zones if z.inclusion]
        if inclusions and not any(z.contains(n, e) for z in inclusions):
            return "outside the " + (inclusions[0].describe() if len(inclusions) == 1 else "inclusion zones")
        for z in self.zones:
            if not z.inclusion and z.contains(n, e):
                return "inside the " + z.describe()
        return None

    def path_breach(self, n0: float, e0: float, n1: float, e1: float, margin: float = 0.0,
                    step: float = 5.0) -> str | None:
        """Why the straight path (n0, e0) -> (n1, e1) leaves the fence, or None when it stays in.

        Points every ``step`` m are tested with :meth:`breach`; exclusion circles are grown by
        ``margin`` m (the aircraft's turn onto the path and its tracking error), so a path that
        only grazes one counts as crossing it.
        """
        length = math.hypot(n1 - n0, e1 - e0)
        count = max(1, int(math.ceil(length / step)))
        for k in range(count + 1):
            n = n0 + (n1 - n0) * k / count
            e = e0 + (e1 - e0) * k / count
            why = self.breach(n, e)
            if why is not None:
                return why
            for z in self.zones:
                if not z.inclusion and z.polygon is None and \
                        math.hypot(n - z.centre[0], e - z.centre[1]) <= z.radius + margin:
                    return f"within {margin:.0f} m of the {z.describe()}"
        return None


@dataclass(frozen=True)
class RallyPoint:
    n: float
    e: float
    h: float            # height above home, m


def _local(item: mi.MissionItem, home) -> tuple[float, float, float]:
    n, e, _ = geodesy.geodetic_to_ned(item.lat, item.lon, home[2], home)
    h = item.z if item.frame in mi.RELATIVE_FRAMES else item.z - home[2]
    return n, e, h


def fence_from_items(items: list[mi.MissionItem], home) -> Geofence:
    """The fence of a checked fence plan (:func:`contract.mission.check_fence`) about ``home``."""
    fence = Geofence()
    k = 0
    while k < len(items):
        it = items[k]
        if it.command in (mi.FENCE_POLYGON_INCLUSION, mi.FENCE_POLYGON_EXCLUSION):
            count = int(it.param1)
            poly = [_local(v, home)[:2] for v in items[k:k + count]]
            fence.zones.append(Zone(it.command == mi.FENCE_POLYGON_INCLUSION, polygon=poly))
            k += count
            continue
        if it.command in (mi.FENCE_CIRCLE_INCLUSION, mi.FENCE_CIRCLE_EXCLUSION):
            fence.zones.append(Zone(it.command == mi.FENCE_CIRCLE_INCLUSION, centre=_local(it, home)[:2],
                                    radius=float(it.param1)))
        elif it.command == mi.FENCE_RETURN_POINT:
            fence.return_point = _local(it, home)
        k += 1
    return fence


def rally_from_items(items: list[mi.MissionItem], home) -> list[RallyPoint]:
    return [RallyPoint(*_local(it, home)) for it in items if it.command == mi.RALLY_POINT]
