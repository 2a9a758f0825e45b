"""Client of the SITL's world endpoint: ground truth in, fault commands out.

Test harnesses, ``zagi-gcs fault`` and the scenario runner use it; the autopilot never does.
The run folder's ``truth.csv`` is written by the SITL itself (``zagi-sitl run --truth``,
:mod:`contract.truthfile`), not from this stream: a UDP stream can lose datagrams on a loaded
machine.
"""

from __future__ import annotations

import time

from contract.dialect import zagi
from contract.endpoint import MavEndpoint
from contract.ports import GCS_COMPID, GCS_SYSID, HOST, SITL_COMPID, WORLD_PORT, port
from contract.signing import LINK_ID_WORLD_CLIENT

from .client import LinkError

#: how long a command that answered IN_PROGRESS may be silent before it is asked again
IN_PROGRESS_RESEND_S = 10.0
RESULT_NAMES = {v: e.name for v, e in zagi.enums["MAV_RESULT"].items()}


class DeadlineReached(LinkError):
    """The wall-clock limit of the run (:attr:`WorldClient.deadline`) passed while waiting: a
    failed run, not a retry."""


class WorldClient:
    """``instance`` picks the port of DESIGN.md; ``addr`` overrides it (host, port).

    ``statustexts`` collects (simulation time of the latest truth, text) of the SITL's events;
    ``faults`` is the latest complete ZAGI_FAULT_STATUS list.
    """

    def __init__(self, instance: int = 0, addr: tuple[str, int] | None = None, signing_key: bytes | None = None):
        self.addr = addr or (HOST, port(WORLD_PORT, instance))
        # a large receive buffer: truth must not be lost under load
        # the SITL's component of whichever vehicle (system 1 + N) answers at this address
        self.system = None
        # records (the fields, half the cost of pymavlink's objects): at 50x real time the truth
        # is a thousand datagrams a wall second, read on the cores the lockstep pair runs on
        self.link = MavEndpoint(GCS_SYSID, GCS_COMPID, connect=self.addr, accept=(None, SITL_COMPID),
                                remote_only=True, rcvbuf=4 << 20, records=True)
        self.link.set_signing(signing_key, link_id=LINK_ID_WORLD_CLIENT, require=False)
        self.mav = self.link.mav
        self._next_hb = 0.0
        self.attitude = None           # last HIL_STATE_QUATERNION
        self.state = None              # last ZAGI_WORLD_STATE
        self.t = 0.0                   # simulation time of the last truth message
        self.heard = False
        self.statustexts: list[tuple[float, str]] = []
        self.faults: list = []
        self._fault_buf: dict[int, object] = {}
        self.acks: list = []
        self.idle = None               # called while a command waits (the runner drains the GCS link)
        self._backlog: list = []       # polled after the last wait's match, not yet seen by a wait
        self.in_progress_resend_s = IN_PROGRESS_RESEND_S
        self.deadline: float | None = None   # time.monotonic() after which every wait fails

    def close(self):
        self.link.close()

    def send(self, msg):
        self.link.send(msg)

    def keepalive(self):
        """A HEARTBEAT at most once a second keeps the truth stream coming (peer timeout 5 s)."""
        now = time.monotonic()
        if now >= self._next_hb:
            self._next_hb = now + 1.0
            self.send(self.mav.heartbeat_encode(zagi.MAV_TYPE_GCS, zagi.MAV_AUTOPILOT_INVALID, 0, 0, 0))

    def inject(self, unit, ftype, instance=0.0, mask=0.0, kind_axis=0.0, magnitude=float("nan"), duration=0.0):
        self.send(self.mav.command_long_encode(self.system or 0, SITL_COMPID, zagi.MAV_CMD_INJECT_FAILURE, 0, float(unit), float(ftype),
                                               float(instance), float(mask), float(kind_axis), float(magnitude),
                                               float(duration)))

    def poll(self):
        self.keepalive()
        out = []
        for m, _ in self.link.receive():
            if self.system is None:
                self.system = m.get_srcSystem()
            self._note(m)
            out.append(m)
        return out

    def _note(self, m):
        self.heard = True
        mid = m.get_msgId()
        if mid == zagi.MAVLINK_MSG_ID_HIL_STATE_QUATERNION:
            self.attitude = m
        elif mid == zagi.MAVLINK_MSG_ID_ZAGI_WORLD_STATE:
            self.state = m
            self.t = m.time_usec * 1e-6
        elif mid == zagi.MAVLINK_MSG_ID_STATUSTEXT:
            self.statustexts.append((self.t, m.text))
        elif mid == zagi.MAVLINK_MSG_ID_COMMAND_ACK:
            self.acks.append(m)
        elif mid == zagi.MAVLINK_MSG_ID_ZAGI_FAULT_STATUS:
            if m.count == 0:
                self.faults, self._fault_buf = [], {}
            else:
                self._fault_buf[m.index] = m
                if len(self._fault_buf) >= m.count:
                    self.faults = [self._fault_buf[i] for i in sorted(self._fault_buf)][:m.count]
                    self._fault_buf = {}

    def _wait(self, predicate, timeout: float, what: str):
        t_end = time.monotonic() + timeout
        while True:
            # what came after the match in the same poll is kept for the next wait: a command's
            # IN_PROGRESS and its final ACK can arrive together, and the final one was then lost
            # (a campaign run held for good at t = 0.04 s, waiting 3600 s for it)
            batch, self._backlog = self._backlog + self.poll(), []
            for i, m in enumerate(batch):
                if predicate(m):
                    self._backlog = batch[i + 1:]
                    return m
            now = time.monotonic()
            if self.deadline is not None and now >= self.deadline:
                raise DeadlineReached(f"the run's wall-clock limit passed (at simulation time {self.t:.1f} s)")
            if now >= t_end:
                raise LinkError(f"timed out after {timeout:g} s waiting for {what}")
            if self.idle is not None:
                self.idle()
            self.link.wait(0.002)

    def wait_heartbeat(self, timeout: float = 5.0):
        """Wait until the endpoint answers (a HEARTBEAT or any message); LinkError if it does not."""
        self._next_hb = 0.0
        return self._wait(lambda m: True, timeout,
                          f"the SITL world endpoint on {self.addr[0]}:{self.addr[1]} "
                          f"(is zagi-sitl running on this instance?)")

    def command(self, cmd: int, *params, timeout: float = 1.0, retries: int = 3, final: bool = True) -> int:
        """COMMAND_LONG to the SITL with retries; returns the final MAV_RESULT (IN_PROGRESS is
        followed to the end when ``final``). LinkError on no answer."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        ask = lambda confirmation: self.send(self.mav.command_long_encode(self.system or 0, SITL_COMPID, cmd,
                                                                          confirmation, *p))
        for attempt in range(retries + 1):
            ask(attempt)
            try:
                ack = self._wait(lambda m: m.get_msgId() == zagi.MAVLINK_MSG_ID_COMMAND_ACK and m.command == cmd,
                                 timeout, "")
            except DeadlineReached:
                raise
            except LinkError:
                continue
            if ack.result == zagi.MAV_RESULT_IN_PROGRESS and final:
                t_end = time.monotonic() + 3600.0
                while True:
                    try:
                        ack = self._wait(lambda m: m.get_msgId() == zagi.MAVLINK_MSG_ID_COMMAND_ACK
                                         and m.command == cmd, self.in_progress_resend_s, "")
                    except DeadlineReached:
                        raise
                    except LinkError:
                        # no word for a while: asked again (the SITL's commands that answer
                        # IN_PROGRESS are idempotent), so a final ACK lost on the way is sent again
                        if time.monotonic() >= t_end:
                            raise LinkError(f"SITL world endpoint: command {cmd}: no final COMMAND_ACK "
                                            f"within an hour") from None
                        ask(attempt)
                        continue
                    if ack.result != zagi.MAV_RESULT_IN_PROGRESS:
                        break
            return ack.result
        raise LinkError(f"SITL world endpoint: command {cmd}: no COMMAND_ACK after {retries + 1} tries")

    def command_ok(self, cmd: int, *params, what: str = "") -> None:
        n = len(self.statustexts)
        result = self.command(cmd, *params)
        if result != zagi.MAV_RESULT_ACCEPTED:
            time.sleep(0.02)
            self.poll()
            why = self.statustexts[-1][1] if len(self.statustexts) > n else ""
            raise LinkError(f"{what or cmd}: {RESULT_NAMES.get(result, result)}" + (f" ({why})" if why else ""))

    def inject_fault(self, unit, instance: int, kind, axis=0, magnitude=float("nan"), duration=0.0) -> None:
        """MAV_CMD_INJECT_FAILURE with the book's kind in param5 (docs/faults.md); LinkError if refused."""
        from contract.faults import FailureType, encode_kind_axis
        self.command_ok(zagi.MAV_CMD_INJECT_FAILURE, int(unit), int(FailureType.WRONG), int(instance), 0, encode_kind_axis(kind, axis),
                        magnitude, duration, what="fault inject")

    def clear_faults(self, unit=None, instance: int = 0) -> None:
        """FAILURE_TYPE OK: clears the unit's faults (every unit when ``unit`` is None)."""
        from contract.faults import Unit
        for u in ([unit] if unit is not None else list(Unit)):
            self.command_ok(zagi.MAV_CMD_INJECT_FAILURE, int(u), 0, int(instance), 0, 0, 0, 0, what="fault clear")

    def run_until(self, t: float) -> None:
        """Hold the lockstep simulation at time ``t`` (MAV_CMD_ZAGI_SIM_RUN_UNTIL); returns
        when it holds there. ``math.inf`` lets it run freely."""
        self.command_ok(zagi.MAV_CMD_ZAGI_SIM_RUN_UNTIL, t, what="run until")

    def set_wind(self, wind_ned) -> None:
        """Steady wind N, E, D in m/s via the SITL's SIM_WIND_* parameters."""
        for name, value in zip(("SIM_WIND_N", "SIM_WIND_E", "SIM_WIND_D"), wind_ned):
            n = len(self.statustexts)
            self.send(self.mav.param_set_encode(self.system or 0, SITL_COMPID, name.encode(), float(value),
                                                zagi.MAV_PARAM_TYPE_REAL32))
            m = self._wait(lambda m: m.get_msgId() == zagi.MAVLINK_MSG_ID_PARAM_VALUE and m.param_id == name,
                           2.0, f"{name} from the SITL")
            if abs(m.param_value - float(value)) > 1e-4:
                why = self.statustexts[-1][1] if len(self.statustexts) > n else "refused"
                raise LinkError(f"wind: {why}")
