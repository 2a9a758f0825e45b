"""The zagi-autopilot process: the MAVLink shell around :class:`~autopilot.core.FlightCore`.

- HIL link: binds 127.0.0.1:4560 (+N); every HIL_SENSOR (with the ZAGI_AIR_DATA,
  ZAGI_ATTITUDE_UNIT and HIL_GPS of its datagram) is one control step, answered at once with a
  HIL_ACTUATOR_CONTROLS that carries its ``time_usec`` (lockstep). A repeated frame is answered
  again without stepping.
- GCS link: binds 127.0.0.1:18570 (+N), streams to QGroundControl's 14550 (every instance: one QGC
  sees every vehicle, by system id 1+N) and the API port 14540 (+N, skipping 14550), and answers
  whoever writes to it.
- Link supervision on the wall clock: no HIL_SENSOR for FS_SENS_TIMEOUT marks every sensor
  unhealthy (the GCS side keeps serving); no GCS heartbeat for FS_GCS_TIMEOUT in flight triggers
  the FS_GCS_ENABLE action (hold or RTL).
"""

from __future__ import annotations

import select
import time
import traceback
from pathlib import Path

from contract.dialect import zagi
from contract.endpoint import MavEndpoint, WaitPolicy
from contract.hil import HIL_ACTUATOR_LOCKSTEP_FLAG
from contract.modes import Mode, base_mode
from contract.ports import (AUTOPILOT_COMPID, AUTOPILOT_GCS_PORT, GCS_API_PORT, GCS_QGC_PORT, HIL_PORT, HOST,
                            SITL_COMPID, WORLD_PORT, port, vehicle_sysid)
from contract.severity import SEV_CRITICAL, SEV_ERROR, SEV_NOTICE, SEV_WARNING
from contract.signing import LINK_ID_HIL
from contract.tlog import TlogWriter

from .core import FlightCore
from . import warm_up_kernels
from .hil_decode import measurements_from_messages
from . import state as vstate
from .logs import RunLog
from .services.command import CommandService
from .services.failure import FailureService
from .services.mission import MissionService
from .services.params import ParamService
from .services.signing import SigningService
from .services.telemetry import TelemetryService

#: a ground station that wrote to the GCS port stays a telemetry peer this long (s), and at most
#: this many are served besides QGroundControl's and the API port (a flood of one-shot senders
#: must not multiply the telemetry)
PEER_TIMEOUT_S = 10.0
MAX_PEERS = 16
#: ... and gets the streams once it has written this often (a ground station sends a HEARTBEAT a
#: second; a one-shot sender gets its answers, not the telemetry)
STREAM_AFTER = 2
#: what a ground station sends that makes it one the GCS-loss failsafe watches (it commanded)
COMMANDING = frozenset(("COMMAND_LONG", "COMMAND_INT", "SET_MODE", "MISSION_COUNT", "MISSION_CLEAR_ALL",
                        "MISSION_SET_CURRENT", "PARAM_SET"))
#: an internal error is reported by STATUSTEXT at most once per this many wall seconds
ERROR_REPORT_S = 5.0
#: parameter changes are written to --params at most this long (wall s) after the first of a burst
PARAM_SAVE_S = 0.2
#: the largest step of simulation time between two HIL frames of one SITL (us): more is not a frame
#: of this stream (lockstep frames are 4-20 ms apart)
MAX_HIL_STEP_US = 1_000_000


class GcsLink(MavEndpoint):
    """The GCS port: streams go to QGroundControl's and the API port and to every peer that wrote
    recently; tlog of both ways. Keeps what the services share about the ground stations."""

    def __init__(self, instance: int, host: str = HOST, tlog: TlogWriter | None = None):
        super().__init__(vehicle_sysid(instance), AUTOPILOT_COMPID, bind=(host, port(AUTOPILOT_GCS_PORT, instance)),
                         targets=[(host, port(GCS_QGC_PORT, instance)), (host, port(GCS_API_PORT, instance))],
                         peer_timeout=PEER_TIMEOUT_S, max_peers=MAX_PEERS, stream_after=STREAM_AFTER, tlog=tlog)
        self.last_gcs_heartbeat = None
        self.commanders: set[tuple[int, int]] = set()    # (system, component) of the GCSs that commanded
        self.mission_current = None      # callable, set by the server

    def send_mission_current(self):
        if self.mission_current:
            self.send(self.mission_current())


class FrameTime:
    """Where the lockstep frames' time goes in this process, summed over the frames: reading the
    datagram (the receive and the MAVLink parsing), decoding it into measurements, the step to the
    reply (estimation, control, the reply sent), and after the reply -- the filters' slow steps,
    telemetry and the record -- which overlaps the SITL's step. Wall-clock time."""

    PHASES = ("read", "decode", "step", "slow_steps", "telemetry_record")

    def __init__(self):
        self.frames = 0
        self.sums = [0.0] * len(self.PHASES)

    def add(self, t_read: float, t_decode: float, t_step: float, t_reply: float, t_slow: float, t_end: float) -> float:
        """One frame's times (``time.perf_counter``) at the start of each phase and its end;
        returns the end (the next frame's reading starts there)."""
        s = self.sums
        s[0] += t_decode - t_read
        s[1] += t_step - t_decode
        s[2] += t_reply - t_step
        s[3] += t_slow - t_reply
        s[4] += t_end - t_slow
        self.frames += 1
        return t_end

    def figures(self) -> dict:
        """Per frame, in microseconds, by phase (and ``frames``)."""
        n = max(1, self.frames)
        return {"frames": self.frames, **{f"{k}_us": 1e6 * v / n for k, v in zip(self.PHASES, self.sums)}}

    def summary(self) -> str:
        f = self.figures()
        return (f"{f['frames']} frames; per frame: reading {f['read_us']:.0f} us, decoding {f['decode_us']:.0f} us, "
                f"the step to the reply {f['step_us']:.0f} us; after the reply the filters' slow steps "
                f"{f['slow_steps_us']:.0f} us, telemetry and the record {f['telemetry_record_us']:.0f} us")


class AutopilotServer:
    def __init__(self, core: FlightCore, params, instance: int = 0, autopilot_type: int = zagi.MAV_AUTOPILOT_GENERIC,
                 run_dir: Path | None = None, params_file: Path | None = None, record: bool = True, log=print,
                 signing_key: bytes | None = None, key_file: Path | None = None, state_dir: Path | None = None,
                 saved_state: dict | None = None):
        self.core = core
        self.params = params
        self.log = log
        warm_up_kernels(core.model)           # load the compiled kernels now, not mid-flight
        self.params_file = params_file
        self.run_dir = Path(run_dir) if run_dir else None
        tlog = None
        self.run_log = RunLog(self.run_dir, record)       # events.csv, flight.ulg
        if self.run_dir:
            # stamped on simulation time (from the Unix time of this start): replays at the flight's pace
            epoch0 = time.time()
            tlog = TlogWriter(self.run_dir / "gcs.tlog", clock=lambda: epoch0 + core.nav.t)
        self.sysid = vehicle_sysid(instance)
        self.wait_policy = WaitPolicy()          # spin or sleep between HIL frames
        self.hil = MavEndpoint(self.sysid, AUTOPILOT_COMPID, bind=(HOST, port(HIL_PORT, instance)), records=True)
        try:
            self.gcs = GcsLink(instance, tlog=tlog)
        except OSError:
            self.hil.close()
            raise
        self.telemetry = TelemetryService(self.gcs, core, autopilot_type)
        if tlog is not None:
            self.telemetry.epoch0 = epoch0           # SYSTEM_TIME and the tlog share one clock
        self.gcs.mission_current = self.telemetry.mission_current
        self.commands = CommandService(self.gcs, core, self.telemetry, log)
        self.missions = MissionService(self.gcs, core, log)
        self.param_service = ParamService(self.gcs, params, self._param_changed)
        self.failure = FailureService(self.gcs, params, (HOST, port(WORLD_PORT, instance)), (self.sysid, SITL_COMPID),
                                      signing_key)
        self.signing = SigningService(self.gcs, signing_key, key_file, log, self.param_service.value_msg)
        # the HIL link signs when given the key, and requires it; every link of a component has its own
        # link id: one stream each (mavlink.io), or a packet of one link replayed on another would
        # advance the other's timestamp and stall it (the fuzzer found that)
        self.hil.set_signing(signing_key, link_id=LINK_ID_HIL)
        #: where the frames' time goes (:class:`FrameTime`): the summary line at exit
        self.frame_time = FrameTime()
        self.stats = {"steps": 0, "hil_bad": 0, "hil_foreign": 0, "hil_nan": 0, "repeats": 0, "errors": 0,
                      "hil_stranger": 0, "hil_replayed": 0,
                      "hil_unsigned": 0}
        self._hil_peer = None             # the SITL that holds the lockstep (its address)
        self._next_error_report = 0.0
        self._params_dirty = None         # wall time of the first unsaved parameter change
        self._errors_unreported = 0
        self._last_usec = None
        self._last_reply = None
        self._last_hil_wall = None
        self._sitl_lost = False
        self._gcs_lost = False
        self._next_heartbeat = 0.0
        self._stop = False
        # persisted state (--state DIR): written when it changes; a saved armed flight is resumed
        # when the first frames continue it (autopilot/state.py)
        self.state_dir = Path(state_dir) if state_dir else None
        self._state_sig = None
        self._resume = None
        self._resume_frames = 0
        if saved_state is not None:
            self.missions.plans.update(vstate.restore(core, saved_state))
            self._state_sig = vstate.signature(core)
            self._resume = saved_state if saved_state["armed"] else None
            log(f"zagi-autopilot: state from {self.state_dir}: mission of {len(self.missions.items)} items, "
                f"fence of {len(core.fence_items)}, {len(core.rally_items)} rally points, "
                f"home {saved_state['home']}" + ("; an armed flight to resume" if self._resume else ""))

    def stop(self, *_):
        self._stop = True

    def close(self):
        self.run_log.close()
        if self.gcs.tlog:
            self.gcs.tlog.close()
        self.hil.close()
        self.gcs.close()
        self.failure.close()
        if self.params_file:
            try:
                self.params.save_file(self.params_file)
            except OSError as exc:
                self.log(f"zagi-autopilot: parameters not saved to {self.params_file}: {exc.strerror}")

    def _internal_error(self, where: str, exc: BaseException, msg=None) -> None:
        """The guard at every message and step boundary: one exception while handling one message
        or one step is logged with what was being handled, counted, reported by STATUSTEXT once
        per burst, and the loop goes on."""
        self.stats["errors"] += 1
        self._errors_unreported += 1
        what = f" handling {msg.get_type()} from {msg.get_srcSystem()}/{msg.get_srcComponent()}" if msg is not None else ""
        self.log(f"zagi-autopilot: internal error in {where}{what}: "
                 + "".join(traceback.format_exception_only(type(exc), exc)).strip())
        now = time.monotonic()
        if now >= self._next_error_report:
            self._next_error_report = now + ERROR_REPORT_S
            n, self._errors_unreported = self._errors_unreported, 0
            try:
                self.gcs.statustext(SEV_ERROR, f"internal error in {where}: {type(exc).__name__} "
                                               f"({n} in the last {ERROR_REPORT_S:g} s; see the log); carrying on")
            except Exception:          # the report itself must not be what ends the loop
                pass

    def _param_changed(self, name):
        """Saved in :meth:`_save_params`, coalesced: a burst of PARAM_SETs is one write."""
        if self.params_file and self._params_dirty is None:
            self._params_dirty = time.monotonic()

    def _save_params(self, now: float, force: bool = False) -> None:
        if self._params_dirty is not None and (force or now - self._params_dirty >= PARAM_SAVE_S):
            self._params_dirty = None
            try:
                self.params.save_file(self.params_file)
            except OSError as exc:
                self.gcs.statustext(SEV_ERROR, f"parameters not saved to {self.params_file}: {exc.strerror}")

    # -- HIL ---------------------------------------------------------------------------------------
    def _measurements(self, msgs):
        meas, usec, nan, gps = measurements_from_messages(msgs)
        if meas is None:
            self.stats["hil_foreign"] += 1
            return None, None
        if gps is not None:
            self.telemetry.last_gps = gps
        if nan:
            self.stats["hil_nan"] += 1
            if self.stats["hil_nan"] == 1 or self.stats["hil_nan"] % 1000 == 0:
                self.gcs.statustext(SEV_WARNING, f"HIL: non-finite or out-of-range sensor fields ignored ({self.stats['hil_nan']} frames)")
        return meas, usec

    def _service_hil(self) -> bool:
        """Process every waiting HIL datagram; True if something arrived."""
        got = False
        bad = self.hil.bad
        clock = time.perf_counter
        t_read = clock()
        for msgs, addr in self.hil.receive_datagrams():
            t0 = clock()
            got = True
            if self._hil_peer is not None and addr != self._hil_peer and not self._sitl_lost:
                self.stats["hil_stranger"] += 1     # only the SITL that holds the lockstep is flown
                continue
            meas, usec = self._measurements(msgs)
            if meas is None:
                continue
            if addr != self._hil_peer:               # the first SITL, or a new one after the old was lost
                if self._hil_peer is not None:
                    self.gcs.statustext(SEV_NOTICE, "HIL: a new SITL holds the lockstep; restarting the stream clocks")
                    self.telemetry.next_usec = {mid: 0 for mid in self.telemetry.next_usec}
                self._hil_peer = addr
                self._last_usec = self._last_reply = None
            elif self._last_usec is not None and (usec < self._last_usec or usec - self._last_usec > MAX_HIL_STEP_US):
                self.stats["hil_replayed"] += 1     # an old (replayed, reordered) or implausible frame
                continue
            self._last_hil_wall = time.monotonic()
            if self._sitl_lost:
                self._sitl_lost = False
                self.telemetry.sensors_lost = False
                self.gcs.statustext(SEV_NOTICE, "SITL link regained")
            if usec == self._last_usec and self._last_reply is not None:
                self.stats["repeats"] += 1          # a resent frame: answer again, do not step
                self.hil.send_bytes(self._last_reply, addr)
                continue
            self._last_usec = usec
            if self._resume is not None:
                self._try_resume(usec)
            t1 = clock()
            try:
                channels = self.core.step(meas)
            except Exception as exc:     # answer anyway (last outputs), or the SITL waits forever
                self._internal_error("the control step", exc)
                channels = list(self.core.channels)
            controls = list(channels) + [0.0] * 12
            reply = self.hil.pack_args(zagi.MAVLink_hil_actuator_controls_message, (
                usec, controls, base_mode(self.core.armed), HIL_ACTUATOR_LOCKSTEP_FLAG))
            self.hil.send_bytes(reply, addr)
            self._last_reply = reply
            self.stats["steps"] += 1
            t2 = clock()
            slow = False
            try:
                slow = self.core.finish()           # the filters' slow steps, after the reply
            except Exception as exc:
                self._internal_error("the filters' slow steps", exc)
            t3 = clock()
            try:
                self._after_step(usec, stream=not slow)
            except Exception as exc:
                self._internal_error("telemetry and logs", exc)
            t_read = self.frame_time.add(t_read, t0, t1, t2, t3, clock())
        self.stats["hil_bad"] += self.hil.bad - bad
        if self.hil.key is not None:
            self.hil.take_refused()                 # unsigned HIL frames are not flown, not answered
            self.stats["hil_unsigned"] = self.hil.unsigned
        return got or self.hil.bad != bad

    #: frames (of the first SITL) within which a saved flight must show it is flying to be resumed
    RESUME_FRAMES = 50

    def _try_resume(self, usec) -> None:
        snap = self._resume
        self._resume_frames += 1
        if usec < snap["time_usec"] or self.core.in_flight() or self._resume_frames >= self.RESUME_FRAMES:
            self._resume = None
            ok, text = vstate.resume(self.core, snap, usec)
            if text:
                self.core.events.append((SEV_CRITICAL if ok else SEV_WARNING, text))

    def _persist(self, usec) -> None:
        """Write the state folder when what it holds changed (rarely: commands, mission items)."""
        if self.state_dir is None or self._resume is not None:
            return
        sig = vstate.signature(self.core)
        if sig == self._state_sig:
            return
        self._state_sig = sig
        try:
            vstate.save(self.state_dir, vstate.snapshot(self.core, usec or 0))
        except OSError as exc:
            self.gcs.statustext(SEV_ERROR, f"state not saved to {self.state_dir}: {exc.strerror}")

    def _after_step(self, usec, stream: bool = True):
        """Reports, telemetry and the record of a frame. ``stream`` False: the telemetry due now
        goes out with the next frame's (10 ms later) -- this frame's time went to the filters'
        slow steps, and both together outlasted the SITL's step (the lockstep waited)."""
        core = self.core
        reached = core.take_reached()
        # what the state folder holds changes on commands and mission progress; a reached item is
        # saved before it is reported, so a ground station never sees progress a restart would lose
        if reached or self.stats["steps"] % 10 == 0:
            self._persist(usec)
        for seq in reached:
            self.gcs.send(self.gcs.mav.mission_item_reached_encode(seq))
            self.gcs.send_mission_current()
        for severity, text in self.run_log.take_events(core, usec):
            self.log(f"zagi-autopilot: t={core.nav.t:.2f} s: {text}")
            self.gcs.statustext(severity, text)
        if stream:
            self.telemetry.stream(usec)
        self.run_log.row(core, usec)

    # -- GCS ---------------------------------------------------------------------------------------
    def _service_gcs(self):
        for m, addr in self.gcs.receive():
            try:
                self._handle_gcs(m, addr)
            except Exception as exc:
                self._internal_error("the GCS link", exc, m)
        if self.gcs.key is not None:
            self.signing.refuse_waiting()

    def _handle_gcs(self, m, addr):
        kind = m.get_type()
        src = (m.get_srcSystem(), m.get_srcComponent())
        if src == (self.sysid, AUTOPILOT_COMPID):
            self.gcs.foreign += 1                 # "from ourselves": our own packets replayed or looped back
            return
        if kind in COMMANDING:
            self.gcs.commanders.add(src)
        if kind == "HEARTBEAT":
            if self.gcs.peer_writes(addr) == 1:
                # a new ground station: answer at once; the streams follow its next heartbeat
                self.gcs.send(self.telemetry.heartbeat(), addr)
            # supervision by identity: once a ground station has commanded, only the heartbeats of
            # those that did keep the failsafe away -- a stranger's cannot mask their loss
            # with signing on, only a signed heartbeat proves the ground station is there
            if (m.type == zagi.MAV_TYPE_GCS and (not self.gcs.commanders or src in self.gcs.commanders)
                    and (self.gcs.key is None or m.get_signed())):
                self.gcs.last_gcs_heartbeat = time.monotonic()
                if self._gcs_lost:
                    self._gcs_lost = False
                    self.gcs.statustext(SEV_NOTICE, "GCS link regained")
            return
        tgt = getattr(m, "target_system", 0)
        if tgt not in (0, self.sysid) and kind not in ("COMMAND_LONG", "COMMAND_INT"):
            return                                 # for another system
        if (not self.signing.handle(m, addr) and not self.missions.handle(m, addr)
                and not self.param_service.handle(m, addr) and not self.failure.handle(m, addr)):
            self.commands.handle(m, addr)

    def _supervise(self, now):
        p = self.params
        if self._last_hil_wall is not None and not self._sitl_lost and now - self._last_hil_wall > p["FS_SENS_TIMEOUT"]:
            self._sitl_lost = True
            self.telemetry.sensors_lost = True
            self.gcs.statustext(SEV_CRITICAL, "SITL link lost: no sensor data")
        hb = self.gcs.last_gcs_heartbeat
        if (hb is not None and not self._gcs_lost and self.core.armed and not self.core.on_ground
                and now - hb > p["FS_GCS_TIMEOUT"]):
            self._gcs_lost = True
            action = int(p["FS_GCS_ENABLE"])
            if action:
                mode = Mode.HOLD if action == 1 else Mode.RTL
                self.core.set_mode(mode)
                self.core.events.append((SEV_CRITICAL, f"GCS heartbeat lost: failsafe {mode.value}"))
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0
            self.gcs.send(self.telemetry.heartbeat())
            if self._sitl_lost or self._last_hil_wall is None:
                self.gcs.send(self.telemetry.sys_status())
        self.missions.tick(now)
        self.failure.poll(now)
        self._save_params(now)
        self._persist(self._last_usec)
        while self.core.events and (self._sitl_lost or self._last_hil_wall is None):
            severity, text = self.core.events.pop(0)
            self.run_log.event(self.core.nav.t, None, severity, text)
            self.gcs.statustext(severity, text)

    def run(self, duration_wall: float | None = None) -> dict:
        t_end = None if duration_wall is None else time.monotonic() + duration_wall
        socks = [self.hil.sock, self.gcs.sock]
        policy = self.wait_policy
        spin_until = 0.0
        next_gcs = 0.0
        waiting = False
        n = 0
        while not self._stop:
            now = time.monotonic()
            if t_end is not None and now >= t_end:
                break
            try:
                got = self._service_hil()
            except Exception as exc:                 # the last line of defence: never end the process
                self._internal_error("the HIL link", exc)
                got = False
            n += 1
            if got:
                if waiting:
                    policy.end()
                waiting = True
            # the ground stations: every 8th frame in lockstep, every millisecond while waiting
            if (got and n % 8 == 0) or (not got and now >= next_gcs):
                next_gcs = now + 0.001
                try:
                    self._service_gcs()
                    self._supervise(now)
                except Exception as exc:
                    self._internal_error("link supervision", exc)
            if got:
                spin_until = time.monotonic() + policy.begin()
            elif now >= spin_until:
                select.select(socks, [], [], 0.05)
        return dict(self.stats, gcs_bad=self.gcs.bad, gcs_unsigned=self.gcs.unsigned, frame_time=self.frame_time.figures())
