"""Failure injection through the autopilot (PX4's SYS_FAILURE_EN semantics).

MAV_CMD_INJECT_FAILURE addressed to the autopilot is refused (DENIED, with a STATUSTEXT saying
which parameter to set) unless SYS_FAILURE_EN is 1; then it is forwarded, as COMMAND_LONG, to the
SITL's world port -- where the faults live -- and the SITL's COMMAND_ACK and STATUSTEXT are relayed
to the ground station that asked. So MAVSDK's Failure plugin and QGroundControl's MAVLink console
work against the autopilot, as against PX4 SITL. The world port itself stays open to ``zagi-gcs
fault``. An answer that does not come within FORWARD_TIMEOUT_S (wall clock) is a FAILED ACK.
"""

from __future__ import annotations

import time
from collections import deque

from contract.dialect import zagi
from contract.endpoint import MavEndpoint
from contract.ports import HOST
from contract.severity import SEV_WARNING
from contract.signing import LINK_ID_FAILURE_FORWARD

#: how long (wall s) a forwarded injection waits for the SITL's answer
FORWARD_TIMEOUT_S = 2.0
#: injections waiting for an answer at once; more are refused (a flood must not grow a queue)
MAX_PENDING = 16


class FailureService:
    def __init__(self, link, params, world_addr: tuple[str, int], sitl_id: tuple[int, int],
                 signing_key: bytes | None = None):
        self.link = link
        self.params = params
        self.world_addr = world_addr
        self.sitl_id = sitl_id
        self.signing_key = signing_key
        self._world: MavEndpoint | None = None      # opened at the first forward
        self._pending: deque = deque()               # (requester addr, sys, comp, sent at)
        self._relay = None                           # (addr, until): where the SITL's texts go

    def close(self) -> None:
        if self._world is not None:
            self._world.close()

    def handle(self, m, addr) -> bool:
        """A MAV_CMD_INJECT_FAILURE for us: refuse or forward it (True); anything else: False."""
        if m.get_type() not in ("COMMAND_LONG", "COMMAND_INT") or m.command != zagi.MAV_CMD_INJECT_FAILURE:
            return False
        if m.target_system not in (0, self.link.mav.srcSystem) or m.target_component not in (0, 1):
            return False
        if int(self.params["SYS_FAILURE_EN"]) != 1:
            self._ack(m, addr, zagi.MAV_RESULT_DENIED)
            self.link.statustext(SEV_WARNING, "failure injection is off: set SYS_FAILURE_EN 1 to forward "
                                              "MAV_CMD_INJECT_FAILURE to the SITL", addr)
            return True
        if len(self._pending) >= MAX_PENDING:
            self._ack(m, addr, zagi.MAV_RESULT_TEMPORARILY_REJECTED)
            return True
        if self._world is None:
            self._world = MavEndpoint(self.link.mav.srcSystem, self.link.mav.srcComponent, bind=(HOST, 0),
                                      connect=self.world_addr)
            self._world.set_signing(self.signing_key, link_id=LINK_ID_FAILURE_FORWARD)
        # two heartbeats make us a peer of the world port for its next 5 s: its STATUSTEXT saying
        # what the SITL did comes to us and is relayed (the truth stream that comes too is drained)
        for _ in range(2):
            self._world.send(self._world.mav.heartbeat_encode(zagi.MAV_TYPE_ONBOARD_CONTROLLER,
                                                              zagi.MAV_AUTOPILOT_INVALID, 0, 0, zagi.MAV_STATE_ACTIVE))
        if m.get_type() == "COMMAND_INT":
            p = (m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z)
        else:
            p = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
        self._world.send(self._world.mav.command_long_encode(*self.sitl_id, zagi.MAV_CMD_INJECT_FAILURE, 0, *p))
        now = time.monotonic()
        self._pending.append((addr, m.get_srcSystem(), m.get_srcComponent(), now))
        self._relay = (addr, now + FORWARD_TIMEOUT_S)
        return True

    def _ack(self, m, addr, result) -> None:
        self.link.send(self.link.mav.command_ack_encode(zagi.MAV_CMD_INJECT_FAILURE, result, 0, 0,
                                                        m.get_srcSystem(), m.get_srcComponent()), addr)

    def poll(self, now: float) -> None:
        """Relay the SITL's answers; time out the unanswered."""
        if self._world is None:
            return
        for m, _ in self._world.receive():
            kind = m.get_type()
            if kind == "COMMAND_ACK" and m.command == zagi.MAV_CMD_INJECT_FAILURE and self._pending:
                addr, sysid, comp, _ = self._pending.popleft()
                self.link.send(self.link.mav.command_ack_encode(zagi.MAV_CMD_INJECT_FAILURE, m.result, 0, 0,
                                                                sysid, comp), addr)
            elif kind == "STATUSTEXT" and self._relay is not None and now < self._relay[1]:
                self.link.statustext(m.severity, f"SITL: {m.text}", self._relay[0])
        while self._pending and now - self._pending[0][3] > FORWARD_TIMEOUT_S:
            addr, sysid, comp, _ = self._pending.popleft()
            self.link.send(self.link.mav.command_ack_encode(zagi.MAV_CMD_INJECT_FAILURE, zagi.MAV_RESULT_FAILED,
                                                            0, 0, sysid, comp), addr)
            self.link.statustext(SEV_WARNING, f"failure injection: no answer from the SITL at "
                                              f"{self.world_addr[0]}:{self.world_addr[1]} (is zagi-sitl running?)", addr)
