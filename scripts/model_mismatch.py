#!/usr/bin/env python3
"""Fly a mission with every pairing of the airframe the SITL flies and the model the autopilot
assumes (``zagi-run --airframe A --model M``), and tabulate what the mismatch costs.

Each flight is a real stack in lockstep (``zagi-run --json``); the figures are on ground truth:
completed or not, cross-track and altitude RMS, lowest height, and the fault reports the
estimator raised (``events.csv``: a report in a fault-free flight is a false alarm, here caused
by the model error alone).

Usage: ``python scripts/model_mismatch.py [--mission examples/square.plan] [--est-types 3,9]
[--airframes book,zagi-e1] [--instance 52] [--json]``. Prints a Markdown table (docs/model.md).
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from contract.states import WORLD_LANDED  # noqa: E402


def fly(airframe: str, model: str, mission: Path, est_type: int, instance: int, timeout: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        params = Path(tmp) / "p.parm"
        params.write_text(f"EST_TYPE {est_type}\n")
        cmd = [sys.executable, "-m", "groundstation.run", "--mission", str(mission), "--airframe", airframe,
               "--model", model, "--instance", str(instance), "--run-dir", str(run_dir), "--params", str(params),
               "--timeout", str(timeout), "--json"]
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
        summary = None
        for line in proc.stdout.splitlines():
            if line.startswith("{"):
                summary = json.loads(line)
        events = []
        if (run_dir / "events.csv").exists():
            with open(run_dir / "events.csv") as f:
                events = [r for r in csv.DictReader(f)]
        crash, h_min = None, float("inf")
        if (run_dir / "truth.csv").exists():
            with open(run_dir / "truth.csv") as f:
                for r in csv.DictReader(f):
                    h_min = min(h_min, -float(r["pd"]))
                    if crash is None and int(r["state"]) == WORLD_LANDED:
                        crash = float(r["t"])
        faults = [e for e in events if "fault detected" in e["text"] or "faulty, isolated" in e["text"]]
        # (zagi-run --json prints its summary for a failed flight too: "result" says which)
        done = bool(summary) and summary.get("result") == "complete"
        fig = (summary or {}).get("figures") or {}
        return {"est_type": est_type, "airframe": airframe, "model": model, "completed": done,
                "crosstrack_rms": fig.get("crosstrack_rms"), "altitude_rms": fig.get("altitude_rms"),
                "height_min": h_min if h_min < float("inf") else None, "crashed_at": crash,
                "fault_reports": len(faults), "first_report": faults[0]["text"] if faults else "",
                "error": None if done else ((summary or {}).get("error")
                                            or (proc.stderr.strip().splitlines() or ["?"])[-1])}


def table(rows) -> str:
    f = lambda v, d=2: "—" if v is None else f"{v:.{d}f}"
    out = ["| EST_TYPE | SITL flies | autopilot's model | completed | xt RMS (m) | alt RMS (m) | lowest height (m) | "
           "crashed at (s) | fault reports | first report |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['est_type']} | {r['airframe']} | {r['model']} | {'yes' if r['completed'] else 'no'} | "
                   f"{f(r['crosstrack_rms'])} | {f(r['altitude_rms'])} | {f(r['height_min'], 1)} | "
                   f"{f(r['crashed_at'], 1)} | {r['fault_reports']} | {r['first_report']} |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", type=Path, default=ROOT / "examples" / "square.plan")
    ap.add_argument("--airframes", default="book,zagi-e1", help="comma-separated airframe names (default book,zagi-e1)")
    ap.add_argument("--est-types", default="3,9",
                    help="EST_TYPEs to fly each pairing with (default 3,9: the RAKF, and the navigation filter alone)")
    ap.add_argument("--instance", type=int, default=52)
    ap.add_argument("--timeout", type=float, default=400.0, help="simulated seconds before a flight is given up")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    names = [a for a in args.airframes.split(",") if a]
    rows = []
    for est in (int(e) for e in args.est_types.split(",") if e):
        for airframe in names:
            for model in names:
                print(f"EST_TYPE {est}: flying {airframe} with the model {model} ...", file=sys.stderr)
                rows.append(fly(airframe, model, args.mission, est, args.instance, args.timeout))
    print(json.dumps(rows, indent=2) if args.json else table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
