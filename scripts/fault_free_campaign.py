#!/usr/bin/env python3
"""The fault-free campaign at the defaults: the 10-minute mission for SEEDS seeds each in calm
air, light and moderate turbulence and a 4 m/s wind, and SEEDS hand launches; prints, per
condition, the flights, flight hours, fault reports (STATUSTEXT and events.csv lines that report
a fault), those in the first 10 s after the mission start, and the cross-track RMS -- a Markdown
table (what the README and docs/estimation.md show), then the campaign's speed.

The same as ``zagi-gcs campaign scenarios/fault_free_ten_minutes.toml --seeds 20 --vary
sim.turbulence=none,light,moderate``, ``... --vary sim.wind=0:4:0`` and ``zagi-gcs campaign
scenarios/fault_free_hand_launch.toml --seeds 20``, in one table.

Usage: ``python scripts/fault_free_campaign.py [--seeds 20] [--jobs 2] [--engine batch|stack]
[--cluster ADDR] [--out DIR] [--json]`` (100 flights, 16 flight hours: about 10 minutes of two
cores with the batch engine).
"""

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from groundstation.campaign import parse_vary, run_campaign  # noqa: E402

TEN = ROOT / "scenarios" / "fault_free_ten_minutes.toml"
HAND = ROOT / "scenarios" / "fault_free_hand_launch.toml"
#: (condition, scenario, --vary)
CONDITIONS = [("calm", TEN, "sim.turbulence=none"), ("light turbulence", TEN, "sim.turbulence=light"),
              ("moderate turbulence", TEN, "sim.turbulence=moderate"), ("4 m/s wind", TEN, "sim.wind=0:4:0"),
              ("hand launch", HAND, None)]


def early_reports(run_dir: Path, start: float, within: float = 10.0) -> int:
    from groundstation.runner import read_events
    from groundstation.scenario import is_detection
    p = run_dir / "events.csv"
    if not p.exists():
        return 0
    return sum(1 for t, _, text in read_events(p) if is_detection(text) and start <= t <= start + within)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--engine", choices=("batch", "stack"), default="batch")
    ap.add_argument("--cluster", help="a Dask scheduler address, or 'local'")
    ap.add_argument("--out", type=Path, help="keep the campaigns' folders here (default: a temporary folder)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    rows, t0 = [], time.monotonic()
    sim = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        base = args.out or Path(tmp)
        for name, scenario, vary in CONDITIONS:
            out = base / name.replace(" ", "_").replace("/", "")
            s = run_campaign(scenario, seeds=args.seeds, jobs=args.jobs, vary=parse_vary([vary] if vary else []),
                             out=out, cluster=args.cluster, progress=not args.json, engine=args.engine)
            sim += s["sim_time"]
            import csv
            with open(out / "runs.csv") as f:
                runs = list(csv.DictReader(f))
            early = 0
            for r in runs:
                res = json.loads((Path(r["run_dir"]) / "result.json").read_text())
                early += early_reports(Path(r["run_dir"]), res.get("mission_start") or 0.0)
            g = s["table_rows"][0]
            rows.append({"condition": name, "flights": s["runs"], "flight_hours": s["sim_time"] / 3600,
                         "fault_reports": g["false_alarms"], "in_first_10_s": early, "completed": g["completed"],
                         "crosstrack_rms_mean": g["crosstrack_rms_mean"], "errors": s["errors"]})
    wall = time.monotonic() - t0
    summary = {"rows": rows, "flights": sum(r["flights"] for r in rows), "flight_hours": sim / 3600,
               "fault_reports": sum(r["fault_reports"] for r in rows), "wall_time": wall,
               "flight_hours_per_hour": sim / wall if wall > 0 else 0.0, "engine": args.engine}
    if args.json:
        print(json.dumps(summary, indent=1))
        return 0
    print("| conditions | flights | flight hours | completed | fault reports | in the first 10 s | cross-track RMS, m |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        xt = "--" if r["crosstrack_rms_mean"] is None else f"{r['crosstrack_rms_mean']:.2f}"
        print(f"| {r['condition']} | {r['flights']} | {r['flight_hours']:.1f} | {r['completed']} | "
              f"{r['fault_reports']} | {r['in_first_10_s']} | {xt} |")
    print(f"\n{summary['flights']} flights, {summary['flight_hours']:.1f} flight hours, "
          f"{summary['fault_reports']} fault reports ({args.engine} engine, {args.jobs} jobs: "
          f"{summary['flight_hours_per_hour']:.0f} flight hours per wall hour).")
    return 0


if __name__ == "__main__":
    sys.exit(main())
