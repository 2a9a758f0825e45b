"""The zagi-sitl process loop: a :class:`~sitl.world.World` between its two links.

Lockstep (default, shared/DESIGN.md "Time"): send the sensors for time t, wait for the
HIL_ACTUATOR_CONTROLS that carries t, apply it, step. Until the first reply the loop
free-wheels slowly, one frame per 0.1 s of wall clock (the world is frozen at its start anyway),
so an autopilot that is already listening always answers frame 0 and the stream is repeatable;
once lockstep has begun it waits as long as it takes, resending the frame every 0.5 s in case a
datagram was lost, and says so after 2 s. ``realtime`` paces steps to the wall clock
(``speedup`` times faster) and uses the newest command, without waiting.

A world-endpoint client can hold the simulation at a given time with
MAV_CMD_ZAGI_SIM_RUN_UNTIL (``hold=True`` starts held at t = 0): no frame is sent while it holds,
so whatever the client does there (inject a fault, command the autopilot) takes effect at
exactly that frame, whatever the wall clock did -- scripted runs are repeatable. Held runs are
in lockstep from frame 0.
"""

from __future__ import annotations

import signal
import time

from contract.ports import HIL_PORT, HOST, WORLD_PORT, port, vehicle_sysid
from contract.severity import SEV_NOTICE, SEV_WARNING
from contract.truthfile import TruthWriter

from .hil_link import HilLink
from .world import World
from .world_link import WorldLink

RESEND_S = 0.5
FREEWHEEL_S = 0.1      # wall seconds per frame before the first reply
WARN_S = 2.0


class SitlServer:
    """Runs a world against the HIL and world links until stopped or ``duration`` elapses."""

    def __init__(self, world: World, instance: int = 0, host: str = HOST, realtime: bool = False,
                 speedup: float = 1.0, truth_rate: float = 25.0, log=print, hold: bool = False,
                 signing_key: bytes | None = None, truth_path=None):
        self.world = world
        #: truth.csv, written here at ``truth_rate`` (contract.truthfile): what a ground station
        #: records of the world endpoint's stream can lose datagrams, this cannot
        self.truth = (TruthWriter(truth_path, int(round(1e6 / truth_rate)) if truth_rate > 0 else 40_000)
                      if truth_path else None)
        self.realtime = realtime
        self.speedup = speedup
        self.log = log
        sysid = vehicle_sysid(instance)          # the vehicle's system id: the SITL is its component 200
        self.hil = HilLink((host, port(HIL_PORT, instance)), signing_key, sysid)
        self.world_link = WorldLink((host, port(WORLD_PORT, instance)), world, truth_rate, signing_key, sysid)
        self.world_link.log = log
        # becomes True at the first matching reply; a held (scripted) run has the autopilot
        # listening before its client lets time run, so it is in lockstep from frame 0 -- no
        # free-wheeling frames whose number would depend on the wall clock
        self.lockstep = bool(hold)
        if hold:
            self.world_link.hold_usec = world.time_usec
        self._stop = False
        self._events_seen = 0
        self._rejected_seen = 0

    def stop(self, *_):
        self._stop = True

    def close(self):
        self.hil.close()
        self.world_link.close()
        if self.truth is not None:
            self.truth.close()

    def _report(self):
        w = self.world
        while self._events_seen < len(w.events):
            text = w.events[self._events_seen]
            self._events_seen += 1
            self.log(f"zagi-sitl: {text}")
            self.world_link.statustext(text, SEV_NOTICE)
        if self.hil.stats.rejected > self._rejected_seen:
            self._rejected_seen = self.hil.stats.rejected
            text = (f"t={w.t:.2f} s: rejected NaN/inf actuator command "
                    f"({self._rejected_seen} so far); last valid command holds")
            self.log(f"zagi-sitl: {text}")
            self.world_link.statustext(text, SEV_WARNING)

    def _hold(self):
        """Wait, serving the world endpoint, until a client moves the hold time on."""
        wl = self.world_link
        while not self._stop and wl.holding():
            wl.poll()
            wl.stream()
            time.sleep(0.0005)
        if self.realtime:
            self._wall0 = time.perf_counter() - (self.world.t - self._sim0) / self.speedup

    def run(self, duration: float | None = None) -> dict:
        """Run until :meth:`stop`, SIGINT/SIGTERM, or ``duration`` simulated seconds."""
        w = self.world
        end_usec = None if duration is None else w.time_usec + int(round(duration * 1e6))
        wall0 = self._wall0 = time.perf_counter()
        sim0 = self._sim0 = w.t
        step = 0
        while not self._stop and (end_usec is None or w.time_usec < end_usec):
            if self.world_link.hold_reached():
                # the truth due now goes out before the hold's final ACK, so a client that stops
                # reading at the ACK has read the same rows every time
                self.world_link.stream()
                self._hold()
                continue
            frame = w.sample()
            self.hil.send_frame(frame)
            if self.truth is not None and self.truth.due(w.time_usec):
                self.truth.write(w.truth_row())
            # the world link's work while the autopilot computes (lockstep is serial: the time
            # between a frame and its reply is the only time that is not on the critical path)
            step += 1
            if step % 5 == 0:
                self.world_link.poll()
            self.world_link.stream()
            if len(w.events) > self._events_seen or self.hil.stats.rejected > self._rejected_seen:
                self._report()
            if self.realtime:
                target = self._wall0 + (w.t - sim0) / self.speedup
                delay = target - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                self.hil.poll(None)
            elif not self.lockstep:
                if self.hil.wait(frame.time_usec, FREEWHEEL_S):
                    self.lockstep = True
                    self.log(f"zagi-sitl: t={w.t:.2f} s: autopilot answered, lockstep on")
            else:
                waited = 0.0
                warned = False
                while not self._stop and not self.hil.wait(frame.time_usec, RESEND_S):
                    waited += RESEND_S
                    self.hil.resend()
                    self.world_link.poll()
                    self.world_link.stream()
                    if waited >= WARN_S and not warned:
                        warned = True
                        self.log(f"zagi-sitl: t={w.t:.2f} s: waiting for the autopilot's "
                                 f"HIL_ACTUATOR_CONTROLS (lockstep)")
                if self._stop:
                    break
            if self.hil.last_controls is not None:
                controls, armed = self.hil.last_controls
                w.set_controls(controls, armed)
            w.step()
        wall = time.perf_counter() - wall0
        return {"sim_time": w.t - sim0, "wall_time": wall,
                "realtime_factor": (w.t - sim0) / wall if wall > 0 else float("inf"),
                "lockstep": self.lockstep, "link": self.hil.stats.as_dict(), "wait": self.hil.policy.figures(),
                "world_bad_datagrams": self.world_link.bad, "landed": w.landed}


def serve(world: World, instance: int = 0, realtime: bool = False, speedup: float = 1.0,
          duration: float | None = None, truth_rate: float = 25.0, log=print, hold: bool = False,
          signing_key: bytes | None = None, truth_path=None) -> dict:
    """Start the links, run, and close them; SIGINT and SIGTERM stop the loop cleanly."""
    server = SitlServer(world, instance, realtime=realtime, speedup=speedup,
                        truth_rate=truth_rate, log=log, hold=hold, signing_key=signing_key, truth_path=truth_path)
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    for s in old:
        signal.signal(s, server.stop)
    try:
        return server.run(duration)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        server.close()
