#!/usr/bin/env python3
"""How a campaign scales: the same RUNS-run campaign on a Dask LocalCluster of 1 and of 2 workers
(and on local worker processes), alternating; prints the wall time of each, the flight hours per
wall hour and the 2-worker speed-up (target: >= 1.6x on this 2-core machine).

Usage: ``python scripts/bench_campaign.py [--runs 20] [--scenario scenarios/baseline.toml]
[--repeat 1] [--json] [--markdown]`` (needs ``pip install .[cluster]``).
"""

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from groundstation.campaign import run_campaign  # noqa: E402


def one(scenario: Path, runs: int, jobs: int, cluster: str | None) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.monotonic()
        s = run_campaign(scenario, seeds=runs, jobs=jobs, out=Path(tmp) / "c", cluster=cluster, progress=False)
        wall = time.monotonic() - t0
    return {"jobs": jobs, "cluster": cluster, "wall": wall, "sim": s["sim_time"], "errors": s["errors"],
            "flight_hours_per_hour": s["sim_time"] / wall}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "baseline.toml")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args(argv)
    best: dict = {}
    for _ in range(args.repeat):
        for label, jobs, cluster in (("Dask, 1 worker", 1, "local"), ("Dask, 2 workers", 2, "local"),
                                     ("local processes, 2", 2, None)):
            r = one(args.scenario, args.runs, jobs, cluster)
            if label not in best or r["wall"] < best[label]["wall"]:
                best[label] = r
    speedup = best["Dask, 1 worker"]["wall"] / best["Dask, 2 workers"]["wall"]
    if args.json:
        print(json.dumps({"runs": args.runs, "scenario": str(args.scenario), "best": best, "speedup": speedup},
                         indent=1))
        return 0
    if args.markdown:
        print(f"| {args.runs} runs of {args.scenario.name} | wall s | flight hours per wall hour |")
        print("|---|---|---|")
        for label, r in best.items():
            print(f"| {label} | {r['wall']:.1f} | {r['flight_hours_per_hour']:.0f} |")
        print(f"\n2 Dask workers against 1: {speedup:.2f}x (target 1.6x).")
        return 0
    for label, r in best.items():
        print(f"{label:20s} {r['wall']:7.1f} s  {r['flight_hours_per_hour']:6.0f} flight h / h  errors {r['errors']}")
    print(f"2 Dask workers against 1: {speedup:.2f}x (target >= 1.6)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
