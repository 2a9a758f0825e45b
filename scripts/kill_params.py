#!/usr/bin/env python3
"""SIGKILL the autopilot at random moments of PARAM_SET bursts; every restart must find, for each
parameter, its old or its new value -- never an empty, torn or default-reset file.

Each trial starts ``zagi-autopilot --params FILE``, sends PARAM_SETs of random in-range values to
four parameters for a random 0.05-0.6 s, kills the process with SIGKILL (no clean-up of any kind),
and loads FILE the way the next start does. The first trial waits for its coalesced save before the
kill, so every restart after it must find a file. Prints one line per trial and the verdict.

Usage: ``python scripts/kill_params.py [--trials 25] [--seed 4] [--instance 32] [--json | --markdown]``.
Exit status 0 when every restart found a complete file with an old or new value of each parameter.
"""

from __future__ import annotations

import argparse
import json
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from autopilot.params import ParamError, ParamStore                    # noqa: E402
from contract.ports import AUTOPILOT_GCS_PORT, HOST, port              # noqa: E402
from groundstation.client import GcsClient, LinkError                  # noqa: E402
from groundstation.stack import wait_started                           # noqa: E402

NAMES = ("PID_H_P", "PID_THETA_P", "NAV_LOITER_RAD", "FDI_ALPHA")


def _fail(args, message: str) -> int:
    """Exit status 2 with ``message`` on stderr (and, with ``--json``, as the verdict on stdout)."""
    print(message, file=sys.stderr)
    if args.json:
        print(json.dumps({"ok": False, "error": message, "trials": []}, indent=2))
    return 2


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=25)
    ap.add_argument("--seed", type=int, default=4)
    ap.add_argument("--instance", type=int, default=32)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--markdown", action="store_true", help="the verdict as the reliability page shows it")
    args = ap.parse_args(argv)
    rng = random.Random(args.seed)
    defaults = ParamStore()
    sent = {n: {defaults[n]} for n in NAMES}
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        params = Path(tmp) / "p.params"
        for trial in range(args.trials):
            ap_proc = subprocess.Popen([sys.executable, "-m", "autopilot.cli", "--instance", str(args.instance),
                                        "--params", str(params), "--run-dir", str(Path(tmp) / f"run{trial}"),
                                        "--no-record"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            c = GcsClient(connect=(HOST, port(AUTOPILOT_GCS_PORT, args.instance)))
            n_set = 0
            try:
                try:
                    # (as a stack waits: until the first HEARTBEAT while the process lives, a minute at
                    # most -- a loaded two-core machine took more than 20 s to start one)
                    wait_started(c, lambda: ["the autopilot"] if ap_proc.poll() is not None else [],
                                 Path(tmp) / f"run{trial}")
                except LinkError as exc:
                    return _fail(args, f"kill_params: the autopilot of trial {trial} did not start ({exc}; "
                                       f"instance {args.instance} in use by another process? try --instance N)")
                deadline = time.monotonic() + rng.uniform(0.05, 0.6)
                while time.monotonic() < deadline:
                    name = NAMES[n_set % len(NAMES)]
                    spec = defaults.specs[name]
                    value = round(rng.uniform(spec.minimum, spec.maximum), 4)
                    sent[name].add(value)
                    c.send(c.mav.param_set_encode(c.target, 1, name.encode(), value, 9))
                    c.recv(0.002)
                    n_set += 1
                if trial == 0:
                    # the first burst is not killed until its coalesced save has landed, so every later
                    # restart must find a file -- a check that does not depend on how fast this machine is
                    wait = time.monotonic() + 10.0
                    while not params.exists() and time.monotonic() < wait:
                        c.recv(0.05)
            finally:
                ap_proc.send_signal(signal.SIGKILL)
                ap_proc.wait(10)
                c.close()
            store = ParamStore()
            problem = ""
            if params.exists():
                try:
                    loaded = store.load_file(params)
                    if loaded != len(store.values):          # every value once (aliases are not saved)
                        problem = f"only {loaded} of {len(store.values)} parameters in the file"
                except ParamError as exc:
                    problem = str(exc)
            else:
                problem = ("no parameter file 10 s after the first burst" if trial == 0
                           else "the parameter file is gone")
            for name in NAMES:
                if not problem and not any(abs(store[name] - v) < 1e-6 * max(1.0, abs(v)) for v in sent[name]):
                    problem = f"{name} = {store[name]} was never sent"
            results.append({"trial": trial, "param_sets": n_set, "file": params.exists(), "problem": problem})
            if not (args.json or args.markdown):
                print(f"kill {trial + 1}/{args.trials}: {n_set} PARAM_SETs, "
                      + ("restart finds old or new values: ok" if not problem else f"FAILED: {problem}"), flush=True)
    ok = all(not r["problem"] for r in results)
    if args.json:
        print(json.dumps({"ok": ok, "trials": results}, indent=2))
    elif args.markdown:
        sets = [r["param_sets"] for r in results]
        print(f"| SIGKILLs | restarts that found every parameter at an old or new value | PARAM_SETs (per burst) |")
        print("|---|---|---|")
        print(f"| {len(results)} | {sum(not r['problem'] for r in results)} | {sum(sets):,} "
              f"({min(sets)}-{max(sets)}) |")
        for r in results:
            if r["problem"]:
                print(f"\n- kill {r['trial'] + 1}: {r['problem']}")
    else:
        print(f"{sum(not r['problem'] for r in results)}/{len(results)} restarts found every parameter at an old or "
              f"new value" + ("" if ok else "; FAILURES above"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
