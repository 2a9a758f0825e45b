"""The SITL's world endpoint: fault commands in, ground truth and the fault list out.

Bound on 127.0.0.1:14700 (+N). Any peer that has written to it in the last 5 s (a
HEARTBEAT is enough) receives HEARTBEAT (1 Hz wall clock), HIL_STATE_QUATERNION and
ZAGI_WORLD_STATE (``truth_rate`` Hz of simulation time), ZAGI_FAULT_STATUS (1 Hz and on every
change) and STATUSTEXT for events. MAV_CMD_INJECT_FAILURE (COMMAND_LONG) is answered with
COMMAND_ACK, and with a STATUSTEXT that says why when it is not ACCEPTED.
MAV_CMD_ZAGI_SIM_RUN_UNTIL holds the simulation at a time (see :mod:`sitl.server`); the steady
wind is the parameters SIM_WIND_N/E/D (PARAM_SET, PARAM_REQUEST_READ). The autopilot never
talks to this endpoint.
"""

from __future__ import annotations

import math
import time

from contract import geodesy
from contract.dialect import statustext_messages, zagi
from contract.endpoint import MavEndpoint
from contract.faults import (ACTUATOR_TYPE_TO_KIND, ACTUATOR_UNITS, INSTANCES, TYPE_TO_KIND,
                             FailureType, Kind, Unit, decode_kind_axis)
from contract.ports import SITL_COMPID, SITL_SYSID, WORLD_MAX_PEERS, WORLD_PEER_TIMEOUT_S
from contract.severity import SEV_INFO, SEV_NOTICE, SEV_WARNING
from contract.signing import LINK_ID_WORLD

from .faults import FaultError, make_fault
from .world import World

MAV_CMD_INJECT_FAILURE = zagi.MAV_CMD_INJECT_FAILURE
MAV_CMD_ZAGI_SIM_RUN_UNTIL = zagi.MAV_CMD_ZAGI_SIM_RUN_UNTIL
SIM_PARAMS = ("SIM_WIND_N", "SIM_WIND_E", "SIM_WIND_D")     # steady wind, m/s (PARAM_SET / _REQUEST_READ)
ACCEPTED, DENIED, UNSUPPORTED, FAILED = (zagi.MAV_RESULT_ACCEPTED, zagi.MAV_RESULT_DENIED,
                                         zagi.MAV_RESULT_UNSUPPORTED, zagi.MAV_RESULT_FAILED)


def interpret_inject_failure(world: World, params) -> tuple[int, str, list | None, tuple | None]:
    """Turn MAV_CMD_INJECT_FAILURE params 1-7 into faults to add or units to clear.

    Returns ``(result, message, faults_to_add, clear)`` where ``clear`` is ``(unit, instances)``.
    Nothing is changed here; the caller applies the outcome only when it is ACCEPTED.
    """
    p1, p2, p3, p4, p5, p6, p7 = (float(p) for p in params)
    if not (math.isfinite(p1) and math.isfinite(p2)):
        return DENIED, "inject failure: unit and type must be numbers", None, None
    if p1 != int(p1) or p2 != int(p2):
        return DENIED, f"inject failure: unit {p1:g} and type {p2:g} must be whole numbers", None, None
    try:
        unit = Unit(int(p1))
    except ValueError:
        return UNSUPPORTED, f"inject failure: unit {int(p1)} not simulated", None, None
    try:
        ftype = FailureType(int(p2))
    except ValueError:
        return DENIED, f"inject failure: type {int(p2)} unknown", None, None
    n = INSTANCES[unit]
    if math.isnan(p3):
        mask = int(p4) if math.isfinite(p4) and p4 == int(p4) else 0
        if mask <= 0 or mask >= (1 << n):
            return DENIED, f"inject failure: {unit.name.lower()} mask {mask} not in 1..{(1 << n) - 1}", None, None
        instances = [i + 1 for i in range(n) if mask & (1 << i)]
    else:
        if not math.isfinite(p3) or p3 != int(p3) or not 0 <= p3 <= n:
            return DENIED, f"inject failure: {unit.name.lower()} instance {p3:g} not in 0..{n}", None, None
        inst = int(p3)
        if not 0 <= inst <= n:
            return DENIED, f"inject failure: {unit.name.lower()} instance {p3:g} not in 0..{n}", None, None
        instances = list(range(1, n + 1)) if inst == 0 else [inst]
    if ftype == FailureType.OK:
        return ACCEPTED, f"faults cleared: {unit.name.lower()} {','.join(map(str, instances))}", None, (unit, instances)
    kind_code, axis = decode_kind_axis(p5)
    if kind_code:
        try:
            kind = Kind(kind_code)
        except ValueError:
            return DENIED, f"inject failure: fault kind {kind_code} unknown (param5 = kind + 100*axis)", None, None
    else:
        table = ACTUATOR_TYPE_TO_KIND.get(unit, {}) if unit in ACTUATOR_UNITS else TYPE_TO_KIND
        if ftype not in table:
            return UNSUPPORTED, f"inject failure: {ftype.name} not simulated for {unit.name.lower()}", None, None
        kind = table[ftype]
    duration = p7 if math.isfinite(p7) and p7 > 0 else math.inf
    magnitude = None if math.isnan(p6) else p6        # NaN: the default magnitude
    try:
        faults = []
        for inst in instances:
            faults += make_fault(unit, inst, kind, magnitude, axis, world.t, duration)
    except FaultError as exc:
        return DENIED, f"inject failure: {exc}", None, None
    text = "; ".join(f.describe() for f in faults)
    return ACCEPTED, f"fault injected: {text}", faults, None


def apply_inject_failure(world: World, params) -> tuple[int, str]:
    """MAV_CMD_INJECT_FAILURE params 1-7 applied to ``world`` (:func:`interpret_inject_failure`);
    returns the MAV_RESULT and what was done (or why not). Nothing changes unless ACCEPTED."""
    try:
        result, text, faults, clear = interpret_inject_failure(world, params)
    except Exception as exc:      # never let a command crash the simulator
        return FAILED, f"inject failure: internal error {exc}"
    if result == ACCEPTED:
        if faults:
            world.faults.add(faults)
        if clear:
            world.faults.clear(clear[0], clear[1])
    return result, text


def set_sim_param(world: World, name: str, value: float) -> tuple[bool, str]:
    """SIM_WIND_N/E/D set to ``value`` m/s (steady wind, as ArduPilot's SITL has SIM_WIND_*):
    (False, why) outside -30..30 m/s, and nothing changes."""
    if not (math.isfinite(value) and abs(value) <= 30.0):
        return False, f"SITL world endpoint: {name} {value:g} not in -30..30 m/s"
    wind = list(world.wind.steady_ned)
    wind[SIM_PARAMS.index(name)] = value
    world.wind.set_steady(wind)
    return True, f"steady wind now {wind} m/s"


class WorldLink:
    """The world endpoint's socket, peers and streams."""

    def __init__(self, bind: tuple[str, int], world: World, truth_rate: float = 25.0, signing_key: bytes | None = None,
                 system: int = SITL_SYSID):
        self.world = world
        self.system = system
        # a flood of one-shot senders must not multiply the truth stream (as on the autopilot's GCS link)
        self.link = MavEndpoint(system, SITL_COMPID, bind=bind, reuse=True, peer_timeout=WORLD_PEER_TIMEOUT_S,
                                max_peers=WORLD_MAX_PEERS, stream_after=2)
        self.link.set_signing(signing_key, link_id=LINK_ID_WORLD)   # faults and time control need a signature
        self.mav = self.link.mav
        self.truth_period_usec = int(round(1e6 / truth_rate)) if truth_rate > 0 else 0
        self._next_truth = 0
        self._next_heartbeat = 0.0
        self._next_faults = 0
        self._fault_version = -1
        self.log = print
        # MAV_CMD_ZAGI_SIM_RUN_UNTIL: hold the simulation at this time (None: run freely), and
        # who waits for the final ACK once it holds there
        self.hold_usec: int | None = None
        self._hold_waiters: list[tuple] = []

    @property
    def peers(self) -> dict:
        return self.link.peers

    @property
    def bad(self) -> int:
        return self.link.bad

    def close(self):
        self.link.close()

    # -- receiving ------------------------------------------------------------------------------
    def poll(self) -> None:
        for m, addr in self.link.receive():
            mid = m.get_msgId()
            if mid == zagi.MAVLINK_MSG_ID_HEARTBEAT and self.link.peer_writes(addr) == 1:
                # a new client: answer at once; the streams follow its next datagram
                self.link.send(self.mav.heartbeat_encode(zagi.MAV_TYPE_GENERIC, zagi.MAV_AUTOPILOT_INVALID,
                                                         0, 0, zagi.MAV_STATE_ACTIVE), addr)
            if mid == zagi.MAVLINK_MSG_ID_COMMAND_LONG:
                self._command_long(m, addr)
            elif mid in (zagi.MAVLINK_MSG_ID_PARAM_SET, zagi.MAVLINK_MSG_ID_PARAM_REQUEST_READ):
                self._param(m, addr)
            elif mid == zagi.MAVLINK_MSG_ID_COMMAND_INT:
                if self._for_us(m):
                    self._ack(addr, m, UNSUPPORTED, "send MAV_CMD_INJECT_FAILURE as COMMAND_LONG")
        if self.link.key is not None:
            for m, addr in self.link.take_refused():
                if m.get_msgId() in (zagi.MAVLINK_MSG_ID_COMMAND_LONG, zagi.MAVLINK_MSG_ID_COMMAND_INT) and self._for_us(m):
                    self._ack(addr, m, zagi.MAV_RESULT_DENIED, "refused: signing is on and it was not validly signed")
        self.link.expire_peers()

    def _for_us(self, m) -> bool:
        return m.target_system in (0, self.system) and m.target_component in (0, SITL_COMPID)

    def _command_long(self, m, addr):
        if not self._for_us(m):
            return                    # addressed to another system: not ours to answer
        if m.command == MAV_CMD_ZAGI_SIM_RUN_UNTIL:
            self._run_until(m, addr)
            return
        if m.command != MAV_CMD_INJECT_FAILURE:
            self._ack(addr, m, UNSUPPORTED, f"SITL world endpoint: command {m.command} unsupported")
            return
        params = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
        result, text = apply_inject_failure(self.world, params)
        if result == ACCEPTED:
            self.log(f"zagi-sitl: t={self.world.t:.2f} s: {text}")
            self._ack(addr, m, result, None)
            self.statustext(text, SEV_NOTICE)
        else:
            self.log(f"zagi-sitl: t={self.world.t:.2f} s: refused: {text}")
            self._ack(addr, m, result, text)

    def _param(self, m, addr):
        """The steady wind as parameters SIM_WIND_N/E/D (m/s), as ArduPilot's SITL has SIM_WIND_*."""
        if not self._for_us(m):
            return
        name = m.param_id
        if name not in SIM_PARAMS:
            self.link.statustext(SEV_WARNING, f"SITL world endpoint: no parameter {name!r}; "
                                              f"it has {', '.join(SIM_PARAMS)}", addr)
            return
        axis = SIM_PARAMS.index(name)
        if m.get_msgId() == zagi.MAVLINK_MSG_ID_PARAM_SET:
            ok, text = set_sim_param(self.world, name, float(m.param_value))
            if not ok:
                self.link.statustext(SEV_WARNING, text, addr)
            else:
                self.log(f"zagi-sitl: t={self.world.t:.2f} s: {text}")
        self.link.send(self.mav.param_value_encode(name.encode(), float(self.world.wind.steady_ned[axis]),
                                                   zagi.MAV_PARAM_TYPE_REAL32, len(SIM_PARAMS), axis), addr)

    def _run_until(self, m, addr):
        t = float(m.param1)
        if math.isnan(t) or t == math.inf:
            self.hold_usec = None
            self._hold_waiters = []
            self._ack(addr, m, ACCEPTED, None)
            return
        if not math.isfinite(t) or t < 0:
            self._ack(addr, m, DENIED, f"run until: time {t:g} s is not a simulation time")
            return
        self.hold_usec = max(int(round(t * 1e6)), self.world.time_usec)
        self._hold_waiters = [(addr, m)]
        self._ack(addr, m, zagi.MAV_RESULT_IN_PROGRESS, None)

    def hold_reached(self) -> bool:
        """True when the simulation has reached the time of MAV_CMD_ZAGI_SIM_RUN_UNTIL."""
        return self.hold_usec is not None and self.world.time_usec >= self.hold_usec

    def holding(self) -> bool:
        """True when the simulation has reached the time of MAV_CMD_ZAGI_SIM_RUN_UNTIL; the
        first call there sends the final ACK (with the truth at that time) to whoever asked."""
        if not self.hold_reached():
            return False
        if self._hold_waiters:
            for addr, m in self._hold_waiters:
                msgs = self.truth_messages() + [self.mav.command_ack_encode(
                    m.command, ACCEPTED, 100, 0, m.get_srcSystem(), m.get_srcComponent())]
                self.link.send_many(msgs, addr)
            self._hold_waiters = []
        return True

    def _ack(self, addr, m, result, text):
        out = [self.mav.command_ack_encode(m.command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent())]
        if text:
            out += statustext_messages(self.mav, SEV_WARNING, text)
        self.link.send_many(out, addr)

    # -- sending --------------------------------------------------------------------------------
    def broadcast(self, msgs) -> None:
        """``msgs`` in one datagram to every peer that wrote in the last WORLD_PEER_TIMEOUT_S."""
        if self.link.peers and msgs:
            self.link.send_many(msgs)

    def statustext(self, text: str, severity: int = SEV_INFO) -> None:
        self.broadcast(statustext_messages(self.mav, severity, text))

    def stream(self) -> None:
        """Send whatever is due: heartbeat (wall clock), truth and fault list (sim time)."""
        if not self.peers:
            return
        w = self.world
        msgs = []
        now = time.monotonic()
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0
            msgs.append(self.mav.heartbeat_encode(zagi.MAV_TYPE_GENERIC, zagi.MAV_AUTOPILOT_INVALID,
                                                  0, 0, zagi.MAV_STATE_ACTIVE))
        if self.truth_period_usec and w.time_usec >= self._next_truth:
            self._next_truth = w.time_usec + self.truth_period_usec
            msgs += self.truth_messages()
        if w.faults.version != self._fault_version or w.time_usec >= self._next_faults:
            self._fault_version = w.faults.version
            self._next_faults = w.time_usec + 1_000_000
            msgs += self.fault_messages()
        self.broadcast(msgs)

    def truth_messages(self) -> list:
        w = self.world
        tr = w.truth()
        pn, pe, pd, u, v, wv, e0, e1, e2, e3, p, q, r = w.x
        lat, lon, alt = geodesy.ned_to_geodetic(pn, pe, pd, w.home)
        g = 9.80665
        wind = w.wind_ned(tr)
        mg = lambda a: max(-32767, min(32767, int(round(a / g * 1000))))
        cms = lambda a: max(-32767, min(32767, int(round(a * 100))))
        state = w.state
        return [
            self.mav.hil_state_quaternion_encode(
                w.time_usec, [e0, e1, e2, e3], p, q, r, int(round(lat * 1e7)), int(round(lon * 1e7)),
                int(round(alt * 1000)), cms(tr.vn), cms(tr.ve), cms(tr.vd),
                max(0, min(65535, int(round(tr.va * 100)))), max(0, min(65535, int(round(tr.va * 100)))),
                mg(tr.fx), mg(tr.fy), mg(tr.fz)),
            self.mav.zagi_world_state_encode(w.time_usec, [pn, pe, pd], [tr.vn, tr.ve, tr.vd], tr.va,
                                             tr.alpha, tr.beta, wind, list(w.actuators.effective),
                                             state, len(w.faults.faults)),
        ]

    def fault_messages(self) -> list:
        w = self.world
        faults = w.faults.faults
        if not faults:
            return [self.mav.zagi_fault_status_encode(w.time_usec, 0, 0, 0, 0, 0, 0, 0.0, 0.0, 0.0)]
        n = min(len(faults), 255)
        return [self.mav.zagi_fault_status_encode(
            w.time_usec, i, n, int(f.unit), f.instance, f.axis, int(f.kind),
            f.magnitude if math.isfinite(f.magnitude) else 0.0, f.start,
            0.0 if math.isinf(f.duration) else f.duration) for i, f in enumerate(faults[:n])]
