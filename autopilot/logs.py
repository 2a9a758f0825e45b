"""Logs of a run: the per-step flight record (``flight.ulg``, ULog) and the events (``events.csv``).

The GCS link's ``gcs.tlog`` is written by the link itself (:mod:`contract.tlog`).
"""

from __future__ import annotations

import csv
from pathlib import Path

from contract.flightlog import FAULT_CODES, MODE_CODES, FlightLogWriter


class FlightRecord:
    """One ULog row per control step (:mod:`contract.flightlog`): estimates, commands, outputs --
    every step while armed, every :data:`DISARMED_US` while not (PX4 logs from arming by
    default; here the wait on the ground is kept, thinned: at 50x real time a ground station's
    few wall seconds of connecting are a minute and a half of frames, a megabyte of record)."""

    #: the rows' interval while disarmed (us)
    DISARMED_US = 100_000

    def __init__(self, path: Path, version: str = ""):
        self.path = Path(path)
        self.log = FlightLogWriter(self.path, version=version)
        self._next_disarmed = 0

    def write(self, core, time_usec: int) -> None:
        if not core.armed:
            if time_usec < self._next_disarmed:
                return
            self._next_disarmed = time_usec + self.DISARMED_US
        n, c, s = core.nav, core.command, core.surfaces
        ctrl = core.controller
        st = core.estimator.status                           # the book filter's last step
        ch = core.channels
        self.log.write(time_usec, (
            MODE_CODES.get(core.mode.value, 0), core.armed, FAULT_CODES.get(st.verdict, -1),
            max(-32768, min(32767, core.executor.current)),
            n.phi, n.theta, n.psi, n.p, n.q, n.r, n.pn, n.pe, n.h, n.vn, n.ve, n.vd, n.airspeed, n.alpha,
            n.beta, n.wind_n, n.wind_e, c.h, c.airspeed, c.chi, ctrl.phi_ref, ctrl.theta_ref,
            core.crosstrack, s.elevator, s.throttle, s.aileron, s.rudder, ch[0], ch[1], ch[2], ch[3],
            st.beta, st.threshold))

    def event(self, time_usec: int, severity: int, text: str) -> None:
        self.log.event(time_usec, severity, text)

    def close(self):
        self.log.close()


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

    def close(self) -> None:
        for f in (self.record, self.events_file):
            if f is not None:
                f.close()
