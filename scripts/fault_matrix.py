#!/usr/bin/env python3
"""Sweep every fault kind on every channel (and every actuator) for OKF, RKF-multiple, RAKF and
the innovation-gating baseline on the book's linear model; print one table.

Rows: bias, drift, noise increment, zero output, freeze, scale and spikes (§3.12) on each of the
nine measured states; loss of effectiveness to 50 % and 10 %, and stuck, on each input column,
with every input driven by doublets (``--profile book`` keeps the book's constant u, under which
the column "obs. under book u" says which actuator rows cannot be seen). Figures per row and
filter, means over the seeds: error ratio (fault window / fault-free window, worst state; zero and
freeze rows judged on the other states, as Table 5.7), the same against the OKF's, how many seeds
detected, the delay, verdict % and channel % of the alarms, the false-alarm rate of fault-free
steps. See :mod:`zagi_lab.fault_matrix`.

Usage: ``python scripts/fault_matrix.py [--seeds 20] [--jobs 2] [--rows PATTERN] [--profile varying|book]
[--size 1] [--json] [--out FILE]``; ``--closed-loop [--seeds 5] [--estimators 0,4,3,5] [--cluster ADDR]``
flies the closed-loop matrix on the SITL instead (:mod:`zagi_lab.closed_loop`); ``--size 0.5`` halves every fault (5-sigma biases, effectiveness
to 75 %), ``--size 1.5`` makes them half as large again. 20 seeds of the RAKF-bank alone take about 15 minutes on two cores.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from groundstation.progress import ProgressBar  # noqa: E402
from zagi_lab import fault_matrix as fm  # noqa: E402


def closed_loop(args) -> int:
    """``--closed-loop``: every fault kind on every channel of the SITL, flown (zagi_lab.closed_loop)."""
    from datetime import datetime, timezone
    from groundstation.campaign import fly_plan
    from zagi_lab import closed_loop as cl
    ests = [int(e) for e in args.estimators.split(",") if e]
    rows = [r for r in cl.rows() if fnmatch.fnmatch(r.name, args.rows)]
    if not rows:
        print(f"fault_matrix: --rows {args.rows!r} matches no row of the closed-loop matrix "
              "(names look like 'gyro p bias', 'left elevon stuck', 'motor off')", file=sys.stderr)
        return 2
    if args.resume and args.runs_dir is None:
        print("fault_matrix: --resume needs --runs-dir, the folder of the runs to read back", file=sys.stderr)
        return 2
    out = args.runs_dir or Path("runs") / f"closed-loop-{datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')}"
    plan, meta = [], []
    for r in rows:
        for e in ests:
            for seed in range(args.seeds):
                label = f"{r.name.replace(' ', '_').replace('%', 'pc')}-EST{e}-seed{seed}"
                plan.append((label, cl.scenario(r, seed, e)))
                meta.append((r, e))
    results, mode = fly_plan(plan, out, jobs=args.jobs, cluster=args.cluster, label="closed-loop matrix:",
                             progress=not args.json, resume=args.resume)
    outcomes = []
    for (label, _), (r, e), res in zip(plan, meta, results):
        o = cl.outcome(r, res, Path(res["run_dir"]))
        o["est"] = e
        outcomes.append(o)
    summary = cl.summarise(outcomes)
    text = (cl.table(summary, ests) + "\n\n" + cl.scorecard(summary, ests)
            + f"\n\n{len(plan)} runs ({len(rows)} rows x {len(ests)} estimators x {args.seeds} seeds).")
    print(f"fault_matrix: {mode}; run folders in {out}", file=sys.stderr)
    if 5 in ests:
        miss = cl.misses(summary, 5)
        text += "\n\nRows where the default estimator misses a target:\n" + (
            "\n".join(f"- {m}" for m in miss) if miss else "- none")
    if args.out:
        args.out.write_text(text + "\n")
    print(json.dumps(summary, indent=1, default=str) if args.json else text)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="seeds per row and filter (default 20)")
    ap.add_argument("--jobs", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--rows", default="*", help="fnmatch pattern on row names, e.g. 'sensor:theta:*' (default all)")
    ap.add_argument("--filters", default=",".join(fm.FILTERS + (fm.ORACLE,)),
                    help=f"comma-separated (default {','.join(fm.FILTERS + (fm.ORACLE,))}: the oracle, the bound "
                         "no filter can pass, sets the sensor rows' target where it is above 2x)")
    ap.add_argument("--profile", choices=("varying", "book"), default="varying", help="input signal (default varying)")
    ap.add_argument("--size", type=float, default=1.0,
                    help="scale every fault's size: sigmas x SIZE, a scale factor 1 + 2 SIZE, an effectiveness "
                         "loss of 50 %% x SIZE (default 1)")
    ap.add_argument("--json", action="store_true", help="print the per-row summary as JSON")
    ap.add_argument("--out", type=Path, help="also write the Markdown table to this file")
    ap.add_argument("--scorecard", action="store_true",
                    help="print only the scorecard and the default's shortfalls (what the README shows)")
    ap.add_argument("--closed-loop", action="store_true",
                    help="fly every fault kind on every channel of the SITL instead (batch engine; --seeds default 5)")
    ap.add_argument("--estimators", default="0,4,3,5", help="with --closed-loop: EST_TYPEs side by side (default 0,4,3,5)")
    ap.add_argument("--cluster", help="with --closed-loop: a Dask scheduler address, or 'local'")
    ap.add_argument("--resume", action="store_true",
                    help="with --closed-loop --runs-dir: runs already flown there (same scenario, seed and "
                         "parameters, no error) are read back, not flown again")
    ap.add_argument("--runs-dir", type=Path, help="with --closed-loop: where the run folders go (default runs/closed-loop-<time>)")
    args = ap.parse_args(argv)
    if args.closed_loop:
        if args.seeds == 20 and "--seeds" not in (argv or sys.argv):
            args.seeds = 5
        return closed_loop(args)
    if args.seeds < 1:
        ap.error("--seeds must be >= 1")
    if not 0 < args.size <= 10:
        ap.error(f"--size must be in (0, 10], got {args.size}")
    filters = tuple(f for f in args.filters.split(",") if f)
    unknown = [f for f in filters if f not in ("okf", "rkf_single", "rkf_multiple", "rakf", "rakf_bank", "gating",
                                               "q_adaptive", fm.ORACLE)]
    if unknown:
        ap.error(f"unknown filter {unknown[0]!r}")
    rows = [r for r in fm.rows() if fnmatch.fnmatch(r.name, args.rows)]
    if not rows:
        ap.error(f"--rows {args.rows!r} matches no row (names look like sensor:theta:bias, actuator:aileron:loe90)")
    bar = ProgressBar(len(rows) * len(filters) * args.seeds, label="fault matrix", unit="runs", stream=sys.stderr)
    results = fm.sweep(rows, filters, range(args.seeds), args.profile, args.jobs, progress=lambda i, n: bar.update(i),
                       size=args.size)
    bar.close()
    summary = fm.summarise(results)
    text = ("" if args.scorecard else fm.table(summary, filters) + "\n\n") + fm.scorecard(summary, filters)
    if "rakf_bank" in filters:
        short = fm.shortfalls(summary, "rakf_bank")
        text += "\n\nRows where the default estimator (rakf_bank) misses a target:\n" + (
            "\n".join(f"- {line}" for line in short) if short else "- none")
    if args.out:
        args.out.write_text(text + "\n")
    print(json.dumps(summary, indent=1) if args.json else text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
