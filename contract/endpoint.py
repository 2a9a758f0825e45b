"""The one UDP MAVLink endpoint every link of the stack is built on.

A :class:`MavEndpoint` is a non-blocking UDP socket speaking the project's dialect as one
system/component: it binds a port (a server: the autopilot's HIL and GCS ports, the SITL's world
port) or a free port and writes to a remote first (a client: the SITL's HIL side, ground
stations, test peers). It

- parses each datagram on its own (:func:`contract.dialect.parse_datagram`) and yields the good
  messages, counting what is not MAVLink, fails its CRC or comes from a source it does not accept
  (:attr:`bad`, :attr:`foreign`);
- tracks the peers that wrote to it, forgetting them after ``peer_timeout`` seconds of silence
  and keeping at most ``max_peers``;
- sends to one address, to its remote, or to every destination (static targets + live peers),
  counting send errors instead of raising (:attr:`send_errors`);
- optionally logs both directions to a ``.tlog`` (:class:`contract.tlog.TlogWriter`);
- with a signing key (:meth:`set_signing`, :mod:`contract.signing`) signs what it sends and
  yields, of what it receives, only the validly signed messages and the unsigned reads; other
  unsigned messages are counted in :attr:`unsigned` and kept for the link to refuse
  (:meth:`take_refused`).

What a link *means* (lockstep, streams, commands) stays in the link; this is only the wire.
"""

from __future__ import annotations

import os
import select
import socket
import struct
import time
from collections import deque
from collections.abc import Iterator

from .dialect import lean, new_mavlink, parse_datagram, saturate, statustext_messages, zagi
from .ports import HOST
from .signing import KEY_BYTES, is_read, timestamp_now

__all__ = ["SPIN_S", "MavEndpoint", "WaitPolicy"]

#: Lockstep peers busy-poll at most this long (s) before they sleep in ``select``: on loopback the
#: scheduler's wake-up from a blocking receive costs more than a whole simulation step (NOTES.md,
#: "Speed facts"), so while each process has a core, spinning is fastest. :class:`WaitPolicy`
#: decides how much of it to use; ZAGI_SPIN_S=0 never spins (the tests set it).
SPIN_S = float(os.environ.get("ZAGI_SPIN_S", "0.002"))


class WaitPolicy:
    """How long a lockstep peer spins before it sleeps: fast on an idle machine, fair on a shared one.

    Spinning pays only while both processes of the pair have a core each: then the answer is seen
    the microsecond it lands, where a sleep adds the scheduler's wake-up. On a shared machine (two
    stacks, a CPU-bound neighbour) a spin holds a core the peer may need to compute the very
    answer it waits for. Two signs tell, and each wait reports them (:meth:`begin`, :meth:`end`):

    - *the answer is late*: it normally comes within the peer's step (a few hundred microseconds,
      learnt from the waits that ended while spinning); the spin budget is three times that but
      at least :data:`MIN_SPIN_S` (the autopilot's 10 Hz filter frames take several times its
      usual step: a tighter budget counted them as misses, and the sleeps that followed cost an
      idle machine a quarter of its speed), and a wait that outlasts it is a miss;
    - *the spin is descheduled*: a process that spins uncontended gets all the CPU time of the
      wall time it waits; much less means others want the core.

    While misses are rare and the spins get their CPU, it spins up to the budget; when misses
    dominate (a moving average over the waits above one half) or the CPU share drops below
    :data:`CONTENDED`, it sleeps in ``select`` at once, and every :data:`PROBE_EVERY` waits one
    spin asks again. Written once; the SITL's HIL link and the autopilot's loop share it.
    """

    #: the share of CPU time in wall time below which a spin counts as contended
    CONTENDED = 0.7
    #: waits between two probing spins while sleeping
    PROBE_EVERY = 200
    #: the budget is this many times the typical answer time (never less than MIN_SPIN_S)
    BUDGET_FACTOR = 3.0
    MIN_SPIN_S = 0.001

    def __init__(self, spin_max: float = SPIN_S):
        self.spin_max = max(0.0, float(spin_max))
        self.share = 1.0              # moving average of CPU time / wall time while spinning
        self.miss = 0.0               # moving average of the waits that outlasted their spin
        self.typical = None           # moving average of the answer time of the waits that spun (s)
        self.sleeping = False
        self.spins = self.sleeps = 0  # waits that ended spinning / sleeping (for the figures)
        self.waited_s = 0.0           # wall time in waits that ended with the datagram
        self._until_probe = 0
        self._w0 = self._c0 = self._spin = 0.0

    def _spin_budget(self) -> float:
        """A spin long enough for the usual answer (all of ``spin_max`` until one is known)."""
        if self.typical is None:
            return self.spin_max
        return min(self.spin_max, max(self.MIN_SPIN_S, self.BUDGET_FACTOR * self.typical))

    @property
    def budget(self) -> float:
        """How long the next wait may spin (s)."""
        if self.spin_max <= 0.0 or self.sleeping:
            return 0.0
        return self._spin_budget()

    def begin(self) -> float:
        """A wait starts now; returns how long it may spin (s)."""
        self._w0, self._c0 = time.perf_counter(), time.process_time()
        self._spin = self.budget
        if self.sleeping:
            self._until_probe -= 1
            if self._until_probe <= 0:        # a probe: one spin, to measure again
                self._until_probe = self.PROBE_EVERY
                self._spin = self._spin_budget()
        return self._spin

    def figures(self) -> dict:
        """Waits that ended spinning and sleeping, the CPU share of the spins, the miss rate."""
        return {"spins": self.spins, "sleeps": self.sleeps, "cpu_share": round(self.share, 3),
                "miss_rate": round(self.miss, 3), "sleeping": self.sleeping,
                "typical_answer_s": self.typical, "waited_s": round(self.waited_s, 6)}

    def end(self) -> None:
        """The awaited datagram came."""
        wall = time.perf_counter() - self._w0
        self.waited_s += wall
        if self._spin <= 0.0:                          # did not spin: nothing learnt
            self.sleeps += 1
            return
        if wall > self._spin:                          # outlasted its spin: a miss
            self.sleeps += 1
            self.miss += 0.1 * (1.0 - self.miss)
        else:
            self.spins += 1
            self.miss -= 0.1 * self.miss
            self.typical = wall if self.typical is None else self.typical + 0.05 * (wall - self.typical)
            if wall >= 2e-5:
                cpu = time.process_time() - self._c0
                self.share += 0.2 * (min(1.0, cpu / wall) - self.share)
        contended = self.miss > 0.5 or self.share < self.CONTENDED
        if contended and not self.sleeping:
            self._until_probe = self.PROBE_EVERY
        self.sleeping = contended


_BAD_DATA = zagi.MAVLINK_MSG_ID_BAD_DATA
_IFLAG_SIGNED = zagi.MAVLINK_IFLAG_SIGNED
#: unsigned writes kept for the link to refuse (the newest; a flood must not grow memory)
_REFUSED_KEPT = 32


class MavEndpoint:
    """One UDP MAVLink endpoint (see the module docstring).

    Parameters
    ----------
    system, component
        The MAVLink identity it sends as.
    bind
        ``(host, port)`` to bind; default ``(HOST, 0)``, a free port.
    connect
        ``(host, port)`` of the remote it writes to when :meth:`send` is given no address.
    targets
        Static destinations besides the live peers, for sends without an address or remote.
    peer_timeout
        Seconds after its last datagram that a writer stays a peer; None: peers are not tracked.
    max_peers
        At most this many peers; for a new one the one-shot peer heard from longest ago is dropped
        (or, if every peer is established, the one heard from longest ago).
    stream_after
        A peer is a destination of :meth:`destinations` (streams, broadcasts) once it has written
        this many datagrams: a ground station keeps writing (heartbeats), a one-shot sender gets
        its direct answers but no streams.
    accept
        ``(system, component)``: only messages from that source are yielded, others counted in
        :attr:`foreign`; None accepts every source, (None, component) that component of any system.
    remote_only
        With a remote (``connect``, or set later): datagrams from any other address are counted in
        :attr:`foreign` -- several stacks share a system id, and a closed socket's port is soon
        reused, so a client must not take another endpoint's traffic for its own.
    tlog
        A :class:`contract.tlog.TlogWriter` that gets every packet sent and received.
    reuse, rcvbuf
        SO_REUSEADDR, and a receive buffer size in bytes (None: the system's).
    """

    def __init__(self, system: int, component: int, *, bind: tuple[str, int] | None = None,
                 connect: tuple[str, int] | None = None, targets=(), peer_timeout: float | None = None,
                 max_peers: int | None = None, stream_after: int = 1, accept: tuple[int, int] | None = None,
                 remote_only: bool = False, tlog=None,
                 reuse: bool = False, rcvbuf: int | None = None, records: bool = False):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if reuse:
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if rcvbuf:
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, int(rcvbuf))
            self.sock.bind(bind or (HOST, 0))
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self.mav = new_mavlink(system, component)
        self.rx = new_mavlink(system, component)
        self.remote = connect
        self.targets = list(targets)
        self.peer_timeout = peer_timeout
        self.max_peers = max_peers
        self.stream_after = stream_after
        self._writes: dict[tuple, int] = {}      # datagrams from each peer (for stream_after)
        self.accept = accept
        self.remote_only = remote_only
        self.tlog = tlog
        #: yield lean records (:func:`contract.dialect.lean.records`) for datagrams of plain
        #: packets while signing is off: the lockstep's HIL links, whose readers use the fields
        self.records = records
        self.peers: dict[tuple, float] = {}
        self.bad = 0              # datagrams with no MAVLink in them, and BAD_DATA (CRC, truncation)
        self.foreign = 0          # good messages from a source not accepted
        self.send_errors = 0
        self.saturated = 0        # messages sent with fields clamped to their wire type
        self.unsigned = 0         # writes refused for want of a valid signature (signing on)
        self.last_addr = None     # who sent the last datagram
        self.key: bytes | None = None
        self._good_stream_ts: dict = {}
        self._refused: deque = deque(maxlen=_REFUSED_KEPT)

    # -- signing -------------------------------------------------------------------------------
    def set_signing(self, key: bytes | None, link_id: int = 0, require: bool = True) -> None:
        """Sign everything sent with ``key`` (32 bytes) and, if ``require``, require it of every
        write received (a vehicle's links; a ground station's client only signs). None turns
        signing off. The timestamp starts at the wall clock (mavlink.io)."""
        if key is not None and len(key) != KEY_BYTES:
            raise ValueError(f"a signing key is {KEY_BYTES} bytes, got {len(key)}")
        self.key = key if require else None
        for m in (self.mav, self.rx):
            m.signing.secret_key = key
            m.signing.link_id = int(link_id) & 0xFF
            m.signing.sign_outgoing = key is not None and m is self.mav
            m.signing.timestamp = max(m.signing.timestamp, timestamp_now())
            # accept every message at the parser and judge it here on its _signed flag, so an
            # unsigned command can be answered with a refusal instead of vanishing
            m.signing.allow_unsigned_callback = (lambda *_: True) if key is not None else None
        self._good_stream_ts.clear()
        self.rx.signing.stream_timestamps.clear()

    def _signature_checked(self, m, addr) -> bool:
        """True if ``m`` may be handled under signing; else counted and kept to be refused."""
        buf = m.get_msgbuf()
        key = None
        if len(buf) > 13 and buf[0] == 0xFD and buf[2] & _IFLAG_SIGNED:
            key = (buf[-13], m.get_srcSystem(), m.get_srcComponent())
        ts = self.rx.signing.stream_timestamps
        if m._signed:
            self._good_stream_ts[key] = ts.get(key)
            return True
        if key is not None:
            # pymavlink records a stream's timestamp before it compares the signature: a forged
            # packet with a far-future timestamp would lock the real sender out. Undo that.
            good = self._good_stream_ts.get(key)
            if good is None:
                ts.pop(key, None)
            else:
                ts[key] = good
        if is_read(m):
            return True
        self.unsigned += 1
        self._refused.append((m, addr))
        return False

    def take_refused(self) -> list:
        """The unsigned writes received since the last call, ``[(message, addr)]``, to refuse."""
        out = list(self._refused)
        self._refused.clear()
        return out

    # -- plumbing ------------------------------------------------------------------------------
    def fileno(self) -> int:
        return self.sock.fileno()

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def close(self) -> None:
        self.sock.close()

    def wait(self, timeout: float) -> bool:
        """Sleep until a datagram is waiting or ``timeout`` seconds pass; True if one is."""
        if timeout <= 0:
            timeout = 0.0
        try:
            return bool(select.select([self.sock], [], [], timeout)[0])
        except (OSError, ValueError):
            return False

    # -- receiving -----------------------------------------------------------------------------
    def receive_datagrams(self, timeout: float = 0.0) -> Iterator[tuple[list, tuple]]:
        """Yield ``(messages, addr)`` for every waiting datagram that holds good messages
        (waiting up to ``timeout`` s for the first). The messages of one datagram come together:
        a HIL frame is one datagram."""
        if timeout > 0 and not self.wait(timeout):
            return
        sock, rx = self.sock, self.rx
        while True:
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:           # ICMP port unreachable from an earlier send, and the like
                continue
            if self.remote_only and self.remote is not None and addr != self.remote:
                self.foreign += 1
                continue
            msgs = (lean.records(data) if self.records and self.key is None else None) or parse_datagram(rx, data)
            good = []
            for m in msgs:
                if m.get_msgId() == _BAD_DATA:
                    self.bad += 1
                elif self.accept is not None and (m.get_srcComponent() != self.accept[1] or (
                        self.accept[0] is not None and m.get_srcSystem() != self.accept[0])):
                    self.foreign += 1
                elif self.key is not None and not self._signature_checked(m, addr):
                    pass
                else:
                    good.append(m)
            if not msgs:
                self.bad += 1
            if not good:
                continue
            self.last_addr = addr
            if self.peer_timeout is not None:
                self._note_peer(addr)
            if self.tlog is not None:
                for m in good:
                    self.tlog.write(m.get_msgbuf())
            yield good, addr

    def receive_raw(self, timeout: float = 0.0) -> tuple[bytes, tuple] | None:
        """One datagram as it came, ``(data, addr)``, waiting up to ``timeout`` s; None if none
        came (for tools that look at the bytes themselves: test peers, fuzzers)."""
        if timeout > 0 and not self.wait(timeout):
            return None
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return None
            except OSError:
                continue
            self.last_addr = addr
            return data, addr

    def receive(self, timeout: float = 0.0) -> Iterator[tuple[object, tuple]]:
        """Yield ``(message, addr)`` for every good message waiting (see :meth:`receive_datagrams`)."""
        for msgs, addr in self.receive_datagrams(timeout):
            for m in msgs:
                yield m, addr

    # -- peers ---------------------------------------------------------------------------------
    def _note_peer(self, addr) -> None:
        peers, writes = self.peers, self._writes
        if addr not in peers and self.max_peers is not None and len(peers) >= self.max_peers:
            self.expire_peers()
            if len(peers) >= self.max_peers:
                # make room: a one-shot sender before a ground station that keeps talking
                one_shot = [a for a in peers if writes.get(a, 0) < self.stream_after]
                victim = min(one_shot or peers, key=peers.get)
                del peers[victim]
                writes.pop(victim, None)
        peers[addr] = time.monotonic()
        writes[addr] = writes.get(addr, 0) + 1

    def peer_writes(self, addr) -> int:
        """How many datagrams ``addr`` has written while a peer (0: not a peer)."""
        return self._writes.get(addr, 0)

    def expire_peers(self) -> None:
        """Forget peers silent for longer than ``peer_timeout``."""
        if self.peer_timeout is None:
            return
        now = time.monotonic()
        for addr in [a for a, t in self.peers.items() if now - t > self.peer_timeout]:
            del self.peers[addr]
            self._writes.pop(addr, None)

    def destinations(self) -> list:
        """The static targets and every live peer that has written ``stream_after`` times, each once."""
        self.expire_peers()
        out = list(self.targets)
        out += [a for a in self.peers if a not in out and self._writes.get(a, 0) >= self.stream_after]
        return out

    # -- sending -------------------------------------------------------------------------------
    def pack(self, msg) -> bytes:
        """The packet of ``msg`` with the link's next sequence number (mavlink.io: one counter
        per sender, +1 per packet; pymavlink advances it only in ``MAVLink.send``, which a UDP
        endpoint does not use). A field its wire type cannot hold is clamped (:func:`saturate`)."""
        try:
            data = lean.pack(self.mav, msg) or msg.pack(self.mav)
        except (struct.error, OverflowError, ValueError, TypeError):
            saturate(msg)
            self.saturated += 1
            data = msg.pack(self.mav)
        return self._packed(data)

    def _packed(self, data: bytes) -> bytes:
        """A packet made with the current sequence number: advance it, log the packet."""
        self.mav.seq = (self.mav.seq + 1) % 256
        if self.tlog is not None:
            self.tlog.write(data)
        return data

    def pack_args(self, cls, args) -> bytes:
        """:meth:`pack` of ``cls(*args)`` (a ``*_encode`` call's arguments) without making the
        message object where :func:`contract.dialect.lean.pack_args` can (the HIL frames)."""
        try:
            data = lean.pack_args(self.mav, cls, args)
        except (struct.error, OverflowError, ValueError, TypeError):
            data = None
        return self.pack(cls(*args)) if data is None else self._packed(data)

    def send_bytes(self, data: bytes, addr=None) -> bool:
        """Send ``data`` to ``addr``; without one to the remote, or without a remote to every
        destination (:meth:`destinations`). False if it reached nobody."""
        if addr is None and self.remote is None:
            sent = False
            for a in self.destinations():
                sent = self._sendto(data, a) or sent
            return sent
        return self._sendto(data, addr or self.remote)

    def _sendto(self, data: bytes, addr) -> bool:
        try:
            self.sock.sendto(data, addr)
            return True
        except OSError:               # nobody listening there yet (ICMP), buffer full, ...
            self.send_errors += 1
            return False

    def send(self, msg, addr=None) -> bool:
        """Pack ``msg`` and send it (to ``addr``, the remote, or every destination)."""
        return self.send_bytes(self.pack(msg), addr)

    def send_many(self, msgs, addr=None, max_bytes: int | None = None) -> bool:
        """Several messages in one datagram (a HIL frame, an ACK with its reason, a truth pair);
        with ``max_bytes``, in as few datagrams of at most that size as they fit (a step's
        telemetry: QGroundControl, MAVSDK and pymavlink parse every packet of a datagram)."""
        if not msgs:
            return True
        if max_bytes is None:
            return self.send_bytes(b"".join(self.pack(m) for m in msgs), addr)
        sent, data = False, b""
        for m in msgs:
            packet = self.pack(m)
            if data and len(data) + len(packet) > max_bytes:
                sent = self.send_bytes(data, addr) or sent
                data = b""
            data += packet
        return self.send_bytes(data, addr) or sent

    def statustext(self, severity: int, text: str, addr=None) -> bool:
        """``text`` as STATUSTEXT (chunked when long, one datagram)."""
        return self.send_many(statustext_messages(self.mav, severity, text), addr)
