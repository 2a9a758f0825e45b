"""Fly a :class:`~groundstation.scenario.Scenario` on a real stack and check its expectations.

The SITL starts held at t = 0 (``zagi-sitl run --hold``). The runner holds it with
MAV_CMD_ZAGI_SIM_RUN_UNTIL at each time something must happen -- arming, the mission start, every
timeline action -- and does it there, so a scenario flies the same way whatever the machine's
load: same seed, same flight, same figures. Actions on reaching a mission item are checked at
0.5 s holds (they happen at the first hold after the MISSION_ITEM_REACHED).

Everything goes through the real links: the mission and parameter protocols and commands to the
autopilot's GCS port, MAV_CMD_INJECT_FAILURE and SIM_WIND_* to the SITL's world endpoint.
The run folder gets the autopilot's tlog, flight record and events, the truth, the timeline as
applied, ``result.json`` and (``groundstation.report``) ``report.md`` with its plots.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

from contract import mission as mi
from contract.dialect import zagi
from contract.flightlog import load_flight
from contract.modes import Mode
from contract.ports import AUTOPILOT_GCS_PORT, HOST, WORLD_PORT, port
from contract.severity import SEV_CRITICAL
from contract.states import WORLD_LANDED
from contract.truthfile import read_truth

from .client import GcsClient, LinkError
from .progress import ProgressBar
from .scenario import Scenario, evaluate, scenario_param
from .stack import STARTUP_TIMEOUT, Stack, StackOptions
from .track import flight_figures
from .world_client import WorldClient

T_ARM = 1.0                # s of simulation: GPS fix and home before arming
ITEM_CHUNK = 0.5           # s between holds while an action waits for a mission item
MAX_CHUNK = 5.0            # s: the longest stretch between holds (completion is noticed at the next)
LANDED_TAIL = 10.0         # s flown on after a touchdown: the autopilot's "landed" and disarm come after it
#: Parameters a scripted run needs whatever the scenario says: holds are wall-clock pauses of
#: the sensor stream, which must not count as a lost SITL link.
RUNNER_PARAMS = {"FS_SENS_TIMEOUT": 10.0}


def _read_csv(path: Path) -> list[dict]:
    import csv
    if not path.exists():
        return []
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = []
    for r in rows:
        d = {}
        for k, v in r.items():
            try:
                d[k] = float(v)
            except (TypeError, ValueError):
                d[k] = v
        out.append(d)
    return out


def read_events(path: Path) -> list[tuple[float, int, str]]:
    return [(float(r["t"]), int(r["severity"]), str(r["text"])) for r in _read_csv(path)]


#: how a scenario is flown: on the real two processes and their links, or in one process
#: (:mod:`groundstation.batch`, the same flight without the sockets)
ENGINES = ("stack", "batch")


class ScenarioRun:
    """One flight of a scenario on instance ``instance``, recorded into ``run_dir``, by
    ``engine`` (:data:`ENGINES`)."""

    def __init__(self, sc: Scenario, run_dir: Path, instance: int = 0, progress: bool = True, say=print,
                 wall_limit: float | None = None, engine: str = "stack"):
        if engine not in ENGINES:
            raise ValueError(f"engine {engine!r}: choose from {', '.join(ENGINES)}")
        self.engine = engine
        self.sc = sc
        self.wall_limit = wall_limit               # wall-clock seconds the flight may take (None: no limit)
        self.run_dir = Path(run_dir)
        self.instance = instance
        self.say = say
        self.progress = progress
        self.applied: dict[str, float] = {}          # fault id -> simulation time injected
        self.timeline_log: list[tuple[float, str, str]] = []
        self.complete = False
        self.landed_at = None
        self.t0 = None

    # -- the links -------------------------------------------------------------------------------
    def _drain(self, at_hold: bool = False):
        """What the vehicle said (completion), progress, and whether a process died; at a hold
        also whether the aircraft is on the ground -- decided only there, on the truth at the
        hold's time, so the flight's end does not depend on when a datagram was read."""
        for m in self.gcs.recv(0.0):
            kind = m.get_type()
            if kind == "MISSION_CURRENT" and m.mission_state == 5:
                self.complete = True
            elif kind == "STATUSTEXT" and "mission complete" in m.text:
                self.complete = True
        if (at_hold and self.world.state is not None and self.world.state.state == WORLD_LANDED
                and self.landed_at is None):
            self.landed_at = self.world.t
        if self.bar is not None and self.t0 is not None:
            self.bar.update(self.world.t - self.t0, f"item {self.gcs.reached[-1] if self.gcs.reached else '-'}")
        dead = self.stack.dead()
        if dead:
            raise LinkError(f"{', '.join(dead)} exited; see {self.run_dir}")

    def _hold(self, t: float):
        self.world.run_until(t)
        self._drain(at_hold=True)

    def _start(self, options: StackOptions, wall0: float) -> None:
        """The two processes and their clients (or the batch engine's one process and its faces)."""
        if self.engine == "batch":
            from .batch import BatchStack
            self.stack = BatchStack(options, self.run_dir)
            self.gcs, self.world = self.stack.gcs, self.stack.world
            if self.wall_limit is not None:
                self.world.deadline = wall0 + self.wall_limit
            return
        self.stack = Stack(options, self.run_dir)
        self.stack.start_autopilot()
        self.gcs = GcsClient(connect=(HOST, port(AUTOPILOT_GCS_PORT, self.instance)))
        self.stack.start_sitl()
        self.stack.wait_started(self.gcs)
        self.world = WorldClient(addr=(HOST, port(WORLD_PORT, self.instance)))
        if self.wall_limit is not None:
            self.world.deadline = wall0 + self.wall_limit
        self.world.wait_heartbeat(STARTUP_TIMEOUT)
        self.world.idle = self._drain

    def _apply(self, a, t: float):
        w, g = self.world, self.gcs
        if a.kind == "fault":
            w.inject_fault(a.unit, a.instance, a.fault_kind, a.axis, a.magnitude, a.duration)
            self.applied[a.id] = t
        elif a.kind == "clear":
            w.clear_faults(a.unit, a.instance)
        elif a.kind == "mode":
            g.set_mode(a.mode) if a.mode != Mode.MISSION else g.command_ok(
                zagi.MAV_CMD_MISSION_START, 0, 0, what="mission start")
        elif a.kind == "param":
            g.param_set(a.name, a.value)
        elif a.kind == "wind":
            w.set_wind(a.wind)
        self.timeline_log.append((t, a.id, a.describe()))

    # -- the flight --------------------------------------------------------------------------------
    def fly(self) -> dict:
        sc = self.sc
        self.run_dir.mkdir(parents=True, exist_ok=True)
        params = {**sc.params, **RUNNER_PARAMS}
        (self.run_dir / "params.parm").write_text("".join(f"{k} {v!r}\n" for k, v in params.items()))
        options = StackOptions(instance=self.instance, seed=sc.seed, airframe=sc.airframe, model=sc.model,
                               sensors=sc.sensors,
                               wind=sc.wind, turbulence=sc.turbulence, start=sc.start, home=sc.home,
                               params=self.run_dir / "params.parm", hold=True, truth=self.run_dir / "truth.csv")
        self.stack = None
        self.bar = None
        self.gcs = self.world = None
        wall0 = time.monotonic()
        try:
            self._start(options, wall0)
            self.gcs.upload_mission(sc.items)
            if sc.fence:
                self.gcs.upload_mission(sc.fence, mission_type=mi.TYPE_FENCE)
            if sc.rally:
                self.gcs.upload_mission(sc.rally, mission_type=mi.TYPE_RALLY)
            t = T_ARM
            self._hold(t)
            for _ in range(20):                       # arming waits for the GPS fix (home)
                try:
                    self.gcs.arm(True)
                    break
                except LinkError:
                    t += 0.5
                    self._hold(t)
            else:
                raise LinkError("arming refused for 10 s of simulation (no GPS fix?)")
            if sc.start == "ground" and sc.items[0].command != mi.NAV_TAKEOFF:
                self.gcs.set_mode(Mode.TAKEOFF)
            self.gcs.command_ok(zagi.MAV_CMD_MISSION_START, 0, 0, what="mission start")
            self.t0 = t0 = t
            end = t0 + min(sc.timeout, sc.duration if sc.duration is not None else math.inf)
            self.bar = ProgressBar(end - t0, f"{sc.name}:", "s sim", enabled=self.progress)
            timed = sorted((a for a in sc.timeline if a.at is not None), key=lambda a: a.at)
            by_item = [a for a in sc.timeline if a.at_item is not None]
            while True:
                if self.complete and sc.duration is None:
                    break
                if self.landed_at is not None and t >= self.landed_at + LANDED_TAIL - 1e-9:
                    break
                if t >= end - 1e-9:
                    break
                nxt = min(end, t + MAX_CHUNK)
                if self.landed_at is not None:
                    nxt = min(nxt, self.landed_at + LANDED_TAIL)
                if timed:
                    nxt = min(nxt, t0 + timed[0].at)
                if by_item:
                    nxt = min(nxt, t + ITEM_CHUNK)
                nxt = max(nxt, t)
                self._hold(nxt)
                t = nxt
                while timed and t0 + timed[0].at <= t + 1e-9:
                    self._apply(timed.pop(0), t)
                reached = set(self.gcs.reached)
                for a in [a for a in by_item if a.at_item in reached]:
                    by_item.remove(a)
                    self._apply(a, t)
            self.bar.close()
            # the SITL stays held at the last hold while the stack stops: letting it run on would
            # log events after the end whose number depends on how fast the stop is
            return self._finish(time.monotonic() - wall0, None)
        except LinkError as exc:
            if self.bar is not None:
                self.bar.close()
            return self._finish(time.monotonic() - wall0, str(exc))
        finally:
            for c in (self.gcs, self.world):
                if c is not None:
                    c.close()
            if self.stack is not None:
                self.stack.stop()

    def _finish(self, wall: float, error: str | None) -> dict:
        """Everything the run measured, as a JSON-able dict (also written to result.json)."""
        if self.stack is not None:
            self.stack.stop()
        sc, d = self.sc, self.run_dir
        truth = read_truth(d / "truth.csv") if (d / "truth.csv").exists() else []
        events = read_events(d / "events.csv")
        flight = load_flight(d) if (d / "flight.ulg").exists() else {}
        t0 = self.t0 if self.t0 is not None else 0.0
        complete_at = next((t for t, _, text in events if text == "mission complete"), None)
        touchdown = next((r["t"] for r in truth if r.get("state") == 2), None)
        t_end = complete_at if complete_at is not None else (truth[-1]["t"] if truth else t0)
        figures = {}
        if truth and flight and len(flight["t"]):
            figures = flight_figures(truth, sc.items, sc.home, flight, t_from=t0, t_to=t_end,
                                     cruise=scenario_param(sc, "NAV_CRUISE_SPD"),
                                     loiter_radius=scenario_param(sc, "NAV_LOITER_RAD"))
        checks = evaluate(sc, t0, truth, flight, events, self.applied, complete_at, touchdown, figures)
        sim = (truth[-1]["t"] - t0) if truth else 0.0
        result = {
            "scenario": sc.name, "path": str(sc.path) if sc.path else None, "seed": sc.seed, "engine": self.engine,
            "params": sc.params, "run_dir": str(d), "error": error,
            "passed": error is None and all(c.passed for c in checks),
            "mission_start": t0, "complete_at": complete_at, "touchdown_at": touchdown,
            "sim_time": sim, "wall_time": wall, "realtime_factor": sim / wall if wall > 0 else 0.0,
            "figures": {k: v for k, v in figures.items()},
            "faults": {k: v - t0 for k, v in self.applied.items()},
            "timeline": [{"t": t - t0, "id": i, "what": text} for t, i, text in self.timeline_log],
            "checks": [{"label": c.label, "limit": c.limit, "measured": c.measured, "passed": c.passed,
                        "note": c.note} for c in checks],
            "detections": [{"t": t - t0, "text": text} for t, sev, text in events if sev <= SEV_CRITICAL],
        }
        (d / "result.json").write_text(json.dumps(_jsonable(result), indent=2))
        self.truth, self.flight, self.events = truth, flight, events
        return result


def _jsonable(x):
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


def run_scenario(sc: Scenario, run_dir: Path, instance: int = 0, progress: bool = True, report: bool = True,
                 say=print, wall_limit: float | None = None, engine: str = "stack") -> dict:
    """Fly ``sc`` and return its result dict; with ``report`` also write report.md and the plots.
    ``wall_limit``: wall-clock seconds after which the flight fails (its ``error`` says so) instead
    of waiting on (the stack engine's); ``engine``: :data:`ENGINES`."""
    run = ScenarioRun(sc, run_dir, instance, progress, say, wall_limit, engine)
    result = run.fly()
    if report:
        from .report import write_report
        write_report(run_dir, sc, result, run.truth, run.flight)
    return result
