"""Mission execution: which item is current, where to fly, when an item is reached.

Items come from the mission protocol (:class:`contract.mission.MissionItem`). The executor
turns the current item into a :class:`Target` -- a line to follow (from the previous
waypoint, or from where the aircraft was when the item became current) or an orbit -- and
reports reached items. Acceptance: within the item's acceptance radius (param2, or
NAV_ACC_RAD) or past the plane through the waypoint normal to the leg. DO_CHANGE_SPEED and
DO_JUMP act when they become current. After the last item the aircraft orbits the last
position (mission complete).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from contract import geodesy
from contract import mission as mi


@dataclass
class Target:
    kind: str                     # "line" or "orbit"
    n: float                      # line end / orbit centre, NED about home (m)
    e: float
    h: float                      # height above home (m)
    start_n: float = 0.0          # line start
    start_e: float = 0.0
    radius: float = 40.0          # orbit radius (m)
    direction: int = 1            # +1 clockwise
    airspeed: float | None = None


class MissionExecutor:
    def __init__(self, items: list, params):
        self.items = list(items)
        self.params = params
        #: the first item flown: 1 after a WPL file's home line (contract.mission.has_home_line)
        self.first = 1 if mi.has_home_line(self.items) else 0
        self.current = self.first
        self._land = None                     # the NAV_LAND glide: (start n, e, h) when it began
        self._delay_at = None                 # NAV_DELAY: where the aircraft waits (n, e, h)
        self.complete = False
        self.reached: list[int] = []          # seq of items reached since the last read
        self.jump_counts: dict[int, int] = {}
        self.speed: float | None = None       # from DO_CHANGE_SPEED
        self._start = None                    # line start for the current leg (n, e)
        self._local_cache: dict = {}          # (lat, lon, z, frame, home) -> (n, e, h)
        self._loiter_start_t = None
        self._loiter_angle = 0.0
        self._last_bearing = None
        self._hold = None                     # orbit after completion

    def __len__(self):
        return len(self.items)

    def set_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.items):
            return False
        self.current = max(seq, self.first)
        self._land = None
        self.complete = False
        self._start = None
        self._loiter_start_t = None
        self._loiter_angle = 0.0
        return True

    def _local(self, item, home):
        """The item's (north, east, height above home); kept per (item, home): a leg asks for
        its two ends every frame."""
        key = (item.lat, item.lon, item.z, item.frame, tuple(home))
        got = self._local_cache.get(key)
        if got is None:
            n, e, _ = geodesy.geodetic_to_ned(item.lat, item.lon, home[2], home)
            h = item.z if item.frame in mi.RELATIVE_FRAMES else item.z - home[2]
            if len(self._local_cache) > 4096:
                self._local_cache.clear()
            got = self._local_cache[key] = (n, e, h)
        return got

    def _advance(self, nav, t):
        self.reached.append(self.items[self.current].seq)
        prev = self.items[self.current]
        if prev.is_nav and prev.command not in (mi.NAV_RETURN_TO_LAUNCH, mi.NAV_TAKEOFF, mi.NAV_DELAY):
            self._start = None  # next leg starts at this waypoint (set below)
        self.current += 1
        self._land = None
        self._loiter_start_t = None
        self._loiter_angle = 0.0
        self._last_bearing = None
        if self.current >= len(self.items):
            self.complete = True
            self.current = len(self.items) - 1
            self._hold = (nav.pn, nav.pe, nav.h)
        return prev

    def update(self, nav, t: float, home) -> Target | None:
        """The target for this step (None when the mission is empty)."""
        p = self.params
        if not self.items:
            return None
        if self.complete:
            n, e, h = self._hold
            last = self.items[-1]
            if last.is_nav and last.command not in mi.UNPLACED_NAV:
                n, e, h = self._local(last, home)
            elif last.command == mi.NAV_RETURN_TO_LAUNCH:
                n, e, h = 0.0, 0.0, p["NAV_RTL_ALT"]
            return Target("orbit", n, e, max(h, p["NAV_MIN_ALT"]), radius=p["NAV_LOITER_RAD"],
                          airspeed=self.speed)
        for _ in range(len(self.items) + 1):          # DO items act at once
            item = self.items[self.current]
            if item.command == mi.DO_CHANGE_SPEED:
                if item.param2 > 0:
                    self.speed = float(item.param2)
                self._advance(nav, t)
            elif item.command == mi.DO_LAND_START:      # a marker: where a mission landing begins
                self._advance(nav, t)
            elif item.command == mi.DO_JUMP:
                target, repeat = int(item.param1), int(item.param2)
                done = self.jump_counts.get(item.seq, 0)
                if repeat == -1 or done < repeat:
                    self.jump_counts[item.seq] = done + 1
                    self.reached.append(item.seq)
                    # the next leg starts where the last one ended (the waypoint reached before
                    # the jump), not at the item before the target in the list: that one may be
                    # far from the aircraft (PX4 and ArduPilot fly from the last waypoint too)
                    self.current = target
                else:
                    self._advance(nav, t)
            else:
                break
            if self.complete:
                return self.update(nav, t, home)
        item = self.items[self.current]
        if not item.is_nav:
            # still DO items after a pass over the mission (a jump repeated more times than there
            # are items): orbit here this step, go on with them the next (endless loops without a
            # NAV item are refused on upload, contract.mission.check_mission)
            return Target("orbit", nav.pn, nav.pe, max(nav.h, p["NAV_MIN_ALT"]), radius=p["NAV_LOITER_RAD"],
                          airspeed=self.speed)
        if self._start is None:
            prev = self._previous_nav(home)
            self._start = prev if prev is not None else (nav.pn, nav.pe)
        if item.command == mi.NAV_TAKEOFF:
            _, _, h = self._local(item, home) if item.frame in mi.GLOBAL_FRAMES else (0, 0, item.z)
            h = max(h, p["NAV_TKO_ALT"]) if h <= 0 else h
            if nav.h >= h - 2.0:
                self._advance(nav, t)
                self._start = (nav.pn, nav.pe)
                return self.update(nav, t, home)
            return Target("takeoff", nav.pn, nav.pe, h, airspeed=self.speed)
        if item.command == mi.NAV_LAND:
            return self._land_target(item, nav, home)
        if item.command == mi.NAV_DELAY:
            # wait param1 s circling where the last leg ended (PX4 holds position; a wing circles)
            if self._loiter_start_t is None:
                self._loiter_start_t = t
                self._delay_at = (nav.pn, nav.pe, max(nav.h, p["NAV_MIN_ALT"]))
            if t - self._loiter_start_t >= item.param1:
                self._advance(nav, t)
                self._start = (nav.pn, nav.pe)
                return self.update(nav, t, home)
            n, e, h = self._delay_at
            return Target("orbit", n, e, h, radius=p["NAV_LOITER_RAD"], airspeed=self.speed)
        if item.command == mi.NAV_RETURN_TO_LAUNCH:
            n, e, h = 0.0, 0.0, p["NAV_RTL_ALT"]
        else:
            n, e, h = self._local(item, home)
        h = max(h, p["NAV_MIN_ALT"])
        if item.command in (mi.NAV_LOITER_UNLIM, mi.NAV_LOITER_TURNS, mi.NAV_LOITER_TIME):
            radius = abs(item.param3) if item.param3 else p["NAV_LOITER_RAD"]
            direction = -1 if item.param3 < 0 else 1
            dist = math.hypot(nav.pn - n, nav.pe - e)
            if self._loiter_start_t is None and dist < radius * 1.5:
                self._loiter_start_t = t
                self._last_bearing = math.atan2(nav.pe - e, nav.pn - n)
            if self._loiter_start_t is not None:
                b = math.atan2(nav.pe - e, nav.pn - n)
                if self._last_bearing is not None:
                    self._loiter_angle += abs((b - self._last_bearing + math.pi) % (2 * math.pi) - math.pi)
                self._last_bearing = b
                done = ((item.command == mi.NAV_LOITER_TIME and t - self._loiter_start_t >= item.param1)
                        or (item.command == mi.NAV_LOITER_TURNS
                            and self._loiter_angle >= 2 * math.pi * item.param1))
                if done:
                    self._advance(nav, t)
                    self._start = (nav.pn, nav.pe)
                    return self.update(nav, t, home)
            return Target("orbit", n, e, h, radius=radius, direction=direction, airspeed=self.speed)
        # waypoint (or RTL point): line from the start of the leg
        sn, se = self._start
        acc = item.param2 if item.command == mi.NAV_WAYPOINT and item.param2 > 0 else p["NAV_ACC_RAD"]
        dn, de = n - sn, e - se
        leg = math.hypot(dn, de)
        dist = math.hypot(n - nav.pn, e - nav.pe)
        to_go = ((n - nav.pn) * dn + (e - nav.pe) * de) / leg if leg > 1e-6 else dist
        passed = leg > 1e-6 and to_go < 0
        if item.command == mi.NAV_WAYPOINT and leg > 1e-6:
            # turn anticipation (Beard & McLain's fillets): leave the leg R tan(turn/2) early, with
            # R the turn radius at the bank limit (x1.5 for the roll-in)
            nxt = self._next_waypoint(home)
            if nxt is not None:
                qn, qe = nxt[0] - n, nxt[1] - e
                q = math.hypot(qn, qe)
                if q > 1e-6:
                    cos_turn = max(-1.0, min(1.0, (dn * qn + de * qe) / (leg * q)))
                    turn = min(math.acos(cos_turn), math.radians(120))
                    va = max(nav.airspeed, 5.0)
                    radius = 1.5 * va * va / (9.81 * math.tan(p["NAV_BANK_LIM"]))
                    if to_go <= max(acc, radius * math.tan(turn / 2)) and abs(self._cross(nav, sn, se, dn, de, leg)) < 3 * acc:
                        passed = True
        if dist <= acc or passed:
            if item.command == mi.NAV_RETURN_TO_LAUNCH:
                self._advance(nav, t)
                return self.update(nav, t, home)
            self._advance(nav, t)
            self._start = (n, e)
            return self.update(nav, t, home)
        if leg < 1e-6:
            sn, se = nav.pn, nav.pe
        return Target("line", n, e, h, start_n=sn, start_e=se, airspeed=self.speed)

    def _land_target(self, item, nav, home) -> Target:
        """NAV_LAND: the glide from where the previous leg ended to the touchdown point (the
        item's position; 0, 0 or NaN: straight ahead along the present course), at NAV_LND_ANG.
        It is reached when the flight core has seen the aircraft rest (:meth:`landed`)."""
        if self._land is None:
            sn, se = self._start
            if item.x == 0 and item.y == 0:
                run = max(nav.h, 0.0) / math.tan(math.radians(self.params["NAV_LND_ANG"]))
                n, e = nav.pn + run * math.cos(nav.chi), nav.pe + run * math.sin(nav.chi)
                sn, se = nav.pn, nav.pe
            else:
                n, e, _ = self._local(item, home)
            if math.hypot(n - sn, e - se) < 1.0:        # no leg to glide along: start from here
                sn, se = nav.pn, nav.pe
            self._land = (sn, se, n, e, max(nav.h, 0.0))
        sn, se, n, e, h0 = self._land
        return Target("land", n, e, h0, start_n=sn, start_e=se, airspeed=self.speed)

    def land_start(self) -> int | None:
        """The index of the mission's first DO_LAND_START, or None."""
        for k, it in enumerate(self.items):
            if it.command == mi.DO_LAND_START:
                return k
        return None

    def landed(self) -> None:
        """The aircraft rests on the ground: a current NAV_LAND is reached and the mission ends."""
        if self.items and not self.complete and self.items[self.current].command == mi.NAV_LAND:
            self.reached.append(self.items[self.current].seq)
            self.complete = True
            self._land = None
            self._hold = (0.0, 0.0, 0.0)

    @staticmethod
    def _cross(nav, sn, se, dn, de, leg):
        return ((nav.pe - se) * dn - (nav.pn - sn) * de) / leg

    def _next_waypoint(self, home):
        for k in range(self.current + 1, len(self.items)):
            it = self.items[k]
            if it.command == mi.NAV_WAYPOINT:
                n, e, _ = self._local(it, home)
                return (n, e)
            if it.is_nav:
                return None
        return None

    def _previous_nav(self, home):
        for k in range(self.current - 1, -1, -1):
            it = self.items[k]
            if it.is_nav and it.command in (mi.NAV_WAYPOINT, mi.NAV_LOITER_TIME, mi.NAV_LOITER_TURNS):
                n, e, _ = self._local(it, home)
                return (n, e)
        return None
