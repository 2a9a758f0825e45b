#!/usr/bin/env python3
"""The control loops' flight figures: the 10-minute mission (``scenarios/fault_free_ten_minutes.toml``,
the waypoints of ``examples/ten_minutes.plan``) flown through the whole stack at the defaults, in
calm air and in a 4 m/s wind with light turbulence, measured on ground truth; prints a Markdown
table (what docs/control.md shows).

Per condition: the cross-track RMS and maximum over the mission, the altitude RMS and the
airspeed error (maximum and RMS) on the level legs -- the scenario checks' own figures
(:mod:`groundstation.scenario`).

Usage: ``python scripts/flight_figures.py [--seed 0] [--instance 40] [--engine stack|batch] [--json]``
(two flights: about a minute on two cores).
"""

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from contract.datafile import tomllib  # noqa: E402
from groundstation.runner import ENGINES, run_scenario  # noqa: E402
from groundstation.scenario import parse_scenario  # noqa: E402

SCENARIO = ROOT / "scenarios" / "fault_free_ten_minutes.toml"
#: (what the table calls it, the scenario's [sim] changes)
CONDITIONS = [("calm air", {}), ("4 m/s wind (0, 4, 0 NED), light turbulence", {"wind": [0.0, 4.0, 0.0],
                                                                              "turbulence": "light"})]


def fly(sim: dict, seed: int, instance: int, engine: str, out: Path) -> dict:
    doc = tomllib.loads(SCENARIO.read_text())
    doc["sim"] = {**doc.get("sim", {}), **sim, "seed": seed}
    sc = parse_scenario(doc, doc["name"], SCENARIO.parent)
    return run_scenario(sc, out, instance=instance, progress=False, report=False, engine=engine)


def markdown(rows: list) -> str:
    lines = ["| conditions | cross-track RMS (max) | altitude RMS, level legs | airspeed error, level legs |",
             "|---|---|---|---|"]
    for name, res in rows:
        f = res.get("figures") or {}
        if res.get("error") or not f:
            lines.append(f"| {name} | not flown: {res.get('error') or 'no figures'} | | |")
            continue
        lines.append(f"| {name} | {f['crosstrack_rms']:.2f} m ({f['crosstrack_max']:.1f} m) | "
                     f"{f['altitude_rms']:.2f} m | max {f['airspeed_err_max']:.2f} m/s, "
                     f"RMS {f['airspeed_err_rms']:.2f} m/s |")
    done = all(r.get("complete_at") for _, r in rows)
    lines += ["", f"Seed {rows[0][1].get('seed', 0)}, the {rows[0][1].get('engine')} engine; "
                  + ("each mission completed." if done else "NOT every mission completed.")]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 epilog="Example: python scripts/flight_figures.py --json")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--instance", type=int, default=40, help="the stack's port block (default 40)")
    ap.add_argument("--engine", choices=ENGINES, default="stack", help="stack: the real processes (default)")
    ap.add_argument("--json", action="store_true", help="the figures as JSON instead of the table")
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, (name, sim) in enumerate(CONDITIONS):
            print(f"flying: {name}", file=sys.stderr, flush=True)
            rows.append((name, fly(sim, args.seed, args.instance, args.engine, Path(tmp) / str(k))))
    if args.json:
        print(json.dumps({name: {"figures": r.get("figures"), "complete_at": r.get("complete_at"),
                                 "error": r.get("error")} for name, r in rows}, indent=2))
    else:
        print(markdown(rows))
    return 0 if all(r.get("complete_at") and not r.get("error") for _, r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
