"""The batch engine: a scenario flown in one process, the SITL's world and the autopilot's flight
core stepped frame by frame exactly as the lockstep steps them, without the sockets.

What crosses a link crosses here as it would on it. Each HIL frame's messages
(:func:`sitl.sensor_fields`) go through the wire's struct and back, the values the link carries
(float32 fields, integer GPS), and are read as the autopilot reads them
(:func:`autopilot.measurements_from_messages`); the actuator reply likewise
(:func:`contract.dialect.lean.carry`: the header and CRC around them carry no value).
Commands, parameter sets and mission items are MAVLink messages, packed and parsed, handed to the
autopilot's own services (:class:`autopilot.CommandService`, :class:`autopilot.ParamService`,
:func:`autopilot.item_from_message`) and to the SITL's own handlers
(:func:`sitl.apply_inject_failure`, :func:`sitl.set_sim_param`). The run folder gets what a
stack's gets from its two processes -- ``truth.csv`` (the SITL's :class:`~contract.truthfile.TruthWriter`),
``events.csv`` and ``flight.ulg`` (the autopilot's :class:`autopilot.RunLog`) -- byte for byte
the same files for the same scenario (``tests/test_batch.py``). What a stack has and this has
not: the ground-station links (no ``gcs.tlog``, no telemetry, nothing for QGroundControl).

:class:`BatchStack` offers what :class:`groundstation.runner.ScenarioRun` uses of a stack and of
its two clients (:class:`~groundstation.client.GcsClient`, :class:`~groundstation.world_client.WorldClient`):
the runner's flight is written once and flown by either engine.
"""

from __future__ import annotations

import gc
import math
import time
from types import SimpleNamespace

from contract import mission as mi
from contract.dialect import lean, new_mavlink, parse_datagram, zagi
from contract.faults import FailureType, encode_kind_axis
from contract.hil import HIL_ACTUATOR_LOCKSTEP_FLAG
from contract.modes import FORCE_ARM_DISARM, base_mode, px4_mode
from contract.ports import AUTOPILOT_COMPID, GCS_COMPID, GCS_SYSID, SITL_COMPID, vehicle_sysid
from contract.truthfile import TruthWriter

from .client import RESULT_NAMES, LinkError
from .world_client import DeadlineReached

__all__ = ["BatchStack"]

_WARMED: set = set()          # the airframe models whose kernels this process has loaded


class _NullLink:
    """The autopilot services' GCS link without a socket: what they send goes nowhere."""

    def __init__(self, system: int):
        self.mav = new_mavlink(system, AUTOPILOT_COMPID)
        self.texts: list[str] = []

    def send(self, msg, addr=None) -> bool:
        return True

    def statustext(self, severity: int, text: str, addr=None) -> bool:
        self.texts.append(text)
        return True

    def send_mission_current(self) -> None:
        pass


class BatchStack:
    """A stack in one process (see the module docstring): the world and the core of
    ``options`` (:class:`~groundstation.stack.StackOptions`: seed, airframe, model, sensors, wind,
    turbulence, start, home, parameter file), writing into ``run_dir``. ``gcs`` and ``world`` are
    its two clients' faces."""

    def __init__(self, options, run_dir):
        import autopilot
        import sitl
        from zagi_airframe import load_airframe
        self.run_dir = run_dir
        # as zagi-sitl run builds its world (sitl/cli.py) ...
        self.w = sitl.World(airframe=options.airframe, sensors=options.sensors, seed=options.seed,
                            wind_ned=tuple(options.wind), turbulence=options.turbulence, start=options.start,
                            home=tuple(options.home))
        # ... and zagi-autopilot its core (autopilot/cli.py)
        self.params = autopilot.ParamStore()
        if options.params:
            self.params.load_file(options.params)
        model = load_airframe(str(options.model or options.airframe))
        if model.name not in _WARMED:
            autopilot.warm_up_kernels(model)
            if not _WARMED:
                # what is loaded now lives as long as the process: out of the garbage collector's
                # reach, its full collections do not walk it again and again (1 % of a flight)
                gc.freeze()
            _WARMED.add(model.name)
        self.core = autopilot.FlightCore(self.params, home=tuple(options.home), model=model)
        self.sysid = vehicle_sysid(options.instance)
        self.run_log = autopilot.RunLog(run_dir)
        self.truth = TruthWriter(run_dir / "truth.csv")
        self._measure = autopilot.measurements_from_messages
        self._fields = sitl.sensor_fields
        self._sitl_mav = new_mavlink(self.sysid, SITL_COMPID)       # packs what the SITL sends
        self._ap_mav = new_mavlink(self.sysid, AUTOPILOT_COMPID)    # ... and the autopilot
        self._gcs_mav = new_mavlink(GCS_SYSID, GCS_COMPID)          # ... and the ground station
        self._rx = new_mavlink(0, 0)                                # reads any of it
        self._link = _NullLink(self.sysid)
        self.commands = autopilot.CommandService(self._link, self.core, None, log=lambda *a: None)
        self.param_service = autopilot.ParamService(self._link, self.params, None)
        self._item = autopilot.item_from_message
        self._inject, self._sim_param = sitl.apply_inject_failure, sitl.set_sim_param
        self.last_controls = None         # the SITL's last valid actuator command (controls, armed)
        self.errors = 0
        self.gcs = _Gcs(self)
        self.world = _World(self)

    # -- what the two processes do in one frame ---------------------------------------------------
    def _wire(self, mav, cls, args) -> list:
        """The messages a receiver reads from the packet of ``cls(*args)``: packed as the sender's
        endpoint packs it, read back as the receiver's reads it."""
        data = lean.pack_args(mav, cls, args) or cls(*args).pack(mav)
        return lean.records(data) or parse_datagram(self._rx, data)

    def _carry(self, mav, cls, args) -> list:
        """:meth:`_wire` for the lockstep's own messages, which carry values only: through the
        wire's struct without the packet around it (:func:`contract.dialect.lean.carry`)."""
        rec = lean.carry(mav, cls, args)
        return [rec] if rec is not None else self._wire(mav, cls, args)

    def frame(self) -> None:
        """One lockstep frame: the SITL's sample and truth row, the autopilot's step, its reply
        applied and the world stepped (sitl/server.py, autopilot/server.py)."""
        w, core = self.w, self.core
        frame = w.sample()
        msgs = []
        for cls, args in self._fields(frame):
            msgs += self._carry(self._sitl_mav, cls, args)
        if self.truth.due(w.time_usec):
            self.truth.write(w.truth_row())
        meas, usec, _, _ = self._measure(msgs)
        try:
            channels = core.step(meas)
        except Exception:                 # as the autopilot: answer with the last outputs
            self.errors += 1
            channels = list(core.channels)
        reply = self._carry(self._ap_mav, zagi.MAVLink_hil_actuator_controls_message,
                           (usec, list(channels) + [0.0] * 12, base_mode(core.armed), HIL_ACTUATOR_LOCKSTEP_FLAG))[0]
        try:
            core.finish()
        except Exception:
            self.errors += 1
        self.gcs.reached += core.take_reached()
        for _, text in self.run_log.take_events(core, usec):
            self.gcs.texts.append(text)
        self.run_log.row(core, usec)
        controls = tuple(reply.controls[:4])
        if all(math.isfinite(c) for c in controls):           # (the SITL keeps the last valid one)
            self.last_controls = (controls, bool(reply.mode & zagi.MAV_MODE_FLAG_SAFETY_ARMED))
        if self.last_controls is not None:
            w.set_controls(*self.last_controls)
        w.step()

    # -- the stack's face -------------------------------------------------------------------------
    def dead(self) -> list[str]:
        return []

    def stop(self) -> None:
        self.run_log.close()
        self.truth.close()


class _Gcs:
    """What the runner uses of a :class:`~groundstation.client.GcsClient`, on the autopilot's
    own services."""

    def __init__(self, stack: BatchStack):
        self.s = stack
        self.reached: list[int] = []
        self.texts: list[str] = []        # the autopilot's events (its STATUSTEXTs), in order
        self._seen = 0

    def recv(self, timeout: float = 0.0) -> list:
        """The autopilot's STATUSTEXTs since the last call (as the runner's drain reads them)."""
        out = [SimpleNamespace(get_type=lambda: "STATUSTEXT", text=t) for t in self.texts[self._seen:]]
        self._seen = len(self.texts)
        return out

    def _command(self, cmd: int, *params, what: str = "") -> None:
        s = self.s
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        m = s._wire(s._gcs_mav, zagi.MAVLink_command_long_message, (s.sysid, AUTOPILOT_COMPID, cmd, 0, *p))[0]
        m = _pymavlink(s, m)
        n = len(s._link.texts)
        result, why = s.commands.dispatch(m.command, [m.param1, m.param2, m.param3, m.param4, m.param5, m.param6,
                                                      m.param7], False, None, None)
        if result != zagi.MAV_RESULT_ACCEPTED:
            raise LinkError(f"{what or cmd}: {RESULT_NAMES.get(result, result)}" + (f" ({why})" if why else "")
                            + (f" {s._link.texts[n:]}" if len(s._link.texts) > n else ""))

    def command_ok(self, cmd: int, *params, what: str = "") -> None:
        self._command(cmd, *params, what=what)

    def arm(self, arm: bool = True, force: bool = False) -> None:
        self._command(zagi.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0,
                      float(FORCE_ARM_DISARM) if force else 0.0, what="arm" if arm else "disarm")

    def set_mode(self, mode) -> None:
        main, sub = px4_mode(mode)
        self._command(zagi.MAV_CMD_DO_SET_MODE, zagi.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, float(main), float(sub),
                      what="set mode")

    def param_set(self, name: str, value: float) -> float:
        s = self.s
        m = _pymavlink(s, s._wire(s._gcs_mav, zagi.MAVLink_param_set_message,
                                  (s.sysid, AUTOPILOT_COMPID, name.encode(), float(value),
                                   zagi.MAV_PARAM_TYPE_REAL32))[0])
        n = len(s._link.texts)
        s.param_service.handle(m, None)
        if len(s._link.texts) > n:
            raise LinkError(s._link.texts[-1])
        return s.params[name]

    def upload_mission(self, items: list, progress=None, mission_type: int = mi.TYPE_MISSION) -> None:
        """The items as MISSION_ITEM_INT carries them, checked and taken as the mission protocol
        takes them (autopilot/services/mission.py)."""
        s = self.s
        got = []
        for it in items:
            m = _pymavlink(s, s._wire(s._gcs_mav, zagi.MAVLink_mission_item_int_message, (
                s.sysid, AUTOPILOT_COMPID, it.seq, it.frame, it.command, it.current, it.autocontinue, it.param1,
                it.param2, it.param3, it.param4, it.x, it.y, it.z, mission_type))[0])
            item = s._item(m)
            code, why = mi.check_plan_item(mission_type, item, len(items))
            if code != mi.ACCEPTED:
                raise LinkError(f"{mi.TYPE_NAMES.get(mission_type, 'mission')} upload: {why}")
            got.append(item)
        code, why = mi.check_plan(mission_type, got)
        if code != mi.ACCEPTED:
            raise LinkError(f"{mi.TYPE_NAMES.get(mission_type, 'mission')} upload: {why}")
        core = s.core
        {mi.TYPE_FENCE: core.set_fence, mi.TYPE_RALLY: core.set_rally}.get(mission_type, core.set_mission)(got)
        if progress:
            progress(len(items), len(items))

    def close(self) -> None:
        pass


def _pymavlink(s: BatchStack, m):
    """A pymavlink message object of a lean record (the autopilot's GCS link reads objects)."""
    return m if hasattr(m, "get_fieldnames") else parse_datagram(s._rx, m.get_msgbuf())[0]


class _World:
    """What the runner uses of a :class:`~groundstation.world_client.WorldClient`, on the
    SITL's own handlers."""

    def __init__(self, stack: BatchStack):
        self.s = stack
        self.t = 0.0
        self.state = None
        self.idle = None
        self.deadline = None

    def run_until(self, t: float) -> None:
        """Frames until simulation time ``t`` (MAV_CMD_ZAGI_SIM_RUN_UNTIL: the SITL holds before
        the frame at ``t``)."""
        s = self.s
        hold = max(int(round(float(t) * 1e6)), s.w.time_usec)
        n = 0
        while s.w.time_usec < hold:
            s.frame()
            n += 1
            if self.deadline is not None and n % 500 == 0 and time.monotonic() >= self.deadline:
                raise DeadlineReached(f"the run's wall-clock limit passed (at simulation time {s.w.t:.1f} s)")
        self.t = s.w.t
        self.state = SimpleNamespace(state=s.w.state)

    def _command(self, *params, what: str) -> None:
        s = self.s
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        m = s._wire(s._gcs_mav, zagi.MAVLink_command_long_message,
                    (s.sysid, SITL_COMPID, zagi.MAV_CMD_INJECT_FAILURE, 0, *p))[0]
        result, text = s._inject(s.w, (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7))
        if result != zagi.MAV_RESULT_ACCEPTED:
            raise LinkError(f"{what}: {RESULT_NAMES.get(result, result)} ({text})")

    def inject_fault(self, unit, instance: int, kind, axis=0, magnitude=float("nan"), duration=0.0) -> None:
        self._command(int(unit), int(FailureType.WRONG), int(instance), 0, encode_kind_axis(kind, axis), magnitude,
                      duration, what="fault inject")

    def clear_faults(self, unit=None, instance: int = 0) -> None:
        from contract.faults import Unit
        for u in ([unit] if unit is not None else list(Unit)):
            self._command(int(u), 0, int(instance), 0, 0, 0, 0, what="fault clear")

    def set_wind(self, wind_ned) -> None:
        s = self.s
        for name, value in zip(("SIM_WIND_N", "SIM_WIND_E", "SIM_WIND_D"), wind_ned):
            m = s._wire(s._gcs_mav, zagi.MAVLink_param_set_message,
                        (s.sysid, SITL_COMPID, name.encode(), float(value), zagi.MAV_PARAM_TYPE_REAL32))[0]
            ok, text = s._sim_param(s.w, name, float(m.param_value))
            if not ok:
                raise LinkError(text)

    def close(self) -> None:
        pass
