"""The flight code: estimation -> mode logic and guidance -> control -> mixer, in sim time.

:class:`FlightCore` has no sockets, threads or clocks. The MAVLink shell feeds it one
:class:`~autopilot.navigation.Measurements` per HIL_SENSOR (:meth:`FlightCore.step`) and calls its
command methods (arm, set_mode, set_mission, ...) for what ground stations ask; each returns
``(ok, reason)`` and changes nothing when it refuses. ``events`` collects (severity, text) for
STATUSTEXT; ``reached`` the mission items reached since the shell last read them.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace

from contract import geodesy
from contract.modes import Mode
from contract.severity import SEV_CRITICAL, SEV_INFO, SEV_NOTICE, SEV_WARNING
from zagi_airframe import DEFAULT_AIRFRAME, Airframe, load_airframe

from .control import Command, Surfaces, make_controller
from .battery import Battery
from .control.mixer import ETA_AMPLIFY, allocate, lateral_trim, slip_bank, to_channels
from .estimation.aid_checks import AlignmentCheck
from .guidance.fence import fence_from_items, rally_from_items
from .guidance.mission import MissionExecutor, Target
from .guidance.reactions import Reactions
from .guidance.path import follow_line, follow_orbit
from .navigation import Measurements, make_estimator
#: Sensors whose loss of valid data is reported as a fault (each air-data sensor's:
#: :mod:`autopilot.navigation.sample_hold`).
HEALTH_REPORTED = ("gyro", "accel", "mag", "baro", "gps", "attitude")
#: The sensor families the fault reactions watch (``autopilot/reactions.toml``).
_FAMILIES = ("airspeed", "baro", "gps", "attitude", "gyro", "accel", "mag")


class FlightCore:
    """The flight code on parameters ``params``; ``model`` is the airframe model the autopilot
    believes it flies (an :class:`~zagi_airframe.Airframe` or its name; the estimator's and the
    LQR's model), ``home`` a fixed home (default: the first GPS fix)."""

    def __init__(self, params, home=None, model: Airframe | str = DEFAULT_AIRFRAME):
        self.params = params
        self.model = load_airframe(model) if isinstance(model, str) else model
        self.estimator = make_estimator(params, self.model)
        self.nav = self.estimator.nav
        if home is not None:
            self.estimator.set_home(home)
        self.home_fixed = home is not None
        self.est_type = int(params["EST_TYPE"])
        self.ctrl_type = int(params["CTRL_TYPE"])
        self.controller = make_controller(self.ctrl_type, params, self.model)
        #: how aileron and rudder trim each other on the model (control.mixer.lateral_trim)
        self.lateral = lateral_trim(self.model)
        self.mode = Mode.HOLD
        self.armed = False
        self.executor = MissionExecutor([], params)
        self.mission_started = False
        self.events: list[tuple[int, str]] = []
        self._health: dict[str, bool] = {}
        self._health_lost: set[str] = set()
        self.surfaces = Surfaces()
        self.channels = [0.0, 0.0, 0.0, 0.0]
        self.command = Command()
        self.target: Target | None = None
        self._judging_held = False       # no fault judged since the flare (FlightEstimator.hold)
        self.crosstrack = 0.0
        self.on_ground = None           # decided at the first frame with air data
        self.setpoint: Command | None = None   # when set, bypasses guidance (step tests, analysis)
        self._hold: Target | None = None
        self._reposition: Target | None = None
        self._rtl_start: tuple | None = None
        self._land: Target | None = None        # Land mode's glide line (start, touchdown, h at start)
        self._takeoff_h: float | None = None    # a takeoff height asked for by NAV_TAKEOFF param7
        self._landed_since: float | None = None
        self._low: deque = deque(maxlen=400)   # (t, sink, |bank|) of the last 4 s in the air below 10 m
        #: how the last touchdown came: sink (m/s), bank (rad), crashed (harder than a belly landing)
        self.touchdown: dict | None = None
        self._home_noted = False
        self._rtl_dest = (0.0, 0.0)
        self.fence_items: list = []
        self.rally_items: list = []
        self._fence = None              # (home, Geofence) built from fence_items
        self._rally = None              # (home, [RallyPoint])
        self._fence_breach: str | None = None
        self._t = None
        self.time_usec = 0
        self.last_meas: Measurements | None = None     # the sensor frame of the last step (telemetry)
        self.alignment = AlignmentCheck()      # the pre-arm check of attitude against accelerometers
        self.battery = Battery(params["BAT_CAPACITY"], int(params["BAT_N_CELLS"]), params["BAT_MAX_CURRENT"])
        #: what the named faults leave and what the autopilot does about it (guidance.reactions)
        self.reactions = Reactions(params, self.model)
        self._ft_decision = "continue"
        self._glide_from: tuple | None = None
        self._theta_glide: float | None = None

    # -- commands (from the GCS services) ------------------------------------------------------
    def in_flight(self) -> bool:
        """Airborne as far as the autopilot can tell (off the ground and flying speed)."""
        return self.on_ground is False and self.nav.airspeed > 5.0

    @property
    def fence_breach(self) -> str | None:
        """Why the aircraft is outside its geofence now, or None."""
        return self._fence_breach

    def arming_check(self) -> tuple[bool, str]:
        """Whether arming would be accepted now (the pre-arm check of SYS_STATUS), and why not."""
        if self.nav.home is None:
            return False, "arming refused: no GPS fix yet (home unknown)"
        limit, d = self.params["COM_ARM_ATT_ACC"], self.alignment.disagreement
        if limit > 0 and d is not None and abs(math.degrees(d[1])) > limit:
            return False, (f"arming refused: attitude unit and accelerometers disagree on {d[0]} by "
                           f"{math.degrees(d[1]):+.1f} deg (COM_ARM_ATT_ACC {limit:g}): one of them is faulty")
        return True, ""

    def arm(self, arm: bool, force: bool = False) -> tuple[bool, str]:
        """Arm or disarm. Disarming in flight stops the motor and the surfaces and the aircraft
        falls, so it takes ``force`` (MAVLink's 21196 in param2), as PX4 asks."""
        if arm == self.armed:
            return True, ""
        if arm:
            ok, why = self.arming_check()
            if not ok:
                return False, why
            self.armed = True
            self.alignment.reset()              # (judged afresh once disarmed again)
            self.controller.engage(self.nav, None)
            self.estimator.restart(self.nav.t)
            self._judging_held = False
            self.events.append((SEV_NOTICE, "armed"))
            if self.mode == Mode.HOLD:
                self._hold = None
        else:
            if self.in_flight():
                if not force:
                    return False, "disarm refused in flight: land first, or force it (param2 21196) to cut everything"
                self.events.append((SEV_WARNING, "disarmed in flight (forced)"))
            self.armed = False
            self.events.append((SEV_NOTICE, "disarmed"))
        return True, ""

    def set_mode(self, mode: Mode) -> tuple[bool, str]:
        if mode != Mode.LAND and self.reactions.landing is not None:
            # a ground station takes the aircraft out of the forced landing: its choice stands
            self.reactions.landing = None
            self._ft_decision = "overridden"
            self.events.append((SEV_WARNING, f"fault reaction: forced landing cancelled by mode {mode.value}"))
        if mode == Mode.MISSION and not self.executor.items:
            return False, "mission mode refused: no mission uploaded"
        if mode == Mode.REPOSITION and self._reposition is None:
            return False, "reposition needs a target (DO_REPOSITION)"
        if mode == Mode.LAND:
            ok, why = self._start_landing()
            if not ok:
                return ok, why
        if mode != self.mode:
            self.events.append((SEV_INFO, f"mode {mode.value}"))
        self.mode = mode
        if mode in (Mode.HOLD, Mode.RTL):
            self._hold = None
            self._rtl_start = None
        if mode == Mode.MISSION:
            self.mission_started = True
            if self.executor.complete:
                self.executor.set_current(0)
        return True, ""

    def set_mission(self, items: list) -> None:
        """Replace the mission (already validated by the mission protocol)."""
        self.executor = MissionExecutor(items, self.params)
        self.mission_started = False
        if self.mode == Mode.MISSION:
            if items:
                self.mission_started = True
            else:
                self.set_mode(Mode.HOLD)

    def set_current(self, seq: int) -> tuple[bool, str]:
        if not self.executor.set_current(seq):
            return False, f"no mission item {seq}"
        return True, ""

    def reposition(self, lat: float, lon: float, alt_rel: float | None) -> tuple[bool, str]:
        if self.nav.home is None:
            return False, "reposition refused: home unknown"
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            return False, "reposition: latitude/longitude out of range"
        n, e, _ = geodesy.geodetic_to_ned(lat, lon, self.nav.home[2], self.nav.home)
        if math.hypot(n, e) > 20_000:
            return False, "reposition: target more than 20 km from home"
        h = self.nav.h if alt_rel is None or math.isnan(alt_rel) else alt_rel
        if not h <= 500.0:                  # (as change_altitude: +inf and FLT_MAX refused too)
            return False, f"reposition: {h:.0f} m above home is above 500 m"
        self._reposition = Target("orbit", n, e, max(h, self.params["NAV_MIN_ALT"]),
                                  radius=self.params["NAV_LOITER_RAD"])
        self.mode = Mode.REPOSITION
        self.events.append((SEV_INFO, f"reposition to {lat:.6f}, {lon:.6f}, {h:.0f} m"))
        return True, ""

    def pause(self) -> tuple[bool, str]:
        """Loiter where the aircraft is (PX4's pause: DO_REPOSITION without a position)."""
        self._hold = None
        if self.mode != Mode.HOLD:
            self.events.append((SEV_INFO, "paused: holding here"))
        return self.set_mode(Mode.HOLD)

    def change_altitude(self, alt_rel: float) -> tuple[bool, str]:
        """Hold the current loiter (or one here) at ``alt_rel`` m above home (QGC's "change
        altitude": a pause, then DO_REPOSITION with only the altitude)."""
        if self.nav.home is None:
            return False, "change altitude refused: home unknown"
        if not self.params["NAV_MIN_ALT"] <= alt_rel <= 500.0:
            return False, f"change altitude: {alt_rel:.0f} m above home not in {self.params['NAV_MIN_ALT']:g}..500 m"
        if self.mode == Mode.REPOSITION and self._reposition is not None:
            self._reposition = replace(self._reposition, h=alt_rel)
        else:
            base = self._hold if self.mode == Mode.HOLD and self._hold is not None else self._orbit_here(self.nav)
            self._reposition = replace(base, h=alt_rel)
            self.mode = Mode.REPOSITION
        self.events.append((SEV_INFO, f"altitude {alt_rel:.0f} m"))
        return True, ""

    #: the smallest orbit the Zagi flies at its bank limit (m), and the largest one accepted
    ORBIT_RADIUS = (20.0, 2000.0)

    def orbit(self, lat: float, lon: float, alt_rel: float | None, radius: float | None) -> tuple[bool, str]:
        """Circle ``lat, lon`` (NaN: here) at ``alt_rel`` (None: this height); ``radius`` signed as
        MAV_CMD_DO_ORBIT param1 (> 0 clockwise; None: NAV_LOITER_RAD)."""
        if self.nav.home is None:
            return False, "orbit refused: home unknown"
        r = self.params["NAV_LOITER_RAD"] if radius is None else radius
        lo, hi = self.ORBIT_RADIUS
        if not lo <= abs(r) <= hi:
            return False, f"orbit: radius {abs(r):g} m not in {lo:g}..{hi:g} m"
        n = self.nav
        if math.isnan(lat) != math.isnan(lon):
            return False, "orbit: give the centre's latitude and longitude, or both NaN (here)"
        if math.isnan(lat):
            lat, lon = n.lat, n.lon
        ok, why = self.reposition(lat, lon, alt_rel)
        if ok:
            self._reposition = replace(self._reposition, radius=abs(r), direction=1 if r > 0 else -1)
        return ok, why

    def takeoff(self, alt_rel: float | None) -> tuple[bool, str]:
        """Takeoff mode, climbing to ``alt_rel`` m above home (None: NAV_TKO_ALT)."""
        if alt_rel is not None and not 5.0 <= alt_rel <= 500.0:
            return False, f"takeoff: {alt_rel:.0f} m above home not in 5..500 m"
        ok, why = self.set_mode(Mode.TAKEOFF)
        if ok:
            self._takeoff_h = alt_rel
        return ok, why

    def change_speed(self, speed: float) -> tuple[bool, str]:
        lo, hi = self.params["FW_AIRSPD_MIN"], self.params["FW_AIRSPD_MAX"]
        if not (lo <= speed <= hi):
            return False, f"speed {speed:g} m/s outside {lo:g}..{hi:g} m/s (FW_AIRSPD_MIN/MAX)"
        self.executor.speed = speed
        self.params.set("NAV_CRUISE_SPD", speed)
        return True, ""

    def land_start(self) -> tuple[bool, str]:
        """MAV_CMD_DO_LAND_START: fly the mission from its DO_LAND_START item."""
        k = self.executor.land_start()
        if k is None:
            return False, "land start refused: the mission has no DO_LAND_START item"
        self.executor.set_current(k)
        ok, why = self.set_mode(Mode.MISSION)
        if ok:
            self.events.append((SEV_INFO, f"mission landing from item {k}"))
        return ok, why

    def _start_landing(self) -> tuple[bool, str]:
        """Land mode: a straight-in glide along the present course at NAV_LND_ANG, a flare at
        NAV_LND_FLARE and a belly landing (the Zagi has no wheels), disarmed once it rests."""
        n = self.nav
        if not self.armed or self.on_ground is not False:
            return False, "mode Land refused: not flying (it lands from the air)"
        if self.mode == Mode.LAND and self._land is not None:
            return True, ""
        tan_g = math.tan(math.radians(self.params["NAV_LND_ANG"]))
        run = max(n.h, 0.0) / tan_g
        course, clear = self._landing_course(n, run)
        self._land = Target("land", n.pn + run * math.cos(course), n.pe + run * math.sin(course), max(n.h, 0.0),
                            start_n=n.pn, start_e=n.pe)
        turn = math.degrees(math.remainder(course - n.chi, 2 * math.pi))
        how = f", turning {turn:+.0f} deg to keep out of the geofence" if abs(turn) > 0.5 else ""
        self.events.append((SEV_INFO, f"landing: glide of {run:.0f} m at {self.params['NAV_LND_ANG']:g} deg{how}"))
        if not clear:
            self.events.append((SEV_WARNING, "landing: every straight-in glide from here leaves the geofence; "
                                             "landing along the present course"))
        return True, ""

    #: the course changes tried for a straight-in glide that would leave the geofence (deg), nearest first
    LAND_TURNS_DEG = (0, 30, -30, 60, -60, 90, -90, 120, -120, 150, -150, 180)
    #: exclusion circles are kept this far from the glide (m): the turn onto it and the tracking error
    LAND_FENCE_MARGIN_M = 20.0
    #: the flare floats the aircraft past the glide's end, and it slides on: the path checked goes on
    #: this long at the ground speed (s; 72 m past the end at 13 m/s was seen leave a fence)
    LAND_FLOAT_S = 7.0

    def _landing_course(self, n, run: float) -> tuple[float, bool]:
        """The course of Land mode's glide: the present one, or the nearest change of it whose
        glide stays inside the geofence (PX4 lands where it is; an autopilot that knows of an
        exclusion zone on the way does not glide through it). Also whether one was found."""
        fence = self._geofence()
        if not fence:
            return n.chi, True
        reach = run + self.LAND_FLOAT_S * max(math.hypot(n.vn, n.ve), self.params["FW_AIRSPD_MIN"])
        for turn in self.LAND_TURNS_DEG:
            c = n.chi + math.radians(turn)
            if fence.path_breach(n.pn, n.pe, n.pn + reach * math.cos(c), n.pe + reach * math.sin(c),
                                 margin=self.LAND_FENCE_MARGIN_M) is None:
                return c, True
        return n.chi, False

    #: in flight a new home farther than this from the aircraft needs the force flag (m): RTL would
    #: fly there (DO_SET_HOME 0, 0, 0 once sent the aircraft towards the Gulf of Guinea, into terrain)
    HOME_FAR_M = 2000.0

    def set_home(self, lat: float, lon: float, alt: float, force: bool = False) -> tuple[bool, str]:
        try:
            home = geodesy.validate_home((lat, lon, alt))
        except ValueError as exc:
            return False, str(exc)
        if self.in_flight() and self.nav.home is not None and not force:
            n, e, d = geodesy.geodetic_to_ned(lat, lon, alt, (self.nav.lat, self.nav.lon, self.nav.alt))
            far = math.hypot(n, e)
            if far > self.HOME_FAR_M or abs(d) > 500.0:
                return False, (f"set home refused in flight: {far / 1000:.1f} km and {abs(d):.0f} m in height from "
                               f"the aircraft (RTL would fly there); force it with param2 21196")
        self.estimator.set_home(home)
        self.home_fixed = True
        self.events.append((SEV_INFO, f"home set to {lat:.6f}, {lon:.6f}, {alt:.1f} m"))
        return True, ""

    # -- the step --------------------------------------------------------------------------------
    def step(self, m: Measurements) -> list[float]:
        """One control step for the sensor frame ``m``; returns the four HIL channels."""
        dt = 0.01 if self._t is None else max(1e-4, min(0.1, m.t - self._t))
        self._t = m.t
        self.last_meas = m
        p = self.params
        if int(p["EST_TYPE"]) != self.est_type:
            self._switch_estimator(int(p["EST_TYPE"]))
        if int(p["CTRL_TYPE"]) != self.ctrl_type:
            self.ctrl_type = int(p["CTRL_TYPE"])
            self.controller = make_controller(self.ctrl_type, p, self.model)
            self.controller.engage(self.nav, self.surfaces)
            self.events.append((SEV_INFO, f"controller {self.controller.name}"))
        # the model is driven by the surfaces, as the HIL_ACTUATOR_CONTROLS' float32 carries them
        # (what the flight record holds, so that a replay gives the estimator the same inputs)
        nav = self.estimator.step(m, self.surfaces.as_float32())
        if not self.armed and m.attitude_ok and m.acc_ok and m.gyro_ok:
            self.alignment.step(dt, m.attitude, m.acc, m.gyro)
        self._watch_health(nav)
        self.events.extend(self.estimator.take_events())
        if self.on_ground is None and m.airdata_valid:
            self.on_ground = nav.airspeed < 4.0
        elif self.on_ground and (nav.airspeed > 7.0 or nav.h > 3.0):
            self.on_ground = False
            self.events.append((SEV_INFO, "airborne"))
        self._detect_landing(nav)
        self._check_fence(nav)
        if not self.home_fixed and nav.home is not None and not self._home_noted:
            self._home_noted = True
            if self.on_ground is False:
                # the SITL's air start holds the aircraft 100 m up: a home taken there puts the
                # ground at its altitude, and the autopilot climbs to NAV_MIN_ALT at arming
                self.events.append((SEV_WARNING, "home taken from the first GPS fix while airborne: heights are "
                                                 "above this point, not the ground; give --home (zagi-run does)"))
        if not self.armed or nav.home is None:
            self.surfaces = Surfaces()
            self.channels = [0.0, 0.0, 0.0, 0.0]
            return self.channels
        if self.on_ground is False:
            self._react(nav)
        if (not self._judging_held and self.in_flight() and nav.h < p["NAV_LND_FLARE"]
                and (self.mode == Mode.LAND or self.reactions.landing is not None)):
            self._judging_held = True       # the flare: the touchdown's blow is no fault (FlightEstimator.hold)
            self.estimator.hold()
        cmd = self.setpoint if self.setpoint is not None else self._guidance(nav, m.t)
        status = self.estimator.status
        actuators = status.actuators
        lost = any(eta < ETA_AMPLIFY for name, (eta, _) in actuators.items() if name.endswith("elevon")
                   or name == "both elevons")
        if lost and not cmd.elevator_lost:
            cmd = replace(cmd, elevator_lost=True)
        r = self.reactions
        if self.setpoint is None and (not r.authority.healthy or r.degraded):
            # the limits scaled to what is left, the speed kept above a degraded estimate's margin
            rudder = actuators.get("rudder")
            cmd = replace(cmd, bank_limit=r.bank_limit(), pitch_limit=r.pitch_limit(),
                          course_trim=not r.authority.healthy,
                          bank_trim=0.0 if rudder is None else slip_bank(self.model, rudder[1], nav.airspeed),
                          airspeed=max(cmd.airspeed, r.min_airspeed()) if cmd.airspeed > 0 else cmd.airspeed)
        self.command = cmd
        self.surfaces = self.controller.step(nav, cmd, dt, m)     # LQR/LQG feed back the sensors (Ch. 10)
        # the actuators the RAKF-bank has named failed: flown around (control.mixer.allocate)
        self.surfaces = allocate(self.surfaces, actuators, p["CTRL_MAX_DEFL"], self.lateral)
        self.channels = to_channels(self.surfaces, p["CTRL_MAX_DEFL"])
        self.battery.step(self.surfaces.throttle, dt)
        return self.channels

    def finish(self) -> bool:
        """The rest of the last step, which its HIL reply need not wait for: the estimator's slow
        steps (:meth:`FlightEstimator.finish`), whose results apply from the next frame. The
        server calls it after sending the reply, so in lockstep it overlaps the SITL's step; a
        caller that does not is caught up at the next :meth:`step`. True if a slow step ran."""
        slow = self.estimator.finish()
        self.events.extend(self.estimator.take_events())
        return slow

    #: at rest on the ground: below this height (m), ground speed (m/s) and sink rate (m/s) ...
    LANDED = (2.0, 1.0, 0.5)
    #: a touchdown harder than a belly landing: more sink (m/s) or more bank (rad) than this
    CRASH_SINK, CRASH_BANK = 3.0, math.radians(30.0)
    #: the seconds before the aircraft came to rest that the touchdown is judged over
    TOUCHDOWN_WINDOW = 1.5

    def _detect_landing(self, nav) -> None:
        """... for NAV_LND_DISARM s in flight: on the ground (after a landing, or a crash), so a
        NAV_LAND item is reached and it disarms as PX4 does (COM_DISARM_LAND). The wind blows over
        a resting Zagi, so airspeed is no test. How it came down is judged on the estimate of the
        last seconds in the air: "landed", or "crashed" when the sink or the bank was more than a
        belly landing takes (CRASH_SINK, CRASH_BANK)."""
        h_max, gs_max, vd_max = self.LANDED
        if self.armed and self.on_ground is False and nav.h < 10.0:
            self._low.append((nav.t, nav.vd, abs(nav.phi)))
        if not self.armed or self.on_ground is not False or not (
                nav.h < h_max and nav.groundspeed < gs_max and abs(nav.vd) < vd_max):
            self._landed_since = None
            return
        if self._landed_since is None:
            self._landed_since = nav.t
        if nav.t - self._landed_since < self.params["NAV_LND_DISARM"]:
            return
        came = [(vd, bank) for t, vd, bank in self._low if self._landed_since - self.TOUCHDOWN_WINDOW <= t <= self._landed_since]
        sink, bank = max((vd for vd, _ in came), default=0.0), max((b for _, b in came), default=0.0)
        self.touchdown = {"sink": sink, "bank": bank, "crashed": sink > self.CRASH_SINK or bank > self.CRASH_BANK}
        self._landed_since = None
        self.on_ground = True
        self._land = None
        if self.touchdown["crashed"]:
            self.events.append((SEV_CRITICAL, f"crashed: touchdown at {sink:.1f} m/s sink, "
                                              f"{math.degrees(bank):.0f} deg bank"))
        else:
            self.events.append((SEV_NOTICE, "landed"))
        if self.mode == Mode.MISSION:
            self.executor.landed()
            if self.executor.complete:
                self.events.append((SEV_NOTICE, "mission complete"))
        self.armed = False
        self.events.append((SEV_NOTICE, "disarmed"))

    def _watch_health(self, nav) -> None:
        """A sensor that stops giving valid data after it had given some is a detected fault
        (zero output, dropout, freeze of the GPS): say so once, and once when it is back."""
        for name in HEALTH_REPORTED:
            ok = bool(nav.healthy.get(name, True))
            was = self._health.get(name)
            if was and not ok:
                self.events.append((SEV_CRITICAL, f"{name}: no valid data, sensor fault detected"))
            elif was is False and ok and name in self._health_lost:
                self.events.append((SEV_NOTICE, f"{name}: valid data again"))
            if was and not ok:
                self._health_lost.add(name)
            self._health[name] = ok

    # -- fault reactions (guidance.reactions) ----------------------------------------------------
    def _react(self, nav) -> None:
        """What the named faults leave, and what to do with it (FT_ACTION): a return, or -- level
        flight out of reach -- the glide to a landing site it can reach (Land mode)."""
        r = self.reactions
        healthy = {fam: nav.sensor_ok(fam) for fam in _FAMILIES}
        r.update(self.estimator.status, nav, healthy, self.in_flight())
        decision = r.decide(nav, self.mode == Mode.MISSION)
        if decision != self._ft_decision and self._ft_decision != "overridden":
            self._ft_decision = decision
            if decision == "land" and r.landing is None and self.armed:
                sites = [("home", 0.0, 0.0)] + [(f"rally point {k + 1}", q.n, q.e)
                                                for k, q in enumerate(self._rally_points())]
                r.plan_landing(nav, sites, self._geofence())
                if self.mode != Mode.LAND:
                    self.events.append((SEV_INFO, "mode land"))
                self.mode = Mode.LAND
                self._land = None
            elif decision == "rtl" and self.mode not in (Mode.RTL, Mode.LAND):
                r.announce(("decision", "rtl"), "fault reaction: too little roll or pitch authority left for the "
                                                "mission: returning to launch")
                self.set_mode(Mode.RTL)
        if r.events:
            self.events.extend(r.events)
            r.events = []

    def _forced_landing(self, nav) -> Command:
        """The glide to the landing site the reactions chose (:class:`ForcedLanding`): to the gate
        downwind of it, circling there down to the final's height, then the final into the wind,
        the flare -- the motor useless, the pitch flying the best glide's speed."""
        p, r = self.params, self.reactions
        L, perf, lim = r.landing, r.landing_perf, r.table["landing"]
        gn, ge = L.gate
        radius = p["NAV_LOITER_RAD"]
        h_final = L.approach * L.slope
        v_ref = perf.airspeed
        # the pitch flies the speed: too fast, nose up; too slow, nose down (the glide's own pitch
        # is the level trim's at that speed less the glide angle)
        theta_glide = self._glide_theta(perf)
        theta = max(-0.35, min(0.25, theta_glide + lim["pitch_per_speed"] * (nav.airspeed - v_ref)))
        if L.phase == "glide":
            if math.hypot(nav.pn - gn, nav.pe - ge) < 1.5 * radius or nav.h <= h_final:
                L.phase = "descend"
            else:
                if self._glide_from is None:
                    self._glide_from = (nav.pn, nav.pe)
                sn, se = self._glide_from
                qn, qe = gn - sn, ge - se
                norm = math.hypot(qn, qe) or 1.0
                chi, self.crosstrack = follow_line(nav.pn, nav.pe, nav.chi, sn, se, qn / norm, qe / norm,
                                                   p["NAV_CHI_INF"], p["NAV_K_PATH"])
                self.target = Target("line", gn, ge, nav.h, start_n=sn, start_e=se)
                return Command(h=nav.h - 5.0, airspeed=v_ref, chi=chi, theta=theta, throttle=0.0)
        if L.phase == "descend":
            un, ue = L.into_wind
            bn, be = L.n - nav.pn, L.e - nav.pe
            dist = math.hypot(bn, be) or 1.0
            lined_up = (bn * un + be * ue) / dist > math.cos(math.radians(25.0))
            heading_in = math.cos(nav.chi) * bn / dist + math.sin(nav.chi) * be / dist > math.cos(math.radians(40.0))
            # leave the circle at the first pass heading in from which the next pass would be too
            # low: a circle loses 2 pi r / V of the best glide's sink, and the final takes up to
            # that much more height by being steeper (faster) than the best glide; the final's
            # height is that of the slope from here (the circle is wide), and one the best glide
            # would not make from here leaves at once, heading in or not
            per_circle = 2.0 * math.pi * radius / v_ref * perf.sink()
            h_final = dist * L.slope
            short = nav.h <= dist / perf.ratio * 1.1
            if (nav.h <= h_final + per_circle and lined_up and heading_in) or short:
                L.phase = "final"
                self._glide_from = (nav.pn, nav.pe)
            else:
                chi, self.crosstrack = follow_orbit(nav.pn, nav.pe, nav.chi, gn, ge, radius, 1, p["NAV_K_ORBIT"])
                self.target = Target("orbit", gn, ge, nav.h, radius=radius)
                return Command(h=nav.h - 5.0, airspeed=v_ref, chi=chi, theta=theta, throttle=0.0)
        # final: the line from where it began to the site, the height on it; the flare below NAV_LND_FLARE
        sn, se = self._glide_from if self._glide_from is not None else L.gate
        qn, qe = L.n - sn, L.e - se
        norm = math.hypot(qn, qe) or 1.0
        chi, self.crosstrack = follow_line(nav.pn, nav.pe, nav.chi, sn, se, qn / norm, qe / norm,
                                           p["NAV_CHI_INF"], p["NAV_K_PATH"])
        self.target = Target("land", L.n, L.e, nav.h, start_n=sn, start_e=se)
        if nav.h <= p["NAV_LND_FLARE"]:
            return Command(h=0.0, airspeed=v_ref, chi=chi, phi=0.0, theta=p["CTRL_TRIM_THETA"] + 0.05, throttle=0.0)
        to_go = max(0.0, ((L.n - nav.pn) * qn + (L.e - nav.pe) * qe) / norm)
        h_ref = min(nav.h, to_go * L.slope)
        if nav.airspeed < r.min_airspeed() + 0.5:
            return Command(h=h_ref, airspeed=v_ref, chi=chi, theta=theta, throttle=0.0)   # speed first
        return Command(h=h_ref, airspeed=v_ref, chi=chi, throttle=0.0)

    def _glide_theta(self, perf) -> float:
        """The pitch of the best glide: the level trim's at its speed less the glide angle."""
        if self._theta_glide is None:
            from zagi_airframe.trim import TrimError, trim
            try:
                tr = trim(perf.airspeed, 0.0, math.inf, self.model)
                self._theta_glide = tr.theta - math.atan(1.0 / perf.ratio)
            except TrimError:
                self._theta_glide = self.params["CTRL_TRIM_THETA"] - 0.1
        return self._theta_glide

    def _switch_estimator(self, kind: int) -> None:
        """EST_TYPE changed in flight: the navigation filter carries on, the book filter starts
        afresh on the current estimate."""
        self.estimator.set_kind(kind, self.armed)
        self.est_type = kind
        self.events.append((SEV_INFO, f"estimator {self.estimator.name}"))

    def _orbit_here(self, nav) -> Target:
        h = max(nav.h, self.params["NAV_MIN_ALT"])
        return Target("orbit", nav.pn, nav.pe, h, radius=self.params["NAV_LOITER_RAD"])

    def _guidance(self, nav, t) -> Command:
        p = self.params
        cruise = p["NAV_CRUISE_SPD"]
        target = None
        if self.mode == Mode.TAKEOFF:
            h_tko = self._takeoff_h if self._takeoff_h is not None else p["NAV_TKO_ALT"]
            target = Target("takeoff", nav.pn, nav.pe, h_tko)
            if nav.h >= h_tko - 2.0 and not self.on_ground:
                self._takeoff_h = None
                self.events.append((SEV_INFO, "takeoff complete"))
                self.set_mode(Mode.MISSION if self.mission_started and self.executor.items else Mode.HOLD)
                return self._guidance(nav, t)
        elif self.mode == Mode.MISSION:
            was_complete = self.executor.complete
            target = self.executor.update(nav, t, nav.home)
            if self.executor.complete and not was_complete:
                self.events.append((SEV_NOTICE, "mission complete"))
            if target is None:
                self.set_mode(Mode.HOLD)
        elif self.mode == Mode.RTL:
            # fly the line from where RTL began to home (or the nearest rally point), then orbit there
            if self._rtl_start is None:
                self._rtl_dest = self._rtl_destination(nav)
            dn, de = self._rtl_dest
            far = math.hypot(nav.pn - dn, nav.pe - de) > p["NAV_LOITER_RAD"] * 1.5
            if self._hold is None and far:
                if self._rtl_start is None:
                    self._rtl_start = (nav.pn, nav.pe)
                sn, se = self._rtl_start
                qn, qe = dn - sn, de - se
                # the line ends at the destination: passed wide of it (a turn the aircraft could
                # not tighten), it orbits there rather than follow the line on, away
                if (nav.pn - sn) * qn + (nav.pe - se) * qe >= qn * qn + qe * qe:
                    self._hold = Target("orbit", dn, de, p["NAV_RTL_ALT"], radius=p["NAV_LOITER_RAD"])
            if self._hold is None and far:
                target = Target("line", dn, de, p["NAV_RTL_ALT"], start_n=self._rtl_start[0],
                                start_e=self._rtl_start[1])
            else:
                if self._hold is None:
                    self._hold = Target("orbit", dn, de, p["NAV_RTL_ALT"], radius=p["NAV_LOITER_RAD"])
                target = self._hold
        elif self.mode == Mode.REPOSITION:
            target = self._reposition
        elif self.mode == Mode.LAND:
            if self.reactions.landing is not None:
                return self._forced_landing(nav)
            target = self._land
        if target is None:                                   # HOLD
            if self._hold is None:
                self._hold = self._orbit_here(nav)
            target = self._hold
        self.target = target
        airspeed = target.airspeed or cruise
        if target.kind == "takeoff" or (self.on_ground and self.mode != Mode.TAKEOFF
                                        and not (self.mode == Mode.MISSION and target.kind == "takeoff")):
            if target.kind != "takeoff":                     # on the ground outside takeoff: idle
                return Command(h=nav.h, airspeed=0.0, chi=nav.chi, phi=0.0,
                               theta=p["CTRL_TRIM_THETA"], throttle=0.0)
            return Command(h=target.h, airspeed=airspeed, chi=nav.psi, phi=0.0,
                           theta=p["CTRL_TRIM_THETA"] + 0.1, throttle=1.0)
        if target.kind == "land":
            return self._landing(nav, target)
        if target.kind == "line":
            qn, qe = target.n - target.start_n, target.e - target.start_e
            norm = math.hypot(qn, qe) or 1.0
            chi, self.crosstrack = follow_line(nav.pn, nav.pe, nav.chi, target.start_n, target.start_e,
                                               qn / norm, qe / norm, p["NAV_CHI_INF"], p["NAV_K_PATH"])
        else:
            chi, self.crosstrack = follow_orbit(nav.pn, nav.pe, nav.chi, target.n, target.e,
                                                target.radius, target.direction, p["NAV_K_ORBIT"])
        return Command(h=target.h, airspeed=airspeed, chi=chi)

    def _rtl_destination(self, nav) -> tuple[float, float]:
        """Home (0, 0), or the nearest rally point when one is nearer (PX4's RTL_TYPE 0)."""
        best, dist = (0.0, 0.0), math.hypot(nav.pn, nav.pe)
        for r in self._rally_points():
            d = math.hypot(nav.pn - r.n, nav.pe - r.e)
            if d < dist:
                best, dist = (r.n, r.e), d
        return best

    # -- geofence and rally points (mission types FENCE and RALLY) --------------------------------
    def set_fence(self, items: list) -> None:
        """Replace the fence plan (already checked by the mission protocol)."""
        self.fence_items = list(items)
        self._fence = None
        self._fence_breach = None

    def set_rally(self, items: list) -> None:
        self.rally_items = list(items)
        self._rally = None

    def _geofence(self):
        home = self.nav.home
        if not self.fence_items or home is None:
            return None
        if self._fence is None or self._fence[0] != home:
            self._fence = (home, fence_from_items(self.fence_items, home))
        return self._fence[1]

    def _rally_points(self):
        home = self.nav.home
        if not self.rally_items or home is None:
            return []
        if self._rally is None or self._rally[0] != home:
            self._rally = (home, rally_from_items(self.rally_items, home))
        return self._rally[1]

    def _check_fence(self, nav) -> None:
        """A breach (entering it, once) is reported and answered as GF_ACTION says; flying back
        inside ends it."""
        fence = self._geofence()
        if fence is None or not self.armed or self.on_ground is not False:
            return
        why = fence.breach(nav.pn, nav.pe)
        if why is None:
            if self._fence_breach is not None:
                self._fence_breach = None
                self.events.append((SEV_NOTICE, "geofence: inside again"))
            return
        if self._fence_breach is not None:
            return
        self._fence_breach = why
        action = int(self.params["GF_ACTION"])
        if action == 0:
            return
        names = {1: "warning only", 2: "hold", 3: "return", 5: "land"}
        self.events.append((SEV_CRITICAL, f"geofence breached: {why}; action {names.get(action, action)}"))
        if action == 2:
            self._hold = None
            self.set_mode(Mode.HOLD)
        elif action == 3:
            self.set_mode(Mode.RTL)
        elif action == 5:
            self.set_mode(Mode.LAND)

    def _landing(self, nav, target: Target) -> Command:
        """The glide to ``target`` (touchdown at n, e; ``target.h`` the height where the glide
        began): height on the line of slope NAV_LND_ANG through the touchdown point, then below
        NAV_LND_FLARE wings level, motor off and the nose a little up, until it rests."""
        p = self.params
        qn, qe = target.n - target.start_n, target.e - target.start_e
        norm = math.hypot(qn, qe) or 1.0
        chi, self.crosstrack = follow_line(nav.pn, nav.pe, nav.chi, target.start_n, target.start_e,
                                           qn / norm, qe / norm, p["NAV_CHI_INF"], p["NAV_K_PATH"])
        to_go = max(0.0, ((target.n - nav.pn) * qn + (target.e - nav.pe) * qe) / norm)
        h_ref = min(target.h, to_go * math.tan(math.radians(p["NAV_LND_ANG"])))
        airspeed = target.airspeed or p["NAV_CRUISE_SPD"]
        if nav.h <= p["NAV_LND_FLARE"]:
            return Command(h=0.0, airspeed=airspeed, chi=chi, phi=0.0, theta=p["CTRL_TRIM_THETA"] + 0.05,
                           throttle=0.0)
        return Command(h=h_ref, airspeed=airspeed, chi=chi)

    # -- read-outs for telemetry ---------------------------------------------------------------
    def take_reached(self) -> list[int]:
        out = self.executor.reached
        self.executor.reached = []
        return out

    def mission_state(self) -> int:
        """MISSION_STATE of MISSION_CURRENT: 1 none, 2 not started, 3 active, 4 paused, 5 complete."""
        if not self.executor.items:
            return 1
        if self.executor.complete:
            return 5
        if self.mode == Mode.MISSION:
            return 3
        return 4 if self.mission_started else 2
