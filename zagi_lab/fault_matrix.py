"""Every fault kind on every channel: the sweep that says what each filter does with it.

The book's linear model (Eq. 2.39, :mod:`zagi_lab.book_model`) at dt = 0.1 s, Q = 1e-4 I and the
R of Eq. 4.36, as in :mod:`zagi_lab.bookcases`; but the fault is any of the §3.12 sensor kinds on
any of the nine measured states, or an actuator fault on any of the four input columns, and the
inputs move (an actuator fault is only observable while its input moves: the book's constant
u = [0.2, 0, 0, 0.2] never moves the throttle or aileron and hides a stuck surface).

One *row* is a fault (kind, channel or column); one *run* is a row with one seed and one filter.
A run lasts 100 s: fault-free from 0 to 40 s, the fault from 40 to 70 s, fault-free again after.
Its figures:

- **error ratio**: mean |x_hat - x| over the fault window divided by that over 10-40 s, per
  state, the worst state; for zero-output and freeze rows the faulty state itself is left out,
  as Table 5.7 does (no filter can know what a sensor that reads nothing should have read);
- **delay**: time from the fault's start to the first step that raises an alarm (NaN: never);
- **verdict %**: of the fault steps that raise an alarm, the share whose verdict (sensor or
  actuator) is the fault's; **channel %**: the share that also name its channel or column;
- **false-alarm rate**: the share of fault-free steps (after a 5 s start) that raise an alarm.

Pure numpy; :func:`sweep` runs rows in parallel processes. ``scripts/fault_matrix.py`` is the CLI.
"""

from __future__ import annotations

import math
import zlib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass

import numpy as np

from autopilot.estimation import KalmanFilter, make_filter

from . import book_model as bm
from .bookcases import Q_BOOK, WINDOW

__all__ = ["ACTUATOR_KINDS", "FILTERS", "INPUTS", "ORACLE", "Row", "SENSOR_KINDS", "magnitude", "rows", "run", "scorecard", "summarise", "sweep", "table"]

STATES = bm.STATES
SIGMA = bm.SIGMA
INPUTS = ("elevator", "throttle", "aileron", "rudder")
FILTERS = ("okf", "rkf_multiple", "rakf", "rakf_bank", "gating")
#: the bound, not a filter one can build: the optimal filter told the fault -- during the fault
#: window it does without the faulty sensor (Table 5.7's view), or, for a noise increment, uses it
#: with its true variance; or it uses the true input column and the input the surface really made
ORACLE = "oracle"
#: sensor fault kinds (§3.12) and the size used, in units of the channel's sigma (Eq. 4.36)
SENSOR_KINDS = {"bias": 10.0, "drift": 1.0, "noise": 10.0, "zero": None, "freeze": None, "scale": 3.0,
                "spike": 30.0}
#: actuator fault kinds: loss of effectiveness to the given fraction, or stuck where it was
ACTUATOR_KINDS = {"loe50": 0.5, "loe90": 0.1, "stuck": None}
DT = bm.DT
STEPS = 1000
FAULT = (40.0, 70.0)
CLEAN = (10.0, 40.0)
SETTLE = 5.0
SPIKE_PERIOD = 2.0


class _Oracle(KalmanFilter):
    """The optimal filter with what :data:`ORACLE` is told: ``told_scale`` (or None) is the
    measurement-noise scale of the step, applied as the robust filters apply theirs (S* R,
    Eq. 5.13); it never reports a fault."""

    told_scale = None

    def adapt(self, beta, e, H, hph, fpf, gqg, u):
        return "none", (self.I_m if self.told_scale is None else self.told_scale), self.I_n


@dataclass(frozen=True)
class Row:
    kind: str               # a SENSOR_KINDS or ACTUATOR_KINDS key
    channel: str            # a state (sensor faults) or an input (actuator faults)

    @property
    def actuator(self) -> bool:
        return self.kind in ACTUATOR_KINDS

    @property
    def name(self) -> str:
        return f"{'actuator' if self.actuator else 'sensor'}:{self.channel}:{self.kind}"


def rows(sensor_kinds=None, actuator_kinds=None, channels=None, inputs=None) -> list[Row]:
    """Every sensor kind on every state, then every actuator kind on every input column."""
    out = [Row(k, c) for k in (sensor_kinds or SENSOR_KINDS) for c in (channels or STATES)]
    out += [Row(k, c) for k in (actuator_kinds or ACTUATOR_KINDS) for c in (inputs or INPUTS)]
    return out


def magnitude(kind: str, size: float = 1.0):
    """The fault's size (:data:`SENSOR_KINDS`, :data:`ACTUATOR_KINDS`) scaled by ``size``: sigmas
    times ``size``; a scale factor's error (3 -> 1 + 2 size); an effectiveness's loss (to 50 % ->
    to 1 - 0.5 size, at least none). ``None`` for the kinds without one (zero, freeze, stuck)."""
    if kind in SENSOR_KINDS:
        v = SENSOR_KINDS[kind]
        if v is None:
            return None
        return 1.0 + (v - 1.0) * size if kind == "scale" else v * size
    v = ACTUATOR_KINDS[kind]
    if v is None or size == 1.0:                 # (1 - (1 - 0.1) is not 0.1 in floating point)
        return v
    return max(0.0, 1.0 - (1.0 - v) * size)


def input_signal(t: float, profile: str) -> np.ndarray:
    """The inputs at ``t``: ``book`` holds Sec. 4.5's u; ``varying`` adds doublets on every column
    (period 8, 10, 6, 12 s, so no two columns move alike)."""
    u = bm.U_BOOK.copy()
    if profile == "book":
        return u
    periods = (8.0, 10.0, 6.0, 12.0)
    amps = (0.05, 0.1, 0.05, 0.05)
    for j, (per, amp) in enumerate(zip(periods, amps)):
        u[j] += amp * (1.0 if (t % per) < per / 2 else -1.0)
    return u


def run(row: Row, filt: str, seed: int, profile: str = "varying", options: dict | None = None,
        detail: bool = False, size: float = 1.0) -> dict:
    """One run (see the module docstring): the figures of ``filt`` on ``row`` with ``seed``;
    ``detail`` adds the per-step absolute errors (``errors``, steps x states) and the verdicts
    (``faults``, ``channels``) -- what to look at when a row fails; ``size`` scales the fault
    (:func:`magnitude`)."""
    mag = magnitude(row.kind, size)
    rng = np.random.default_rng([seed, zlib.crc32(row.name.encode())])   # the same noise for every filter
    F, Bd = bm.discrete(DT)
    R = np.diag(SIGMA ** 2)
    told = {"B": Bd, "H": np.eye(9)}          # what the oracle is told, step by step
    h_without = np.eye(9)                     # the oracle doing without the faulty sensor
    noise_told = np.ones(9)                   # and the noise scale it is told in the fault window
    if not row.actuator and row.kind == "noise":
        # a noisier sensor still measures its state: told its variance, the optimal filter uses it
        noise_told[STATES.index(row.channel)] = mag ** 2
    elif not row.actuator:
        h_without[STATES.index(row.channel), STATES.index(row.channel)] = 0.0   # its gain column is zero
    if filt == ORACLE:
        f = _Oracle(F, lambda x, u: told["B"], lambda x: told["H"], Q_BOOK, R, np.zeros(9), np.eye(9))
    else:
        f = make_filter(filt, F, Bd, np.eye(9), Q_BOOK, R, np.zeros(9), np.eye(9), alpha=0.01, window=WINDOW,
                        **(options or {}))
    x = np.zeros(9)
    c = STATES.index(row.channel) if not row.actuator else INPUTS.index(row.channel)
    held = None                       # freeze: the reading at the onset; stuck: the input at the onset
    err, alarm, verdict_ok, channel_ok, in_fault, clean = [], [], [], [], [], []
    faults, channels = [], []
    for i in range(1, STEPS + 1):
        t = i * DT
        u_cmd = input_signal(t - DT, profile)
        active = FAULT[0] <= t < FAULT[1] - 1e-9
        u_true = u_cmd.copy()
        b_true = Bd
        if active and row.actuator:
            if row.kind == "stuck":
                held = u_cmd[c] if held is None else held
                u_true[c] = held
            else:
                b_true = Bd.copy()
                b_true[:, c] *= mag
        x = F @ x + b_true @ u_true
        noise = rng.standard_normal(9) * SIGMA
        if active and not row.actuator and row.kind == "noise":
            noise[c] *= mag
        z = x + noise
        if active and not row.actuator:
            s = SIGMA[c]
            if row.kind == "bias":
                z[c] += mag * s
            elif row.kind == "drift":
                z[c] += mag * s * (t - FAULT[0])
            elif row.kind == "zero":
                z[c] = 0.0
            elif row.kind == "freeze":
                held = z[c] if held is None else held
                z[c] = held
            elif row.kind == "scale":
                z[c] = x[c] * mag + noise[c]
            elif row.kind == "spike" and round((t - FAULT[0]) / DT) % round(SPIKE_PERIOD / DT) == 0:
                z[c] += mag * s
        u_in = u_cmd
        if filt == ORACLE:
            told["B"], told["H"] = b_true, (h_without if active else np.eye(9))
            f.told_scale = np.diag(noise_told) if active and row.kind == "noise" else None
            if active and row.actuator:
                u_in = u_true
        r = f.step(z, u_in)
        err.append(np.abs(r.x - x))
        a = r.fault != "none"
        alarm.append(a)
        in_fault.append(active)
        clean.append(not active and t >= SETTLE and not (FAULT[1] <= t < FAULT[1] + 10.0))
        want = "actuator" if row.actuator else "sensor"
        if detail:
            faults.append(r.fault)
            channels.append(named_channel(r, r.fault) if a else None)
        verdict_ok.append(a and r.fault == want)
        channel_ok.append(a and r.fault == want and named_channel(r, want) == row.channel)
    t = np.arange(1, STEPS + 1) * DT
    err = np.array(err)
    fw = (t >= FAULT[0] - 1e-9) & (t < FAULT[1] - 1e-9)
    cw = (t >= CLEAN[0] - 1e-9) & (t < CLEAN[1] - 1e-9)
    ratio = err[fw].mean(axis=0) / np.maximum(err[cw].mean(axis=0), 1e-12)
    if not row.actuator and row.kind in ("zero", "freeze"):
        ratio[c] = 0.0                # Table 5.7: judged on the other states
    alarm, in_fault, clean = np.array(alarm), np.array(in_fault), np.array(clean)
    fault_alarms = alarm & in_fault
    first = np.flatnonzero(fault_alarms)
    n_alarm = int(fault_alarms.sum())
    out = {"row": row.name, "filter": filt, "seed": seed, "error_ratio": float(ratio.max()),
            "worst_state": STATES[int(ratio.argmax())],
            "delay": float(t[first[0]] - FAULT[0]) if first.size else math.nan,
            "alarm_steps": n_alarm,
            "verdict_pct": 100.0 * float(np.array(verdict_ok)[in_fault].sum()) / n_alarm if n_alarm else math.nan,
            "channel_pct": 100.0 * float(np.array(channel_ok)[in_fault].sum()) / n_alarm if n_alarm else math.nan,
            "false_alarm_rate": float(alarm[clean].mean()),
            "observable_book_u": observable_under_book_u(row)}
    if detail:
        out.update(errors=err, faults=faults, channels=channels)
    return out


def named_channel(r, verdict: str) -> str | None:
    """The channel a step's result names: a StepResult ``channel`` if the filter gives one; else
    for a sensor verdict the largest MNSF (S*) or, for the gating filter, the largest test ratio."""
    if r.channel_index is not None:
        return (STATES if verdict == "sensor" else INPUTS)[r.channel_index]
    if verdict != "sensor":
        return None
    if r.test_ratio is not None:
        return STATES[int(np.argmax(r.test_ratio))]
    d = np.diag(r.scale)
    return STATES[int(np.argmax(d))] if d.max() > 1.0 else None


def observable_under_book_u(row: Row) -> bool:
    """Whether the fault changes what the aircraft does under the book's constant u (sensor faults
    always show in their channel; an actuator column the book's u leaves at zero, or a constant
    input held stuck, does not)."""
    if not row.actuator:
        return True
    if row.kind == "stuck":
        return False
    return bool(bm.U_BOOK[INPUTS.index(row.channel)] != 0.0)


def _run_task(args):
    return run(*args)


def sweep(row_list, filters=FILTERS, seeds=range(20), profile="varying", jobs: int = 2, progress=None,
          size: float = 1.0) -> list[dict]:
    """Every run of ``row_list`` × ``filters`` × ``seeds``; ``progress(done, total)`` as they end;
    ``size`` scales every fault (:func:`magnitude`)."""
    tasks = [(r, f, s, profile, None, False, size) for r in row_list for f in filters for s in seeds]
    out = []
    if jobs <= 1:
        for i, task in enumerate(tasks, 1):
            out.append(_run_task(task))
            if progress:
                progress(i, len(tasks))
        return out
    with ProcessPoolExecutor(jobs) as ex:
        for i, res in enumerate(ex.map(_run_task, tasks, chunksize=8), 1):
            out.append(res)
            if progress:
                progress(i, len(tasks))
    return out


def summarise(results: list[dict]) -> list[dict]:
    """Per row and filter: the means over seeds (NaN-aware), and how many seeds detected."""
    groups: dict[tuple, list[dict]] = {}
    for r in results:
        groups.setdefault((r["row"], r["filter"]), []).append(r)
    out = []
    for (row, filt), rs in groups.items():
        def mean(key):
            v = np.array([x[key] for x in rs], float)
            return float(np.nanmean(v)) if np.isfinite(v).any() else math.nan
        out.append({"row": row, "filter": filt, "seeds": len(rs), "error_ratio": mean("error_ratio"),
                    "vs_okf": math.nan,
                    "error_ratio_max": float(max(x["error_ratio"] for x in rs)),
                    "detected": sum(math.isfinite(x["delay"]) for x in rs), "delay": mean("delay"),
                    "verdict_pct": mean("verdict_pct"), "channel_pct": mean("channel_pct"),
                    "false_alarm_rate": mean("false_alarm_rate"),
                    "observable_book_u": rs[0]["observable_book_u"]})
    okf = {o["row"]: o["error_ratio"] for o in out if o["filter"] == "okf"}
    for o in out:                     # the issue's "error <= 1/3 of the OKF's": ratio of the error ratios
        if o["row"] in okf and okf[o["row"]] > 0:
            o["vs_okf"] = o["error_ratio"] / okf[o["row"]]
    return out


def table(summary: list[dict], filters=FILTERS) -> str:
    """Markdown: one line per row, each cell the filters' figures in ``filters`` order."""
    by = {(s["row"], s["filter"]): s for s in summary}
    names = list(dict.fromkeys(s["row"] for s in summary))
    f = lambda v, d=2: "—" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{d}f}"
    pct = lambda v: "—" if v is None or math.isnan(v) else f"{v:.0f}"
    head = " / ".join(filters)
    out = [f"| fault | obs. under book u | error ratio ({head}) | vs OKF | seeds detected | delay s | verdict % | "
           f"channel % | false-alarm rate |", "|---|---|---|---|---|---|---|---|---|"]
    for n in names:
        cells = [by.get((n, k)) for k in filters]
        get = lambda key, fmt: " / ".join(fmt(c[key]) if c else "—" for c in cells)
        seeds = next(c["seeds"] for c in cells if c)
        detected = " / ".join(str(c["detected"]) if c else "—" for c in cells) + f" (of {seeds})"
        out.append(f"| {n} | {'yes' if cells[0]['observable_book_u'] else 'no'} | {get('error_ratio', f)} | "
                   f"{get('vs_okf', f)} | {detected} | {get('delay', lambda v: f(v, 1))} | "
                   f"{get('verdict_pct', pct)} | {get('channel_pct', pct)} | {get('false_alarm_rate', lambda v: f(v, 3))} |")
    return "\n".join(out)


def as_dict(row: Row) -> dict:
    return asdict(row)


#: the acceptance targets per row: a sensor row's error ratio at most 2 -- or, where the oracle's
#: own ratio is above 2 (no filter can do better than the optimal filter told the fault: the h
#: noise row), within 10 % of the oracle's; an actuator row's error at most a third of the OKF's;
#: verdict and channel of the alarms; the false-alarm rate of fault-free steps at most alpha
TARGETS = {"sensor_error_ratio": 2.0, "oracle_margin": 1.1, "actuator_vs_okf": 1 / 3, "verdict_pct": 95.0,
           "channel_pct": 90.0, "false_alarm_rate": 0.01}


def sensor_target(row: dict, oracle: dict) -> float:
    """The error ratio a sensor row must stay within (:data:`TARGETS`): 2, or 1.1 times the
    oracle's where the oracle's is above 2 (``oracle``: row name -> its error ratio)."""
    bound = oracle.get(row["row"], math.nan)
    if math.isfinite(bound) and bound > TARGETS["sensor_error_ratio"]:
        return TARGETS["oracle_margin"] * bound
    return TARGETS["sensor_error_ratio"]


def shortfalls(summary: list[dict], filt: str) -> list[str]:
    """The rows where ``filt`` misses a target, each with the figures that miss (what a report
    lists as still short)."""
    oracle = {x["row"]: x["error_ratio"] for x in summary if x["filter"] == ORACLE}
    out = []
    for x in (x for x in summary if x["filter"] == filt):
        miss = []
        if x["row"].startswith("sensor") and x["error_ratio"] > sensor_target(x, oracle):
            miss.append(f"error ratio {x['error_ratio']:.2f} (target {sensor_target(x, oracle):.2f})")
        if x["row"].startswith("actuator") and not x["vs_okf"] <= TARGETS["actuator_vs_okf"]:
            miss.append(f"{x['vs_okf']:.2f} of the OKF's error")
        for key, name in (("verdict_pct", "verdict"), ("channel_pct", "channel")):
            if not x[key] >= TARGETS[key]:
                miss.append(f"{name} {x[key]:.0f} %")
        if not x["false_alarm_rate"] <= TARGETS["false_alarm_rate"]:
            miss.append(f"false alarms {100 * x['false_alarm_rate']:.1f} %")
        if miss:
            out.append(f"{x['row']}: " + ", ".join(miss))
    return out


def scorecard(summary: list[dict], filters=FILTERS) -> str:
    """Per filter, how many rows meet each target (:data:`TARGETS`; the oracle's figures, when the
    summary has them, set the sensor rows' bound: :func:`sensor_target`). Verdict and channel
    count the rows observable under the input profile."""
    oracle = {x["row"]: x["error_ratio"] for x in summary if x["filter"] == ORACLE}
    head = "sensor rows <= 2 or within 10 % of the oracle" if oracle else "sensor rows error ratio <= 2"
    lines = [f"| filter | {head} | actuator rows <= 1/3 OKF | verdict >= 95 % | "
             "channel >= 90 % | false alarms <= 0.01 |", "|---|---|---|---|---|---|"]
    for filt in (f for f in filters if f != ORACLE):
        rs = [x for x in summary if x["filter"] == filt]
        sens = [x for x in rs if x["row"].startswith("sensor")]
        act = [x for x in rs if x["row"].startswith("actuator")]
        ok = lambda cond, xs: f"{sum(1 for x in xs if cond(x))}/{len(xs)}"
        lines.append(f"| {filt} | {ok(lambda x: x['error_ratio'] <= sensor_target(x, oracle), sens)} | "
                     f"{ok(lambda x: x['vs_okf'] <= TARGETS['actuator_vs_okf'], act)} | "
                     f"{ok(lambda x: x['verdict_pct'] >= TARGETS['verdict_pct'], rs)} | "
                     f"{ok(lambda x: x['channel_pct'] >= TARGETS['channel_pct'], rs)} | "
                     f"{ok(lambda x: x['false_alarm_rate'] <= TARGETS['false_alarm_rate'], rs)} |")
    return "\n".join(lines)
