#!/usr/bin/env python3
"""Cost of one estimator step on this machine: the RAKF on the book's 9 states -- the flight
default ``rakf_bank`` (its bank of 13 hypothesis filters) and the book's ``rakf`` (its one
isolation filter) -- plus the Ch. 7 air-data FDI (three local filters, federated fusion). Prints
microseconds per step. Targets: <= 1 ms for the RAKF and the FDI together (issues 4, 11);
<= 150 us, and our OKF no slower than filterpy's ``KalmanFilter`` (``predict`` + ``update`` on the
same 9-state model, timed in the same run when filterpy is installed: ``pip install .[bench]``)
(issue 14).

Usage: ``python scripts/bench_estimation.py [--steps 3000] [--json]``.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autopilot.estimation import AirDataFDI, make_filter  # noqa: E402
from zagi_lab import book_model as bm  # noqa: E402
from zagi_lab import bookcases as bc  # noqa: E402


def filterpy_step(F, B, R, steps: int, rng) -> float | None:
    """filterpy's KalmanFilter on the same model: predict(u) + update(z), us per step."""
    try:
        from filterpy.kalman import KalmanFilter as FilterpyKF
    except ImportError:
        return None
    kf = FilterpyKF(dim_x=9, dim_z=9, dim_u=B.shape[1])
    kf.F, kf.B, kf.H, kf.Q, kf.R = F, B, np.eye(9), bc.Q_BOOK, R
    kf.x, kf.P = np.zeros(9), np.eye(9)
    zs = rng.standard_normal((steps, 9)) * bm.SIGMA
    t0 = time.perf_counter()
    for z in zs:
        kf.predict(u=bm.U_BOOK)
        kf.update(z)
    return (time.perf_counter() - t0) / steps * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    F, B = bm.discrete()
    R = np.diag(bm.SIGMA ** 2)
    results = {}
    for kind in ("okf", "rkf_multiple", "rakf", "rakf_bank"):
        f = make_filter(kind, F, B, np.eye(9), bc.Q_BOOK, R, np.zeros(9), np.eye(9), window=bc.WINDOW)
        zs = rng.standard_normal((args.steps, 9)) * bm.SIGMA
        for z in zs[:20]:               # warm up: numba's compiled kernels load (or compile) at first use
            f.step(z, bm.U_BOOK)
        t0 = time.perf_counter()
        for z in zs:
            f.step(z, bm.U_BOOK)
        results[kind] = (time.perf_counter() - t0) / args.steps * 1e6
    fdi = AirDataFDI(0.2, 0.0087, 0.0087, 0.1, 0.01, sigma_attitude=(0.0087, 0.0087, 0.0175))
    c = np.eye(3)
    tas = 10 + 0.2 * rng.standard_normal((args.steps, 3))
    aoa = 0.2 + 0.0087 * rng.standard_normal((args.steps, 3))
    aos = 0.0087 * rng.standard_normal((args.steps, 2))
    v = np.array([9.8, 0.0, 0.0])
    for i in range(20):
        fdi.step(tas[i], aoa[i], aos[i], v, c)
    t0 = time.perf_counter()
    for i in range(args.steps):
        fdi.step(tas[i], aoa[i], aos[i], v, c)
    results["airdata_fdi"] = (time.perf_counter() - t0) / args.steps * 1e6
    results["rakf_plus_airdata"] = results["rakf"] + results["airdata_fdi"]
    results["rakf_bank_plus_airdata"] = results["rakf_bank"] + results["airdata_fdi"]
    results["filterpy_kf"] = filterpy_step(F, B, R, args.steps, rng)
    if results["filterpy_kf"] is not None:
        results["okf_over_filterpy"] = results["okf"] / results["filterpy_kf"]
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        for k, v in results.items():
            if k == "okf_over_filterpy":
                print(f"{'okf / filterpy':22s} {v:8.2f}        (target <= 1)")
            elif v is None:
                print(f"{k:22s}   not installed (pip install .[bench])")
            else:
                print(f"{k:22s} {v:8.1f} us/step")
        print(f"target: RAKF + air-data FDI <= 150 us/step -> "
              f"{'met' if results['rakf_plus_airdata'] <= 150 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
