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
import time
from datetime import datetime, timezone
from pathlib import Path

from contract.dialect import zagi
from contract.geodesy import DEFAULT_HOME
from contract.modes import Mode
from contract.ports import AUTOPILOT_GCS_PORT, GCS_API_PORT, GCS_QGC_PORT, port
from contract.severity import SEV_CRITICAL
from contract.signing import key_file_arg

from .client import GcsClient, LinkError
from .missionfile import MissionFileError, read_mission
from .stack import Stack, StackOptions
from .track import flight_figures, mission_polyline, read_truth
from .world_client import TruthRecorder, WorldClient


def build_parser():
    ap = argparse.ArgumentParser(prog="zagi-run", description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="Examples:\n  zagi-run\n  zagi-run --mission examples/square.plan\n"
                                        "  zagi-run --mission m.plan --wind 0,4,0 --turbulence light --instance 3")
    ap.add_argument("--mission", type=Path, metavar="FILE", help="fly this mission and exit when it completes")
    ap.add_argument("--instance", type=int, default=0, help="first instance N: its ports and system id 1+N (contract/ports.py), default 0")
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
    ap.add_argument("--wind", default="0,0,0", metavar="N,E,D", help="steady wind, m/s (default 0,0,0)")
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


def fly_mission(client: GcsClient, items, start: str, timeout: float, say=print, world=None, recorder=None) -> dict:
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
        if world is not None:
            msgs = world.poll()
            if recorder is not None:
                recorder.feed(msgs)
        for m in client.recv(0.05):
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
    args = build_parser().parse_args(argv)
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
    try:
        wind = tuple(float(v) for v in args.wind.split(","))
        if len(wind) != 3:
            raise ValueError
    except ValueError:
        print(f"zagi-run: --wind {args.wind!r}: give three numbers N,E,D in m/s", file=sys.stderr)
        return 2
    key_file, key = args.signing_key if args.signing_key is not None else (None, None)
    options = StackOptions(instance=args.instance, seed=args.seed, airframe=args.airframe, model=args.model,
                           sensors=args.sensors,
                           wind=wind, turbulence=args.turbulence, start=args.start, faults=args.faults,
                           params=args.params, realtime=args.realtime, speedup=args.speedup,
                           autopilot_type=args.autopilot_type, signing_key=key_file,
                           state=run_dir / "state")
    stack = Stack(options, run_dir)
    client = world = recorder = None
    try:
        stack.start_autopilot()
        # zagi-run's own client writes to the autopilot's port, leaving 14540 to MAVSDK / zagi-gcs
        client = GcsClient(connect=("127.0.0.1", port(AUTOPILOT_GCS_PORT, args.instance)), signing_key=key)
        stack.start_sitl()
        print(f"zagi-run: SITL and autopilot started (instance {args.instance}); logs in {run_dir}")
        print(f"zagi-run: QGroundControl connects by itself (it listens on UDP {port(GCS_QGC_PORT, args.instance)}); "
              f"MAVSDK: udpin://0.0.0.0:{port(GCS_API_PORT, args.instance)}; "
              f"MAVProxy: --master=udpout:127.0.0.1:{port(AUTOPILOT_GCS_PORT, args.instance)}")
        client.wait_heartbeat(15)
        world = WorldClient(args.instance, signing_key=key)
        world.keepalive()
        recorder = TruthRecorder(run_dir / "truth.csv")
        if items is None:
            print("zagi-run: running; Ctrl-C stops both")
            while not stack.dead():
                client.recv(0.5)
            print("zagi-run: a process exited; see the logs", file=sys.stderr)
            return 1
        times = fly_mission(client, items, args.start, args.timeout, world=world, recorder=recorder)
        recorder.close()
        recorder = None
        figures = flight_figures(read_truth(run_dir / "truth.csv"), mission_polyline(items, DEFAULT_HOME))
        print(f"zagi-run: on ground truth: cross-track RMS {figures['crosstrack_rms']:.2f} m "
              f"(max {figures['crosstrack_max']:.1f} m), altitude RMS {figures['altitude_rms']:.2f} m and "
              f"airspeed error max {figures['airspeed_err_max']:.2f} m/s on level legs")
        print(f"zagi-run: done; tlog {run_dir / 'gcs.tlog'}, flight record {run_dir / 'flight.csv'}, "
              f"truth {run_dir / 'truth.csv'}")
        if args.json:
            print(json.dumps({"result": "complete", "run_dir": str(run_dir), **times, "figures": figures}))
        return 0
    except LinkError as exc:
        dead = stack.dead()
        extra = f" ({', '.join(dead)} exited; see {run_dir})" if dead else ""
        print(f"zagi-run: {exc}{extra}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("zagi-run: stopped")
        return 130
    finally:
        for c in (client, world, recorder):
            if c:
                c.close()
        stack.stop()


if __name__ == "__main__":
    sys.exit(main())
