"""A MAVLink ground-station client on pymavlink and a UDP socket (system 255, component 190).

Listens on the API port (127.0.0.1:14540 + 10 N, like MAVSDK's ``udpin://:14540``), learns the
autopilot's address from its HEARTBEAT, and speaks the command, mission and parameter
protocols as mavlink.io describes them: commands with a 1 s timeout and 3 retries, mission
upload with MISSION_ITEM_INT answering the vehicle's requests, downloads with MISSION_REQUEST_INT
and the spec's timeout and retries. It sends its own HEARTBEAT at 1 Hz while it waits.
"""

from __future__ import annotations

import math
import time

from contract import mission as mi
from contract.dialect import param_from_wire, zagi
from contract.endpoint import MavEndpoint
from contract.modes import FORCE_ARM_DISARM, Mode, px4_mode
from contract.ports import (AUTOPILOT_COMPID, GCS_API_PORT, GCS_COMPID, GCS_SYSID,
                            HOST, port)
from contract.signing import LINK_ID_GCS_CLIENT


__all__ = ["GcsClient", "LinkError"]


class LinkError(RuntimeError):
    """The vehicle did not answer, or refused; the message says which and what to do."""


RESULT_NAMES = {v: e.name for v, e in zagi.enums["MAV_RESULT"].items()}
MISSION_RESULT_NAMES = {v: e.name for v, e in zagi.enums["MAV_MISSION_RESULT"].items()}


#: the HEARTBEAT interval of a client whose vehicle has not answered yet (:meth:`GcsClient._heartbeat`)
PROBE_S = 0.1


class GcsClient:
    def __init__(self, instance: int = 0, listen: tuple[str, int] | None = None,
                 connect: tuple[str, int] | None = None, signing_key: bytes | None = None,
                 system: int | None = None):
        """Listen on the API port of ``instance`` (or ``listen``); or, with ``connect``, use a
        free local port and write to the autopilot's own GCS port, which answers any writer.
        With ``signing_key`` everything sent is signed (MAVLink 2 signing, :mod:`contract.signing`).
        ``system``: the vehicle's system id; by default learnt from the first autopilot
        HEARTBEAT (instance N's vehicle is system 1 + N)."""
        self.system = system
        self.link = MavEndpoint(GCS_SYSID, GCS_COMPID, reuse=True, connect=connect,
                                bind=None if connect else (listen or (HOST, port(GCS_API_PORT, instance))),
                                accept=None if system is None else (system, AUTOPILOT_COMPID), remote_only=True,
                                records=True)      # the fields (lean records): the telemetry is read beside the lockstep
        self.link.set_signing(signing_key, link_id=LINK_ID_GCS_CLIENT, require=False)
        self.mav = self.link.mav
        self.last: dict[str, object] = {}
        self._mtype = mi.TYPE_MISSION      # the mission type of the upload in progress
        self.statustexts: list[str] = []
        self.severities: list[int] = []          # of every STATUSTEXT chunk, in order
        self.reached: list[int] = []
        self.params: dict[str, float] = {}
        self.send_heartbeats = True
        self._chunks: dict[int, list] = {}
        self._next_hb = 0.0

    @property
    def target(self) -> int:
        """The system id commands go to (0, every system, until the vehicle is known)."""
        return self.system or 0

    @property
    def vehicle(self):
        """The autopilot's address: given (``connect``) or learnt from its HEARTBEAT."""
        return self.link.remote

    def close(self):
        self.link.close()

    # -- plumbing --------------------------------------------------------------------------------
    def send(self, msg):
        if self.vehicle is None:
            raise LinkError("no vehicle yet: wait_heartbeat() first")
        self.link.send(msg)

    def _heartbeat(self):
        now = time.monotonic()
        if self.send_heartbeats and self.vehicle is not None and now >= self._next_hb:
            # once a second (as QGroundControl and MAVSDK); until the vehicle's own HEARTBEAT has
            # come (``last`` holds only the vehicle's messages), every PROBE_S: a client that writes
            # first (``connect``) to an autopilot still starting loses what arrives before the port
            # is bound, and waited up to a second more
            self._next_hb = now + (1.0 if "HEARTBEAT" in self.last else PROBE_S)
            self.link.send(self.mav.heartbeat_encode(zagi.MAV_TYPE_GCS, zagi.MAV_AUTOPILOT_INVALID, 0, 0,
                                                     zagi.MAV_STATE_ACTIVE))

    def recv(self, timeout: float = 0.1):
        """Messages that arrived within ``timeout`` seconds (0: only what is already there)."""
        out = []
        t_end = time.monotonic() + timeout
        while True:
            self._heartbeat()
            got = False
            for m, addr in self.link.receive(max(0.0, min(0.05, t_end - time.monotonic()))):
                got = True
                if self.system is None:
                    if not (m.get_type() == "HEARTBEAT" and m.get_srcComponent() == AUTOPILOT_COMPID
                            and m.type != zagi.MAV_TYPE_GCS):
                        continue                 # until the vehicle is known, only its HEARTBEAT counts
                    self.system = m.get_srcSystem()
                    self.link.accept = (self.system, AUTOPILOT_COMPID)
                if self.vehicle is None and m.get_type() == "HEARTBEAT":
                    self.link.remote = addr
                self._note(m)
                out.append(m)
            now = time.monotonic()
            if now >= t_end and (not got or now >= t_end + 0.05):
                return out

    def _note(self, m):
        kind = m.get_type()
        self.last[kind] = m
        if kind == "STATUSTEXT":
            self.severities.append(m.severity)
            # reassemble chunked texts (STATUSTEXT id/chunk_seq): a chunk under 50 bytes ends one
            sid = getattr(m, "id", 0)
            if sid:
                self._chunks.setdefault(sid, []).append(m.text)
                if len(m.text.encode()) < 50:
                    self.statustexts.append("".join(self._chunks.pop(sid)))
            else:
                self.statustexts.append(m.text)
        elif kind == "MISSION_ITEM_REACHED":
            self.reached.append(m.seq)

    def wait(self, predicate, timeout: float, what: str):
        """Receive until ``predicate(msg)`` is true for a message; returns it."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            for m in self.recv(0.05):
                if predicate(m):
                    return m
        raise LinkError(f"timed out after {timeout:g} s waiting for {what}")

    def wait_heartbeat(self, timeout: float = 10.0):
        return self.wait(lambda m: m.get_type() == "HEARTBEAT", timeout,
                         "the autopilot's HEARTBEAT (is zagi-autopilot running on this instance?)")

    # -- commands ----------------------------------------------------------------------------------
    def command(self, cmd: int, *params, timeout: float = 1.0, retries: int = 3) -> int:
        """COMMAND_LONG with retries; returns the MAV_RESULT (raises LinkError on no answer)."""
        p = list(params) + [0.0] * (7 - len(params))
        for attempt in range(retries + 1):
            self.send(self.mav.command_long_encode(self.target, AUTOPILOT_COMPID, cmd, attempt, *p))
            try:
                ack = self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd, timeout, "")
                return ack.result
            except LinkError:
                continue
        raise LinkError(f"command {cmd}: no COMMAND_ACK after {retries + 1} tries")

    def command_int(self, cmd: int, frame: int, p1, p2, p3, p4, x: int, y: int, z: float,
                    timeout: float = 1.0, retries: int = 3) -> int:
        """COMMAND_INT (positions as degE7) with retries; returns the MAV_RESULT."""
        for _ in range(retries + 1):
            self.send(self.mav.command_int_encode(self.target, AUTOPILOT_COMPID, frame, cmd, 0, 0,
                                                  p1, p2, p3, p4, x, y, z))
            try:
                return self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd, timeout, "").result
            except LinkError:
                continue
        raise LinkError(f"command {cmd}: no COMMAND_ACK after {retries + 1} tries")

    def command_int_ok(self, cmd: int, frame: int, *params, what: str = "") -> None:
        n = len(self.statustexts)
        result = self.command_int(cmd, frame, *params)
        if result != zagi.MAV_RESULT_ACCEPTED:
            self.recv(0.05)                     # the STATUSTEXT that says why follows the ACK
            why = self.statustexts[-1] if len(self.statustexts) > n else ""
            raise LinkError(f"{what or cmd}: {RESULT_NAMES.get(result, result)}" + (f" ({why})" if why else ""))

    def command_ok(self, cmd: int, *params, what: str = "") -> None:
        n = len(self.statustexts)
        result = self.command(cmd, *params)
        if result != zagi.MAV_RESULT_ACCEPTED:
            self.recv(0.05)                     # the STATUSTEXT that says why follows the ACK
            why = self.statustexts[-1] if len(self.statustexts) > n else ""
            raise LinkError(f"{what or cmd}: {RESULT_NAMES.get(result, result)}" + (f" ({why})" if why else ""))

    def arm(self, arm: bool = True, force: bool = False):
        """COMPONENT_ARM_DISARM; ``force`` sends MAVLink's 21196 (disarm in flight)."""
        self.command_ok(zagi.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0,
                        float(FORCE_ARM_DISARM) if force else 0.0, what="arm" if arm else "disarm")

    def set_mode(self, mode: Mode):
        """MAV_CMD_DO_SET_MODE in PX4's encoding (contract.modes)."""
        main, sub = px4_mode(mode)
        self.command_ok(zagi.MAV_CMD_DO_SET_MODE, zagi.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, float(main), float(sub),
                        what="set mode")

    def home_position(self, timeout: float = 3.0) -> tuple[float, float, float]:
        """The vehicle's home (lat, lon deg, alt m MSL): its HOME_POSITION, asked for with
        MAV_CMD_REQUEST_MESSAGE (as QGroundControl does at connect)."""
        m = self.last.get("HOME_POSITION")
        if m is None:
            result = self.command(zagi.MAV_CMD_REQUEST_MESSAGE, float(zagi.MAVLINK_MSG_ID_HOME_POSITION))
            if result != zagi.MAV_RESULT_ACCEPTED:
                raise LinkError(f"home position: {RESULT_NAMES.get(result, result)} (the vehicle has no home yet)")
            m = self.last.get("HOME_POSITION") or self.wait(lambda m: m.get_type() == "HOME_POSITION", timeout,
                                                            "HOME_POSITION")
        return m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3

    # -- missions ------------------------------------------------------------------------------------
    def _mission_reason(self, n_before: int) -> str:
        """The autopilot's own word on this transfer: a STATUSTEXT about the mission since it began."""
        texts = [t for t in self.statustexts[n_before:] if "mission" in t.lower()]
        return f" ({texts[-1]})" if texts else ""

    def upload_mission(self, items: list, progress=None, timeout: float = 0.25, retries: int = 40,
                       deadline: float | None = None, mission_type: int = mi.TYPE_MISSION) -> None:
        """Mission upload (mavlink.io): MISSION_COUNT, then answer every MISSION_REQUEST_INT with its
        MISSION_ITEM_INT until MISSION_ACK. The vehicle drives the transfer and re-requests what it
        misses, so a lost item costs one of its timeouts and never restarts the upload: MISSION_COUNT
        is only resent while no request has come yet, and a silence of ``timeout`` re-sends the last
        item asked for (a duplicate makes the vehicle repeat its request at once, quicker than its own
        1.5 s timeout). Gives up after ``retries`` silent timeouts in a row (10 s by default), or at
        ``deadline`` seconds overall (default 5 s + 1.5 s per item). The previous mission stays on
        the vehicle on any failure. (At 50 % loss each way a round trip succeeds one time in four:
        a 0.25 s nudge makes that about 1 s per item.) ``mission_type``: mission, fence or rally
        (contract.mission.TYPE_*), the same protocol."""
        count = len(items)
        what = mi.TYPE_NAMES.get(mission_type, "mission")
        self._mtype = mission_type
        n_before = len(self.statustexts)
        t_end = time.monotonic() + (deadline if deadline is not None else 5.0 + 1.5 * count)
        count_msg = self.mav.mission_count_encode(self.target, AUTOPILOT_COMPID, count, mission_type)
        self.send(count_msg)
        last_seq = None
        silent = 0
        while True:
            left = t_end - time.monotonic()
            if left <= 0:
                done = 0 if last_seq is None else last_seq
                raise LinkError(f"{what} upload: not finished within the deadline ({done} of {count} items "
                                f"acknowledged); the previous {what} is unchanged" + self._mission_reason(n_before))
            try:
                m = self.wait(lambda m: m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"),
                              min(timeout, left), "MISSION_REQUEST_INT")
            except LinkError:
                silent += 1
                if silent > retries:
                    raise LinkError(f"{what} upload: the vehicle went silent ({retries} timeouts of {timeout:g} s "
                                    f"in a row); the previous {what} is unchanged"
                                    + self._mission_reason(n_before)) from None
                if last_seq is None:
                    self.send(count_msg)                 # the count (or the first request) was lost
                else:
                    self._send_item(items[last_seq])     # the item (or the next request) was lost
                continue
            silent = 0
            if getattr(m, "mission_type", mi.TYPE_MISSION) != mission_type:
                continue                                 # another type's transfer
            if m.get_type() == "MISSION_ACK":
                if last_seq is None and m.type == mi.ACCEPTED and count:
                    continue                             # an ACK of an earlier transfer
                if m.type != mi.ACCEPTED:
                    raise LinkError(f"{what} upload: {MISSION_RESULT_NAMES.get(m.type, m.type)}"
                                    + self._mission_reason(n_before))
                if progress:
                    progress(count, count)
                return
            if not 0 <= m.seq < count:
                continue
            last_seq = m.seq
            self._send_item(items[m.seq])
            if progress:
                progress(m.seq + 1, count)

    def _send_item(self, it) -> None:
        self.send(self.mav.mission_item_int_encode(self.target, AUTOPILOT_COMPID, it.seq, it.frame,
                                                   it.command, it.current, it.autocontinue, it.param1,
                                                   it.param2, it.param3, it.param4, it.x, it.y, it.z,
                                                   self._mtype))

    def download_mission(self, timeout: float = 1.5, retries: int = 5, mission_type: int = mi.TYPE_MISSION) -> list:
        """Mission download: MISSION_REQUEST_LIST (resent on silence), MISSION_REQUEST_INT per item
        with the spec's retries, then MISSION_ACK. ``mission_type``: mission, fence or rally."""
        n_before = len(self.statustexts)
        what = mi.TYPE_NAMES.get(mission_type, "mission")
        for attempt in range(retries + 1):
            self.send(self.mav.mission_request_list_encode(self.target, AUTOPILOT_COMPID, mission_type))
            try:
                count = self.wait(lambda m: m.get_type() == "MISSION_COUNT" and m.mission_type == mission_type,
                                  timeout, "MISSION_COUNT").count
                break
            except LinkError:
                if attempt == retries:
                    raise LinkError(f"{what} download: no MISSION_COUNT after {retries + 1} requests"
                                    + self._mission_reason(n_before)) from None
        items = []
        for seq in range(count):
            for attempt in range(retries + 1):
                self.send(self.mav.mission_request_int_encode(self.target, AUTOPILOT_COMPID, seq, mission_type))
                try:
                    m = self.wait(lambda m: m.get_type() == "MISSION_ITEM_INT" and m.seq == seq
                                  and m.mission_type == mission_type, timeout, "")
                    break
                except LinkError:
                    if attempt == retries:
                        raise LinkError(f"{what} download: no item {seq} of {count} after {retries + 1} requests"
                                        + self._mission_reason(n_before)) from None
            items.append(mi.MissionItem(m.seq, m.frame, m.command, m.param1, m.param2, m.param3, m.param4,
                                        m.x, m.y, m.z, m.current, m.autocontinue))
        self.send(self.mav.mission_ack_encode(self.target, AUTOPILOT_COMPID, mi.ACCEPTED, mission_type))
        return items

    def clear_mission(self, timeout: float = 1.5, mission_type: int = mi.TYPE_MISSION) -> None:
        self.send(self.mav.mission_clear_all_encode(self.target, AUTOPILOT_COMPID, mission_type))
        ack = self.wait(lambda m: m.get_type() == "MISSION_ACK" and m.mission_type == mission_type, timeout,
                        "MISSION_ACK")
        if ack.type != mi.ACCEPTED:
            raise LinkError(f"{mi.TYPE_NAMES.get(mission_type, 'mission')} clear: "
                            f"{MISSION_RESULT_NAMES.get(ack.type, ack.type)}")

    # -- parameters ------------------------------------------------------------------------------------
    def param_list(self, timeout: float = 3.0) -> dict:
        self.send(self.mav.param_request_list_encode(self.target, AUTOPILOT_COMPID))
        got: dict[str, float] = {}
        total = None
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end and (total is None or len(got) < total):
            for m in self.recv(0.05):
                if m.get_type() == "PARAM_VALUE":
                    got[m.param_id] = param_from_wire(m.param_value, m.param_type)
                    total = m.param_count
        if total is None or len(got) < total:
            raise LinkError(f"param list: got {len(got)} of {total if total is not None else '?'} parameters")
        self.params.update(got)
        return got

    def param_set(self, name: str, value: float, timeout: float = 1.0) -> float:
        ptype = zagi.MAV_PARAM_TYPE_REAL32
        n_before = len(self.statustexts)
        self.send(self.mav.param_set_encode(self.target, AUTOPILOT_COMPID, name.encode(), float(value), ptype))
        m = None
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            for x in self.recv(0.05):
                if x.get_type() == "PARAM_VALUE" and x.param_id == name:
                    m = x
            if m is not None:
                break
            if len(self.statustexts) > n_before and "param" in self.statustexts[-1].lower():
                raise LinkError(self.statustexts[-1])
        if m is None:
            raise LinkError(f"param set {name}: no PARAM_VALUE")
        got = param_from_wire(m.param_value, m.param_type)
        if not math.isclose(got, float(value), rel_tol=1e-6, abs_tol=1e-9):
            why = self.statustexts[-1] if len(self.statustexts) > n_before else "refused"
            raise LinkError(f"param set {name}: {why}")
        return got

    def param_get(self, name: str, timeout: float = 1.0) -> float:
        self.send(self.mav.param_request_read_encode(self.target, AUTOPILOT_COMPID, name.encode(), -1))
        n_before = len(self.statustexts)
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            for x in self.recv(0.05):
                if x.get_type() == "PARAM_VALUE" and x.param_id == name:
                    return param_from_wire(x.param_value, x.param_type)
            if len(self.statustexts) > n_before:
                raise LinkError(self.statustexts[-1])
        raise LinkError(f"param get {name}: no answer")
