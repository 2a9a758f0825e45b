"""What the autopilot does about a fault the estimator has named (ours): fly on what is left.

The estimator names a sensor or an actuator and, for an actuator, estimates what is left of it
(effectiveness ``eta``, offset ``d``: :mod:`autopilot.estimation.fault_estimation`). This module
turns that into what the aircraft does, from one table of data (``autopilot/reactions.toml``):

- **authority** (:func:`authority`): the roll, pitch and thrust left, as fractions of the healthy
  aircraft's -- an elevon's effectiveness less what its offset takes of the other's range, the
  throttle's effectiveness against what level flight needs at cruise (the model's trim);
- **limits**: bank and pitch limits scaled to the roll and pitch left (never below the table's
  floors: the aircraft must still turn and climb), a higher minimum speed while the airspeed is
  estimated rather than measured;
- **a decision** when the authority left is too small for the mission, by ``FT_ACTION``
  (PX4's failsafe actions, chosen here from the estimate): continue with the limits, return to
  launch, or -- when level flight is out of reach (the motor off or short of the thrust it needs)
  -- glide to a landing site it can reach (home or a rally point inside the glide range at the
  model's best glide, the wind along the way counted, the geofence respected) and belly-land there
  (:class:`ForcedLanding`).

Each decision is announced once (a STATUSTEXT), and the vehicle's MAV_STATE says it: CRITICAL
while it flies degraded, EMERGENCY while it glides to land.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from contract.datafile import tomllib
from contract.severity import SEV_ALERT, SEV_CRITICAL, SEV_WARNING

__all__ = ["Authority", "ForcedLanding", "GlidePerformance", "Reactions", "authority", "final_approach", "glide_performance",
           "landing_site", "load_table"]

TABLE = Path(__file__).resolve().parents[1] / "reactions.toml"


def load_table(path: Path = TABLE) -> dict:
    """The reaction table (``autopilot/reactions.toml``)."""
    return tomllib.loads(Path(path).read_text())


@dataclass(frozen=True)
class Authority:
    """What is left, as fractions of the healthy aircraft's (1: all of it)."""
    roll: float = 1.0
    pitch: float = 1.0
    thrust: float = math.inf     # of what level flight at cruise needs (>= 1: it can hold height)
    surfaces: tuple = ()         # the failed actuators named: ((name, eta, offset), ...)
    balance: float = 0.0         # the share of the elevons' travel a stuck rudder's balance holds

    @property
    def healthy(self) -> bool:
        return not self.surfaces


def authority(actuators: dict, max_deflection: float, thrust_needed: float,
              da_per_dr: float | None = None) -> Authority:
    """The authority left by the failed ``actuators`` (name -> (eta, offset), as the estimator
    names them: left/right/both elevons, rudder, throttle). An elevon gives half the roll and half
    the pitch; what it gives is its effectiveness, less the share of the other's range its offset
    takes to balance (a surface stuck at 10 deg of 30 takes a third of the other's travel). A
    rudder's offset is balanced by the aileron (``da_per_dr``, :func:`autopilot.control.mixer.
    lateral_trim`), whose trim takes that share of both elevons' travel from the roll and the
    pitch (a rudder hard over at 24 deg takes two thirds on the book's Zagi).
    ``thrust_needed``: the fraction of the motor's full thrust that level flight at cruise needs."""
    roll = pitch = 1.0
    balance = 0.0
    thrust = math.inf                 # (no throttle named: as much as it ever had)
    for name, (eta, offset) in actuators.items():
        eta = max(0.0, min(1.0, eta))
        taken = min(1.0, abs(offset) / max(max_deflection, 1e-6))
        if name == "rudder" and da_per_dr is not None:
            balance = taken = min(1.0, abs(da_per_dr * offset) / max(max_deflection, 1e-6))
            roll -= taken
            pitch -= taken
        elif name in ("left elevon", "right elevon"):
            roll -= 0.5 * (1.0 - eta) + 0.5 * taken
            pitch -= 0.5 * (1.0 - eta) + 0.5 * taken
        elif name == "both elevons":
            roll *= eta * (1.0 - taken)
            pitch *= eta * (1.0 - taken)
        elif name == "throttle":
            thrust = eta / max(thrust_needed, 1e-6)
    return Authority(max(0.0, roll), max(0.0, pitch), max(0.0, thrust),
                     tuple((n, e, d) for n, (e, d) in sorted(actuators.items())), balance)


@dataclass(frozen=True)
class GlidePerformance:
    """The model's glide with the motor off: best-glide airspeed (m/s), glide ratio there."""
    airspeed: float
    ratio: float

    def sink(self) -> float:
        return self.airspeed / self.ratio


_GLIDE_CACHE: dict = {}


def glide_performance(model, v_min: float, v_max: float, speeds: int = 7) -> GlidePerformance:
    """The best glide of the airframe ``model`` between ``v_min`` and ``v_max``: at each speed
    the level trim's thrust equals the drag, and gliding at that speed the lift is the weight and
    the drag the thrust it no longer has, so L/D = W / T_trim (small glide angles). Cached per
    model and range (a few trims, once)."""
    key = (model.name, round(v_min, 3), round(v_max, 3))
    got = _GLIDE_CACHE.get(key)
    if got is not None:
        return got
    from zagi_airframe.aerodynamics import coefficients, thrust_c
    from zagi_airframe.trim import TrimError, trim
    c = coefficients(model)
    weight = model.mass * model.g
    best = None
    for k in range(speeds):
        v = v_min + (v_max - v_min) * k / max(1, speeds - 1)
        try:
            tr = trim(v, 0.0, math.inf, model)
        except TrimError:
            continue
        drag = thrust_c(c, tr.Va, tr.throttle)
        if drag <= 0:
            continue
        ratio = weight / drag
        if best is None or ratio > best.ratio:
            best = GlidePerformance(v, ratio)
    got = _GLIDE_CACHE[key] = best or GlidePerformance(v_min, 5.0)
    return got


def reach(h: float, perf: GlidePerformance, tailwind: float, reserve: float) -> float:
    """How far (m, over the ground) a glide from height ``h`` goes: the time aloft above
    ``reserve`` m (the approach and the flare) at the best glide's sink rate, at the best
    glide's airspeed plus the ``tailwind`` along the way."""
    return max(0.0, h - reserve) / perf.sink() * max(0.0, perf.airspeed + tailwind)


def landing_site(pn: float, pe: float, h: float, wind, sites, perf: GlidePerformance, margin: float,
                 reserve: float, fence=None):
    """The landing site to glide to: home if it is within reach (``margin`` times its distance,
    the straight glide inside the ``fence``), else the nearest site that is; ``sites`` are
    ``(name, n, e)``, home first. Returns ``(name, n, e, distance, reach)``, or None when none is
    within reach."""
    best = None
    for k, (name, n, e) in enumerate(sites):
        dn, de = n - pn, e - pe
        d = math.hypot(dn, de)
        tail = (wind[0] * dn + wind[1] * de) / d if d > 1.0 else 0.0
        r = reach(h, perf, tail, reserve)
        if r < margin * d:
            continue
        if fence is not None and d > 1.0 and fence.path_breach(pn, pe, n, e, margin=10.0) is not None:
            continue
        if k == 0:
            return name, n, e, d, r
        if best is None or d < best[3]:
            best = (name, n, e, d, r)
    return best


def final_approach(nav, site, into, wind, perf: GlidePerformance, slope: float, lim: dict, fence=None,
                   radius: float = 40.0) -> tuple[tuple, float]:
    """The final's course and length: into the wind, as long as the table's ``approach`` where the
    height left over the site allows -- the glide there, then the leg out to the gate downwind and
    the final back at ``slope`` must fit in it above the flare's ``reserve`` / 3 -- never shorter
    than ``min_approach``; and inside the ``fence`` (the gate's circle too): shorter, then turned
    off the wind by 30 deg steps up to 90, until it fits."""
    n, e = site
    d = math.hypot(n - nav.pn, e - nav.pe)
    along = (wind[0] * (n - nav.pn) + wind[1] * (e - nav.pe)) / d if d > 1.0 else 0.0
    h_site = nav.h - d * perf.sink() / max(1.0, perf.airspeed + along)
    w_back = -(wind[0] * into[0] + wind[1] * into[1])        # the wind along the leg out (downwind)
    per_m = slope + perf.sink() / max(1.0, perf.airspeed + w_back)
    longest = lim["approach"]
    fit = (h_site - lim["reserve"] / 3.0) / per_m
    approach = max(lim.get("min_approach", 100.0), min(longest, fit))
    if fence is None:
        return into, approach
    base = math.atan2(into[1], into[0])
    for turn in (0.0, 30.0, -30.0, 60.0, -60.0, 90.0, -90.0):
        a = base + math.radians(turn)
        u = (math.cos(a), math.sin(a))
        length = approach
        while length >= lim.get("min_approach", 100.0) - 1e-6:
            gn, ge = n - length * u[0], e - length * u[1]
            inside = fence.path_breach(n, e, gn, ge, margin=10.0) is None and all(
                fence.path_breach(gn, ge, gn + radius * math.cos(b), ge + radius * math.sin(b), margin=10.0) is None
                for b in (0.0, math.pi / 2, math.pi, 1.5 * math.pi))
            if inside:
                return u, length
            length *= 0.8
    return into, approach


@dataclass
class ForcedLanding:
    """A glide to the landing site ``(n, e)`` with the motor useless, and the belly landing there.

    Phases: ``glide`` (the straight line to a point ``approach`` m downwind of the site, at the
    best glide's airspeed, pitch flying the speed), ``descend`` (circling that point until the
    height is what a final approach of that length at the table's glide slope needs), ``final``
    (the line into the wind to the site, the height on that slope, and the flare at
    NAV_LND_FLARE). The aircraft rests where the glide ends: the site, within the final's error."""
    name: str
    n: float
    e: float
    into_wind: tuple            # unit vector of the final's course (into the wind; north when calm)
    approach: float             # m: the final's length
    slope: float                # the final's height over distance
    phase: str = "glide"
    _circle_from: float = field(default=math.nan, repr=False)

    @property
    def gate(self) -> tuple[float, float]:
        """Where the final begins: ``approach`` m downwind of the site."""
        un, ue = self.into_wind
        return self.n - self.approach * un, self.e - self.approach * ue


class Reactions:
    """The reactions of one flight (see the module docstring): :meth:`update` each step with what
    the estimator says; :attr:`limits` and :attr:`landing` are what guidance and the controllers
    follow; ``events`` the announcements."""

    def __init__(self, params, model, table: dict | None = None):
        self.params = params
        self.model = model
        self.table = table if table is not None else load_table()
        self.authority = Authority()
        self.landing: ForcedLanding | None = None
        self.degraded: set[str] = set()
        self.events: list[tuple[int, str]] = []
        self.state = "nominal"        # nominal, degraded, emergency (MAV_STATE: ACTIVE, CRITICAL, EMERGENCY)
        self._announced: set = set()
        self._thrust_needed = None
        self._trims = None                # the model's level-trim elevator by airspeed (trim_airspeed)
        from ..control.mixer import lateral_trim
        lateral = lateral_trim(model)
        self._da_per_dr = None if lateral is None else lateral.da_per_dr
        self._wanted, self._wanted_since, self._decided = "continue", 0.0, "continue"
        self._since: dict = {}            # sensor reaction -> when its families became unhealthy

    # -- what is left ------------------------------------------------------------------------
    def thrust_needed(self) -> float:
        """The fraction of the motor's full thrust level flight at cruise needs (the model's trim)."""
        if self._thrust_needed is None:
            from zagi_airframe.aerodynamics import coefficients, thrust_c
            from zagi_airframe.trim import TrimError, trim
            v = self.params["NAV_CRUISE_SPD"]
            c = coefficients(self.model)
            try:
                throttle = trim(v, 0.0, math.inf, self.model).throttle
            except TrimError:                 # (no trim of this model there: the parameters' trim)
                throttle = self.params["CTRL_TRIM_DT"]
            full = thrust_c(c, v, 1.0)
            self._thrust_needed = min(1.0, thrust_c(c, v, throttle) / full) if full > 0 else 1.0
        return self._thrust_needed

    def _scaled(self, full: float, left: float, floor: float) -> float:
        """A limit scaled to the authority ``left``: all of it with all, ``keep`` of it with none
        (the table's), never below ``floor``."""
        keep = self.table["limits"]["keep"]
        return max(floor, full * (keep + (1.0 - keep) * max(0.0, min(1.0, left))))

    def bank_limit(self) -> float:
        """NAV_BANK_LIM scaled to the roll left."""
        return self._scaled(self.params["NAV_BANK_LIM"], self.authority.roll, self.table["limits"]["bank_floor"])

    def pitch_limit(self) -> float:
        """PID_THETA_LIM scaled to the pitch left."""
        return self._scaled(self.params["PID_THETA_LIM"], self.authority.pitch, self.table["limits"]["pitch_floor"])

    def min_airspeed(self) -> float:
        """FW_AIRSPD_MIN, raised while an estimate the speed loop needs is degraded, and at least
        :meth:`trim_airspeed` while the pitch left is short."""
        extra = sum(self.table["sensor"][d].get("speed_margin", 0.0) for d in self.degraded
                    if d in self.table["sensor"])
        return max(self.params["FW_AIRSPD_MIN"] + extra, self.trim_airspeed())

    def trim_airspeed(self) -> float:
        """The slowest speed from FW_AIRSPD_MIN up whose level trim (the model's) takes no more
        elevator than the table's ``trim_share`` of the elevons' travel a stuck rudder's balance
        leaves (``Authority.balance``): the elevator's trim falls with the speed, and elevons that
        spend their travel on the aileron's balance have too little left to hold the height at
        cruise (a rudder hard over: the pitch loop saturated, the aircraft sank 1 m/s at 10 m/s).
        A failed elevon is balanced by the rudder (pitch first, control.mixer), and takes no
        speed. 0 with no balance held; the fastest when no speed up to FW_AIRSPD_MAX is enough."""
        a = self.authority
        if a.balance <= 0.0:
            return 0.0
        room = self.table["limits"]["trim_share"] * (1.0 - a.balance) * self.params["CTRL_MAX_DEFL"]
        speeds = self._elevator_trims()
        for v, de in speeds:
            if abs(de) <= room:
                return v
        return speeds[-1][0] if speeds else 0.0

    def _elevator_trims(self) -> list:
        """(airspeed, the level trim's elevator) from FW_AIRSPD_MIN to FW_AIRSPD_MAX by 0.5 m/s,
        of the model (computed once: a trim is a few ms)."""
        if self._trims is None:
            from zagi_airframe.trim import TrimError, trim
            lo, hi = self.params["FW_AIRSPD_MIN"], self.params["FW_AIRSPD_MAX"]
            self._trims = []
            for k in range(int((hi - lo) / 0.5) + 1):
                v = lo + 0.5 * k
                try:
                    self._trims.append((v, trim(v, 0.0, math.inf, self.model).elevator))
                except TrimError:
                    continue
        return self._trims

    # -- the step ------------------------------------------------------------------------------
    def update(self, status, nav, healthy: dict, flying: bool) -> None:
        """What the estimator says now: ``status`` (its :class:`EstimatorStatus`), ``nav`` the
        estimate, ``healthy`` the sensor families' health, ``flying`` whether in the air."""
        if not flying:
            return
        tab = self.table
        now = (set() if all(healthy.values()) else     # (every family healthy: the usual frame)
               {name for name, spec in tab["sensor"].items() if any(not healthy.get(fam, True) for fam in spec["families"])})
        # a family degraded for a second (a verdict the estimator has not confirmed comes and goes)
        t = nav.t
        self._since = {d: self._since.get(d, t) for d in now}
        degraded = {d for d, since in self._since.items() if t - since >= 1.0}
        for d in sorted(degraded - self.degraded):
            spec = tab["sensor"][d]
            self._say(("sensor", d), SEV_WARNING, f"fault reaction: {spec['what']} degraded: {spec['reaction']}")
        self.degraded = degraded
        if status.actuators or not self.authority.healthy:
            self.authority = authority(status.actuators, self.params["CTRL_MAX_DEFL"], self.thrust_needed(),
                                       self._da_per_dr)
        a = self.authority
        for name, eta, offset in a.surfaces:
            fast = self.trim_airspeed()
            self._say(("actuator", name), SEV_WARNING,
                      f"fault reaction: {name} at {max(0.0, eta):.0%}"
                      + (f", offset {math.degrees(offset):+.0f} deg" if name != "throttle" and abs(offset) > 0.02 else "")
                      + f": bank limit {math.degrees(self.bank_limit()):.0f} deg, pitch limit "
                        f"{math.degrees(self.pitch_limit()):.0f} deg"
                      + (f", airspeed at least {fast:.1f} m/s" if fast > self.params["FW_AIRSPD_MIN"] else ""))
        self.state = "degraded" if (degraded or not a.healthy) else "nominal"
        if self.landing is not None:
            self.state = "emergency"

    def decide(self, nav, mission_active: bool) -> str:
        """What to do with the authority left, by FT_ACTION: "continue", "rtl" or "land"; the
        first time it changes it is announced. Level flight out of reach (thrust below what it
        needs) is "land" whatever FT_ACTION says short of report-only (0); low roll or pitch
        authority is "rtl" under FT_ACTION 2 or 4 (auto)."""
        action = int(self.params["FT_ACTION"])
        a = self.authority
        lim = self.table["limits"]
        if action in (0, 1) or a.healthy:
            wanted = "continue"
        elif a.thrust < lim["thrust_margin"]:
            wanted = "land"
        elif min(a.roll, a.pitch) < lim["authority_rtl"]:
            wanted = "land" if action == 3 else "rtl"
        else:
            wanted = "continue"
        # acted on once it has held for a while: the estimate of a fault just named moves for a
        # second or two before it settles
        t = nav.t
        if wanted != self._wanted:
            self._wanted, self._wanted_since = wanted, t
        hold = lim["land_after"] if wanted == "land" else lim["rtl_after"]
        if wanted != "continue" and t - self._wanted_since < hold:
            return self._decided
        self._decided = wanted
        return wanted

    def plan_landing(self, nav, sites, fence) -> ForcedLanding | None:
        """Choose the landing site (:func:`landing_site`) and plan the glide to it; announce it."""
        p, lim = self.params, self.table["landing"]
        perf = glide_performance(self.model, p["FW_AIRSPD_MIN"] + lim["speed_margin"], p["FW_AIRSPD_MAX"])
        wind = (nav.wind_n, nav.wind_e)
        site = landing_site(nav.pn, nav.pe, nav.h, wind, sites, perf, lim["reach_margin"], lim["reserve"], fence)
        w = math.hypot(*wind)
        # the final into the wind; in calm air straight in from where the aircraft is (no leg out
        # beyond the site and back: on a calm day that cost the glide 2 x the final's length)
        into = (-wind[0] / w, -wind[1] / w) if w > 0.5 else (math.cos(nav.chi), math.sin(nav.chi))
        if w <= 0.5 and site is not None and math.hypot(site[1] - nav.pn, site[2] - nav.pe) > 1.0:
            d = math.hypot(site[1] - nav.pn, site[2] - nav.pe)
            into = ((site[1] - nav.pn) / d, (site[2] - nav.pe) / d)
        if site is None:
            # nothing within reach: straight ahead, into the wind, where it can
            name, n, e = "straight ahead", nav.pn + into[0] * 2 * lim["approach"], nav.pe + into[1] * 2 * lim["approach"]
            text = (f"fault reaction: level flight out of reach (thrust {self.authority.thrust:.0%} of level "
                    f"flight's); no landing site within the glide (L/D {perf.ratio:.1f}): landing straight ahead")
        else:
            name, n, e, d, r = site
            text = (f"fault reaction: level flight out of reach (thrust {self.authority.thrust:.0%} of level "
                    f"flight's); gliding to {name} ({d:.0f} m; reach {r:.0f} m at L/D {perf.ratio:.1f}, "
                    f"{perf.airspeed:.1f} m/s) to land")
        slope = 1.0 / (lim["slope_factor"] * perf.ratio)
        into, approach = final_approach(nav, (n, e), into, wind, perf, slope, lim, fence,
                                        p["NAV_LOITER_RAD"])
        self.landing = ForcedLanding(name, n, e, into, approach, slope)
        self.landing_perf = perf
        self.state = "emergency"
        self._say(("landing", name), SEV_ALERT, text)
        return self.landing

    def _say(self, key, severity: int, text: str) -> None:
        if key not in self._announced:
            self._announced.add(key)
            self.events.append((severity, text))

    def announce(self, key, text: str, severity: int = SEV_CRITICAL) -> None:
        self._say(key, severity, text)
