"""The flight code: estimation -> mode logic and guidance -> control -> mixer, in sim time.

:class:`FlightCore` has no sockets, threads or clocks. The MAVLink shell feeds it one
:class:`~autopilot.navigation.Measurements` per HIL_SENSOR (:meth:`FlightCore.step`) and calls its
command methods (arm, set_mode, set_mission, ...) for what ground stations ask; each returns
``(ok, reason)`` and changes nothing when it refuses. ``events`` collects (severity, text) for
STATUSTEXT; ``reached`` the mission items reached since the shell last read them.
"""

from __future__ import annotations

import math

from contract import geodesy
from contract.modes import Mode
from contract.severity import SEV_CRITICAL, SEV_INFO, SEV_NOTICE, SEV_WARNING
from zagi_airframe import DEFAULT_AIRFRAME, Airframe, load_airframe

from .control import Command, Surfaces, make_controller
from .control.mixer import to_channels
from .guidance.mission import MissionExecutor, Target
from .guidance.path import follow_line, follow_orbit
from .navigation import Measurements, make_estimator
#: Sensors whose loss of valid data is reported as a fault (air data: by the Ch. 7 FDI; the
#: attitude unit: by the book filter).
HEALTH_REPORTED = ("gyro", "accel", "mag", "baro", "gps")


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
            self.nav.home = tuple(home)
        self.home_fixed = home is not None
        self.est_type = int(params["EST_TYPE"])
        self.ctrl_type = int(params["CTRL_TYPE"])
        self.controller = make_controller(self.ctrl_type, params, self.model)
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
        self.crosstrack = 0.0
        self.on_ground = None           # decided at the first frame with air data
        self.setpoint: Command | None = None   # when set, bypasses guidance (step tests, analysis)
        self._hold: Target | None = None
        self._reposition: Target | None = None
        self._rtl_start: tuple | None = None
        self._t = None
        self.time_usec = 0
        self.last_meas: Measurements | None = None     # the sensor frame of the last step (telemetry)

    # -- commands (from the GCS services) ------------------------------------------------------
    def in_flight(self) -> bool:
        """Airborne as far as the autopilot can tell (off the ground and flying speed)."""
        return self.on_ground is False and self.nav.airspeed > 5.0

    def arm(self, arm: bool, force: bool = False) -> tuple[bool, str]:
        """Arm or disarm. Disarming in flight stops the motor and the surfaces and the aircraft
        falls, so it takes ``force`` (MAVLink's 21196 in param2), as PX4 asks."""
        if arm == self.armed:
            return True, ""
        if arm:
            if self.nav.home is None:
                return False, "arming refused: no GPS fix yet (home unknown)"
            self.armed = True
            self.controller.engage(self.nav, None)
            self.estimator.restart(self.nav.t)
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
        if mode == Mode.MISSION and not self.executor.items:
            return False, "mission mode refused: no mission uploaded"
        if mode == Mode.REPOSITION and self._reposition is None:
            return False, "reposition needs a target (DO_REPOSITION)"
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
        self._reposition = Target("orbit", n, e, max(h, self.params["NAV_MIN_ALT"]),
                                  radius=self.params["NAV_LOITER_RAD"])
        self.mode = Mode.REPOSITION
        self.events.append((SEV_INFO, f"reposition to {lat:.6f}, {lon:.6f}, {h:.0f} m"))
        return True, ""

    def change_speed(self, speed: float) -> tuple[bool, str]:
        if not (7.0 <= speed <= 16.0):
            return False, f"speed {speed:g} m/s outside 7..16 m/s"
        self.executor.speed = speed
        self.params.set("NAV_CRUISE_SPD", speed)
        return True, ""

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
        self.nav.home = home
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
        nav = self.estimator.step(m, self.surfaces.as_tuple())     # the model is driven by the surfaces
        self._watch_health(nav)
        self.events.extend(self.estimator.take_events())
        if self.on_ground is None and m.airdata_valid:
            self.on_ground = nav.airspeed < 4.0
        elif self.on_ground and (nav.airspeed > 7.0 or nav.h > 3.0):
            self.on_ground = False
            self.events.append((SEV_INFO, "airborne"))
        if not self.armed or nav.home is None:
            self.surfaces = Surfaces()
            self.channels = [0.0, 0.0, 0.0, 0.0]
            return self.channels
        cmd = self.setpoint if self.setpoint is not None else self._guidance(nav, m.t)
        self.command = cmd
        self.surfaces = self.controller.step(nav, cmd, dt, m)     # LQR/LQG feed back the sensors (Ch. 10)
        self.channels = to_channels(self.surfaces, p["CTRL_MAX_DEFL"])
        return self.channels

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
            target = Target("takeoff", nav.pn, nav.pe, p["NAV_TKO_ALT"])
            if nav.h >= p["NAV_TKO_ALT"] - 2.0 and not self.on_ground:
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
            # fly the line from where RTL began to home, then orbit home
            if self._hold is None and math.hypot(nav.pn, nav.pe) > p["NAV_LOITER_RAD"] * 1.5:
                if self._rtl_start is None:
                    self._rtl_start = (nav.pn, nav.pe)
                target = Target("line", 0.0, 0.0, p["NAV_RTL_ALT"], start_n=self._rtl_start[0],
                                start_e=self._rtl_start[1])
            else:
                if self._hold is None:
                    self._hold = Target("orbit", 0.0, 0.0, p["NAV_RTL_ALT"], radius=p["NAV_LOITER_RAD"])
                target = self._hold
        elif self.mode == Mode.REPOSITION:
            target = self._reposition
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
        if target.kind == "line":
            qn, qe = target.n - target.start_n, target.e - target.start_e
            norm = math.hypot(qn, qe) or 1.0
            chi, self.crosstrack = follow_line(nav.pn, nav.pe, nav.chi, target.start_n, target.start_e,
                                               qn / norm, qe / norm, p["NAV_CHI_INF"], p["NAV_K_PATH"])
        else:
            chi, self.crosstrack = follow_orbit(nav.pn, nav.pe, nav.chi, target.n, target.e,
                                                target.radius, target.direction, p["NAV_K_ORBIT"])
        return Command(h=target.h, airspeed=airspeed, chi=chi)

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
