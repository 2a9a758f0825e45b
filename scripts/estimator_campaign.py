#!/usr/bin/env python3
"""The campaign table over every fault scenario: each flown with the OKF, the PX4 EKF2-style
innovation gate, the book's RAKF and the RAKF-bank (EST_TYPE 0, 4, 3, 5), a few seeds each, and
the cross-track RMS, completion, detection and isolation per fault family.

Every scenario of ``scenarios/`` and ``scenarios/open/`` with a fault on its timeline is a
``zagi-gcs campaign`` (real stacks in lockstep, :func:`groundstation.campaign.run_campaign`) with
``--vary params.EST_TYPE=...`` over the seeds; the air-data FDI runs in every one (it is the
navigation core, not an EST_TYPE). A scenario's family is the unit its first fault breaks
(:data:`groundstation.campaign.FAMILIES`). Prints two Markdown tables -- per family, then per
scenario -- and, per family, whether the RAKF's cross-track RMS beats the gate's.

Usage: ``python scripts/estimator_campaign.py [--seeds 3] [--jobs 2] [--types 0,4,3,5]
[--only PATTERN] [--out DIR] [--json]``; ``--report DIR`` prints the tables of an earlier run's
folder without flying. Three seeds of the 22 fault scenarios take about 33 minutes on two cores.
"""

from __future__ import annotations

import argparse
import csv
import fnmatch
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from groundstation.campaign import CampaignError, aggregate, fault_family, family_table, run_campaign  # noqa: E402
from groundstation.scenario import ScenarioError, load_scenario  # noqa: E402

NAMES = {0: "OKF", 3: "RAKF (book)", 4: "gating (EKF2-style)", 5: "RAKF-bank"}


def fault_scenarios(pattern: str = "*") -> list[Path]:
    """The scenarios with a fault on their timeline (``scenarios/``, then ``scenarios/open/``)."""
    out = []
    for path in sorted((ROOT / "scenarios").glob("*.toml")) + sorted((ROOT / "scenarios" / "open").glob("*.toml")):
        if fnmatch.fnmatch(path.stem, pattern) and fault_family(load_scenario(path)) is not None:
            out.append(path)
    return out


def _f(v, p=2):
    return "—" if v is None else f"{v:.{p}f}"


def family_markdown(rows: list[dict]) -> str:
    head = ["family", "estimator", "scenarios", "runs", "completed", "xt RMS (m)", "detected", "named right",
            "false alarms"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        lines.append(f"| {r['family']} | {NAMES.get(r['EST_TYPE'], r['EST_TYPE'])} | {r['scenarios']} | {r['runs']} | "
                     f"{r['completed']} | {_f(r['crosstrack_rms_mean'])} | {r['detected']} | "
                     f"{_f(r['isolation_accuracy'])} | {r['false_alarms']} |")
    return "\n".join(lines)


#: cross-track RMS figures closer than this (relative) are the same: the estimator did not act
SAME = 0.02


def verdicts(rows: list[dict]) -> list[str]:
    """Per family: the RAKF's (3) and the RAKF-bank's (5) cross-track RMS against the gate's (4)."""
    by = {(r["family"], r["EST_TYPE"]): r["crosstrack_rms_mean"] for r in rows}
    out = []
    for fam in sorted({r["family"] for r in rows}):
        gate = by.get((fam, 4))
        for t in (3, 5):
            mine = by.get((fam, t))
            if gate is None or mine is None:
                continue
            if abs(mine - gate) <= SAME * max(abs(gate), 1e-9):
                word = "the same as"
            else:
                word = "better than" if mine < gate else "WORSE than"
            out.append(f"- {fam}: {NAMES[t]} {mine:.2f} m, {word} gating's {gate:.2f} m")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="seeds per scenario and estimator (default 3)")
    ap.add_argument("--jobs", type=int, default=2, help="stacks at a time (default 2)")
    ap.add_argument("--types", default="0,4,3,5", help="EST_TYPE values (default 0,4,3,5)")
    ap.add_argument("--only", default="*", help="fnmatch pattern on scenario names (default all)")
    ap.add_argument("--out", type=Path, help="campaign folder (default a temporary one)")
    ap.add_argument("--json", action="store_true", help="print the per-family and per-scenario rows as JSON")
    ap.add_argument("--report", type=Path, metavar="DIR", help="print the tables of an earlier --out folder; fly nothing")
    args = ap.parse_args(argv)
    try:
        types = [int(t) for t in args.types.split(",") if t]
    except ValueError:
        ap.error(f"--types must be comma-separated integers, got {args.types!r}")
    if not types or any(t not in NAMES for t in types):
        ap.error(f"--types: each one of {sorted(NAMES)}, got {args.types!r}")
    try:
        paths = fault_scenarios(args.only)
    except ScenarioError as exc:
        print(f"estimator_campaign: {exc}", file=sys.stderr)
        return 2
    if not paths:
        ap.error(f"--only {args.only!r} matches no fault scenario")
    if args.report:
        groups = read_groups(args.report, paths)
        if not groups:
            print(f"estimator_campaign: {args.report}: no scenario's runs.csv there", file=sys.stderr)
            return 2
        return print_tables(groups, args.json, args.report)
    out = args.out or Path(tempfile.mkdtemp(prefix="estimator-campaign-"))
    groups = []
    for i, path in enumerate(paths, 1):
        print(f"[{i}/{len(paths)}] {path.relative_to(ROOT)}", file=sys.stderr)
        try:
            summary = run_campaign(path, seeds=args.seeds, jobs=args.jobs, vary=[("params.EST_TYPE", types)],
                                   out=out / path.stem, progress=True)
        except CampaignError as exc:
            print(f"estimator_campaign: {path.name}: {exc}", file=sys.stderr)
            return 2
        fam = fault_family(load_scenario(path))
        groups += [{**g, "scenario": path.stem, "family": fam} for g in summary["table_rows"]]
    return print_tables(groups, args.json, out)


def _cell(v: str):
    if v == "":
        return None
    try:
        return int(v)
    except ValueError:
        try:
            return float(v)
        except ValueError:
            return v


def read_groups(folder: Path, paths: list[Path]) -> list[dict]:
    """The per-scenario groups of an earlier run, from its ``<scenario>/runs.csv`` files."""
    groups = []
    for path in paths:
        runs = folder / path.stem / "runs.csv"
        if not runs.is_file():
            continue
        with open(runs, newline="") as f:
            rows = [{k: _cell(v) for k, v in r.items()} for r in csv.DictReader(f)]
        fam = fault_family(load_scenario(path))
        groups += [{**g, "scenario": path.stem, "family": fam} for g in aggregate(rows, ["EST_TYPE"])]
    return groups


def print_tables(groups: list[dict], as_json: bool, out: Path) -> int:
    rows = family_table(groups)
    if as_json:
        print(json.dumps({"families": rows, "scenarios": groups}, indent=1, default=str))
        return 0
    print(family_markdown(rows))
    print()
    print("\n".join(verdicts(rows)))
    print()
    head = ["scenario", "estimator", "runs", "completed", "xt RMS (m)", "detected", "named right", "false alarms"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for g in groups:
        print(f"| {g['scenario']} | {NAMES.get(g['EST_TYPE'], g['EST_TYPE'])} | {g['runs']} | {g['completed']} | "
              f"{_f(g['crosstrack_rms_mean'])} | {g['detected']} | {_f(g['isolation_accuracy'])} | {g['false_alarms']} |")
    print(f"\nruns: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
