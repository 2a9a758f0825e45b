#!/usr/bin/env python3
"""Mission upload through a lossy link: 20 uploads of a 20-item mission at each loss level.

Starts one zagi-autopilot (no SITL is needed for the mission protocol), puts a seeded loopback
proxy that drops ``loss`` of the datagrams *each way* between it and zagi-gcs's client, and uploads
a 20-item mission ``--uploads`` times per level, alternating two missions so that each success is
visible. After every upload a direct client downloads the mission: a success must have replaced
it item for item, a failure must have left the previous one intact. Prints, per level: uploads
completed, mean and max time, failures, and whether every failure kept the previous mission: a
Markdown table on standard output (progress on standard error).

Targets: 100 % at 10 % loss within 15 s each, >= 95 % at 30 %, >= 50 % at 50 %.

Usage: ``python scripts/mission_loss.py [--levels 0.1,0.3,0.5] [--uploads 20] [--items 20]
[--instance 31] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from contract import geodesy                                           # noqa: E402
from contract import mission as mi                                     # noqa: E402
from contract.geodesy import DEFAULT_HOME                              # noqa: E402
from contract.ports import AUTOPILOT_GCS_PORT, HOST, port              # noqa: E402
from groundstation.client import GcsClient, LinkError                  # noqa: E402
from groundstation.stack import Stack, StackOptions                    # noqa: E402
from zagi_lab.lossy_proxy import LossyProxy                            # noqa: E402

TARGETS = {0.1: (1.00, 15.0), 0.3: (0.95, None), 0.5: (0.50, None)}


def mission(n: int, alt: float) -> list:
    items = []
    for k in range(n):
        lat, lon, _ = geodesy.ned_to_geodetic(200.0 * (k % 4 in (1, 2)), 200.0 * (k % 4 >= 2), 0.0, DEFAULT_HOME)
        items.append(mi.MissionItem(k, mi.FRAME_GLOBAL_RELATIVE_ALT, mi.NAV_WAYPOINT, x=int(lat * 1e7),
                                    y=int(lon * 1e7), z=alt + k))
    return items


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", default="0.1,0.3,0.5", help="loss each way, comma-separated (default 0.1,0.3,0.5)")
    ap.add_argument("--uploads", type=int, default=20)
    ap.add_argument("--items", type=int, default=20)
    ap.add_argument("--instance", type=int, default=31)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    levels = [float(v) for v in args.levels.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        stack = Stack(StackOptions(instance=args.instance), Path(tmp))
        direct = None
        try:
            stack.start_autopilot()
            direct = GcsClient(connect=(HOST, port(AUTOPILOT_GCS_PORT, args.instance)))
            direct.wait_heartbeat(20)
            if stack.dead():
                print(f"mission_loss: the autopilot did not start (instance {args.instance} in use? try --instance N)",
                      file=sys.stderr)
                return 2
            missions = (mission(args.items, 100.0), mission(args.items, 150.0))
            direct.upload_mission(missions[0])
            on_vehicle = missions[0]
            for level in levels:
                times, failures, kept = [], [], True
                for k in range(args.uploads):
                    new = missions[1] if on_vehicle is missions[0] else missions[0]
                    proxy = LossyProxy((HOST, port(AUTOPILOT_GCS_PORT, args.instance)), level, seed=1000 * k + 7)
                    lossy = GcsClient(connect=proxy.address)
                    t0 = time.monotonic()
                    try:
                        lossy.upload_mission(new)
                        ok, why = True, ""
                    except LinkError as exc:
                        ok, why = False, str(exc)
                    dt = time.monotonic() - t0
                    lossy.close()
                    proxy.close()
                    if not ok:
                        time.sleep(1.6)              # the vehicle's upload timeout frees the transfer
                    got = [it.z for it in direct.download_mission()]
                    if ok:
                        times.append(dt)
                        on_vehicle = new
                    else:
                        failures.append(why[:120])
                    if got != [it.z for it in on_vehicle]:
                        kept = False
                    if not args.json:                # (progress on stderr: stdout is the table)
                        print(f"loss {level:.0%}: upload {k + 1}/{args.uploads}: "
                              + (f"ok in {dt:.1f} s" if ok else f"FAILED after {dt:.1f} s: {why[:80]}"),
                              file=sys.stderr, flush=True)
                share, within = TARGETS.get(level, (None, None))
                row = {"loss": level, "uploads": args.uploads, "completed": len(times),
                       "mean_s": round(statistics.mean(times), 2) if times else None,
                       "max_s": round(max(times), 2) if times else None, "failures": failures,
                       "vehicle_mission_always_right": kept}
                row["target_met"] = (share is None or len(times) >= share * args.uploads) and \
                    (within is None or (times and max(times) <= within)) and kept
                rows.append(row)
        finally:
            if direct is not None:
                direct.close()
            stack.stop()
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print("| loss each way | completed | mean s | max s | mission on the vehicle always right | target |")
        print("|---|---|---|---|---|---|")
        for r in rows:
            share, within = TARGETS.get(r["loss"], (None, None))
            tgt = "—" if share is None else f"≥ {share:.0%}" + (f" within {within:g} s" if within else "")
            print(f"| {r['loss']:.0%} | {r['completed']}/{r['uploads']} | {r['mean_s']} | {r['max_s']} | "
                  f"{'yes' if r['vehicle_mission_always_right'] else 'NO'} | {tgt}: "
                  f"{'met' if r['target_met'] else 'NOT met'} |")
    return 0 if all(r["target_met"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
