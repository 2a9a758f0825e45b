#!/usr/bin/env python3
"""Closed-loop fault flights: each fault injected through the SITL's world endpoint in
the middle of a mission, flown with EST_TYPE 0 (OKF) and 3 (RAKF), against the fault-free run.
The cruise speed goes up by 2 m/s at 45 s in every run.

Real stacks in lockstep (``groundstation.runner``), out 600 m, across 150 m and back at 10 m/s, each
fault from 20 s after the mission start; figures on ground truth. The OKF runs are the
non-fault-tolerant baseline: the book's optimal filter with the Ch. 7 air-data FDI off
(FDI_ENABLE 0) -- with the FDI on, the air-data faults never reach any EST_TYPE. Prints a markdown table
(``--json`` for scripts). Usage: ``python scripts/closed_loop_faults.py [--instance N]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

MISSION = {"local": [[600, 0, 100], [600, 150, 100], [0, 150, 100]]}
ESTIMATED = ("airspeed", "pitch", "h")          # estimate-against-truth RMS after the fault
#: name -> (fault action, extra parameters)
FAULTS = {
    "none": (None, {}),
    "pitch bias 0.2 rad": ({"unit": "attitude", "axis": "pitch", "kind": "bias", "magnitude": 0.2}, {}),
    "TAS1 frozen": ({"unit": "airspeed", "instance": 1, "kind": "freeze"}, {}),
    "AoA1 +5 deg": ({"unit": "aoa", "instance": 1, "kind": "bias", "magnitude": 0.0873}, {}),
    # at 10 m/s a 30 % elevator cannot trim (0.51 rad needed, the limit is 0.3): 12 m/s, limit 0.45
    "elevator at 30 %": ({"unit": "servo", "instance": 0, "kind": "loe", "magnitude": 0.3},
                         {"NAV_CRUISE_SPD": 12.0, "CTRL_ELEV_LIM": 0.45}),
}


def scenario(fault: str, est_type: int):
    from groundstation.scenario import parse_scenario
    action, extra = FAULTS[fault]
    base = {"EST_TYPE": est_type, **({"FDI_ENABLE": 0} if est_type == 0 else {})}
    cruise = extra.get("NAV_CRUISE_SPD", 10.0)
    doc = {"name": f"{fault} EST_TYPE {est_type}", "params": {**base, **extra}, "mission": MISSION,
           "expect": [{"check": "mission_complete", "by": 200}]
           + [{"check": "estimate_rms", "state": s, "max": 1e9, "from": 20.0} for s in ESTIMATED],
           "timeout": 250,
           # a speed change after the fault: a frozen airspeed sensor shows only when the speed moves
           "timeline": [{"at": 45.0, "action": "param", "name": "NAV_CRUISE_SPD", "value": cruise + 2.0}]}
    if action:
        doc["timeline"].append({"at": 20.0, "action": "fault", "id": "f", **action})
    return parse_scenario(doc, "closed_loop", Path("."))


def fly(fault: str, est_type: int, instance: int, run_dir: Path, engine: str = "stack") -> dict:
    """One flight on a real stack on ``instance`` (or the batch engine: the same flight in one
    process, tests/test_batch.py)."""
    from groundstation.runner import run_scenario
    r = run_scenario(scenario(fault, est_type), run_dir, instance, progress=False, report=False, engine=engine)
    fig = r["figures"]
    est = {f"{s}_estimate_rms": c["measured"] for s, c in zip(ESTIMATED, r["checks"][1:])}
    return {"fault": fault, "EST_TYPE": est_type, "completed": r["complete_at"] is not None,
            "crosstrack_rms": fig.get("crosstrack_rms"), "altitude_rms": fig.get("altitude_rms"), **est,
            "error": r["error"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--instance", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for fault in FAULTS:
            for est in ((3,) if fault == "none" else (0, 3)):
                rows.append(fly(fault, est, args.instance, Path(tmp) / f"{len(rows)}"))
                if not args.json:
                    print(f"{fault}, EST_TYPE {est}: done", file=sys.stderr)
    if args.json:
        print(json.dumps(rows))
        return 0
    ref = rows[0]["crosstrack_rms"]
    print("| fault | EST_TYPE | completed | cross-track RMS (m) | / fault-free | altitude RMS (m) | "
          "airspeed estimate RMS (m/s) | pitch estimate RMS (rad) | h estimate RMS (m) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['fault']} | {r['EST_TYPE']} | {'yes' if r['completed'] else 'NO'} | {r['crosstrack_rms']:.2f} | "
              f"{r['crosstrack_rms'] / ref:.2f} | {r['altitude_rms']:.2f} | {r['airspeed_estimate_rms']:.3f} | "
              f"{r['pitch_estimate_rms']:.4f} | {r['h_estimate_rms']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
