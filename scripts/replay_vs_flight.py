#!/usr/bin/env python3
"""A fault put into a recorded flight against the same fault flown: for each seed, the θ-bias
flight of ``scenarios/ch5_theta_bias.toml`` in turbulence (the fault flown), and the same flight
without the fault recorded with the estimator-replay profile, replayed with the fault injected at
the same time (``zagi-gcs replay --inject``). Prints, per seed, the channel each names and the
delay from the fault's onset to the report; the two delays should agree within 0.2 s.

Usage: ``python scripts/replay_vs_flight.py [--seeds 3] [--turbulence moderate] [--est-type 5]
[--magnitude RAD] [--json]`` (batch engine; about 15 s a seed).
"""

import argparse
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from groundstation.replay import compare  # noqa: E402
from groundstation.runner import read_events, run_scenario  # noqa: E402
from groundstation.scenario import load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "ch5_theta_bias.toml"


def first_report(run_dir: Path, onset: float):
    for t, _, text in read_events(run_dir / "events.csv"):
        if "fault detected" in text and t >= onset:
            return t, text
    return None, None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--turbulence", default="moderate")
    ap.add_argument("--est-type", type=int, default=5)
    ap.add_argument("--magnitude", type=float, help="the bias, rad (default: the scenario's 0.2)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for seed in range(args.seeds):
            over = {"sim.seed": seed, "sim.turbulence": args.turbulence, "params.EST_TYPE": args.est_type}
            sc = load_scenario(SCENARIO, over)
            fault = next(a for a in sc.timeline if a.kind == "fault")
            if args.magnitude is not None:
                fault.magnitude = args.magnitude
            flown = run_scenario(sc, tmp / f"flown{seed}", progress=False, report=False, engine="batch")
            onset = flown["mission_start"] + flown["faults"][fault.id]
            t_fly, text_fly = first_report(tmp / f"flown{seed}", onset)
            clean = load_scenario(SCENARIO, {**over, "params.SDLOG_PROFILE": 3})
            clean.timeline = [a for a in clean.timeline if a.kind != "fault"]
            base = run_scenario(clean, tmp / f"clean{seed}", progress=False, report=False, engine="batch")
            spec = (f"unit={fault.unit.name.lower()},kind={fault.fault_kind.name.lower()},axis={fault.axis},"
                    f"magnitude={fault.magnitude},"
                    f"at={flown['faults'][fault.id]:.6f}")
            cmp = compare(tmp / f"clean{seed}", [args.est_type], inject=[spec], jobs=1)
            row = cmp["table"][f"EST_TYPE{args.est_type}"]
            t_rep = row["first_report"]
            text_rep = next((text for t, text in row["reports"] if t == t_rep), None) if t_rep is not None else None
            d_fly = None if t_fly is None else t_fly - onset
            d_rep = None if t_rep is None else t_rep - cmp["fault_at"]
            rows.append({"seed": seed, "flown_delay": d_fly, "flown_report": text_fly, "replay_delay": d_rep,
                         "replay_report": text_rep, "difference": None if None in (d_fly, d_rep) else d_rep - d_fly,
                         "mission_start": (flown["mission_start"], base["mission_start"])})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"theta bias {SCENARIO.name}, turbulence {args.turbulence}, EST_TYPE {args.est_type}")
    print(f"{'seed':>4s} {'flown delay':>12s} {'replay delay':>13s} {'difference':>11s}  reports (flown | replay)")
    ok = True
    for r in rows:
        f = "-" if r["flown_delay"] is None else f"{r['flown_delay']:.2f} s"
        p = "-" if r["replay_delay"] is None else f"{r['replay_delay']:.2f} s"
        d = "-" if r["difference"] is None else f"{r['difference']:+.2f} s"
        ok = ok and r["difference"] is not None and abs(r["difference"]) <= 0.2
        print(f"{r['seed']:4d} {f:>12s} {p:>13s} {d:>11s}  {r['flown_report']} | {r['replay_report']}")
    print(f"target: every difference within 0.2 s -> {'met' if ok else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
