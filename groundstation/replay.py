"""Replay: the estimators re-run on a recorded flight (``zagi-gcs replay``).

A flight recorded with the estimator-replay profile (SDLOG_PROFILE 3; :mod:`contract.flightlog`)
holds every sensor frame the autopilot's estimator was given, the surfaces it was driven with,
and what was done to it besides (parameters, arming, EST_TYPE, home: ``zagi_estimator_event``).
:func:`read_stream` reads them back; :func:`replay` feeds them to a fresh flight estimator
(:func:`autopilot.make_estimator`: the navigation filter, the book filter of EST_TYPE, the
air-data FDI) frame by frame -- open loop: the flight is what it was, whatever the estimator
says -- and writes its topics of the flight record again (:class:`autopilot.EstimateRecord`).
With the flight's own parameters the estimates are the flight's own, bit for bit.

Faults can be put into the stream (:func:`parse_inject`: the fault vocabulary of ``zagi-gcs
fault inject`` and the scenario files, through :class:`sitl.FaultTable`): a fault-free flight in
turbulence becomes a fault study without flying again. Sensor faults only, and not
``noise_increment`` (a recorded reading does not hold its noise apart); an actuator fault
changes the flight, which a replay cannot.

:func:`compare` runs several EST_TYPEs (on worker processes) and measures each against
``truth.csv``: RMS error per state, the fault reports with their times and channels, the
false alarms (reports before the first fault); :func:`plot` draws them.
"""

from __future__ import annotations

import contextlib
import gc
import math
import operator
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from contract import geodesy
from contract.faults import SENSOR_KINDS, Kind, Unit
from contract.flightlog import EVENTS, MODE_CODES, VALID_BITS, load_topics
from contract.hil import AOA_BIT, AOS_BIT, TAS_BIT

__all__ = ["ReplayError", "Stream", "compare", "parse_inject", "plot", "plot_ready", "read_stream", "replay",
           "replay_many"]

_F1 = struct.Struct("<f")
#: the states compared with the truth: (name, the estimate's attribute, truth column, angle)
STATES = [("roll", "phi", "roll", True), ("pitch", "theta", "pitch", True), ("yaw", "psi", "yaw", True),
          ("h", "h", None, False), ("airspeed", "airspeed", "airspeed", False),
          ("alpha", "alpha", "alpha", True), ("beta", "beta", "beta", True)]


class ReplayError(ValueError):
    """A record that cannot be replayed, or an option that cannot be applied; says why."""


def _f32(x: float) -> float:
    return _F1.unpack(_F1.pack(x))[0]


@dataclass
class Stream:
    """A recorded flight as the estimator saw it: ``frames`` ``(time_usec, Measurements,
    inputs)``, ``events`` per frame index (what was done to the estimator before that frame),
    ``initial`` the parameters off their defaults at the start, ``armed`` per frame, the airframe
    ``model`` the autopilot flew with, ``mission_start`` (s, the first frame in mission mode)."""
    frames: list
    events: dict
    initial: dict
    armed: np.ndarray
    model: str
    mission_start: float | None
    home: tuple | None = None
    source: str = ""
    params: dict = field(default_factory=dict)


@contextlib.contextmanager
def _no_gc():
    """Python's cycle collector paused: building a stream's frames (hundreds of thousands of
    objects, none of them in a cycle) it would scan them again and again as they grow -- half the
    build's time."""
    on = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if on:
            gc.enable()


def _s(v) -> str:
    return bytes(int(c) & 0xFF for c in v).split(b"\0", 1)[0].decode()


#: the topics besides the sensor frames that a replay reads: fixes, what was done to the
#: estimator, arming, the mission's start, home
REPLAY_CONTEXT = ("vehicle_gps_position", "zagi_estimator_event", "vehicle_status", "zagi_control", "home_position")


#: the sensor frames' topics, every one on every frame
_FRAME_TOPICS = ("zagi_estimator_input", "sensor_combined", "vehicle_magnetometer", "vehicle_air_data",
                 "differential_pressure", "zagi_air_data", "zagi_attitude_unit")


def _record(path) -> Path:
    """The flight record of ``path`` (a run folder or its ``flight.ulg``), or a refusal."""
    p = Path(path)
    p = p / "flight.ulg" if p.is_dir() else p
    if not p.exists():
        raise ReplayError(f"{p}: no flight record here (zagi-autopilot writes flight.ulg in its --run-dir)")
    return p


def _read_topics(p: Path) -> tuple[dict, str, dict]:
    """pyulog's reading of the topics a replay needs (most of :func:`read_stream`'s time): each
    topic's columns, the airframe model, the parameters at the start."""
    from pyulog import ULog
    try:                                        # (the topics replay reads only: half the record's messages)
        ulog = ULog(str(p), message_name_filter_list=[*_FRAME_TOPICS, *REPLAY_CONTEXT])
    except Exception as exc:                    # pyulog's own errors on a file that is not a ULog
        raise ReplayError(f"{p}: not a readable flight record ({exc})") from None
    return ({d.name: d.data for d in ulog.data_list if d.multi_id == 0}, ulog.msg_info_dict.get("zagi_model", "zagi"),
            dict(ulog.initial_parameters))


def read_stream(path) -> Stream:
    """The estimator's frames of the record ``path`` (a run folder or its ``flight.ulg``)."""
    p = _record(path)
    return _stream(p, *_read_topics(p))


def _stream(p: Path, data: dict, model: str, parameters: dict) -> Stream:
    """The :class:`Stream` of the record ``p`` from its topics (:func:`_read_topics`)."""
    from autopilot import Measurements
    need = _FRAME_TOPICS
    if any(n not in data for n in need):
        raise ReplayError(f"{p}: the record has no estimator-replay topics: fly with SDLOG_PROFILE 3 "
                          f"(zagi-gcs param set SDLOG_PROFILE 3, or params = {{SDLOG_PROFILE = 3}} in a scenario)")
    inp = data["zagi_estimator_input"]
    t_us = inp["timestamp"]
    n = len(t_us)
    for name in need[1:]:
        if not np.array_equal(data[name]["timestamp"], t_us):
            raise ReplayError(f"{p}: {name} is not on every estimator frame (a record cut short?)")
    sc, mg, ad, dp = (data[k] for k in need[1:5])
    air, att = data["zagi_air_data"], data["zagi_attitude_unit"]
    gps = data.get("vehicle_gps_position")
    gps_at = {} if gps is None else {int(t): i for i, t in enumerate(gps["timestamp"])}

    def col(d, name):
        return d[name].astype(np.float64).tolist()

    gyro = [col(sc, f"gyro_rad[{i}]") for i in range(3)]
    acc = [col(sc, f"accelerometer_m_s2[{i}]") for i in range(3)]
    mag = [col(mg, f"magnetometer_ga[{i}]") for i in range(3)]
    aoa = [col(air, f"aoa[{i}]") for i in range(3)]
    aos = [col(air, f"aos[{i}]") for i in range(2)]
    tas = [col(air, f"tas[{i}]") for i in range(3)]
    atts = [col(att, k) for k in ("roll", "pitch", "yaw")]
    press, temp, diff = col(ad, "baro_pressure_pa"), col(ad, "baro_temp_celcius"), col(dp, "differential_pressure_pa")
    valid, airv = inp["valid"].tolist(), inp["airdata_valid"].tolist()
    inputs = [col(inp, f"inputs[{i}]") for i in range(4)]
    bit = {name: 1 << i for i, name in enumerate(VALID_BITS)}
    b_gyro, b_acc, b_mag, b_baro, b_diff, b_att, b_gps = (bit[k] for k in ("gyro_ok", "acc_ok", "mag_ok", "baro_ok",
                                                                           "diff_ok", "attitude_ok", "gps"))
    frames = []
    with _no_gc():
        # (a frame's values as tuples of the columns zipped: a tenth of the time of indexing each)
        for us, v, g, a, mg_, pr, tp, df, aa, ss, tt, at, av, u in zip(
                t_us.tolist(), valid, zip(*gyro), zip(*acc), zip(*mag), press, temp, diff, zip(*aoa), zip(*aos),
                zip(*tas), zip(*atts), airv, zip(*inputs)):
            m = Measurements(us * 1e-6, g, a, mg_, pr, tp, bool(v & b_gyro), bool(v & b_acc), bool(v & b_mag),
                             bool(v & b_baro), df, bool(v & b_diff), aa, ss, tt, av, at, bool(v & b_att))
            if v & b_gps:
                j = gps_at.get(us)
                if j is None:
                    raise ReplayError(f"{p}: a GPS fix of the frame at {us * 1e-6:.2f} s is missing")
                m.gps = {"lat": float(gps["latitude_deg"][j]), "lon": float(gps["longitude_deg"][j]),
                         "alt": float(gps["altitude_msl_m"][j]), "vn": float(gps["vel_n_m_s"][j]),
                         "ve": float(gps["vel_e_m_s"][j]), "vd": float(gps["vel_d_m_s"][j]),
                         "fix_type": int(gps["fix_type"][j])}
            frames.append((us, m, u))
    # what was done to the estimator, by the frame it came before
    events: dict[int, list] = {}
    initial: dict[str, float] = {}
    ev = data.get("zagi_estimator_event")
    index = {int(t): k for k, t in enumerate(t_us)}
    if ev is not None:
        codes = {v: k for k, v in EVENTS.items()}
        for i in range(len(ev["timestamp"])):
            kind = codes.get(int(ev["event"][i]))
            vals = [float(ev[f"value[{j}]"][i]) for j in range(3)]
            if kind == "param":
                name = _s([ev[f"name[{j}]"][i] for j in range(16)])
                if vals[1] == 1.0:
                    initial[name] = vals[0]
                    continue
                entry = ("param", name, vals[0])
            elif kind == "restart":
                entry = ("restart", vals[0], vals[1])
            elif kind == "kind":
                entry = ("kind", int(vals[0]), bool(vals[1]))
            elif kind == "home":
                entry = ("home", *vals)
            elif kind == "hold":
                entry = ("hold",)
            else:
                continue
            events.setdefault(index.get(int(ev["timestamp"][i]), 0), []).append(entry)
    st = data.get("vehicle_status")
    if st is not None and len(st["timestamp"]):
        j = np.searchsorted(st["timestamp"], t_us, side="right") - 1
        armed = np.where(j >= 0, st["arming_state"][np.clip(j, 0, None)] == 2, False)
    else:
        armed = np.zeros(n, dtype=bool)
    ctl = data.get("zagi_control")
    mission_start = None
    if ctl is not None:
        on = np.flatnonzero(ctl["mode"] == MODE_CODES["mission"])
        if on.size:
            mission_start = float(ctl["timestamp"][on[0]]) * 1e-6
    home = data.get("home_position")
    home = None if home is None or not len(home["timestamp"]) else (
        float(home["lat"][0]), float(home["lon"][0]), float(home["alt"][0]))
    return Stream(frames, events, initial, armed, model, mission_start, home, str(p), parameters)


# -- faults in the stream ---------------------------------------------------------------------------------
_KEYS = {"unit", "kind", "instance", "axis", "magnitude", "at", "duration", "period"}


def parse_inject(text: str, t0: float = 0.0) -> list:
    """``unit=attitude,kind=bias,axis=pitch,magnitude=0.05,at=30[,instance=1,duration=10]``
    (the keys of a scenario's fault action; ``at`` s after ``t0``, the mission's start) ->
    :class:`sitl.faults.Fault` list. Raises :class:`ReplayError` naming what is wrong."""
    import sitl
    spec = {}
    for part in filter(None, (s.strip() for s in text.split(","))):
        key, eq, value = part.partition("=")
        if not eq or key.strip() not in _KEYS:
            raise ReplayError(f"--inject {text!r}: {part!r} is not KEY=VALUE with KEY one of {', '.join(sorted(_KEYS))}")
        spec[key.strip()] = value.strip()
    if "unit" not in spec or "kind" not in spec:
        raise ReplayError(f"--inject {text!r}: give unit= and kind= (e.g. unit=attitude,kind=bias,axis=pitch,at=30)")
    try:
        num = {k: float(spec[k]) for k in ("magnitude", "at", "duration", "period") if k in spec}
        axis = spec.get("axis", "0")
        faults = sitl.make_fault(spec["unit"], int(spec.get("instance", 1)), spec["kind"], num.get("magnitude"),
                                 int(axis) if axis.isdigit() else axis, start=t0 + num.get("at", 0.0),
                                 duration=num.get("duration", math.inf), period=num.get("period", 0.0))
    except sitl.FaultError as exc:
        raise ReplayError(f"--inject {text!r}: {exc}") from None
    except ValueError as exc:
        raise ReplayError(f"--inject {text!r}: {exc}") from None
    for f in faults:
        if f.unit not in _SENSOR_FIELDS or f.kind not in SENSOR_KINDS:
            raise ReplayError(f"--inject {text!r}: a replay breaks sensors only (an actuator fault changes "
                              f"the flight, which a replay cannot): fly it (zagi-gcs fault inject)")
        if f.kind == Kind.NOISE_INCREMENT:
            raise ReplayError(f"--inject {text!r}: noise_increment needs the reading's noise, which a recorded "
                              f"stream does not hold apart: fly it (zagi-gcs fault inject)")
    return faults


#: unit -> the frame field it breaks (an instance's element of a tuple where there are several)
_SENSOR_FIELDS = {Unit.GYRO: "gyro", Unit.ACCEL: "acc", Unit.MAG: "mag", Unit.BARO: "pressure",
                  Unit.AIRSPEED: "tas", Unit.AOA: "aoa", Unit.AOS: "aos", Unit.ATTITUDE: "attitude", Unit.GPS: "gps"}
_OK = {Unit.GYRO: "gyro_ok", Unit.ACCEL: "acc_ok", Unit.MAG: "mag_ok", Unit.BARO: "baro_ok",
       Unit.ATTITUDE: "attitude_ok"}
_AIR_BIT = {Unit.AIRSPEED: TAS_BIT, Unit.AOA: AOA_BIT, Unit.AOS: AOS_BIT}


def _break(table, m, home) -> None:
    """Frame ``m`` through the fault table, in place, as the SITL's sensors would have read it
    (values rounded to the float32 a HIL message carries)."""
    t = m.t
    for unit, name in _SENSOR_FIELDS.items():
        for inst in {f.instance for f in table.faults if f.unit == unit}:
            if not table.for_unit(unit, inst, t):
                continue
            if unit == Unit.GPS:
                if m.gps is None or home is None:
                    continue
                g = m.gps
                n, e, d = geodesy.geodetic_to_ned(g["lat"], g["lon"], g["alt"], home)
                (n, e, d), ok = table.apply_sensor(unit, inst, t, [n, e, d], [0.0, 0.0, 0.0])
                if not ok:
                    m.gps = None
                else:
                    lat, lon, alt = geodesy.ned_to_geodetic(n, e, d, home)
                    m.gps = dict(g, lat=round(lat * 1e7) * 1e-7, lon=round(lon * 1e7) * 1e-7, alt=round(alt * 1e3) * 1e-3)
                continue
            if unit in _AIR_BIT:
                values = list(getattr(m, name))
                i = inst - 1
                old = values[i]
                (v,), ok = table.apply_sensor(unit, inst, t, [old], [0.0])
                values[i] = _f32(v)
                setattr(m, name, tuple(values))
                bitmask = 1 << (_AIR_BIT[unit] + i)
                m.airdata_valid = (m.airdata_valid | bitmask) if ok else (m.airdata_valid & ~bitmask)
                if unit == Unit.AIRSPEED and inst == 1:
                    # the pitot of HIL_SENSOR is TAS1: q_c = 1/2 rho V^2 moves with it
                    m.diff_pressure = _f32(m.diff_pressure * (v * abs(v)) / (old * abs(old))) if old else m.diff_pressure
                    m.diff_ok = m.diff_ok and ok
                continue
            if unit == Unit.BARO:
                (v,), ok = table.apply_sensor(unit, inst, t, [m.pressure], [0.0])
                m.pressure = _f32(v)
            else:
                vals, ok = table.apply_sensor(unit, inst, t, list(getattr(m, name)), [0.0] * 3)
                setattr(m, name, tuple(_f32(x) for x in vals))
            if not ok:
                setattr(m, _OK[unit], False)
                if unit in (Unit.GYRO, Unit.ACCEL):
                    setattr(m, name, (0.0, 0.0, 0.0))     # as the HIL decoding gives a field not updated


# -- the replay -------------------------------------------------------------------------------------------
def replay(stream: Stream, est_type: int | None = None, params: dict | None = None, inject: list | None = None,
           out: Path | None = None, progress=None) -> dict:
    """Run a fresh flight estimator over ``stream``; ``est_type`` instead of the flight's
    EST_TYPE (its changes in flight then ignored), ``params`` over the flight's (the flight's
    changes of them ignored), ``inject`` faults (:func:`parse_inject`) in the sensor stream.
    Writes the estimator's topics to ``out`` (a ``.ulg``) if given. Returns the estimates per
    frame (``t`` and the :data:`STATES` attributes), the fault reports ``(t, severity, text)``
    and the EST_TYPE."""
    return replay_many(stream, [est_type], params, inject, [out], progress)[0]


class _Lane:
    """One estimator of a replay: its parameters, its faults, its record, what it estimated."""

    def __init__(self, stream: Stream, est_type, params, out, model):
        import autopilot
        from contract.ulog import ULogWriter
        store = autopilot.ParamStore()
        overrides = dict(params or {})
        if est_type is not None:
            overrides["EST_TYPE"] = est_type
        try:
            for name, v in stream.initial.items():
                if name in store.specs:
                    store.set(name, v)
            for name, v in overrides.items():
                store.set(name, v)
        except autopilot.ParamError as exc:
            raise ReplayError(str(exc)) from None
        self.store, self.est_type = store, est_type
        self.overridden = {store.canonical(n) for n in overrides}
        self.est = autopilot.make_estimator(store, model)
        self.log = self.rec = None
        if out is not None:
            self.log = ULogWriter(out)
            self.log.info("sys_name", "zagi-gcs replay")
            self.log.info("ver_data_format", 2)
            self.rec = autopilot.EstimateRecord(self.log)
        self.rows = []                           # per frame: t and the STATES attributes
        self.reports = []

    def apply(self, entry) -> None:
        """What was done to the flight's estimator before a frame, done to this one (a home: the
        caller's, for every lane at once)."""
        kind, est = entry[0], self.est
        if kind == "param":
            if self.store.canonical(entry[1]) not in self.overridden and entry[1] in self.store.specs:
                self.store.set(entry[1], entry[2])
        elif kind == "restart":
            est.restart(entry[1], entry[2])
        elif kind == "kind":
            if self.est_type is None:
                est.set_kind(entry[1], entry[2])
        elif kind == "hold":
            est.hold()

    def result(self) -> dict:
        if self.log is not None:
            for rt, sev, text in self.reports:
                self.log.log(int(round(rt * 1e6)), sev, text)
            self.log.close()
        cols = np.array(self.rows, dtype=float).reshape(-1, 1 + len(STATES)).T
        return {"est_type": int(self.store["EST_TYPE"]), "estimator": self.est.name, "t": cols[0] * 1e-6,
                "series": {a: cols[1 + i] for i, (_, a, _, _) in enumerate(STATES)}, "reports": self.reports}


def replay_many(stream: Stream, est_types: list, params: dict | None = None, inject: list | None = None,
                outs: list | None = None, progress=None) -> list[dict]:
    """:func:`replay` with each of ``est_types`` (and its record ``outs[i]``) in one pass over the
    stream: the estimators share their navigation filter while they agree
    (:class:`autopilot.EstimatorGroup`), each one's estimates bit for bit its replay alone's."""
    import copy

    import autopilot
    from zagi_airframe import load_airframe
    model = load_airframe(stream.model)
    outs = list(outs) if outs is not None else [None] * len(est_types)
    lanes = [_Lane(stream, k, params, o, model) for k, o in zip(est_types, outs)]
    group = autopilot.EstimatorGroup([lane.est for lane in lanes],
                                     alone={i for i, k in enumerate(est_types) if k is None})
    # (a fault's reading depends on the frame, the table's draws and home alone -- which every
    # estimator has alike, its first GPS fix's or the one given: one table for all)
    table = None
    if inject:
        import sitl
        table = sitl.FaultTable(np.random.default_rng(0))
        table.add(inject)
    states = operator.attrgetter(*(a for _, a, _, _ in STATES))
    armed = stream.armed
    every = max(1, len(stream.frames) // 50)
    for k, (us, m, inputs) in enumerate(stream.frames):
        for entry in stream.events.get(k, ()):
            if entry[0] == "home":
                group.set_home(entry[1:])
            else:
                for lane in lanes:
                    lane.apply(entry)
        if table is not None:
            m = copy.copy(m)
            _break(table, m, lanes[0].est.nav.home or stream.home)
        navs = group.step(m, inputs)
        group.finish()
        for lane, nav, events in zip(lanes, navs, group.take_events()):
            for sev, text in events:
                lane.reports.append((nav.t, sev, text))
            if lane.rec is not None:
                lane.rec.write(lane.est, us, bool(armed[k]))
            lane.rows.append((us, *states(nav)))
            lane.est.journal.clear()
        if progress is not None and k % every == 0:
            progress(k / len(stream.frames))
    return [lane.result() for lane in lanes]


# -- comparison -----------------------------------------------------------------------------------------
def _truth(run_dir: Path):
    from contract.truthfile import read_truth
    p = run_dir / "truth.csv"
    return read_truth(p) if p.exists() else []


def measure(result: dict, truth: list, fault_at: float | None, t_from: float = -math.inf) -> dict:
    """RMS of each state against ``truth`` (its rows in flight, from ``t_from``), the fault
    reports (time, text) and the false alarms among them (before ``fault_at``)."""
    t, series = result["t"], result["series"]
    rms = {}
    rows = [r for r in truth if r.get("state", 1) == 1 and r["t"] >= t_from]
    if rows:
        tt = np.array([r["t"] for r in rows])
        j = np.clip(np.searchsorted(t, tt + 1e-9, side="right") - 1, 0, len(t) - 1)
        for name, attr, col, angle in STATES:
            true = np.array([-r["pd"] for r in rows]) if col is None else np.array([r[col] for r in rows])
            d = series[attr][j] - true
            if angle:
                d = np.arctan2(np.sin(d), np.cos(d))
            rms[name] = float(np.sqrt(np.mean(d * d)))
    faults = [(rt, text) for rt, sev, text in result["reports"] if "fault detected" in text]
    false = [(rt, text) for rt, text in faults if fault_at is None or rt < fault_at]
    return {"rms": rms, "reports": [(round(rt, 3), text) for rt, text in faults],
            "false_alarms": len(false), "first_report": next((rt for rt, _ in faults if fault_at is None
                                                              or rt >= fault_at), None)}


_SHARED: dict = {}      # the stream and its faults, for the forked workers of compare()


def _one(job):
    """Some EST_TYPEs' replay in a worker process forked from :func:`compare` (which read the
    stream): (est_types, params, outs)."""
    est_types, params, outs = job
    return replay_many(_SHARED["stream"], est_types, params, _SHARED["faults"], outs)


def _tasks(kinds: list) -> list[list[int]]:
    """The replays of ``kinds`` in passes: the EST_TYPEs that share a navigation filter in one
    (:class:`autopilot.EstimatorGroup`), each other one (the RAKF-bank's, with its aid-source
    checks; the flight's own, which may change) alone -- the costliest first."""
    import autopilot
    group = [i for i, k in enumerate(kinds) if k is not None and autopilot.EstimatorGroup.shares(k)]
    tasks = ([group] if group else []) + [[i] for i in range(len(kinds)) if i not in group]
    # (a group of several costs about what the RAKF-bank alone does; then the rest)
    return sorted(tasks, key=lambda t: (-len(t), _COST.get(kinds[t[0]], 9)))


#: the single replays' order on the workers: the costliest first, so that two workers finish together
_COST = {5: 0, 3: 1, 4: 2, 2: 3, 1: 4, 0: 5, 9: 6}


def compare(run_dir, est_types=None, params=None, inject=(), out=None, jobs: int = 2, progress=None,
            meanwhile=None) -> dict:
    """Replay the run ``run_dir`` with each of ``est_types`` (default: the flight's own), on
    ``jobs`` worker processes; measure each against the run's ``truth.csv``. Returns the table
    (per EST_TYPE: estimator, rms, reports, false alarms, first report after the fault), each
    one's estimates and the truth's rows (for :func:`plot`); with ``out``, writes each one's
    record there (``EST_TYPE<k>.ulg``, ``flown.ulg``). ``meanwhile``: the caller's work to do while
    the workers replay (:func:`plot_ready`)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    run_dir = Path(run_dir)
    stream = _read_warm(run_dir)               # (refused here, with its reason, before any worker starts)
    kinds = list(est_types) if est_types else [None]
    tasks = _tasks(kinds)
    parallel = len(tasks) > 1 and jobs > 1
    start = _result(run_dir).get("mission_start")
    if start is not None:                      # (the runner's own, to the frame; the record's is to 40 ms)
        stream.mission_start = float(start)
    faults = [f for text in inject for f in parse_inject(text, stream.mission_start or 0.0)]
    records = out is not None                  # (the estimators' records only where asked for)
    out = Path(out) if out is not None else run_dir / "replay"
    out.mkdir(parents=True, exist_ok=True)
    label = [f"EST_TYPE{k}" if k is not None else "flown" for k in kinds]
    outs = [out / f"{lab}.ulg" if records else None for lab in label]
    p = params or {}
    truth = None
    if not parallel:
        results = replay_many(stream, kinds, p, faults, outs, progress=progress)
    else:
        # forked workers share the stream read here (a spawned one would read the file again)
        # and the kernels loaded (_read_warm)
        _SHARED.update(stream=stream, faults=faults)
        results = [None] * len(kinds)
        try:
            with ProcessPoolExecutor(min(jobs, len(tasks)), mp_context=mp.get_context("fork")) as ex:
                jobs_ = [([kinds[i] for i in t], p, [outs[i] for i in t]) for t in tasks]
                passes = ex.map(_one, jobs_)
                truth = _truth(run_dir)        # (while the workers replay)
                if meanwhile is not None:
                    meanwhile()
                for t, res in zip(tasks, passes):
                    for i, r in zip(t, res):
                        results[i] = r
                    if progress is not None:
                        progress(sum(r is not None for r in results) / len(results))
        finally:
            _SHARED.clear()
    if truth is None:
        truth = _truth(run_dir)
    fault_at = min((f.start for f in faults), default=None)
    if fault_at is None:
        fault_at = _flown_fault_onset(run_dir)
    table = {}
    for lab, res in zip(label, results):
        row = measure(res, truth, fault_at, stream.mission_start or -math.inf)
        row.update(estimator=res["estimator"], est_type=res["est_type"],
                   record=str(out / f"{lab}.ulg") if records else None)
        table[lab] = row
    return {"run_dir": str(run_dir), "out": str(out), "inject": list(inject), "fault_at": fault_at,
            "mission_start": stream.mission_start, "frames": len(stream.frames), "sim_time":
            (stream.frames[-1][0] - stream.frames[0][0]) * 1e-6 if stream.frames else 0.0, "table": table,
            "results": dict(zip(label, results)), "truth": truth}


def _read_warm(run_dir) -> Stream:
    """:func:`read_stream`, with pyulog's reading in a child process while this one imports the
    flight code and loads its compiled kernels, which the replay here and the workers it forks
    then have (else a second each, after the reading)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool
    p = _record(run_dir)
    if mp.current_process().daemon:         # (a daemon has no children: read here)
        return read_stream(p)
    with ProcessPoolExecutor(1, mp_context=mp.get_context("fork")) as ex:
        topics = ex.submit(_read_topics, p)     # (forked before numba is imported: the child reads only)
        import autopilot
        from zagi_airframe import load_airframe
        # (any airframe's: every model's coefficients have the same types, the kernels' only input)
        autopilot.warm_up_kernels(load_airframe())
        try:
            read = topics.result()
        except BrokenProcessPool:               # (the child died: read here)
            read = _read_topics(p)
        return _stream(p, *read)


def _result(run_dir: Path) -> dict:
    """The run's result.json (the scenario runner's), or {}."""
    import json
    p = Path(run_dir) / "result.json"
    try:
        return json.loads(p.read_text()) if p.exists() else {}
    except (OSError, ValueError):
        return {}


def _flown_fault_onset(run_dir: Path) -> float | None:
    """The first fault the run's scenario applied (its result.json), in simulation time."""
    r = _result(run_dir)
    faults = r.get("faults") or {}
    if not faults:
        return None
    return float(r.get("mission_start") or 0.0) + min(float(v) for v in faults.values())


def plot_ready():
    """The plotting library imported, for :func:`plot` (half a second: ``compare`` does it while
    its workers replay)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot(cmp: dict, path: Path) -> Path:
    """Each estimator's error against the truth over time (roll, pitch, height, airspeed), the
    fault reports marked: ``path`` (a PNG)."""
    plt = plot_ready()
    truth = cmp["truth"] if "truth" in cmp else _truth(Path(cmp["run_dir"]))
    rows = [r for r in truth if r.get("state", 1) == 1]
    # (fixed margins: tight_layout draws the figure once more to measure it, a third of the time)
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True,
                             gridspec_kw=dict(left=0.09, right=0.98, top=0.96, bottom=0.06, hspace=0.12))
    if rows:
        tt = np.array([r["t"] for r in rows])
        for ax, (name, attr, col, angle) in zip(axes, [STATES[0], STATES[1], STATES[3], STATES[4]]):
            true = np.array([-r["pd"] for r in rows]) if col is None else np.array([r[col] for r in rows])
            for lab, res in cmp["results"].items():
                j = np.clip(np.searchsorted(res["t"], tt + 1e-9, side="right") - 1, 0, len(res["t"]) - 1)
                d = res["series"][attr][j] - true
                if angle:
                    d = np.degrees(np.arctan2(np.sin(d), np.cos(d)))
                ax.plot(tt, d, lw=0.8, label=f"{lab} ({res['estimator']})")
                for rt, _, text in res["reports"]:
                    if "fault detected" in text:
                        ax.axvline(rt, color=ax.lines[-1].get_color(), lw=0.6, ls=":")
            ax.set_ylabel(f"{name} error" + (", deg" if angle else ", m" if name == "h" else ", m/s"))
            if cmp.get("fault_at") is not None:
                ax.axvline(cmp["fault_at"], color="tab:red", lw=1.0)
        axes[0].legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("simulation time, s")
    axes[0].set_title(f"replay of {Path(cmp['run_dir']).name}" + (f" with {', '.join(cmp['inject'])}" if cmp["inject"] else ""))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
