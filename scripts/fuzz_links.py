#!/usr/bin/env python3
"""Fuzz every UDP port of both processes while a mission flies, and check after every batch that
nothing was harmed.

Starts one stack (zagi-sitl + zagi-autopilot, lockstep, loopback only), uploads and starts the
mission (default ``examples/ten_minutes.plan``; it is restarted whenever it completes), then sends
``--packets`` datagrams in batches, spread over

- the autopilot's HIL port and GCS port, the SITL's world port and the SITL's own HIL socket
  (an ephemeral port, found in /proc),

of these kinds:

- ``random``: random bytes, 1-300 long;
- ``truncated``: a valid packet cut short;
- ``bitflip``: a valid packet with 1-8 bits flipped (the CRC then fails);
- ``bitflip_crc``: the same with the CRC repaired, so the parser hands garbage fields on;
- ``replay``: a datagram the stack sent (telemetry, truth, acknowledgements) sent back to it;
- ``hostile``: a valid message a ground station or SITL may send, every numeric field drawn from
  NaN, +-inf, +-FLT_MAX, +-1e30 and the integer extremes;
- ``flood``: 50 valid one-datagram messages (HEARTBEAT, PARAM_REQUEST_READ) from as many fresh
  source ports (one-shot peers).

After every batch: both processes alive; a HEARTBEAT within 3 s; the parameter list complete and
unchanged; the mission downloads item for item as uploaded; the aircraft armed, in mission mode
(or back to it once the mission completes) and at mission height. At the end the mission flown
to completion, then both processes stopped and their logs searched for tracebacks and internal
errors. Prints the verdict and one table (per port and kind: datagrams sent) in Markdown (progress
on standard error); ``--json`` for scripts.

Two ways to run it:

- open (the default, signing off): a well-formed message that changes the vehicle is obeyed, as
  the protocol says, whoever sends it -- a repaired bit flip that happens to be a valid
  MISSION_CLEAR_ALL clears the mission. So repaired bit flips and replays that decode to a
  message that writes (mission, mode, parameter, command, signing, HIL controls) are not sent
  (counted as ``skipped``), nor commands that take no parameter a value could be hostile in (RTL,
  mission start, hold, takeoff). Hostile-value writes are sent: they must be refused (their
  position, where a command takes one, is never "not given": a pause or an orbit "here" with
  every other field NaN is a well-formed command).
- ``--signing``: every process and the script's own client sign with a key; nothing is left out,
  and every unsigned write must be refused (SETUP_SIGNING included: the first open run found that
  a stranger's SETUP_SIGNING turned signing on and locked every ground station out; it is now
  refused unless the autopilot runs with ``--signing-key``).

Usage: ``python scripts/fuzz_links.py [--packets 1000000] [--signing] [--max-seconds 1800]
[--batch 20000] [--seed 1] [--instance 30] [--json]``. Exit status 0 when every check held.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import socket
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from contract.dialect import new_mavlink, parse_datagram, zagi                        # noqa: E402
from contract.signing import save_key                                  # noqa: E402
from contract.ports import AUTOPILOT_GCS_PORT, HIL_PORT, HOST, WORLD_PORT, port, vehicle_sysid   # noqa: E402
from groundstation.client import GcsClient, LinkError                  # noqa: E402
from groundstation.missionfile import read_mission                    # noqa: E402
from groundstation.stack import Stack, StackOptions                    # noqa: E402
from groundstation.world_client import WorldClient                     # noqa: E402

KINDS = ("random", "truncated", "bitflip", "bitflip_crc", "replay", "hostile", "flood")
FLT_MAX = 3.4028234663852886e38
HOSTILE_FLOATS = (math.nan, math.inf, -math.inf, FLT_MAX, -FLT_MAX, 1e30, -1e30)
_INT_LIMITS = {"int8_t": (-128, 127), "uint8_t": (1, 255), "int16_t": (-32768, 32767), "uint16_t": (1, 65535),
               "int32_t": (-2 ** 31, 2 ** 31 - 1), "uint32_t": (1, 2 ** 32 - 1),
               "int64_t": (-2 ** 63, 2 ** 63 - 1), "uint64_t": (1, 2 ** 64 - 1)}
#: messages sent with hostile values (what ground stations and the SITL send)
HOSTILE_TYPES = ("COMMAND_LONG", "COMMAND_INT", "PARAM_SET", "PARAM_REQUEST_READ", "MISSION_COUNT",
                 "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_SET_CURRENT",
                 "MISSION_ACK", "SET_MODE", "REQUEST_DATA_STREAM", "HEARTBEAT", "HIL_SENSOR", "HIL_GPS",
                 "HIL_ACTUATOR_CONTROLS", "ZAGI_AIR_DATA", "ZAGI_ATTITUDE_UNIT", "SET_POSITION_TARGET_GLOBAL_INT",
                 "SYSTEM_TIME", "TIMESYNC", "STATUSTEXT")
#: commands with no parameter that could be hostile: obeyed as they should be, so not sent
NO_PARAMETER = {zagi.MAV_CMD_NAV_RETURN_TO_LAUNCH, zagi.MAV_CMD_MISSION_START, zagi.MAV_CMD_NAV_LOITER_UNLIM,
                zagi.MAV_CMD_NAV_TAKEOFF}
#: messages that change the vehicle when well-formed (open runs do not send them from mutations)
WRITES = frozenset(getattr(zagi, "MAVLINK_MSG_ID_" + n) for n in (
    "MISSION_CLEAR_ALL", "MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_SET_CURRENT",
    "MISSION_WRITE_PARTIAL_LIST", "SET_MODE", "PARAM_SET", "COMMAND_LONG", "COMMAND_INT", "SETUP_SIGNING",
    "HIL_ACTUATOR_CONTROLS", "SET_POSITION_TARGET_GLOBAL_INT", "SET_POSITION_TARGET_LOCAL_NED",
    "SET_ATTITUDE_TARGET", "MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE", "SET_HOME_POSITION",
    "SET_GPS_GLOBAL_ORIGIN", "PARAM_EXT_SET"))
COMMANDS = sorted(c for c in zagi.enums["MAV_CMD"] if c not in NO_PARAMETER and c < 65536)


# -- the stack -----------------------------------------------------------------------------------------
def sitl_hil_port(pid: int, known: set[int]) -> int | None:
    """The SITL's ephemeral HIL port: the UDP socket of process ``pid`` not in ``known``."""
    inodes = set()
    try:
        for fd in os.listdir(f"/proc/{pid}/fd"):
            try:
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            m = re.fullmatch(r"socket:\[(\d+)\]", link)
            if m:
                inodes.add(m.group(1))
        lines = Path(f"/proc/{pid}/net/udp").read_text().splitlines()[1:]
    except OSError:
        return None
    for line in lines:
        f = line.split()
        if f[9] in inodes:
            p = int(f[1].split(":")[1], 16)
            if p not in known:
                return p
    return None


class Fuzzer:
    """Builds and sends the datagrams; counts them per (port name, kind)."""

    def __init__(self, rng: random.Random, ports: dict[str, int], open_run: bool = True, sysid: int = 1):
        self.rng = rng
        self.ports = ports
        self.sysid = sysid
        self.open_run = open_run
        self.mav = new_mavlink(255, 190)
        self._check = new_mavlink(0, 0)
        self.socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(8)]
        for s in self.socks:
            s.bind((HOST, 0))
            s.setblocking(False)
        self.sent = Counter()
        self.skipped = 0
        self.pool: list[bytes] = []          # valid packets (ours and the stack's) to mutate and replay
        self.replays: list[bytes] = []       # datagrams the stack sent

    def close(self):
        for s in self.socks:
            s.close()

    def remember(self, data: bytes, from_stack: bool = False) -> None:
        target = self.replays if from_stack else self.pool
        if len(target) < 4000:
            target.append(bytes(data))
        else:
            target[self.rng.randrange(len(target))] = bytes(data)

    def hostile_message(self):
        rng = self.rng
        name = rng.choice(HOSTILE_TYPES)
        cls = zagi.mavlink_map[getattr(zagi, "MAVLINK_MSG_ID_" + name)]
        values = []
        for fname, ftype, alen in zip(cls.fieldnames, cls.fieldtypes, cls.array_lengths):
            if fname == "target_system":
                v = rng.choice((0, 1))
            elif fname == "target_component":
                v = rng.choice((0, 1, 200))
            elif fname == "command":
                v = rng.choice(COMMANDS)
            elif fname == "mission_type":
                v = rng.choice((0, 255))
            elif self.open_run and ((name == "COMMAND_LONG" and fname in ("param5", "param6"))
                                    or (name == "COMMAND_INT" and fname in ("x", "y"))):
                # a position is never "not given" in an open run (NaN; 0 or INT32_MAX in
                # COMMAND_INT): a pause or an orbit "here" is a well-formed command, obeyed
                v = (rng.choice([f for f in HOSTILE_FLOATS if not math.isnan(f)]) if name == "COMMAND_LONG"
                     else rng.choice((-2 ** 31, 2 ** 30)))
            elif fname == "param_id":
                v = rng.choice((b"PID_H_P", b"EST_TYPE", b"CTRL_TYPE", b"FS_GCS_ENABLE", b"NAV_CRUISE_SPD",
                                bytes(rng.randrange(1, 256) for _ in range(16))))
            elif ftype == "char":
                v = bytes(rng.randrange(256) for _ in range(alen or 1))
            elif ftype in ("float", "double"):
                v = [rng.choice(HOSTILE_FLOATS) for _ in range(alen)] if alen else rng.choice(HOSTILE_FLOATS)
            else:
                lo, hi = _INT_LIMITS[ftype]
                pick = lambda: rng.choice((lo, hi, hi // 2 + 1))       # noqa: E731
                v = [pick() for _ in range(alen)] if alen else pick()
            values.append(v)
        msg = cls(*values)
        try:
            return msg.pack(self.mav)
        except Exception:                     # a value pymavlink cannot pack: skip it
            return None

    def _mutate(self, kind: str) -> bytes | None:
        rng = self.rng
        if kind == "random":
            return bytes(rng.randrange(256) for _ in range(rng.randint(1, 300)))
        if kind == "hostile":
            return self.hostile_message()
        if kind == "replay":
            return self._not_a_write(rng.choice(self.replays)) if self.replays else None
        if not self.pool:
            return None
        base = bytearray(rng.choice(self.pool))
        if kind == "truncated":
            return bytes(base[:rng.randrange(1, len(base))]) if len(base) > 1 else None
        for _ in range(rng.randint(1, 8)):
            i = rng.randrange(len(base))
            base[i] ^= 1 << rng.randrange(8)
        if kind == "bitflip_crc":
            return self._not_a_write(_repair_crc(base))
        return bytes(base)

    def _not_a_write(self, data):
        """``data``, or None in an open run if it decodes to a well-formed write (module docstring)."""
        if data is None or not self.open_run:
            return data
        if any(m.get_msgId() in WRITES for m in parse_datagram(self._check, data)):
            self.skipped += 1
            return None
        return data

    def send(self, n: int, pace_s: float, between=None) -> None:
        """``n`` datagrams of random kinds to random ports; ``pace_s`` of sleep and a call of
        ``between`` (the ground station's own heartbeat) per 200."""
        rng = self.rng
        names = list(self.ports)
        k = 0
        while k < n:
            # a flood is 50 datagrams: weighted so that every kind gets about as many datagrams
            kind = rng.choices(KINDS, weights=[50 if k != "flood" else 1 for k in KINDS])[0]
            name = rng.choice(names)
            addr = (HOST, self.ports[name])
            if kind == "flood":
                for _ in range(min(50, n - k)):
                    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                        msg = (self.mav.heartbeat_encode(6, 8, 0, 0, 4) if rng.random() < 0.5 else
                               self.mav.param_request_read_encode(self.sysid, 1, b"PID_H_P", -1))
                        try:
                            s.sendto(msg.pack(self.mav), addr)
                        except OSError:
                            pass
                    self.sent[(name, kind)] += 1
                    k += 1
                continue
            data = self._mutate(kind)
            if data is None:
                continue
            try:
                rng.choice(self.socks).sendto(data, addr)
            except OSError:
                pass
            self.sent[(name, kind)] += 1
            k += 1
            if k % 200 == 0:
                if between is not None:
                    between()
                if pace_s:
                    time.sleep(pace_s)


def _repair_crc(buf: bytearray) -> bytes | None:
    """Recompute the CRC of a (mutated) MAVLink 2 packet so that it parses; None if its id is unknown."""
    if len(buf) < 12 or buf[0] != 0xFD:
        return None
    plen = buf[1]
    msgid = buf[7] | buf[8] << 8 | buf[9] << 16
    cls = zagi.mavlink_map.get(msgid)
    end = 10 + plen
    if cls is None or len(buf) < end + 2:
        return None
    buf[2] &= ~zagi.MAVLINK_IFLAG_SIGNED & 0xFF          # not signed (the signature would not check)
    crc = zagi.x25crc(bytes(buf[1:end]))
    crc.accumulate(bytes([cls.crc_extra]))
    return bytes(buf[:end]) + bytes([crc.crc & 0xFF, crc.crc >> 8])


# -- the checks -------------------------------------------------------------------------------------------
class Checker:
    def __init__(self, client: GcsClient, world: WorldClient, items, fuzzer: Fuzzer):
        self.c = client
        self.world = world
        self.items = items
        self.fuzzer = fuzzer
        self.params = None
        self.completions = 0
        self._state = None
        self.failures: list[str] = []

    def pump(self, seconds: float):
        """Receive for ``seconds``; keep what the stack sent for replays; restart a completed mission."""
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            self._take(self.c.recv(0.05))

    def _take(self, msgs) -> None:
        for m in msgs:
            self.fuzzer.remember(m.get_msgbuf(), from_stack=True)
            if m.get_type() == "MISSION_CURRENT":
                if m.mission_state == 5 and self._state != 5:     # the moment it completes
                    self.completions += 1
                    self.c.command_ok(zagi.MAV_CMD_MISSION_START, 0, 0, what="mission restart")
                self._state = m.mission_state
        for m in self.world.poll():
            self.fuzzer.remember(m.get_msgbuf(), from_stack=True)

    def keep_alive(self):
        """A ground station's 1 Hz heartbeats go on while it fuzzes (else GCS loss, rightly)."""
        self._take(self.c.recv(0))

    def _retry(self, what, fn, tries=4):
        for k in range(tries):
            try:
                return fn()
            except LinkError as exc:
                if k == tries - 1:
                    raise LinkError(f"{what}: {exc}") from None
                self.pump(0.3)

    def check(self, stack: Stack) -> list[str]:
        bad = []
        dead = stack.dead()
        if dead:
            return [f"process exited: {', '.join(dead)}"]
        try:
            hb = self.c.wait(lambda m: m.get_type() == "HEARTBEAT", 3.0, "a HEARTBEAT")
            params = self._retry("parameter list", lambda: self.c.param_list(5.0))
            if self.params is None:
                self.params = params
            elif params != self.params:
                changed = sorted(k for k in set(params) | set(self.params) if params.get(k) != self.params.get(k))
                bad.append(f"parameters changed: {changed[:8]}")
            got = self._retry("mission download", lambda: self.c.download_mission())
            if [(i.command, i.x, i.y, i.z) for i in got] != [(i.command, i.x, i.y, i.z) for i in self.items]:
                bad.append(f"mission changed ({len(got)} items)")
            armed = bool(hb.base_mode & zagi.MAV_MODE_FLAG_SAFETY_ARMED)
            main_mode, sub_mode = (hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF
            if not armed:
                bad.append("disarmed")
            if (main_mode, sub_mode) != (4, 4):
                bad.append(f"not in mission mode (custom_mode 0x{hb.custom_mode:x})")
            st = self.world.state
            if st is not None:
                height = -st.position[2]
                if not 60.0 <= height <= 140.0:
                    bad.append(f"height {height:.0f} m")
        except LinkError as exc:
            bad.append(str(exc))
        return bad


def _summary(log: str) -> dict:
    """The exit summary a process printed with --json at the end of its log ({} if none)."""
    start = log.rfind("\n{")
    for text in (log[start + 1:] if start >= 0 else "", log[log.find("{"):] if log.startswith("{") else ""):
        try:
            return json.loads(text)
        except ValueError:
            continue
    return {}


def markdown(result: dict, fuzzer, signing: bool) -> str:
    """The run as the reliability page shows it: the verdict, datagrams per port and kind, and
    what the processes counted."""
    errors = result.get("log_errors", {})
    lines = [f"**{'Signing' if signing else 'Open'} run**: {result.get('sent', 0):,} datagrams in "
             f"{result.get('batches', 0)} batches, {result['wall_s']:.0f} s; "
             + ("every check held after every batch" if result["ok"] else "FAILURES") + "; "
             f"missions completed {result.get('missions_completed', 0)}; process exits "
             f"{'none' if not result.get('exited_early') else result['exited_early']}; tracebacks or internal "
             f"errors in the logs {sum(errors.values())}; "
             + ("nothing left out" if signing else f"{result.get('skipped_writes', 0):,} mutations and replays "
                "that decode to a well-formed write not sent") + "."]
    lines += [f"- {f}" for f in result["failures"]]
    if fuzzer:
        lines += ["", "| port | " + " | ".join(KINDS) + " | all |", "|---|" + "---|" * (len(KINDS) + 1)]
        for name in fuzzer.ports:
            row = [fuzzer.sent[(name, k)] for k in KINDS]
            lines.append(f"| {name} | " + " | ".join(str(v) for v in row) + f" | {sum(row)} |")
    said = []
    for name, counted in result["counted"].items():
        flat = {k: v for k, v in (counted.get("link", counted) if isinstance(counted.get("link"), dict)
                                 else counted).items() if isinstance(v, (int, float))}
        said.append(f"{name} -- " + ", ".join(f"{k} {v}" for k, v in flat.items()))
    if said:
        lines += ["", "What the processes counted (their exit summaries): " + "; ".join(said) + "."]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 epilog="Example: python scripts/fuzz_links.py --packets 1000000")
    ap.add_argument("--packets", type=int, default=100_000, help="datagrams in all (default 100000)")
    ap.add_argument("--batch", type=int, default=20_000, help="datagrams between two checks (default 20000)")
    ap.add_argument("--max-seconds", type=float, default=1800.0, help="stop fuzzing after this many wall seconds")
    ap.add_argument("--pace", type=float, default=0.004, help="sleep per 200 datagrams, s (default 0.004)")
    ap.add_argument("--mission", type=Path, default=ROOT / "examples" / "ten_minutes.plan")
    ap.add_argument("--signing", action="store_true",
                    help="run the stack and the script's client with MAVLink 2 signing; fuzz with everything")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--instance", type=int, default=30)
    ap.add_argument("--run-dir", type=Path, help="keep the stack's logs here (default: a temporary folder)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    say = lambda *a: print(*a, file=sys.stderr)        # progress: standard output is the result
    rng = random.Random(args.seed)
    items = read_mission(args.mission)
    tmp = None
    run_dir = args.run_dir
    if run_dir is None:
        tmp = tempfile.TemporaryDirectory()
        run_dir = Path(tmp.name)
    # --json: each process prints its exit summary (what it counted and dropped) into its log
    key = keyfile = None
    if args.signing:
        key = bytes(rng.randrange(256) for _ in range(32))
        run_dir.mkdir(parents=True, exist_ok=True)
        keyfile = run_dir / "signing.key"
        save_key(keyfile, key)
    options = StackOptions(instance=args.instance, seed=args.seed, extra_sitl=["--json"], extra_autopilot=["--json"],
                           signing_key=keyfile)
    stack = Stack(options, run_dir)
    client = world = fuzzer = None
    result = {"failures": []}
    t0 = time.monotonic()
    try:
        stack.start_autopilot()
        client = GcsClient(connect=(HOST, port(AUTOPILOT_GCS_PORT, args.instance)), signing_key=key)
        stack.start_sitl()
        client.wait_heartbeat(20)
        world = WorldClient(args.instance, signing_key=key)
        world.wait_heartbeat(10)
        client.upload_mission(items)
        client.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT", 30, "a position")
        client.arm(True)
        client.command_ok(zagi.MAV_CMD_MISSION_START, 0, 0, what="mission start")
        ports = {"autopilot HIL": port(HIL_PORT, args.instance), "autopilot GCS": port(AUTOPILOT_GCS_PORT, args.instance),
                 "SITL world": port(WORLD_PORT, args.instance)}
        sitl_pid = next(p.pid for p, _, name in stack.procs if name == "sitl")
        hil = sitl_hil_port(sitl_pid, set(ports.values()))
        if hil is not None:
            ports["SITL HIL"] = hil
        fuzzer = Fuzzer(rng, ports, open_run=not args.signing, sysid=vehicle_sysid(args.instance))
        # the pool of valid packets to mutate: what ground stations and the SITL send
        for _ in range(300):
            data = fuzzer.hostile_message()
            if data:
                fuzzer.remember(data)
        for msg in (client.mav.heartbeat_encode(6, 8, 0, 0, 4), client.mav.param_request_list_encode(client.target, 1),
                    client.mav.mission_request_list_encode(client.target, 1, 0)):
            fuzzer.remember(msg.pack(fuzzer.mav))
        checker = Checker(client, world, items, fuzzer)
        checker.pump(1.0)
        first = checker.check(stack)
        if first:
            raise LinkError(f"the stack was not healthy before fuzzing: {first}")
        sent = 0
        batch_no = 0
        while sent < args.packets and time.monotonic() - t0 < args.max_seconds:
            n = min(args.batch, args.packets - sent)
            fuzzer.send(n, args.pace, between=checker.keep_alive)
            sent += n
            batch_no += 1
            checker.pump(0.5)
            bad = checker.check(stack)
            say(f"fuzz_links: batch {batch_no}: {sent}/{args.packets} datagrams, "
                f"{time.monotonic() - t0:.0f} s, missions completed {checker.completions}: "
                + ("ok" if not bad else "; ".join(bad)))
            checker.failures += [f"batch {batch_no}: {b}" for b in bad]
            if stack.dead():
                break
        # the mission flown to the end
        if not stack.dead():
            done_before = checker.completions
            t_end = time.monotonic() + 600
            while checker.completions == done_before and time.monotonic() < t_end and not stack.dead():
                checker.pump(0.5)
            if checker.completions == done_before:
                checker.failures.append("the mission did not complete after the fuzzing")
        result.update(sent=sent, batches=batch_no, signing=args.signing, skipped_writes=fuzzer.skipped, missions_completed=checker.completions,
                      failures=checker.failures, ports=ports)
    except LinkError as exc:
        result["failures"].append(str(exc))
    finally:
        dead = stack.dead()
        for c in (client, world, fuzzer):
            if c is not None:
                c.close()
        stack.stop()
        logs = {name: (run_dir / f"{name}.log").read_text(errors="replace") for name in ("autopilot", "sitl")
                if (run_dir / f"{name}.log").exists()}
        if tmp is not None:
            tmp.cleanup()
    errors = {name: len(re.findall(r"Traceback|internal error", text)) for name, text in logs.items()}
    result["counted"] = {name: _summary(text) for name, text in logs.items()}
    result.update(exited_early=dead, log_errors=errors, wall_s=round(time.monotonic() - t0, 1),
                  by_port_kind={f"{p} / {k}": v for (p, k), v in sorted(fuzzer.sent.items())} if fuzzer else {})
    if dead:
        result["failures"].append(f"process exited during the run: {dead}")
    if any(errors.values()):
        result["failures"].append(f"tracebacks or internal errors in the logs: {errors}")
    ok = not result["failures"]
    result["ok"] = ok
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(markdown(result, fuzzer, args.signing))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
