#!/usr/bin/env python3
"""Fly every scenario of ``scenarios/`` once (its own seed, the batch engine) and print the
reference table of docs/scenarios.md: what each one is, the estimator it flies, whether it
passed, what each of its checks measured and the first fault report.

Usage: ``python scripts/scenario_table.py [--jobs 2] [--only PATTERN] [--runs-dir DIR]``
(about 4 minutes on two cores). Exit status 1 when a scenario fails its expectations.
"""

from __future__ import annotations

import argparse
import fnmatch
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from autopilot.params import ParamStore  # noqa: E402
from groundstation.campaign import fly_plan  # noqa: E402
from groundstation.scenario import ScenarioError, load_scenario  # noqa: E402

#: EST_TYPE -> the name the estimation reference gives it
ESTIMATORS = {0: "OKF", 1: "RKF, single MNSF", 2: "RKF, multiple MNSF", 3: "RAKF (the book's)",
              4: "innovation gating", 5: "RAKF-bank", 9: "navigation filter only"}


#: words a full stop follows inside a sentence
ABBREVIATIONS = ("Ch", "Chs", "Eq", "Eqs", "Sec", "Fig", "Figs", "e.g", "i.e", "cf", "vs")


def first_sentence(text: str) -> str:
    text = " ".join((text or "").split())
    start = 0
    while (end := text.find(". ", start)) >= 0:
        if not text[:end].endswith(ABBREVIATIONS):
            return text[:end + 1]
        start = end + 2
    return text


def cell(text: str) -> str:
    """Text for a Markdown table cell (a ``|`` of the text is not a column)."""
    return text.replace("|", "\\|").replace("\n", " ")


def measured(check: dict) -> str:
    """A check's label with what it measured (``-`` where nothing was: no detection)."""
    v = check.get("measured")
    value = "-" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))
    return f"{check['label']}: {value}" + ("" if check.get("passed") else " **(fail)**")


def row(path: Path, sc, result: dict) -> str:
    est = int(sc.params.get("EST_TYPE", ParamStore()["EST_TYPE"]))
    checks = "; ".join(measured(c) for c in result.get("checks", []))
    if result.get("error"):
        checks = f"error: {result['error']}"
    det = result.get("detections") or []
    report = f"{det[0]['t']:.1f} s: {det[0]['text']}" if det else "none"
    verdict = "pass" if result.get("passed") else "**FAIL**"
    return (f"| `{path.stem}` | {cell(first_sentence(sc.description))} | {ESTIMATORS.get(est, est)} | {verdict} | "
            f"{cell(checks)} | {cell(report)} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--only", default="*", help="fnmatch pattern on the scenario names (default all)")
    ap.add_argument("--runs-dir", type=Path, help="where the run folders go (default a temporary folder)")
    args = ap.parse_args(argv)
    paths = [p for p in sorted((ROOT / "scenarios").glob("*.toml")) if fnmatch.fnmatch(p.stem, args.only)]
    if not paths:
        print(f"scenario_table: --only {args.only!r} matches no scenario of scenarios/", file=sys.stderr)
        return 2
    try:
        scenarios = [load_scenario(p) for p in paths]
    except ScenarioError as exc:
        print(f"scenario_table: {exc}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        out = args.runs_dir or Path(tmp)
        results, _ = fly_plan([(p.stem, sc) for p, sc in zip(paths, scenarios)], out, jobs=args.jobs,
                              label="scenarios:")
    print("| scenario | what it is | estimator | result | checks: what each measured | first fault report |")
    print("|---|---|---|---|---|---|")
    for p, sc, res in zip(paths, scenarios, results):
        print(row(p, sc, res))
    failed = [p.stem for p, res in zip(paths, results) if not res.get("passed")]
    print(f"\n{len(paths) - len(failed)} of {len(paths)} scenarios pass"
          + (f"; failing: {', '.join(failed)}" if failed else "") + ". Times are seconds of simulation "
          "from the mission's start; each scenario flies its own seed.")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
