"""``zagi-run``: start zagi-sitl and zagi-autopilot together (like ArduPilot's sim_vehicle.py).

Without ``--mission`` it runs until Ctrl-C and prints how to connect QGroundControl. With
``--mission FILE`` (.plan, QGC WPL 110 or CSV) it uploads the mission, arms, takes off (ground
start) or starts airborne, flies it in lockstep and exits 0 when the mission completes, or 1
with the reason when it cannot. Every run writes into its own folder (runs/<UTC time>-<name>/):
the tlog and flight record of the autopilot, the ground truth of the SITL (truth.csv) and the
logs of both processes.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from contract.dialect import zagi
from contract.cmdline import home_arg, parse_args, triple_arg
from contract.geodesy import DEFAULT_HOME
from contract.modes import Mode
from contract.ports import AUTOPILOT_GCS_PORT, GCS_API_PORT, GCS_QGC_PORT, MAX_INSTANCE, port, vehicle_sysid
from contract.severity import SEV_CRITICAL
from contract.signing import key_file_arg
from contract.truthfile import read_truth

from .client import GcsClient, LinkError
from .missionfile import MissionFileError, read_mission
from .progress import reader_gone
from .stack import Stack, StackOptions
from .track import flight_figures


def build_parser():
    ap = argparse.ArgumentParser(prog="zagi-run", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="Examples:\n  zagi-run\n  zagi-run --mission examples/square.plan\n"
                                        "  zagi-run --mission m.plan --wind 0,4,0 --turbulence light --instance 3\n"
                                        "  zagi-run --count 3 --mission examples/square.plan   # three vehicles, one QGC")
    ap.add_argument("--mission", type=Path, metavar="FILE", help="fly this mission and exit when it completes")
    ap.add_argument("--instance", type=int, default=0, help="first instance N: its ports and system id 1+N (contract/ports.py), default 0")
    ap.add_argument("--count", type=int, default=1, metavar="K",
                    help="start K stacks, instances N..N+K-1 = systems N+1..N+K, all streaming to QGroundControl's "
                         "14550; with --mission each flies it (default 1)")
    ap.add_argument("--name", default=None, help="name of the run folder (default: the mission's name or 'run')")
    ap.add_argument("--run-dir", type=Path, help="run folder (default runs/<UTC time>-<name>)")
    ap.add_argument("--realtime", action="store_true", help="pace to the wall clock instead of lockstep")
    ap.add_argument("--speedup", type=float, default=1.0, help="with --realtime: N times the wall clock")
    ap.add_argument("--start", choices=("air", "ground"), default="air", help="airborne at trim or hand launch")
    ap.add_argument("--seed", type=int, default=0, help="seed of the SITL (default 0)")
    ap.add_argument("--airframe", default="book", help="the airframe the SITL flies: book, zagi-e1 or a .toml (default book)")
    ap.add_argument("--model", default=None,
                    help="the airframe model the autopilot assumes (its estimator and LQR): book, zagi-e1 or a "
                         ".toml (default: the --airframe flown; give another for a deliberate model mismatch)")
    ap.add_argument("--sensors", default="default", help="SITL sensor preset (default default)")
    ap.add_argument("--wind", type=triple_arg("--wind N,E,D"), default=(0.0, 0.0, 0.0), metavar="N,E,D",
                    help="steady wind towards north, east, down, m/s (default 0,0,0)")
    ap.add_argument("--home", type=home_arg, default=DEFAULT_HOME, metavar="LAT,LON,ALT",
                    help="home position, deg, deg, m MSL (default %s)" % ",".join(f"{v:g}" for v in DEFAULT_HOME))
    ap.add_argument("--turbulence", default="none", choices=("none", "light", "moderate"))
    ap.add_argument("--faults", type=Path, help="SITL fault file (docs/faults.md)")
    ap.add_argument("--params", type=Path, help="autopilot parameter file")
    ap.add_argument("--autopilot-type", choices=("generic", "px4"), default="px4")
    ap.add_argument("--signing-key", type=key_file_arg, metavar="FILE",
                    help="MAVLink 2 signing key file (64 hex digits or a passphrase) for the SITL, the autopilot "
                         "and zagi-run's own client; other ground stations need the same key to command")
    ap.add_argument("--json", action="store_true", help="print a JSON summary (times, flight figures) at the end")
    ap.add_argument("--timeout", type=float, default=3600.0,
                    help="give up when the mission has not completed after this many simulated seconds (default 3600)")
    return ap


#: how often (wall s) zagi-run reads what the stack sent while a mission flies
POLL_S = 0.01


def fly_mission(client: GcsClient, items, start: str, timeout: float, say=print) -> dict:
    """Upload, arm, start and wait for completion; raises LinkError with the reason.

    Returns the simulated and wall-clock duration of the flight (mission start to complete)."""
    from contract import mission as mi
    bar = {"last": -1}

    def progress(done, total):
        pct = int(100 * done / total)
        if pct // 10 != bar["last"]:
            bar["last"] = pct // 10
            say(f"zagi-run: mission upload {done}/{total}")

    client.upload_mission(items, progress)
    say(f"zagi-run: mission of {len(items)} items accepted")
    client.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT", 30, "a position estimate (GPS fix)")
    client.arm(True)
    say("zagi-run: armed")
    if start == "ground" and items[0].command != mi.NAV_TAKEOFF:
        client.set_mode(Mode.TAKEOFF)            # takeoff first, then the mission
        client.wait(lambda m: m.get_type() == "STATUSTEXT" and "takeoff complete" in m.text, 600,
                    "takeoff to complete")
    client.command_ok(zagi.MAV_CMD_MISSION_START, 0, 0, what="mission start")
    say("zagi-run: mission started")
    last = len(items) - 1
    t0 = None
    t_sim = None
    wall0 = time.monotonic()
    reported = set()
    while True:
        # in batches, 100 times a wall second: woken for every datagram (two thousand a second
        # at 30x), this process took a core from the lockstep pair 13 % of the time
        time.sleep(POLL_S)
        for m in client.recv(0):
            kind = m.get_type()
            if kind == "GLOBAL_POSITION_INT":
                t = t_sim = m.time_boot_ms * 1e-3
                t0 = t if t0 is None else t0
                if t - t0 > timeout:
                    raise LinkError(f"mission not complete after {timeout:g} simulated seconds "
                                    f"(at item {client.last.get('MISSION_CURRENT').seq if client.last.get('MISSION_CURRENT') else '?'})")
            elif kind == "MISSION_ITEM_REACHED" and m.seq not in reported:
                reported.add(m.seq)
                say(f"zagi-run: reached item {m.seq} of {last}")
            elif kind == "MISSION_CURRENT" and m.mission_state == 5:
                wall = time.monotonic() - wall0
                sim = (t_sim - t0) if t0 is not None else 0.0
                say(f"zagi-run: mission complete: {sim:.0f} s simulated in {wall:.1f} s "
                    f"({sim / wall if wall > 0 else 0:.1f}x real time)")
                return {"sim_time": sim, "wall_time": wall, "realtime_factor": sim / wall if wall > 0 else 0.0}
            elif kind == "STATUSTEXT" and m.severity <= SEV_CRITICAL:
                say(f"zagi-run: autopilot: {m.text}")
            elif kind == "HEARTBEAT" and not (m.base_mode & 128):
                raise LinkError("the autopilot disarmed during the mission")


def main(argv=None) -> int:
    args = parse_args(build_parser(), argv)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))   # stop the stack's processes too
    items = None
    if args.mission:
        try:
            items = read_mission(args.mission)
        except MissionFileError as exc:
            print(f"zagi-run: {exc}", file=sys.stderr)
            return 2
    name = args.name or (args.mission.stem if args.mission else "run")
    run_dir = args.run_dir or Path("runs") / f"{datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')}-{name}"
    run_dir.mkdir(parents=True, exist_ok=True)
    wind, home = args.wind, args.home
    if not 1 <= args.count <= 16 or args.instance + args.count - 1 > MAX_INSTANCE:
        print(f"zagi-run: --count {args.count} from --instance {args.instance}: give 1..16 stacks within "
              f"instances 0..{MAX_INSTANCE}", file=sys.stderr)
        return 2
    key_file, key = args.signing_key if args.signing_key is not None else (None, None)
    vehicles = []
    try:
        for k in range(args.count):
            n = args.instance + k
            folder = run_dir if args.count == 1 else run_dir / f"vehicle{vehicle_sysid(n)}"
            folder.mkdir(parents=True, exist_ok=True)
            options = StackOptions(instance=n, seed=args.seed + k, airframe=args.airframe, model=args.model,
                                   sensors=args.sensors,
                                   wind=wind, home=home, turbulence=args.turbulence, start=args.start,
                                   faults=args.faults,
                                   params=args.params, realtime=args.realtime, speedup=args.speedup,
                                   autopilot_type=args.autopilot_type, signing_key=key_file,
                                   state=folder / "state", truth=folder / "truth.csv")
            v = Vehicle(n, folder, Stack(options, folder))
            vehicles.append(v)
            v.stack.start_autopilot()
            # zagi-run's own client writes to the autopilot's port, leaving 14540 to MAVSDK / zagi-gcs
            v.client = GcsClient(connect=("127.0.0.1", port(AUTOPILOT_GCS_PORT, n)), signing_key=key)
            v.stack.start_sitl()
            print(f"zagi-run: SITL and autopilot started (instance {n}, system {vehicle_sysid(n)}); logs in {folder}")
            print(f"zagi-run: QGroundControl connects by itself (it listens on UDP {port(GCS_QGC_PORT, n)}); "
                  f"MAVSDK: udpin://0.0.0.0:{port(GCS_API_PORT, n)}; "
                  f"MAVProxy: --master=udpout:127.0.0.1:{port(AUTOPILOT_GCS_PORT, n)}")
        for v in vehicles:
            v.stack.wait_started(v.client)
        if items is None:
            print("zagi-run: running; Ctrl-C stops " + ("both" if args.count == 1 else f"all {args.count} stacks"))
            while not any(v.stack.dead() for v in vehicles):
                for v in vehicles:
                    v.client.recv(0.5 / len(vehicles))
            print("zagi-run: a process exited; see the logs", file=sys.stderr)
            return 1
        _fly_all(vehicles, items, args)
        failed = [v for v in vehicles if v.error]
        for v in vehicles:
            if v.error:
                dead = v.stack.dead()
                extra = f" ({', '.join(dead)} exited; see {v.folder})" if dead else ""
                print(f"zagi-run: {v.label}{v.error}{extra}", file=sys.stderr)
                continue
            v.stack.stop()                          # (the SITL's truth.csv is complete once it has stopped)
            v.figures = f = run_figures(v.folder, items, home, args.params)
            print(f"zagi-run: {v.label}on ground truth: cross-track RMS {f['crosstrack_rms']:.2f} m "
                  f"(max {f['crosstrack_max']:.1f} m), altitude RMS {f['altitude_rms']:.2f} m and "
                  f"airspeed error max {f['airspeed_err_max']:.2f} m/s on level legs")
            print(f"zagi-run: {v.label}done; tlog {v.folder / 'gcs.tlog'}, flight record {v.folder / 'flight.ulg'}, "
                  f"truth {v.folder / 'truth.csv'}")
        if args.json:
            runs = [{"system": vehicle_sysid(v.instance), "instance": v.instance, "run_dir": str(v.folder),
                     "result": "failed" if v.error else "complete", "error": v.error, **(v.times or {}),
                     "figures": v.figures} for v in vehicles]
            out = runs[0] if args.count == 1 else {"result": "failed" if failed else "complete", "vehicles": runs}
            print(json.dumps(out))
        return 1 if failed else 0
    except LinkError as exc:
        dead = [d for v in vehicles for d in v.stack.dead()]
        extra = f" ({', '.join(dead)} exited; see {run_dir})" if dead else ""
        print(f"zagi-run: {exc}{extra}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("zagi-run: stopped")
        return 130
    except BrokenPipeError:
        return reader_gone()                  # the stacks are stopped all the same (below)
    finally:
        for v in vehicles:
            if v.client:
                v.client.close()
            v.stack.stop()


def run_figures(folder: Path, items, home, params_file: Path | None = None) -> dict:
    """The flight figures of a finished run (:func:`groundstation.track.flight_figures`): the
    truth against the legs the executor flew, from the mission's start to its completion."""
    import math
    from autopilot import ParamStore
    from contract.flightlog import MODE_CODES, load_flight
    from .runner import read_events
    params = ParamStore()
    if params_file:
        params.load_file(params_file)
    flown = load_flight(folder)
    started = [t for t, m in zip(flown["t"].tolist(), flown["mode"].tolist()) if m == MODE_CODES["mission"]]
    done = next((t for t, _, text in read_events(folder / "events.csv") if text == "mission complete"), None)
    return flight_figures(read_truth(folder / "truth.csv"), items, home, flown,
                          cruise=params["NAV_CRUISE_SPD"], loiter_radius=params["NAV_LOITER_RAD"],
                          t_from=started[0] if started else math.inf, t_to=done)


@dataclass
class Vehicle:
    """One stack of a ``zagi-run --count K`` and what its flight gave."""
    instance: int
    folder: Path
    stack: Stack
    client: GcsClient | None = None
    label: str = ""
    times: dict | None = None
    figures: dict | None = None
    error: str | None = None
    reader_gone: bool = False         # stdout was closed under its flight (``zagi-run ... | head``)


def _fly_all(vehicles: list, items, args) -> None:
    """Fly the mission with every vehicle at once (a thread each: the clients only wait on sockets)."""
    many = len(vehicles) > 1

    def fly(v):
        v.label = f"vehicle {vehicle_sysid(v.instance)}: " if many else ""
        try:
            v.times = fly_mission(v.client, items, args.start, args.timeout,
                                  say=(lambda text, v=v: print(text.replace("zagi-run: ", f"zagi-run: {v.label}", 1))))
        except LinkError as exc:
            v.error = str(exc)
        except BrokenPipeError:
            v.reader_gone = True

    threads = [threading.Thread(target=fly, args=(v,), daemon=True) for v in vehicles]
    for t in threads:
        t.start()
    for t in threads:
        while t.is_alive():
            t.join(0.2)
    if any(v.reader_gone for v in vehicles):
        raise BrokenPipeError("stdout closed")    # main() ends quietly and stops every stack


if __name__ == "__main__":
    sys.exit(main())
