#!/usr/bin/env python3
"""Cost of one estimator step on this machine: the RAKF on the book's 9 states -- the default
``rakf_bank`` (its bank of 14 hypothesis filters, its fault estimator and rivals) and the book's
``rakf`` (its one isolation filter) -- and the OKF, the multiple-MNSF RKF and the Ch. 7 air-data
FDI (three local filters, federated fusion). The filters see the book's linear model flying
(Eq. 4.39 with doublets on every input, its process and measurement noise): fault-free, and --
for the two RAKFs -- with the elevator column at half effectiveness, a fault the bank names and
estimates. Prints microseconds per step and the default's cost over the book RAKF's (target: at
most 2, fault-free), and our OKF against filterpy's ``KalmanFilter`` on the same model when
filterpy is installed (``pip install .[bench]``; target: no slower).

On the linear model at the book's alpha the bank's chance alarms open fault episodes (its fault
estimator, rivals and shadow filters run while one lasts) on about a third of the fault-free
steps. With ``--flight`` it also flies the 10-minute fault-free mission
(``scenarios/fault_free_ten_minutes.toml``, the batch engine, recorded for replay) and replays it
with EST_TYPE 3 and 5: the book filter's 10 Hz step in flight (its Jacobians, the filter, the
reports) and the whole flight estimator per 100 Hz frame (the navigation filter, the aid-source
checks, the book filter).

Usage: ``python scripts/bench_estimation.py [--steps 3000] [--flight] [--json | --markdown]``.
"""

import argparse
import contextlib
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from autopilot.estimation import AirDataFDI, make_filter, warm_up  # noqa: E402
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


def trajectory(F, B, steps: int, rng, loss: float | None = None):
    """Inputs and measurements of the book's linear model flying (Eq. 4.39 with the fault
    matrix's doublets on every input, process noise Q, measurement noise R): what the filters see
    in flight, fault-free -- or, with ``loss``, the elevator column losing that much from the start
    (a fault the bank names and estimates: the cost of a step during a fault episode)."""
    from zagi_lab.fault_matrix import input_signal
    x = np.zeros(9)
    b_true = B.copy()
    if loss is not None:
        b_true[:, 0] *= loss
    us, zs = [], []
    q = np.sqrt(np.diag(bc.Q_BOOK))
    for k in range(steps + 50):
        u = input_signal(k * bm.DT, "varying")
        x = F @ x + b_true @ u + q * rng.standard_normal(9)
        us.append(u)
        zs.append(x + bm.SIGMA * rng.standard_normal(9))
    return us, zs


def episode_split(f, us, zs) -> dict:
    """The RAKF-bank ``f`` (new) over the same steps, each timed: its step outside and inside its
    fault episodes (an estimator open before or after the step: a chance alarm's, fault-free),
    us, and the share of the steps inside."""
    for u, z in zip(us[:50], zs[:50]):
        f.step(z, u)
    spent, steps = [0.0, 0.0], [0, 0]
    for u, z in zip(us[50:], zs[50:]):
        inside = f.estimator is not None
        t0 = time.perf_counter()
        f.step(z, u)
        dt = time.perf_counter() - t0
        k = int(inside or f.estimator is not None)
        spent[k] += dt
        steps[k] += 1
    return {"rakf_bank_quiet": spent[0] / max(steps[0], 1) * 1e6, "rakf_bank_episode": spent[1] / max(steps[1], 1) * 1e6,
            "rakf_bank_episode_share": steps[1] / max(sum(steps), 1)}


def in_flight() -> dict:
    """The book filter's 10 Hz step and the flight estimator's 100 Hz frame, us, replaying a
    fault-free 10-minute flight with EST_TYPE 3 and 5 (see the module docstring)."""
    import tempfile
    from groundstation import cli, replay
    from autopilot.navigation.book_filter import BookFilter
    with tempfile.TemporaryDirectory(prefix="bench-estimation-") as d:
        tmp = Path(d)
        scenario = tmp / "fault_free_ten_minutes.toml"
        scenario.write_text((ROOT / "scenarios" / "fault_free_ten_minutes.toml").read_text()
                            + "\n[params]\nSDLOG_PROFILE = 3\n")
        with contextlib.redirect_stdout(sys.stderr):     # (the flight's own report: not this table)
            flown = cli.main(["run", "--engine", "batch", "--no-report", "--quiet", "--run-dir",
                              str(tmp / "run"), str(scenario)])
        if flown != 0:
            raise SystemExit("bench_estimation: the fault-free flight failed its checks")
        stream = replay.read_stream(tmp / "run")
    finish, spent = BookFilter.finish, {}

    def timed(self, *a, **kw):                    # the book filter's 10 Hz work, timed
        t0 = time.perf_counter()
        ran = finish(self, *a, **kw)
        if ran:
            acc = spent.setdefault("book", [0.0, 0])
            acc[0] += time.perf_counter() - t0
            acc[1] += not self._staged            # (the RAKF's step in two calls: one step)
        return ran

    out = {}
    BookFilter.finish = timed
    try:
        for k in (3, 5):
            spent.clear()
            t0 = time.perf_counter()
            replay.replay(stream, k)
            whole = time.perf_counter() - t0
            book, steps = spent["book"]
            out[f"flight_book_step_est{k}"] = book / steps * 1e6
            out[f"flight_frame_est{k}"] = whole / len(stream.frames) * 1e6
    finally:
        BookFilter.finish = finish
    out["flight_book_step_ratio"] = out["flight_book_step_est5"] / out["flight_book_step_est3"]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--markdown", action="store_true", help="a Markdown table (what docs/estimation.md shows)")
    ap.add_argument("--flight", action="store_true",
                    help="also the cost in flight: a fault-free 10-minute flight replayed with EST_TYPE 3 and 5")
    args = ap.parse_args(argv)
    # every kernel loaded first, as the autopilot loads them before a flight (warm_up): the
    # figures are the steady step, not a first call's load of a kernel the first steps did not use
    warm_up()
    rng = np.random.default_rng(0)
    F, B = bm.discrete()
    R = np.diag(bm.SIGMA ** 2)
    results = {}
    clean = trajectory(F, B, args.steps, rng)
    faulty = trajectory(F, B, args.steps, rng, loss=0.5)
    for kind in ("okf", "rkf_multiple", "rakf", "rakf_bank"):
        for label, (us, zs) in (("", clean), ("_in_fault", faulty)):
            if label and kind not in ("rakf", "rakf_bank"):
                continue
            f = make_filter(kind, F, B, np.eye(9), bc.Q_BOOK, R, np.zeros(9), np.eye(9), window=bc.WINDOW)
            for u, z in zip(us[:50], zs[:50]):   # (the filter's own start: its windows fill)
                f.step(z, u)
            t0 = time.perf_counter()
            for u, z in zip(us[50:], zs[50:]):
                f.step(z, u)
            results[kind + label] = (time.perf_counter() - t0) / (len(zs) - 50) * 1e6
            if kind == "rakf_bank" and not label:
                results.update(episode_split(make_filter(kind, F, B, np.eye(9), bc.Q_BOOK, R, np.zeros(9), np.eye(9),
                                                         window=bc.WINDOW), us, zs))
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
    results["default_over_rakf"] = results["rakf_bank"] / results["rakf"]
    results["default_over_rakf_in_fault"] = results["rakf_bank_in_fault"] / results["rakf_in_fault"]
    results["filterpy_kf"] = filterpy_step(F, B, R, args.steps, rng)
    if results["filterpy_kf"] is not None:
        results["okf_over_filterpy"] = results["okf"] / results["filterpy_kf"]
    if args.flight:
        results.update(in_flight())
    if args.json:
        print(json.dumps(results, indent=2))
    elif args.markdown:
        names = {"okf": "OKF", "rkf_multiple": "RKF, multiple MNSF", "rakf": "RAKF (the book's, EST_TYPE 3)",
                 "rakf_in_fault": "RAKF, elevator at half", "rakf_bank": "RAKF-bank (the default, EST_TYPE 5)",
                 "rakf_bank_in_fault": "RAKF-bank, elevator at half", "airdata_fdi": "air-data FDI (Ch. 7)",
                 "filterpy_kf": "filterpy KalmanFilter (the same model)"}
        print("| step | us |")
        print("|---|---|")
        for k, label in names.items():
            if results.get(k) is not None:
                print(f"| {label} | {results[k]:.0f} |")
        print(f"\nThe default's step over the book RAKF's: {results['default_over_rakf']:.1f}x fault-free, "
              f"{results['default_over_rakf_in_fault']:.1f}x in a fault (target 2x). Fault-free, its step outside "
              f"fault episodes is {results['rakf_bank_quiet']:.0f} us, inside them {results['rakf_bank_episode']:.0f} us "
              f"(the fault estimator, its rivals and shadow filters): chance alarms open episodes on "
              f"{100 * results['rakf_bank_episode_share']:.0f} % of the steps.")
        if args.flight:
            print("\n| in a fault-free 10-minute flight | EST_TYPE 3 (the book's RAKF) | EST_TYPE 5 (the default) |")
            print("|---|---|---|")
            print(f"| the book filter's 10 Hz step, us | {results['flight_book_step_est3']:.0f} "
                  f"| {results['flight_book_step_est5']:.0f} |")
            print(f"| the flight estimator's 100 Hz frame, us | {results['flight_frame_est3']:.0f} "
                  f"| {results['flight_frame_est5']:.0f} |")
            print(f"\nIn flight the default's 10 Hz step is {results['flight_book_step_ratio']:.2f}x the book RAKF's.")
    else:
        for k, v in results.items():
            if k == "okf_over_filterpy":
                print(f"{'okf / filterpy':22s} {v:8.2f}        (target <= 1)")
            elif k == "flight_book_step_ratio":
                print(f"{'in flight: default / book rakf':22s} {v:8.2f}        (the 10 Hz step; target <= 2)")
            elif k.startswith("default_over_rakf"):
                what = "the default (rakf_bank) / the book's rakf" + (", in a fault" if k.endswith("fault") else "")
                print(f"{what:22s} {v:8.2f}        (target <= 2)")
            elif k == "rakf_bank_episode_share":
                print(f"{'rakf_bank episodes':22s} {100 * v:8.1f} %      (of the fault-free steps: chance alarms' episodes)")
            elif v is None:
                print(f"{k:22s}   not installed (pip install .[bench])")
            else:
                print(f"{k:22s} {v:8.1f} us/step")
        print(f"target: the default's step <= 2x the book RAKF's -> "
              f"{'met' if results['default_over_rakf'] <= 2.0 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
