#!/usr/bin/env python3
"""Benchmark the whole stack: zagi-run flies the 10-minute mission (examples/ten_minutes.plan:
legs 300-900 m, 90 deg turns, 100 m, 10 m/s) in lockstep; prints simulated seconds per wall
second of the flight, and the flight figures on ground truth.

The figure is the best of ``--repeat`` flights (default 2): this machine's speed wanders by tens of
percent from minute to minute. The flight figures are those of the first flight (the flights
differ only in the moment the mission starts, which depends on the wall clock).

Usage: ``python scripts/bench_stack.py [--wind 0,4,0 --turbulence light] [--repeat 2] [--instance 8] [--json]``.
Target (issue 3): >= 20x on this 2-core machine.
"""

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", default=str(ROOT / "examples" / "ten_minutes.plan"))
    ap.add_argument("--instance", type=int, default=8)
    ap.add_argument("--wind", default="0,0,0")
    ap.add_argument("--turbulence", default="none")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=2, help="flights; the fastest is reported (default 2)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    runs = []
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as tmp:
            p = subprocess.run([sys.executable, "-m", "groundstation.run", "--mission", args.mission, "--instance",
                                str(args.instance), "--run-dir", tmp, "--wind", args.wind, "--turbulence",
                                args.turbulence, "--seed", str(args.seed), "--json"],
                               cwd=ROOT, capture_output=True, text=True)
        if p.returncode != 0:
            print(p.stdout + p.stderr, file=sys.stderr)
            return 1
        runs.append(json.loads(p.stdout.strip().splitlines()[-1]))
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
