#!/usr/bin/env python3
"""Benchmark the whole stack: zagi-run flies the 10-minute mission (examples/ten_minutes.plan:
legs 300-900 m, 90 deg turns, 100 m, 10 m/s) in lockstep; prints simulated seconds per wall
second of the flight, and the flight figures on ground truth.

The figure is the best of ``--repeat`` flights (default 2): this machine's speed wanders by tens of
percent from minute to minute. The flight figures are those of the first flight (the flights
differ only in the moment the mission starts, which depends on the wall clock).

With ``--one-shot-peers N`` every flight runs twice, alternately: once quiet and once while N
fresh sockets each send one HEARTBEAT to the autopilot's GCS port, spread over the flight (a
flood of one-shot ground stations); it prints both figures and the slowdown.

With ``--contention`` it also flies two stacks at once and one beside a CPU-bound process
(``python -c "while True: pass"``) and prints each against the single figure, with the SITL
lost-link reports the autopilot sent.

With ``--compare-est K`` it flies the default and EST_TYPE K alternately and the SITL against an
echo peer (``python -m sitl.echo``, an autopilot that costs nothing) in the same run, and prints
the default against both.

Usage: ``python scripts/bench_stack.py [--wind 0,4,0 --turbulence light] [--repeat 2] [--instance 8]
[--one-shot-peers 1000 [--markdown]] [--contention] [--compare-est 3 [--markdown [--frames]]] [--json]``.
Targets: >= 50x on this 2-core machine; >= 40 % of it for each of two stacks at once and
beside a CPU hog, no lost link.
"""

import argparse
import json
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _one_shot_peers(n: int, addr, stop: threading.Event, spread_s: float = 20.0) -> None:
    """``n`` fresh sockets, one HEARTBEAT (MAV_TYPE_GCS) each, over ``spread_s`` wall seconds."""
    from contract.dialect import new_mavlink
    mav = new_mavlink(255, 190)
    data = mav.heartbeat_encode(6, 8, 0, 0, 4).pack(mav)
    for _ in range(n):
        if stop.wait(spread_s / n):
            return
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.sendto(data, addr)
            except OSError:
                pass


def _fly(args, flood: int, est_type: int | None = None) -> dict:
    from contract.ports import AUTOPILOT_GCS_PORT, HOST, port
    stop = threading.Event()
    th = None
    if flood:
        th = threading.Thread(target=_one_shot_peers, args=(flood, (HOST, port(AUTOPILOT_GCS_PORT, args.instance)),
                                                             stop), daemon=True)
    with tempfile.TemporaryDirectory() as tmp:
        extra = []
        if est_type is not None:
            (Path(tmp) / "est.params").write_text(f"EST_TYPE {est_type}\n")
            extra = ["--params", str(Path(tmp) / "est.params")]
        proc = subprocess.Popen([sys.executable, "-m", "groundstation.run", "--mission", args.mission, "--instance",
                                 str(args.instance), "--run-dir", str(Path(tmp) / "run"), "--wind", args.wind,
                                 "--turbulence", args.turbulence, "--seed", str(args.seed), "--json", *extra],
                                cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if th is not None:
            time.sleep(3.0)                # the stack is up and flying
            th.start()
        out, err = proc.communicate()
        stop.set()
        if proc.returncode != 0:
            print(out + err, file=sys.stderr)
            raise SystemExit(1)
        result = json.loads(out.strip().splitlines()[-1])
        result.update(_budget(Path(tmp) / "run", result))
    return result


def _budget(run_dir: Path, result: dict) -> dict:
    """The per-frame budget from the SITL's summary line (its work, and its wait for the
    autopilot, which is the autopilot's work plus the two link crossings), and the lost-link
    reports in the autopilot's tlog."""
    import re
    from contract.tlog import read_tlog
    out = {"lost_link_reports": 0}
    text = (run_dir / "sitl.log").read_text() if (run_dir / "sitl.log").exists() else ""
    m = re.search(r"([0-9.]+) s simulated in ([0-9.]+) s .*waits spun (\d+), slept (\d+).*waited ([0-9.]+) s", text)
    if m:
        sim, wall, spun, slept, waited = (float(v) for v in m.groups())
        frames = sim * 100.0
        out.update(frame_us=1e6 * wall / frames, sitl_work_us=1e6 * (wall - waited) / frames,
                   wait_for_autopilot_us=1e6 * waited / frames, sitl_waits_spun=int(spun), sitl_waits_slept=int(slept))
    # the autopilot's own account of its frames (its summary line at exit: autopilot.server.FrameTime)
    text = (run_dir / "autopilot.log").read_text() if (run_dir / "autopilot.log").exists() else ""
    m = re.search(r"(\d+) frames; per frame: reading ([0-9.]+) us, decoding ([0-9.]+) us, the step to the reply "
                  r"([0-9.]+) us; after the reply the filters' slow steps ([0-9.]+) us, telemetry and the record "
                  r"([0-9.]+) us", text)
    if m:
        out["autopilot_us"] = dict(zip(("read", "decode", "step", "slow_steps", "telemetry_record"),
                                       (float(v) for v in m.groups()[1:])))
    tlog = run_dir / "gcs.tlog"
    if tlog.exists():
        out["lost_link_reports"] = sum(1 for _, msg in read_tlog(tlog) if msg.get_type() == "STATUSTEXT"
                                       and "link lost" in msg.text)
    return out


def _contention(args) -> dict:
    """The fairness figures: the best single flight, two stacks at once (each against it),
    one beside a CPU-bound process."""
    import copy
    single = max((_fly(args, 0) for _ in range(args.repeat)), key=lambda r: r["realtime_factor"])
    results = {}
    a2 = copy.copy(args)
    a2.instance = args.instance + 2
    pair = []
    threads = [threading.Thread(target=lambda a=a: pair.append(_fly(a, 0))) for a in (args, a2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    results["two_at_once"] = pair
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        results["beside_cpu_hog"] = [_fly(args, 0)]
    finally:
        hog.kill()
        hog.wait()
    out = {"single": single["realtime_factor"], "single_frame_us": single.get("frame_us")}
    for k, runs in results.items():
        out[k] = [{"realtime_factor": r["realtime_factor"], "share_of_single": r["realtime_factor"] / single["realtime_factor"],
                   "lost_link_reports": r["lost_link_reports"]} for r in runs]
    return out


def _echo(args) -> float:
    """The SITL in lockstep against a minimal echo peer (``python -m sitl.echo``), 60 s simulated:
    what the stack would fly at with an autopilot that costs nothing."""
    sys.path.insert(0, str(ROOT / "scripts"))
    from bench_sitl import lockstep
    return lockstep(60.0, args.instance + 3)["realtime_factor"]


def _compare(args) -> dict:
    """The default estimator against EST_TYPE ``args.compare_est``, alternating flights, and the
    echo-lockstep figure in the same run; each the best of ``--repeat``."""
    default, other, echo = [], [], []
    for _ in range(args.repeat):
        default.append(_fly(args, 0))
        other.append(_fly(args, 0, args.compare_est))
        echo.append(_echo(args))
    best_d = max(default, key=lambda r: r["realtime_factor"])
    best_o = max(other, key=lambda r: r["realtime_factor"])
    return {"default": best_d["realtime_factor"], "other": best_o["realtime_factor"], "echo": max(echo),
            "other_est_type": args.compare_est, "default_runs": [r["realtime_factor"] for r in default],
            "other_runs": [r["realtime_factor"] for r in other], "echo_runs": echo,
            "default_over_other": best_d["realtime_factor"] / best_o["realtime_factor"],
            "default_over_echo": best_d["realtime_factor"] / max(echo),
            # where the best flights' frames went: the SITL's work, and the autopilot's by phase
            "default_frame": {k: best_d.get(k) for k in ("frame_us", "sitl_work_us", "autopilot_us")},
            "other_frame": {k: best_o.get(k) for k in ("frame_us", "sitl_work_us", "autopilot_us")}}


def _frame_table(args, res: dict) -> None:
    """Where the best flights' frames went, as a Markdown table (``--frames``)."""
    print(f"| the 10-minute mission in lockstep, best of {args.repeat}, us a frame | frame | SITL | "
          "reading | decoding | step to the reply | slow steps | telemetry and record |")
    print("|---|---|---|---|---|---|---|---|")
    for n, f in ((f"the default ({res['default']:.1f}x)", res["default_frame"]),
                 (f"EST_TYPE {args.compare_est} ({res['other']:.1f}x)", res["other_frame"])):
        ap = f.get("autopilot_us")
        if f.get("frame_us") is None or not ap:
            print(f"| {n} | (no figures) | | | | | | |")
            continue
        print(f"| {n} | {f['frame_us']:.0f} | {f['sitl_work_us']:.0f} | {ap['read']:.0f} | {ap['decode']:.0f} | "
              f"{ap['step']:.0f} | {ap['slow_steps']:.0f} | {ap['telemetry_record']:.0f} |")


def _frame_line(name: str, f: dict) -> str:
    """One flight's frame: its length, the SITL's work, the autopilot's phases."""
    ap = f.get("autopilot_us") or {}
    if f.get("frame_us") is None or not ap:
        return f"  {name}: (no frame figures)"
    return (f"  {name}: frame {f['frame_us']:.0f} us = SITL {f['sitl_work_us']:.0f} us + the rest; autopilot: "
            f"reading {ap['read']:.0f}, decoding {ap['decode']:.0f}, step to the reply {ap['step']:.0f}, after "
            f"it: slow steps {ap['slow_steps']:.0f}, telemetry and record {ap['telemetry_record']:.0f} us")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", default=str(ROOT / "examples" / "ten_minutes.plan"))
    ap.add_argument("--instance", type=int, default=8)
    ap.add_argument("--wind", default="0,0,0")
    ap.add_argument("--turbulence", default="none")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=2, help="flights; the fastest is reported (default 2)")
    ap.add_argument("--one-shot-peers", type=int, default=0, metavar="N",
                    help="also fly each repeat with N one-shot HEARTBEAT senders and print the slowdown")
    ap.add_argument("--contention", action="store_true",
                    help="also fly two stacks at once and one beside a CPU-bound process; print each "
                         "against the single figure (target: >= 40 %%, no lost link)")
    ap.add_argument("--compare-est", type=int, metavar="K",
                    help="also fly with EST_TYPE K, alternating, and the SITL against an echo peer; print the "
                         "default against both (targets: >= 95 %% of EST_TYPE 3's, >= 0.8 of the echo's)")
    ap.add_argument("--markdown", action="store_true",
                    help="with --compare-est or --one-shot-peers: a Markdown table")
    ap.add_argument("--frames", action="store_true",
                    help="with --compare-est and --markdown: where the best flights' frames went (the SITL's work, the "
                         "autopilot's phases), instead of the speeds")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.compare_est is not None:
        res = _compare(args)
        if args.json:
            print(json.dumps(res, indent=2))
        elif args.markdown and args.frames:
            _frame_table(args, res)
        elif args.markdown:
            print(f"| the 10-minute mission in lockstep, best of {args.repeat} | sim s / wall s | against the default |")
            print("|---|---|---|")
            print(f"| the default (EST_TYPE 5, the RAKF-bank) | {res['default']:.1f} | 1.00 |")
            print(f"| EST_TYPE {args.compare_est} | {res['other']:.1f} | {res['other'] / res['default']:.2f} |")
            print(f"| the SITL against an echo peer (an autopilot that costs nothing) | {res['echo']:.1f} | "
                  f"{res['echo'] / res['default']:.2f} |")
        else:
            print(f"10-minute mission, best of {args.repeat}: default {res['default']:.1f}x, EST_TYPE "
                  f"{args.compare_est} {res['other']:.1f}x -> {100 * res['default_over_other']:.0f} % (target >= 95 %); "
                  f"echo lockstep {res['echo']:.1f}x -> {res['default_over_echo']:.2f} (target >= 0.8)")
            print("  runs: default " + ", ".join(f"{v:.1f}" for v in res["default_runs"]) + f"; EST_TYPE "
                  f"{args.compare_est} " + ", ".join(f"{v:.1f}" for v in res["other_runs"]) + "; echo "
                  + ", ".join(f"{v:.1f}" for v in res["echo_runs"]))
            print(_frame_line("default", res["default_frame"]))
            print(_frame_line(f"EST_TYPE {args.compare_est}", res["other_frame"]))
        return 0
    if args.contention:
        res = _contention(args)
        if args.json:
            print(json.dumps(res, indent=2))
        else:
            print(f"single stack, best of {args.repeat}: {res['single']:.1f}x ({res['single_frame_us']:.0f} us per frame)")
            for k in ("two_at_once", "beside_cpu_hog"):
                for r in res[k]:
                    print(f"  {k.replace('_', ' '):15s}: {r['realtime_factor']:5.1f}x = {100 * r['share_of_single']:3.0f} % "
                          f"of single (target >= 40 %), lost-link reports {r['lost_link_reports']}")
        return 0
    runs, flooded = [], []
    for _ in range(args.repeat):
        runs.append(_fly(args, 0))
        if args.one_shot_peers:
            flooded.append(_fly(args, args.one_shot_peers))
    if flooded:
        quiet = max(r["realtime_factor"] for r in runs)
        loud = max(r["realtime_factor"] for r in flooded)
        res = {"quiet": quiet, "one_shot_peers": args.one_shot_peers, "with_peers": loud,
               "slowdown": 1.0 - loud / quiet, "quiet_runs": [r["realtime_factor"] for r in runs],
               "peer_runs": [r["realtime_factor"] for r in flooded]}
        if args.json:
            print(json.dumps(res, indent=2))
        elif args.markdown:
            print(f"| the 10-minute mission in lockstep | runs (sim s / wall s) | best of {args.repeat} |")
            print("|---|---|---|")
            print("| quiet | " + ", ".join(f"{v:.1f}" for v in res["quiet_runs"]) + f" | {quiet:.1f} |")
            print(f"| with {args.one_shot_peers} one-shot peers | " + ", ".join(f"{v:.1f}" for v in res["peer_runs"])
                  + f" | {loud:.1f} |")
            print(f"\nSlowdown {100 * res['slowdown']:.1f} % (target: at most 10 %; a negative slowdown is the "
                  "machine's wander between flights).")
        else:
            print(f"stack, 10-minute mission, best of {args.repeat}: quiet {quiet:.1f}x; with {args.one_shot_peers} "
                  f"one-shot peers {loud:.1f}x: slowdown {100 * res['slowdown']:.1f} % (target <= 10 %)")
            print("  runs: quiet " + ", ".join(f"{v:.1f}" for v in res["quiet_runs"]) + "; with peers "
                  + ", ".join(f"{v:.1f}" for v in res["peer_runs"]))
        return 0
    summary = dict(runs[0])
    fastest = max(runs, key=lambda r: r["realtime_factor"])
    summary.update(sim_time=fastest["sim_time"], wall_time=fastest["wall_time"],
                   realtime_factor=fastest["realtime_factor"])
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    f = summary["figures"]
    print(f"stack in lockstep, 10-minute mission: {summary['sim_time']:.0f} s simulated in "
          f"{summary['wall_time']:.1f} s = {summary['realtime_factor']:.1f} sim s / wall s   (target >= 50)")
    if "frame_us" in fastest:
        print(f"per 100 Hz frame: {fastest['frame_us']:.0f} us = SITL {fastest['sitl_work_us']:.0f} us + waiting for the "
              f"autopilot {fastest['wait_for_autopilot_us']:.0f} us (its step and two loopback crossings); "
              f"lost-link reports {fastest['lost_link_reports']}")
        print(_frame_line("where it goes", fastest))
    print(f"on ground truth: cross-track RMS {f['crosstrack_rms']:.2f} m (max {f['crosstrack_max']:.1f}), "
          f"altitude RMS {f['altitude_rms']:.2f} m, airspeed error max {f['airspeed_err_max']:.2f} m/s "
          f"(RMS {f['airspeed_err_rms']:.2f}) on level legs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
