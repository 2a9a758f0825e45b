#!/usr/bin/env python3
"""Benchmark the whole stack: zagi-run flies the 10-minute mission (examples/ten_minutes.plan:
legs 300-900 m, 90 deg turns, 100 m, 10 m/s) in lockstep; prints simulated seconds per wall
second of the flight, and the flight figures on ground truth.

The figure is the best of ``--repeat`` flights (default 2): this machine's speed wanders by tens of
percent from minute to minute. The flight figures are those of the first flight (the flights
differ only in the moment the mission starts, which depends on the wall clock).

With ``--one-shot-peers N`` every flight runs twice, alternately: once quiet and once while N
fresh sockets each send one HEARTBEAT to the autopilot's GCS port, spread over the flight (a
flood of one-shot ground stations); it prints both figures and the slowdown.

Usage: ``python scripts/bench_stack.py [--wind 0,4,0 --turbulence light] [--repeat 2] [--instance 8]
[--one-shot-peers 1000] [--json]``.
Target (issue 3): >= 20x on this 2-core machine.
"""

import argparse
import json
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _one_shot_peers(n: int, addr, stop: threading.Event, spread_s: float = 20.0) -> None:
    """``n`` fresh sockets, one HEARTBEAT (MAV_TYPE_GCS) each, over ``spread_s`` wall seconds."""
    from contract.dialect import new_mavlink
    mav = new_mavlink(255, 190)
    data = mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav)
    for _ in range(n):
        if stop.wait(spread_s / n):
            return
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.sendto(data, addr)
            except OSError:
                pass


def _fly(args, flood: int) -> dict:
    from contract.ports import AUTOPILOT_GCS_PORT, HOST, port
    stop = threading.Event()
    th = None
    if flood:
        th = threading.Thread(target=_one_shot_peers, args=(flood, (HOST, port(AUTOPILOT_GCS_PORT, args.instance)),
                                                             stop), daemon=True)
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.Popen([sys.executable, "-m", "groundstation.run", "--mission", args.mission, "--instance",
                                 str(args.instance), "--run-dir", tmp, "--wind", args.wind, "--turbulence",
                                 args.turbulence, "--seed", str(args.seed), "--json"],
                                cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if th is not None:
            time.sleep(3.0)                # the stack is up and flying
            th.start()
        out, err = proc.communicate()
        stop.set()
    if proc.returncode != 0:
        print(out + err, file=sys.stderr)
        raise SystemExit(1)
    return json.loads(out.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", default=str(ROOT / "examples" / "ten_minutes.plan"))
    ap.add_argument("--instance", type=int, default=8)
    ap.add_argument("--wind", default="0,0,0")
    ap.add_argument("--turbulence", default="none")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=2, help="flights; the fastest is reported (default 2)")
    ap.add_argument("--one-shot-peers", type=int, default=0, metavar="N",
                    help="also fly each repeat with N one-shot HEARTBEAT senders and print the slowdown")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    runs, flooded = [], []
    for _ in range(args.repeat):
        runs.append(_fly(args, 0))
        if args.one_shot_peers:
            flooded.append(_fly(args, args.one_shot_peers))
    if flooded:
        quiet = max(r["realtime_factor"] for r in runs)
        loud = max(r["realtime_factor"] for r in flooded)
        res = {"quiet": quiet, "one_shot_peers": args.one_shot_peers, "with_peers": loud,
               "slowdown": 1.0 - loud / quiet, "quiet_runs": [r["realtime_factor"] for r in runs],
               "peer_runs": [r["realtime_factor"] for r in flooded]}
        if args.json:
            print(json.dumps(res, indent=2))
        else:
            print(f"stack, 10-minute mission, best of {args.repeat}: quiet {quiet:.1f}x; with {args.one_shot_peers} "
                  f"one-shot peers {loud:.1f}x: slowdown {100 * res['slowdown']:.1f} % (target <= 10 %)")
            print("  runs: quiet " + ", ".join(f"{v:.1f}" for v in res["quiet_runs"]) + "; with peers "
                  + ", ".join(f"{v:.1f}" for v in res["peer_runs"]))
        return 0
    summary = dict(runs[0])
    fastest = max(runs, key=lambda r: r["realtime_factor"])
    summary.update(sim_time=fastest["sim_time"], wall_time=fastest["wall_time"],
                   realtime_factor=fastest["realtime_factor"])
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    f = summary["figures"]
    print(f"stack in lockstep, 10-minute mission: {summary['sim_time']:.0f} s simulated in "
          f"{summary['wall_time']:.1f} s = {summary['realtime_factor']:.1f} sim s / wall s   (target >= 20)")
    print(f"on ground truth: cross-track RMS {f['crosstrack_rms']:.2f} m (max {f['crosstrack_max']:.1f}), "
          f"altitude RMS {f['altitude_rms']:.2f} m, airspeed error max {f['airspeed_err_max']:.2f} m/s "
          f"(RMS {f['airspeed_err_rms']:.2f}) on level legs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
