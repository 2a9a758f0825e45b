"""``zagi-gcs campaign``: one scenario over many seeds and variants, in parallel, aggregated.

Every run is a whole stack in lockstep on a port instance of its own, so runs never share a
socket: locally ``jobs`` at a time in threads (each run is two processes), or with ``cluster``
as tasks on a Dask distributed cluster, each starting its stack where it lands. Runs are
deterministic (the SITL is held at every action, see :mod:`groundstation.runner`), so a campaign
gives the same table whichever way it runs.

Instances: a run claims ``base + 7 k`` (instances go up to 99) for the first k whose ports are
free and not claimed by another run on the machine (a lock file in the temp folder); differences
of multiples of 7 never hit DESIGN.md's port overlaps (1, 5 and 6 instances apart).
"""

from __future__ import annotations

import csv
import itertools
import math
import os
import re
import socket
import statistics
import tempfile
import threading
from concurrent.futures import ThreadPoolExecutor, as_completed
from datetime import datetime, timezone
from pathlib import Path

from .scenario import ScenarioError, _matches, is_detection, load_scenario


class CampaignError(ValueError):
    """A campaign that cannot start (bad --vary, a broken scenario, no Dask)."""


def _number_or_text(v: str):
    v = v.strip()
    for kind in (int, float):
        try:
            return kind(v)
        except ValueError:
            pass
    return v


def parse_vary(specs: list[str]) -> list[tuple[str, list]]:
    """``["params.EST_TYPE=0,3"]`` -> ``[("params.EST_TYPE", [0, 3])]`` (numbers where they parse;
    ``sim.wind=0:0:0,0:4:0`` gives two list values)."""
    out = []
    for spec in specs:
        key, sep, values = spec.partition("=")
        if not sep or not key or not values:
            raise CampaignError(f"--vary {spec!r}: give KEY=V1,V2,... (e.g. params.EST_TYPE=0,3)")
        vals = []
        for v in values.split(","):
            v = v.strip()
            if ":" in v:                                 # a list value: sim.wind=0:4:0 is [0, 4, 0]
                vals.append([_number_or_text(x) for x in v.split(":")])
            else:
                vals.append(_number_or_text(v))
        out.append((key.strip(), vals))
    return out


def variants(vary: list[tuple[str, list]]) -> list[dict]:
    if not vary:
        return [{}]
    keys = [k for k, _ in vary]
    return [dict(zip(keys, combo)) for combo in itertools.product(*(v for _, v in vary))]


# -- port instances ------------------------------------------------------------------------------------
_claim_lock = threading.Lock()


def _ports_free(n: int) -> bool:
    from contract.ports import AUTOPILOT_GCS_PORT, GCS_API_PORT, HIL_PORT, WORLD_PORT, port
    # the ports an instance's processes and clients bind; not QGroundControl's 14550, which every
    # instance only sends to (a running QGroundControl holds it)
    for base in (HIL_PORT, WORLD_PORT, GCS_API_PORT, AUTOPILOT_GCS_PORT):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind(("127.0.0.1", port(base, n)))
        except OSError:
            return False
        finally:
            s.close()
    return True


def claim_instance(base: int = 0, step: int = 7) -> tuple[int, Path]:
    """The first free instance ``base + step k`` (<= 99) on this machine, with its lock file."""
    with _claim_lock:
        for n in range(base, 100, step):
            lock = Path(tempfile.gettempdir()) / f"zagi-instance-{n}.lock"
            try:
                fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                try:
                    pid = int(lock.read_text() or 0)
                    os.kill(pid, 0)
                    continue                     # held by a live process
                except (ValueError, ProcessLookupError, PermissionError, OSError):
                    lock.unlink(missing_ok=True)  # stale: its owner is gone
                    try:
                        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
                    except FileExistsError:
                        continue
            os.write(fd, str(os.getpid()).encode())
            os.close(fd)
            if _ports_free(n):
                return n, lock
            lock.unlink(missing_ok=True)
    raise RuntimeError(f"no free port instance {base}, {base + step}, ... on this machine")


def run_label(variant: dict, seed: int) -> str:
    """The folder name of one campaign run: only letters, digits and ``. _ - + = ,`` (a --vary
    value may hold anything, a '/' or '..' included), never hidden, at most 120 characters."""
    def text(x):
        return "_".join(map(str, x)) if isinstance(x, (list, tuple)) else str(x)
    raw = "-".join(f"{k.split('.')[-1]}{text(x)}" for k, x in variant.items()) + f"-seed{seed}"
    return re.sub(r"[^A-Za-z0-9._+=,-]", "_", raw).lstrip(".")[:120] or f"seed{seed}"


def wall_limit_for(sc, factor: float = 4.0) -> float:
    """The default wall-clock limit of one campaign run: the scenario's simulated span (its
    duration, else its timeout) at a quarter of real time, plus two minutes to start and stop. A
    lockstep run that slow is stuck, not slow (two stacks on two cores run at 10x each)."""
    span = sc.duration if sc.duration is not None else sc.timeout
    return 120.0 + factor * float(span)


def run_one(sc, run_dir: str, base: int = 0, shared_cores: bool = True, wall_limit: float | None = None) -> dict:
    """One campaign run (also the Dask task): claim an instance, fly, release, return the result.

    ``shared_cores``: other stacks run beside this one, so its processes sleep instead of
    busy-polling while they wait for each other (ZAGI_SPIN_S=0): two stacks on two cores then
    run at 11x each instead of 3x."""
    from .runner import run_scenario
    if shared_cores:
        os.environ["ZAGI_SPIN_S"] = "0"
    n, lock = claim_instance(base)
    try:
        return run_scenario(sc, Path(run_dir), n, progress=False, report=False, wall_limit=wall_limit)
    finally:
        lock.unlink(missing_ok=True)


# -- aggregation ---------------------------------------------------------------------------------------------
def run_row(result: dict, variant: dict, seed: int, sc) -> dict:
    """The campaign figures of one run."""
    first_fault = min(result["faults"].values(), default=None)
    dets = [d for d in result["detections"] if is_detection(d["text"])]
    delay = math.nan
    isolated_ok = math.nan
    if first_fault is not None:
        after = [d for d in dets if d["t"] >= first_fault - 1e-9]
        if after:
            delay = after[0]["t"] - first_fault
        wanted = [e.as_ for e in sc.expect if e.check == "detected" and e.as_]
        if wanted:
            isolated_ok = float(bool(after) and any(
                _matches(d["text"], wanted[0]) for d in after))
    false_alarms = sum(1 for d in dets if first_fault is None or d["t"] < first_fault)
    fig = result.get("figures") or {}
    row = {**{k.split(".")[-1]: v for k, v in variant.items()}, "seed": seed, "passed": int(bool(result["passed"])),
           "completed": int(result.get("complete_at") is not None),
           "completion_time": (result["complete_at"] - result["mission_start"])
           if result.get("complete_at") is not None else math.nan,
           "crosstrack_rms": fig.get("crosstrack_rms", math.nan), "altitude_rms": fig.get("altitude_rms", math.nan),
           "detected": int(math.isfinite(delay)), "detection_delay": delay, "isolation_correct": isolated_ok,
           "false_alarms": false_alarms, "error": result.get("error") or "", "run_dir": result["run_dir"]}
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}


def aggregate(rows: list[dict], keys: list[str]) -> list[dict]:
    groups: dict[tuple, list] = {}
    for r in rows:
        # a list value (sim.wind) groups as a tuple
        groups.setdefault(tuple(tuple(r[k]) if isinstance(r[k], list) else r[k] for k in keys), []).append(r)

    def mean(rs, col):
        v = [r[col] for r in rs if r[col] is not None]
        return statistics.fmean(v) if v else None

    out = []
    for key, rs in groups.items():
        out.append({**dict(zip(keys, key)), "runs": len(rs), "completed": sum(r["completed"] for r in rs),
                    "passed": sum(r["passed"] for r in rs),
                    "crosstrack_rms_mean": mean(rs, "crosstrack_rms"),
                    "crosstrack_rms_max": max((r["crosstrack_rms"] for r in rs if r["crosstrack_rms"] is not None),
                                              default=None),
                    "altitude_rms_mean": mean(rs, "altitude_rms"),
                    "detected": sum(r["detected"] for r in rs), "detection_delay_mean": mean(rs, "detection_delay"),
                    "isolation_accuracy": mean(rs, "isolation_correct"),
                    "false_alarms": sum(r["false_alarms"] for r in rs),
                    "errors": sum(1 for r in rs if r["error"])})
    return out


#: a fault scenario's family, by the unit its first fault breaks (the campaign table over every
#: fault scenario, docs/estimation.md); a servo by its instance (contract/faults.py: 1 left
#: elevon, 2 right elevon, 3 rudder)
FAMILIES = {"attitude": "attitude unit", "gyro": "rate gyros", "baro": "barometer", "airspeed": "air data",
            "aoa": "air data", "aos": "air data", "gps": "GPS", "motor": "motor"}
SERVO_FAMILIES = {1: "elevons", 2: "elevons", 3: "rudder"}


def fault_family(sc) -> str | None:
    """The family of a scenario's first fault (:data:`FAMILIES`), None without a fault."""
    first = next((a for a in sc.timeline if a.kind == "fault"), None)
    if first is None:
        return None
    name = first.unit.name.lower()
    if name == "servo":
        return SERVO_FAMILIES.get(first.instance, f"servo {first.instance}")
    return FAMILIES.get(name, name)


def family_table(groups: list[dict], key: str = "EST_TYPE") -> list[dict]:
    """Per (family, ``key`` value): the campaign groups of many scenarios taken together -- each
    ``groups`` item one scenario's group (:func:`aggregate`) with its ``family`` -- the cross-track
    RMS as the mean of the scenarios' means (every scenario weighs the same), the counts summed."""
    out: dict[tuple, dict] = {}
    for g in groups:
        o = out.setdefault((g["family"], g[key]), {"family": g["family"], key: g[key], "scenarios": 0, "runs": 0,
                                                    "completed": 0, "detected": 0, "false_alarms": 0,
                                                    "_xt": [], "_iso": []})
        o["scenarios"] += 1
        for k in ("runs", "completed", "detected", "false_alarms"):
            o[k] += g[k]
        if g["crosstrack_rms_mean"] is not None:
            o["_xt"].append(g["crosstrack_rms_mean"])
        if g["isolation_accuracy"] is not None:
            o["_iso"].append(g["isolation_accuracy"])
    rows = []
    for o in out.values():
        xt, iso = o.pop("_xt"), o.pop("_iso")
        o["crosstrack_rms_mean"] = statistics.fmean(xt) if xt else None
        o["isolation_accuracy"] = statistics.fmean(iso) if iso else None
        rows.append(o)
    return sorted(rows, key=lambda r: (r["family"], str(r[key])))


def format_table(summary: dict) -> str:
    keys = summary["keys"]
    head = keys + ["runs", "completed", "passed", "xt RMS mean (m)", "xt RMS max (m)", "alt RMS (m)",
                   "detected", "delay mean (s)", "isolation", "false alarms"]
    f = lambda v, p=2: "—" if v is None else (f"{v:.{p}f}" if isinstance(v, float) else str(v))
    lines = [f"Campaign {summary['scenario']}: {summary['runs']} runs ({summary['seeds']} seeds"
             f"{' x ' + str(len(summary['groups'])) + ' variants' if keys else ''}), "
             f"{summary['mode']}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for g in summary["groups"]:
        cells = [str(g[k]) for k in keys] + [str(g["runs"]), str(g["completed"]), str(g["passed"]),
                                              f(g["crosstrack_rms_mean"]), f(g["crosstrack_rms_max"]),
                                              f(g["altitude_rms_mean"]), str(g["detected"]),
                                              f(g["detection_delay_mean"]), f(g["isolation_accuracy"]),
                                              str(g["false_alarms"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def run_campaign(scenario: Path, seeds: int = 10, jobs: int = 2, vary=None, out: Path | None = None,
                 cluster: str | None = None, instance_base: int = 0, progress: bool = True,
                 first_seed: int = 0, run_limit: float | None = None) -> dict:
    """Run every (variant, seed); write runs.csv and table.md into ``out``; return the summary.
    ``run_limit``: wall-clock seconds one run may take before it fails (a row with an error, not
    a campaign held up); default :func:`wall_limit_for` the scenario."""
    vary = vary or []
    if seeds < 1 or jobs < 1:
        raise CampaignError("--seeds and --jobs must be at least 1")
    plan = []
    for variant in variants(vary):
        for seed in range(first_seed, first_seed + seeds):
            try:
                sc = load_scenario(scenario, {**variant, "sim.seed": seed})
            except ScenarioError as exc:
                raise CampaignError(str(exc)) from None
            plan.append((variant, seed, sc))
    if run_limit is not None and not run_limit > 0:
        raise CampaignError(f"--run-limit must be a positive number of seconds, got {run_limit}")
    limits = [run_limit if run_limit is not None else wall_limit_for(sc) for _, _, sc in plan]
    name = plan[0][2].name
    out = Path(out) if out else Path("runs") / f"campaign-{datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')}-{name}"
    out.mkdir(parents=True, exist_ok=True)
    label = run_label
    dirs = [str((out / label(v, s)).resolve()) for v, s, _ in plan]
    from .progress import ProgressBar
    bar = ProgressBar(len(plan), f"campaign {name}:", "runs", enabled=progress)
    results: list = [None] * len(plan)
    if cluster:
        mode = f"Dask cluster {cluster}"
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise CampaignError("--cluster needs Dask: pip install 'zagi-sitl-autopilot[cluster]'") from None
        local = None
        if cluster == "local":
            local = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None)
            client = Client(local)
            mode = f"Dask LocalCluster of {jobs} workers"
        else:
            try:
                client = Client(cluster, timeout=10)
            except (OSError, TimeoutError) as exc:
                raise CampaignError(f"--cluster {cluster}: cannot reach the scheduler: {exc}") from None
        try:
            futures = {client.submit(run_one, sc, d, instance_base, True, limits[i], pure=False): i
                       for i, ((_, _, sc), d) in enumerate(zip(plan, dirs))}
            from dask.distributed import as_completed as dask_completed
            for done, fut in enumerate(dask_completed(list(futures)), 1):
                results[futures[fut]] = fut.result()
                bar.update(done)
        finally:
            client.close()
            if local is not None:
                local.close()
    else:
        mode = f"{jobs} local jobs"
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(run_one, sc, d, instance_base, jobs > 1, limits[i]): i
                       for i, ((_, _, sc), d) in enumerate(zip(plan, dirs))}
            for done, fut in enumerate(as_completed(futures), 1):
                results[futures[fut]] = fut.result()
                bar.update(done)
    bar.close()
    rows = [run_row(r, v, s, sc) for r, (v, s, sc) in zip(results, plan)]
    keys = [k.split(".")[-1] for k, _ in vary]
    with open(out / "runs.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    groups = aggregate(rows, keys)
    summary = {"scenario": name, "seeds": seeds, "runs": len(rows), "keys": keys, "mode": mode,
               "groups": groups, "table": groups, "errors": sum(g["errors"] for g in groups),
               "csv": str(out / "runs.csv")}
    text = format_table(summary)
    (out / "table.md").write_text(text + "\n")
    summary["table"] = str(out / "table.md")
    summary["table_rows"] = groups
    return summary
