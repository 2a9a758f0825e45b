"""The closed-loop fault matrix: every fault kind on every channel the SITL can break, flown.

Where :mod:`zagi_lab.fault_matrix` sweeps the filters on the book's linear model, this flies the
whole aircraft: each *row* is a fault -- one of the §3.12 sensor kinds on one channel of every
sensor the autopilot uses (rate gyros, accelerometers, magnetometer, barometer, GPS, the three
airspeed sensors, the AoA and AoS vanes, the attitude unit), or a loss of effectiveness (50 %,
90 %) or a stuck surface (where it is, and hard over) on every servo, or the motor losing half,
nine tenths or all of its thrust -- injected at a random time and place of a mission (seeded),
in calm air on even seeds and light turbulence on odd ones, for each estimator asked for. Every
run is a scenario flown by the batch engine on :func:`groundstation.campaign.fly_plan` (local
worker processes or a Dask cluster), so a row is what a user's own scenario file would give.

Per run (:func:`outcome`): *completed* (the mission), *returned* (the autopilot chose to return
and circles home or the nearer rally point, where PX4's RTL goes, within 150 m), *landed* (a
touchdown no harder than a belly landing -- 3 m/s sink, 20 deg bank -- where the autopilot chose
to land, within 100 m), *flying* (in the air at the end, the mission not done) or *lost*; whether
the first report after the fault names the fault's channel; its delay; reports before the fault
(false alarms); the height lost; the cross-track RMS. :func:`table` gives the
Markdown per row and estimator, :func:`scorecard` the share of rows that meet the targets.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from pathlib import Path

__all__ = ["ESTIMATORS", "Row", "names", "outcome", "rows", "scenario", "scorecard", "summarise", "table"]

#: the estimators the table sets side by side (EST_TYPE -> label)
ESTIMATORS = {0: "OKF", 4: "gating", 3: "RAKF", 5: "RAKF-bank (default)"}
#: the sensor channels: (unit, instance, axis, the channel's name, the names a report may give it)
CHANNELS = [
    ("gyro", 1, 1, "gyro p", ("p",)), ("gyro", 1, 2, "gyro q", ("q",)), ("gyro", 1, 3, "gyro r", ("r",)),
    ("accel", 1, 1, "accel x", ("accelerometer x",)), ("accel", 1, 2, "accel y", ("accelerometer y",)),
    ("accel", 1, 3, "accel z", ("accelerometer z",)),
    ("mag", 1, 1, "mag x", ("magnetometer",)), ("mag", 1, 2, "mag y", ("magnetometer",)),
    ("mag", 1, 3, "mag z", ("magnetometer",)),
    ("baro", 1, 0, "baro", ("h", "baro")),
    ("gps", 1, 1, "GPS north", ("GPS position", "gps")), ("gps", 1, 2, "GPS east", ("GPS position", "gps")),
    ("gps", 1, 3, "GPS down", ("GPS position", "gps")),
    *[("airspeed", k, 0, f"TAS{k}", (f"TAS{k}", "u", "airspeed")) for k in (1, 2, 3)],
    *[("aoa", k, 0, f"AoA{k}", (f"AoA{k}", "w")) for k in (1, 2, 3)],
    *[("aos", k, 0, f"AoS{k}", (f"AoS{k}", "beta")) for k in (1, 2)],
    ("attitude", 1, 1, "attitude phi", ("phi",)), ("attitude", 1, 2, "attitude theta", ("theta",)),
    ("attitude", 1, 3, "attitude psi", ("psi",)),
]
SENSOR_KINDS = ("bias", "drift", "loss_of_accuracy", "freeze", "calibration", "noise_increment", "zero", "spike",
                "dropout", "intermittent")
#: the actuator rows: (unit, instance, kind, magnitude, the row's name, the name a report gives it)
SERVOS = ((1, "left elevon"), (2, "right elevon"), (3, "rudder"))
ACTUATORS = [
    *[(("servo", k, "loss_of_effectiveness", 0.5, f"{name} at 50 %", name),
       ("servo", k, "loss_of_effectiveness", 0.1, f"{name} at 10 %", name),
       ("servo", k, "stuck", math.nan, f"{name} stuck", name),
       ("servo", k, "stuck", 0.45, f"{name} stuck hard over", name)) for k, name in SERVOS],
    (("motor", 1, "loss_of_effectiveness", 0.5, "motor at 50 %", "throttle"),
     ("motor", 1, "loss_of_effectiveness", 0.1, "motor at 10 %", "throttle"),
     ("motor", 1, "motor_off", math.nan, "motor off", "throttle")),
]
#: the mission: a rectangle at 100 m (two minutes), a rally point beside it, the fault 20-40 s after
#: the start; a run ends at the mission's completion, a landing, or TIMEOUT s
MISSION = [[350, 0, 100], [350, 250, 100], [0, 250, 100], [0, 0, 100]]
RALLY = [[150, 450, 60]]
FAULT_WINDOW = (20.0, 40.0)
TIMEOUT = 240.0
SAFE_SINK, SAFE_BANK, SAFE_DISTANCE = 3.0, 20.0, 100.0


@dataclass(frozen=True)
class Row:
    unit: str
    instance: int
    axis: int
    kind: str
    magnitude: float
    name: str                 # what the table calls it
    named_as: tuple           # the channel names a report may give it

    @property
    def actuator(self) -> bool:
        return self.unit in ("servo", "motor")


def rows() -> list[Row]:
    """Every sensor kind on every channel, then every actuator row. A sensor row may also be named
    by its unit, where the health watcher reports the unit by the SITL's name
    (:data:`autopilot.core.HEALTH_REPORTED`: "gyro: no valid data", "baro: intermittent data"): the
    SITL's dropout and intermittent lose the whole unit, and a barometer reading zero is out of
    range. The air-data sensors' own names are already their channels' ("TAS2: no valid data").
    A dropout or an intermittent unit is named by any of its channels (the attitude unit's theta
    lost with its phi: "phi" names the unit that failed)."""
    from autopilot.core import HEALTH_REPORTED
    out = []
    for unit, inst, axis, name, named in CHANNELS:
        unit_names = tuple(dict.fromkeys(n for u, i, _, _, ns in CHANNELS if (u, i) == (unit, inst) for n in ns))
        for kind in SENSOR_KINDS:
            names = named + ((unit,) if unit in HEALTH_REPORTED and unit not in named else ())
            if kind in ("dropout", "intermittent"):
                names = names + tuple(n for n in unit_names if n not in names)
            out.append(Row(unit, inst, axis, kind, math.nan, f"{name} {kind.replace('_', ' ')}", names))
    for group in ACTUATORS:
        for unit, inst, kind, mag, name, named in group:
            out.append(Row(unit, inst, 0, kind, mag, name, (named,)))
    return out


def fault_time(row: Row, seed: int) -> float:
    """When the fault starts (s after the mission start): seeded, the same for every estimator."""
    u = (zlib.crc32(f"{row.name}/{seed}".encode()) % 10007) / 10007.0
    return FAULT_WINDOW[0] + (FAULT_WINDOW[1] - FAULT_WINDOW[0]) * u


def scenario(row: Row, seed: int, est_type: int):
    """The run of ``row`` with ``seed`` and estimator ``est_type``, as a checked scenario."""
    from groundstation.scenario import parse_scenario
    tf = fault_time(row, seed)
    fault = {"at": round(tf, 2), "action": "fault", "id": "fault", "unit": row.unit, "instance": row.instance,
             "kind": row.kind, "axis": row.axis}
    if not math.isnan(row.magnitude):
        fault["magnitude"] = row.magnitude
    doc = {"name": f"cl-{row.name.replace(' ', '_').replace('%', 'pc')}"[:60],
           "sim": {"seed": seed, "turbulence": "light" if seed % 2 else "none"},
           "params": {"EST_TYPE": est_type}, "mission": {"local": MISSION}, "rally": {"local": RALLY},
           "timeline": [fault], "timeout": TIMEOUT}
    return parse_scenario(doc, doc["name"], Path("."))


def _site(events: list) -> tuple | None:
    """Where a forced landing was chosen (n, e): home or the rally point, from its announcement."""
    for t, _, text in events:
        if "gliding to home" in text:
            return 0.0, 0.0
        if "gliding to rally point 1" in text:
            return float(RALLY[0][0]), float(RALLY[0][1])
        if "landing straight ahead" in text:
            return None
    return None


def names(text: str, row: Row) -> bool:
    """Whether a report names the row's channel: the bank's and the checks' "detected: p", the
    FDI's "TAS1 faulty", a unit's loss "gyro: no valid data" (see :func:`rows`)."""
    return any(f"detected: {n}" in text or f"{n} faulty" in text or text.startswith(f"{n}: ")
               for n in row.named_as)


def outcome(row: Row, result: dict, run_dir: Path) -> dict:
    """The figures of one run (see the module docstring)."""
    from contract.truthfile import read_truth
    from groundstation.runner import read_events
    from groundstation.scenario import is_detection, touchdown_state
    t0 = result.get("mission_start") or 0.0
    tf = t0 + (min(result.get("faults", {}).values(), default=math.nan))
    truth = read_truth(run_dir / "truth.csv") if (run_dir / "truth.csv").exists() else []
    events = read_events(run_dir / "events.csv") if (run_dir / "events.csv").exists() else []
    dets = [(t, text) for t, sev, text in events if sev <= 2 and is_detection(text)]
    after = [(t, text) for t, text in dets if t >= tf - 1e-9]
    first = after[0] if after else None
    named = bool(first) and names(first[1], row)
    named_any = any(names(text, row) for _, text in after)
    before = [r for r in truth if tf - 5.0 <= r["t"] < tf and r.get("state", 1) == 1]
    h0 = sum(-r["pd"] for r in before) / len(before) if before else math.nan
    low = min((-r["pd"] for r in truth if r["t"] >= tf and r.get("state", 1) == 1), default=math.nan)
    landed_at = next((r for r in truth if r.get("state") == 2), None)
    status = "lost"
    if result.get("complete_at") is not None:
        status = "completed"
    elif landed_at is not None:
        sink, bank = touchdown_state(truth)
        site = _site(events)
        near = site is not None and math.hypot(landed_at["pn"] - site[0], landed_at["pe"] - site[1]) <= SAFE_DISTANCE
        if sink <= SAFE_SINK and bank <= SAFE_BANK and near:
            status = "landed"
    elif truth and truth[-1].get("state", 1) == 1:
        last = truth[-1]
        # brought home (or to the rally point PX4's RTL goes to when it is nearer) and circling
        # it; or not done
        there = min(math.hypot(last["pn"] - n, last["pe"] - e) for n, e, _ in [(0.0, 0.0, 0.0)] + RALLY)
        returned = any("returning to launch" in text for _, _, text in events)
        status = "returned" if returned and there < 150.0 and -last["pd"] > 20.0 else "flying"
    fig = result.get("figures") or {}
    return {"row": row.name, "seed": result.get("seed"), "status": status, "named": named, "named_any": named_any,
            "delay": (first[0] - tf) if first else math.nan,
            "false_alarms": sum(1 for t, _ in dets if t < tf),
            "height_lost": max(0.0, h0 - low) if math.isfinite(h0) and math.isfinite(low) else math.nan,
            "crosstrack_rms": fig.get("crosstrack_rms", math.nan), "error": result.get("error") or ""}


def summarise(outcomes: list[dict]) -> list[dict]:
    """Per row and estimator: the share of seeds completed or landed, named right, the delay,
    false alarms, height lost and cross-track RMS (means)."""
    groups: dict = {}
    for o in outcomes:
        groups.setdefault((o["row"], o["est"]), []).append(o)
    out = []
    for (row, est), os_ in groups.items():
        def mean(key):
            v = [o[key] for o in os_ if isinstance(o[key], float) and math.isfinite(o[key])]
            return sum(v) / len(v) if v else math.nan
        n = len(os_)
        out.append({"row": row, "est": est, "seeds": n,
                    "completed": sum(o["status"] == "completed" for o in os_),
                    "landed": sum(o["status"] in ("landed", "returned") for o in os_),
                    "flying": sum(o["status"] == "flying" for o in os_),
                    "lost": sum(o["status"] == "lost" for o in os_),
                    "named": sum(o["named"] for o in os_) / n, "delay": mean("delay"),
                    "false_alarms": sum(o["false_alarms"] for o in os_), "height_lost": mean("height_lost"),
                    "crosstrack_rms": mean("crosstrack_rms")})
    return out


def _f(v, d=1):
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{d}f}"


def table(summary: list[dict], estimators) -> str:
    """Markdown: a line per row; per estimator "completed+landed/seeds (lost), named %, delay s,
    false alarms, height lost m"."""
    by = {(s["row"], s["est"]): s for s in summary}
    names = list(dict.fromkeys(s["row"] for s in summary))
    head = " | ".join(ESTIMATORS.get(e, str(e)) for e in estimators)
    lines = [f"| fault | {head} |", "|---|" + "---|" * len(estimators)]
    for n in names:
        cells = []
        for e in estimators:
            s = by.get((n, e))
            if s is None:
                cells.append("—")
                continue
            ok = s["completed"] + s["landed"]
            cells.append(f"{ok}/{s['seeds']}" + (f" ({s['lost']} lost)" if s["lost"] else "")
                         + f", named {100 * s['named']:.0f} %, {_f(s['delay'])} s, fa {s['false_alarms']}, "
                           f"-{_f(s['height_lost'], 0)} m")
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: the targets per row: the share of seeds that complete or land safely, named right
TARGETS = {"flown": 1.0, "named": 0.9}


def scorecard(summary: list[dict], estimators) -> str:
    """Per estimator: rows where every seed completed or landed safely, rows named right on 90 %
    of seeds or more, rows lost on every seed (uncommanded crashes), false alarms."""
    lines = ["| estimator | rows flown safely (every seed) | rows named right (>= 90 %) | rows lost on every seed | "
             "false alarms |", "|---|---|---|---|---|"]
    for e in estimators:
        rs = [s for s in summary if s["est"] == e]
        if not rs:
            continue
        safe = sum(1 for s in rs if s["completed"] + s["landed"] == s["seeds"])
        named = sum(1 for s in rs if s["named"] >= TARGETS["named"])
        lost = sum(1 for s in rs if s["lost"] == s["seeds"])
        fa = sum(s["false_alarms"] for s in rs)
        lines.append(f"| {ESTIMATORS.get(e, e)} | {safe}/{len(rs)} | {named}/{len(rs)} | {lost} | {fa} |")
    return "\n".join(lines)


def misses(summary: list[dict], est: int) -> list[str]:
    """The rows where ``est`` misses a target, with what it got."""
    out = []
    for s in summary:
        if s["est"] != est:
            continue
        why = []
        if s["completed"] + s["landed"] < s["seeds"]:
            why.append(f"{s['completed']} completed, {s['landed']} landed, {s['flying']} still flying, "
                       f"{s['lost']} lost of {s['seeds']}")
        if s["named"] < TARGETS["named"]:
            why.append(f"named right on {100 * s['named']:.0f} %")
        if why:
            out.append(f"{s['row']}: " + "; ".join(why))
    return out

