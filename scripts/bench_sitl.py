#!/usr/bin/env python3
"""Benchmark the SITL: simulated seconds per wall second.

1. physics + sensors alone: ``World.sample()`` + ``World.step()`` in a loop (100 Hz sensors,
   200 Hz RK4, the default sensors), in calm air and in light turbulence;
2. lockstep against a minimal pymavlink echo client (``python -m sitl.echo``) in its own
   process, both real processes on loopback UDP, 100 Hz;
3. when the ``jsbsim`` package is installed (``pip install .[bench]``), JSBSim's c172x in the
   same run, as a user would drive it from Python: 200 Hz, two property writes (throttle,
   elevator) per step, in level flight at 3000 ft and 100 kt -- and the ratio of our physics +
   sensors to it.

Each figure is the best of ``--repeat`` runs (default 3): this machine's speed wanders by tens of
percent from minute to minute, and the best run is the one least disturbed.

Usage: ``python scripts/bench_sitl.py [--seconds 60] [--repeat 3] [--instance 9] [--json]``.
Targets: physics + sensors at least as fast as JSBSim c172x (ratio >= 1), lockstep >= 100x.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from contract.channels import mix  # noqa: E402
from sitl import World  # noqa: E402


def physics_and_sensors(seconds: float, turbulence: str) -> float:
    w = World(sensors="default", turbulence=turbulence)
    lim = w.af.max_deflection
    w.set_controls([*mix(w.trim.elevator / lim, 0.0), 0.0, w.trim.throttle], True)
    n = int(seconds * 100)
    t0 = time.perf_counter()
    for _ in range(n):
        w.sample()
        w.step()
    return w.t / (time.perf_counter() - t0)


def jsbsim_c172x(seconds: float) -> float | None:
    """JSBSim's c172x at 200 Hz, driven from Python; None when jsbsim is not installed."""
    try:
        import jsbsim
    except ImportError:
        return None
    import os
    import tempfile
    out = os.dup(1)                  # JSBSim prints its banner on the C stdout: keep --json clean
    null = os.open(os.devnull, os.O_WRONLY)
    sys.stdout.flush()
    os.dup2(null, 1)
    here = os.getcwd()
    tmp = tempfile.TemporaryDirectory()
    os.chdir(tmp.name)               # c172x writes a CSV (JSBout172B.csv) in the working folder
    try:
        fdm = jsbsim.FGFDMExec(None)
        fdm.set_debug_level(0)
        fdm.load_model("c172x")
        fdm.disable_output()
    finally:
        os.dup2(out, 1)
        os.close(null)
        os.close(out)
    fdm.set_dt(1.0 / 200.0)
    for k, v in (("ic/h-sl-ft", 3000.0), ("ic/vt-kts", 100.0), ("ic/psi-true-deg", 0.0),
                 ("ic/lat-geod-deg", 41.0), ("ic/long-gc-deg", 29.0)):
        fdm[k] = v
    fdm.run_ic()
    fdm["propulsion/engine/set-running"] = 1
    n = int(seconds * 200)
    t0 = time.perf_counter()
    for _ in range(n):
        fdm["fcs/throttle-cmd-norm"] = 0.75
        fdm["fcs/elevator-cmd-norm"] = -0.02
        fdm.run()
    rate = fdm.get_sim_time() / (time.perf_counter() - t0)
    del fdm
    os.chdir(here)
    tmp.cleanup()
    return rate


def lockstep(seconds: float, instance: int) -> dict:
    echo = subprocess.Popen([sys.executable, "-m", "sitl.echo", "--instance", str(instance)], cwd=ROOT)
    try:
        time.sleep(1.0)
        out = subprocess.run([sys.executable, "-m", "sitl.cli", "run", "--instance", str(instance),
                              "--duration", str(seconds), "--json"], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout
        return json.loads(out)
    finally:
        echo.terminate()
        echo.wait()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per run (default 60)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per figure; the best is reported (default 3)")
    ap.add_argument("--instance", type=int, default=9, help="port instance for the lockstep run (default 9)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args(argv)
    calm_runs, jsb_runs = [], []
    for _ in range(args.repeat):        # interleaved with JSBSim's, so both see the same machine
        calm_runs.append(physics_and_sensors(args.seconds, "none"))
        jsb_runs.append(jsbsim_c172x(args.seconds))
    calm = max(calm_runs)
    jsb = None if jsb_runs[0] is None else max(jsb_runs)
    turb = max(physics_and_sensors(args.seconds, "light") for _ in range(args.repeat))
    ls = max((lockstep(args.seconds, args.instance) for _ in range(args.repeat)),
             key=lambda r: r["realtime_factor"])
    result = {"physics_sensors_calm": calm, "physics_sensors_light_turbulence": turb,
              "lockstep_echo_100hz": ls["realtime_factor"], "lockstep_replies": ls["link"]["replies"],
              "jsbsim_c172x_200hz": jsb, "ratio_to_jsbsim": None if jsb is None else calm / jsb,
              "targets": {"ratio_to_jsbsim": 1.0, "lockstep": 100.0}}
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"physics + sensors, calm air        : {calm:7.1f} sim s / wall s   (target >= 100)")
        print(f"physics + sensors, light turbulence: {turb:7.1f} sim s / wall s")
        print(f"lockstep vs pymavlink echo, 100 Hz : {ls['realtime_factor']:7.1f} sim s / wall s   (target >= 100)"
              f"  [{ls['link']['replies']} replies in {ls['wall_time']:.1f} s]")
        if jsb is None:
            print("JSBSim c172x                       :   not installed (pip install .[bench])")
        else:
            print(f"JSBSim c172x, 200 Hz, from Python  : {jsb:7.1f} sim s / wall s   "
                  f"(ours / JSBSim = {calm / jsb:.2f}, target >= 1)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
