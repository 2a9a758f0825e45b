"""report.md and its PNG plots for a scenario run (matplotlib, Agg backend).

- ``track.png``: the true track against the plan on a local north-east map, faults marked;
- ``altitude_airspeed.png``: true height and airspeed against the autopilot's commands;
- ``estimate.png``: the autopilot's estimates of h, airspeed, roll and pitch against truth;
- ``beta.png``: the book filter's β_k against its χ² threshold (EST_TYPE 0-3),
  fault windows shaded in every time plot.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .track import mission_polyline


def fault_windows(result: dict, t_end: float) -> list[tuple[float, float, str]]:
    """(start, end, id) of each injected fault in mission time, ended by its duration, a later
    clear of all faults or of its unit, or the end of the run."""
    out = []
    timeline = result.get("timeline", [])
    for fid, start in result.get("faults", {}).items():
        end = t_end
        for e in timeline:
            if e["t"] > start and e["what"].split(": ", 1)[-1].startswith("clear"):
                end = min(end, e["t"])
        out.append((start, end, fid))
    return out


def _shade(ax, windows):
    for a, b, _ in windows:
        ax.axvspan(a, b, color="tab:red", alpha=0.12, lw=0)


def write_report(run_dir, sc, result: dict, truth: list, flight: dict) -> Path:
    """``flight``: the record's columns (:func:`contract.flightlog.load_flight`)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = Path(run_dir)
    t0 = result["mission_start"] or 0.0
    tr = [r for r in truth if r["t"] >= t0]
    keep = flight["t"] >= t0 if len(flight.get("t", ())) else slice(0, 0)
    fl = {k: v[keep] for k, v in flight.items()} if len(flight.get("t", ())) else {}
    t_end = (tr[-1]["t"] - t0) if tr else 0.0
    windows = fault_windows(result, t_end)
    tt = [r["t"] - t0 for r in tr]
    ft = (fl["t"] - t0) if fl else []
    plots = []

    if tr:
        fig, ax = plt.subplots(figsize=(6, 6))
        pts = mission_polyline(sc.items, sc.home)
        ax.plot([0] + [p[1] for p in pts], [0] + [p[0] for p in pts], "k--", lw=1, label="plan")
        ax.plot([r["pe"] for r in tr], [r["pn"] for r in tr], "tab:blue", lw=1.2, label="flown (truth)")
        for a, _, fid in windows:
            r = min(tr, key=lambda r: abs(r["t"] - t0 - a))
            ax.plot(r["pe"], r["pn"], "rx", ms=9)
            ax.annotate(fid, (r["pe"], r["pn"]), fontsize=8, color="tab:red")
        ax.set_xlabel("east, m")
        ax.set_ylabel("north, m")
        ax.set_aspect("equal", "datalim")
        ax.legend(loc="best", fontsize=8)
        ax.set_title(f"{sc.name}: track")
        fig.tight_layout()
        fig.savefig(d / "track.png", dpi=90)
        plt.close(fig)
        plots.append(("Track against plan", "track.png"))

        fig, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        axs[0].plot(tt, [-r["pd"] for r in tr], label="true height")
        axs[1].plot(tt, [r["airspeed"] for r in tr], label="true airspeed")
        if fl:
            axs[0].plot(ft, fl["cmd_h"], "k--", lw=1, label="command")
            axs[1].plot(ft, fl["cmd_airspeed"], "k--", lw=1, label="command")
        axs[0].set_ylabel("h, m")
        axs[1].set_ylabel("Va, m/s")
        axs[1].set_xlabel("time after mission start, s")
        for ax in axs:
            _shade(ax, windows)
            ax.legend(loc="best", fontsize=8)
        fig.tight_layout()
        fig.savefig(d / "altitude_airspeed.png", dpi=90)
        plt.close(fig)
        plots.append(("Altitude and airspeed against command", "altitude_airspeed.png"))

    if tr and fl:
        fig, axs = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
        spec = [("h, m", "h", lambda r: -r["pd"], 1.0), ("Va, m/s", "airspeed", lambda r: r["airspeed"], 1.0),
                ("roll, deg", "phi", lambda r: r["roll"], 180 / math.pi),
                ("pitch, deg", "theta", lambda r: r["pitch"], 180 / math.pi)]
        for ax, (label, col, true, k) in zip(axs, spec):
            ax.plot(tt, [k * true(r) for r in tr], label="truth", lw=1.2)
            ax.plot(ft[::10], k * fl[col][::10], label="estimate", lw=0.9)
            ax.set_ylabel(label)
            _shade(ax, windows)
        axs[0].legend(loc="best", fontsize=8)
        axs[-1].set_xlabel("time after mission start, s")
        fig.tight_layout()
        fig.savefig(d / "estimate.png", dpi=90)
        plt.close(fig)
        plots.append(("Estimate against truth", "estimate.png"))

    finite = np.isfinite(fl["est_beta"]) if fl else np.zeros(0, bool)
    if finite.any():
        bt, bb, bth = ft[finite][::10], fl["est_beta"][finite][::10], fl["est_threshold"][finite][::10]
        fig, ax = plt.subplots(figsize=(8, 3))
        ax.semilogy(bt, np.maximum(bb, 1e-3), lw=0.8, label="β_k")
        ax.semilogy(bt, bth, "k--", lw=1, label="χ² threshold")
        _shade(ax, windows)
        ax.set_xlabel("time after mission start, s")
        ax.legend(loc="best", fontsize=8)
        fig.tight_layout()
        fig.savefig(d / "beta.png", dpi=90)
        plt.close(fig)
        plots.append(("β_k against threshold (fault windows shaded)", "beta.png"))

    lines = [f"# Scenario {sc.name}: {'PASS' if result['passed'] else 'FAIL'}", ""]
    if sc.description:
        lines += [sc.description, ""]
    lines += [f"Seed {sc.seed}, airframe {sc.airframe} (autopilot's model {sc.model or sc.airframe}), sensors {sc.sensors}, wind {list(sc.wind)} m/s, "
              f"turbulence {sc.turbulence}; parameters {sc.params or 'defaults'}.", "",
              f"{result['sim_time']:.0f} s simulated in {result['wall_time']:.1f} s "
              f"({result['realtime_factor']:.1f}x real time)."]
    if result.get("error"):
        lines += ["", f"**Run stopped:** {result['error']}"]
    lines += ["", "| expectation | limit | measured | result | note |", "|---|---|---|---|---|"]
    for c in result["checks"]:
        m = c["measured"]
        lines.append(f"| {c['label']} | {c['limit']:g} | {'—' if m is None else f'{m:.3g}'} | "
                     f"{'pass' if c['passed'] else '**FAIL**'} | {c['note']} |")
    if result["timeline"]:
        lines += ["", "## Timeline (s after the mission start)", ""]
        lines += [f"- {e['t']:.2f} s: {e['what']}" for e in result["timeline"]]
    if result["detections"]:
        lines += ["", "## Fault reports of the autopilot", ""]
        lines += [f"- {e['t']:.2f} s: {e['text']}" for e in result["detections"][:50]]
    for title, name in plots:
        lines += ["", f"## {title}", "", f"![{title}]({name})"]
    path = d / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
