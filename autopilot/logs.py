"""Logs of a run: the per-step flight record (``flight.ulg``, ULog) and the events (``events.csv``).

The GCS link's ``gcs.tlog`` is written by the link itself (:mod:`contract.tlog`).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from contract import atmosphere, geodesy
from contract.flightlog import (ESTIMATE_TOPICS, EVENTS, FAULT_CODES, MODE_CODES, NAV_STATES, POSITION_SETPOINT,
                                PROFILE_REPLAY, SENSOR_TOPICS, TOPICS)
from contract.ulog import ULogWriter
from zagi_airframe.dynamics import euler_to_quaternion

from .navigation.estimator import solution_status

__all__ = ["EstimateRecord", "EventLog", "FlightRecord", "RunLog"]


def _nan9(v) -> list:
    return [math.nan] * 9 if v is None else [float(x) for x in v]


def _setpoint(target, home, previous: bool = False) -> tuple:
    """A ``position_setpoint``'s fields (after its timestamp) of a guidance target (its start for
    ``previous``)."""
    if target is None or home is None:
        return (False, 0, math.nan, math.nan, math.nan, math.nan, math.nan)
    n, e = (target.start_n, target.start_e) if previous else (target.n, target.e)
    lat, lon, alt = geodesy.ned_to_geodetic(n, e, -target.h, home)
    kind = {"orbit": 2, "land": 4}.get(target.kind, 0)      # PX4 SETPOINT_TYPE_LOITER, _LAND, _POSITION
    return (True, kind, lat, lon, alt, target.radius if target.kind == "orbit" else math.nan,
            target.airspeed if target.airspeed is not None else math.nan)


class EstimateRecord:
    """The estimator's topics of the flight record (:data:`contract.flightlog.ESTIMATE_TOPICS`),
    at their intervals: what the autopilot writes in flight and ``zagi-gcs replay`` writes again
    from the recorded frames (the same function, so that the two compare bit for bit)."""

    def __init__(self, log: ULogWriter):
        self.log = log
        self._groups = _groups(log, ESTIMATE_TOPICS)

    def write(self, estimator, time_usec: int, armed: bool) -> None:
        for group in self._groups:
            if group.due(time_usec, armed):
                for topic in group.topics:
                    self.log.write(topic, time_usec, _ESTIMATE[topic.name](estimator))


class _Group:
    """Topics of one interval: due when it has passed (aligned to its multiples; at least
    :data:`FlightRecord.DISARMED_US` apart while disarmed unless ``always``)."""

    __slots__ = ("interval", "topics", "next", "always", "armed")

    def __init__(self, interval: int, topics: list, always: bool = False):
        self.interval, self.topics, self.next, self.always, self.armed = interval, topics, 0, always, False

    def due(self, time_usec: int, armed: bool) -> bool:
        if armed != self.armed:                 # armed or disarmed: a sample now, then the new interval
            self.armed, self.next = armed, 0
        if time_usec < self.next:
            return False
        iv = self.interval if armed or self.always else max(self.interval, FlightRecord.DISARMED_US)
        self.next = (time_usec // iv + 1) * iv if iv > 0 else time_usec + 1
        return True


def _groups(log: ULogWriter, names, interval=None, always: bool = False) -> list:
    by: dict[int, list] = {}
    for name in names:
        fields, iv = TOPICS[name]
        by.setdefault(iv if interval is None else interval, []).append(log.topic(name, fields))
    return [_Group(iv, topics, always) for iv, topics in sorted(by.items())]


def _attitude(est):
    n = est.nav
    return euler_to_quaternion(n.phi, n.theta, n.psi)


def _local(est):
    n, st = est.nav, est.status
    home = n.home
    ok = home is not None
    ref = home if ok else (math.nan, math.nan, math.nan)
    return (ok, True, ok, True, n.pn, n.pe, -n.h, n.vn, n.ve, n.vd, n.psi, st.pos_horiz_accuracy,
            st.pos_vert_accuracy, ref[0], ref[1], ref[2])


def _airspeed(est):
    n = est.nav
    # indicated = calibrated = equivalent airspeed at these speeds: V sqrt(rho / rho0) (ISA at
    # the estimated altitude)
    eas = n.airspeed * math.sqrt(max(0.0, atmosphere.density_at(n.alt) / atmosphere.density_at(0.0)))
    return eas, eas, n.airspeed


def _estimator_status(est):
    n, st = est.nav, est.status
    mode = ((1 if n.sensor_ok("attitude") or n.sensor_ok("gyro") else 0)            # CS_TILT_ALIGN
            | (2 if n.sensor_ok("attitude") or n.sensor_ok("mag") else 0)         # CS_YAW_ALIGN
            | (4 if n.home is not None and n.sensor_ok("gps") else 0)             # CS_GPS
            | (1 << 9 if n.sensor_ok("baro") else 0))                              # CS_BARO_HGT
    healthy = [n.sensor_ok("gps"), n.sensor_ok("gps") and not st.gps_glitch, n.sensor_ok("baro")]
    health = sum(1 << i for i, ok in enumerate(healthy) if ok)
    timeout = sum(1 << i for i, ok in enumerate(healthy) if not n.healthy.get(("gps", "gps", "baro")[i], False))
    return (mode, 0, st.pos_horiz_accuracy, st.pos_vert_accuracy, int(st.rejected) & 0xFFFF, st.heading_ratio,
            st.vel_ratio, st.gps_ratio, 0.0, st.tas_ratio, 0.0, solution_status(n, st), 0, health, timeout)


def _book(est):
    st = est.status
    channel = st.channels.index(st.channel) if st.channel in st.channels else -1
    return (st.beta, st.threshold, FAULT_CODES.get(st.verdict, -1), channel, *_nan9(st.innovation),
            *_nan9(st.scale))


_ESTIMATE = {
    "vehicle_attitude": _attitude,
    "vehicle_angular_velocity": lambda est: (est.nav.p, est.nav.q, est.nav.r),
    "vehicle_local_position": _local,
    "vehicle_global_position": lambda est: (est.nav.lat, est.nav.lon, est.nav.alt, est.nav.vn, est.nav.ve,
                                            est.nav.vd, est.status.pos_horiz_accuracy,
                                            est.status.pos_vert_accuracy),
    "airspeed_validated": _airspeed,
    "wind": lambda est: (est.nav.wind_n, est.nav.wind_e),
    "zagi_air_flow": lambda est: (est.nav.alpha, est.nav.beta),
    "estimator_status": _estimator_status,
    "zagi_book_filter": _book,
}


def _sensors(m) -> dict:
    """The sensor topics' values of a frame (:class:`~autopilot.navigation.Measurements`)."""
    temp_k = m.temperature + 273.15
    return {
        "sensor_combined": (*m.gyro, *m.acc),
        "vehicle_magnetometer": tuple(m.mag),
        "vehicle_air_data": (atmosphere.altitude_from_pressure(m.pressure) if m.pressure > 0 else math.nan,
                             m.temperature, m.pressure, m.pressure / (atmosphere.R_AIR * temp_k) if temp_k > 0 else 0.0),
        "differential_pressure": (m.diff_pressure,),
        "zagi_air_data": (*m.aoa, *m.aos, *m.tas, m.airdata_valid),
        "zagi_attitude_unit": tuple(m.attitude),
    }


def _gps(g) -> tuple:
    ground = math.hypot(g["vn"], g["ve"])
    return (g["lat"], g["lon"], g["alt"], g.get("fix_type", 3), g.get("eph", 0) * 0.01, g.get("epv", 0) * 0.01,
            g.get("satellites", 0), ground, g["vn"], g["ve"], g["vd"], math.atan2(g["ve"], g["vn"]), True)


def _valid_bits(m) -> int:
    flags = (m.gyro_ok, m.acc_ok, m.mag_ok, m.baro_ok, m.diff_ok, m.attitude_ok, m.gps is not None)
    bits = _VALID_BITS.get(flags)
    if bits is None:                # (a frame's flags are one of a few combinations: each summed once)
        bits = _VALID_BITS[flags] = sum(1 << i for i, ok in enumerate(flags) if ok)
    return bits


_VALID_BITS: dict = {}


class FlightRecord:
    """The flight record ``flight.ulg`` (:mod:`contract.flightlog`): PX4's topics and ours, each
    at its interval, written after every control step -- every 100 ms while disarmed (PX4 logs
    from arming by default; here the wait on the ground is kept, thinned: at 50x real time a
    ground station's few wall seconds of connecting are a minute and a half of frames). The
    definitions (topics, the parameters at the start) are written with the first row.

    SDLOG_PROFILE's bit 1 (estimator replay) adds every frame the estimator was given and what
    was done to it (:attr:`FlightEstimator.journal <autopilot.navigation.FlightEstimator.journal>`),
    for ``zagi-gcs replay``."""

    #: the rows' interval while disarmed (us)
    DISARMED_US = 100_000

    def __init__(self, path: Path, version: str = ""):
        self.path = Path(path)
        self.version = version
        self.log: ULogWriter | None = None
        self._status = self._home = self._triplet = None
        self._next_status = 0

    def _open(self, core) -> None:
        log = self.log = ULogWriter(self.path)
        log.info("sys_name", "zagi-autopilot")
        if self.version:
            log.info("ver_sw", self.version)
        log.info("ver_data_format", 2)
        log.info("zagi_model", getattr(core.model, "name", str(core.model)))
        p = core.params
        for name in p.names:
            spec = p.specs[name]
            if not spec.alias_of:
                log.parameter(name, p[name], is_int=spec.is_int)
        self.profile = int(p["SDLOG_PROFILE"])
        log.nested("position_setpoint", POSITION_SETPOINT)
        self.estimate = EstimateRecord(log)
        self._control = _groups(log, ("vehicle_attitude_setpoint", "actuator_outputs", "zagi_control"))
        replay = bool(self.profile & PROFILE_REPLAY)
        self._sensor_groups = _groups(log, SENSOR_TOPICS, interval=0 if replay else None, always=replay)
        self._changes = {name: log.topic(name, TOPICS[name][0])
                         for name in ("vehicle_status", "position_setpoint_triplet", "home_position")}
        self._gps_topic = log.topic("vehicle_gps_position", TOPICS["vehicle_gps_position"][0])
        self._input = self._event = None
        if replay:
            self._input = log.topic("zagi_estimator_input", TOPICS["zagi_estimator_input"][0])
            self._event = log.topic("zagi_estimator_event", TOPICS["zagi_estimator_event"][0])

    def write(self, core, time_usec: int) -> None:
        if self.log is None:
            self._open(core)
        log, est, armed = self.log, core.estimator, core.armed
        if self._event is not None and est.journal:
            for entry in est.journal:
                self._write_event(time_usec, entry)
        est.journal.clear()
        m = est.last_frame
        if m is not None:
            if self._input is not None:
                log.write(self._input, time_usec, (_valid_bits(m), m.airdata_valid, *est.last_inputs))
            values = None
            for group in self._sensor_groups:
                if group.due(time_usec, armed):
                    values = values or _sensors(m)
                    for topic in group.topics:
                        log.write(topic, time_usec, values[topic.name])
            if m.gps is not None:
                log.write(self._gps_topic, time_usec, _gps(m.gps))
        self.estimate.write(est, time_usec, armed)
        c, s, ctrl, ch = core.command, core.surfaces, core.controller, core.channels
        for group in self._control:
            if group.due(time_usec, armed):
                for topic in group.topics:
                    if topic.name == "vehicle_attitude_setpoint":
                        phi, theta = ctrl.phi_ref, ctrl.theta_ref
                        values = (phi, theta, c.chi, *euler_to_quaternion(phi, theta, c.chi), s.throttle, 0.0, 0.0)
                    elif topic.name == "actuator_outputs":
                        values = (4, *ch, 0.0, 0.0, 0.0, 0.0)
                    else:
                        values = (MODE_CODES.get(core.mode.value, 0), armed,
                                  max(-32768, min(32767, core.executor.current)), c.h, c.airspeed, c.chi,
                                  core.crosstrack, s.elevator, s.throttle, s.aileron, s.rudder)
                    log.write(topic, time_usec, values)
        self._write_changes(core, time_usec)

    def _write_changes(self, core, time_usec: int) -> None:
        status = (NAV_STATES.get(core.mode.value, 0), 2 if core.armed else 1, 2,
                  getattr(core.reactions, "state", "nominal") != "nominal")
        if status != self._status or time_usec >= self._next_status:
            self._status, self._next_status = status, time_usec + 1_000_000
            self.log.write(self._changes["vehicle_status"], time_usec, status)
        home = core.nav.home
        triplet = (core.target, home)
        if triplet != self._triplet:
            self._triplet = triplet
            self.log.write(self._changes["position_setpoint_triplet"], time_usec,
                           (time_usec, *_setpoint(core.target, home, previous=True), time_usec,
                            *_setpoint(core.target, home), time_usec, *_setpoint(None, home)))
        if home != self._home:
            self._home = home
            if home is not None:
                self.log.write(self._changes["home_position"], time_usec, (*home, True))

    def _write_event(self, time_usec: int, entry: tuple) -> None:
        kind = entry[0]
        if kind in ("param", "param0"):
            name, values = entry[1].encode()[:16], (float(entry[2]), 1.0 if kind == "param0" else 0.0, 0.0)
            code = EVENTS["param"]
        else:
            name = b""
            values = tuple(float(v) for v in entry[1:]) + (0.0,) * (4 - len(entry))
            code = EVENTS[kind]
        self.log.write(self._event, time_usec, (code, name, *values))

    def event(self, time_usec: int, severity: int, text: str) -> None:
        if self.log is not None:
            self.log.log(time_usec, severity, text)

    def close(self):
        if self.log is not None:
            self.log.close()
        else:                       # nothing flown: an empty record, still a ULog file
            ULogWriter(self.path).close()


class EventLog:
    """events.csv: every STATUSTEXT event of the core with its simulation time (t, severity, text),
    flushed line by line, so scripts can time detections exactly."""

    def __init__(self, path: Path):
        self.f = open(path, "w", newline="")
        self.w = csv.writer(self.f)
        self.w.writerow(["t", "severity", "text"])
        self.f.flush()

    def write(self, t: float, severity: int, text: str) -> None:
        # to the microsecond: the simulation time is a sum of steps, and 640.9599999999999 is
        # 640.96 to anyone reading the file
        self.w.writerow([repr(round(float(t), 6)), int(severity), text])
        self.f.flush()

    def close(self):
        self.f.close()


class RunLog:
    """What the autopilot writes of its flight into a run folder, step by step: ``events.csv``
    (:class:`EventLog`) and the flight record ``flight.ulg`` (:class:`FlightRecord`, unless
    ``record`` is False). The MAVLink shell (:mod:`autopilot.server`) and the batch engine
    (:mod:`groundstation.batch`) both write through it after each step, so their files are the
    same for the same flight. Without a ``run_dir`` it writes nothing."""

    def __init__(self, run_dir: Path | None, record: bool = True):
        self.events_file = self.record = None
        if run_dir is not None:
            run_dir = Path(run_dir)
            run_dir.mkdir(parents=True, exist_ok=True)
            self.events_file = EventLog(run_dir / "events.csv")
            if record:
                self.record = FlightRecord(run_dir / "flight.ulg")

    def take_events(self, core, time_usec: int) -> list[tuple[int, str]]:
        """The core's events since the last call, written (stamped with the estimate's time) and
        returned for the ground stations."""
        out, core.events = core.events, []
        for severity, text in out:
            self.event(core.nav.t, time_usec, severity, text)
        return out

    def event(self, t: float, time_usec: int | None, severity: int, text: str) -> None:
        if self.events_file is not None:
            self.events_file.write(t, severity, text)
        if self.record is not None and time_usec is not None:
            self.record.event(time_usec, severity, text)

    def row(self, core, time_usec: int) -> None:
        """The flight record's row of this step."""
        if self.record is not None:
            self.record.write(core, time_usec)
        else:
            core.estimator.journal.clear()

    def close(self) -> None:
        for f in (self.record, self.events_file):
            if f is not None:
                f.close()
