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
import json
import math
import os
import re
import socket
import statistics
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from datetime import datetime, timezone
from pathlib import Path

from .scenario import ScenarioError, _matches, is_detection, load_scenario


__all__ = ["CampaignError", "fly_plan", "parse_vary", "run_campaign", "variants"]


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
    raw = "-".join([f"{k.split('.')[-1]}{text(x)}" for k, x in variant.items()] + [f"seed{seed}"])
    return re.sub(r"[^A-Za-z0-9._+=,-]", "_", raw).lstrip(".")[:120] or f"seed{seed}"


def wall_limit_for(sc, factor: float = 4.0) -> float:
    """The default wall-clock limit of one campaign run: the scenario's simulated span (its
    duration, else its timeout) at a quarter of real time, plus two minutes to start and stop. A
    lockstep run that slow is stuck, not slow (two stacks on two cores run at 10x each)."""
    span = sc.duration if sc.duration is not None else sc.timeout
    return 120.0 + factor * float(span)


def run_one(sc, run_dir: str, base: int = 0, shared_cores: bool = True, wall_limit: float | None = None,
            engine: str = "stack") -> dict:
    """One campaign run: claim an instance (the stack engine's ports), fly, release, return the
    result.

    ``shared_cores``: other stacks run beside this one, so its processes sleep instead of
    busy-polling while they wait for each other (ZAGI_SPIN_S=0): two stacks on two cores then
    run at 11x each instead of 3x."""
    from .runner import run_scenario
    if engine == "batch":
        return run_scenario(sc, Path(run_dir), 0, progress=False, report=False, wall_limit=wall_limit, engine="batch")
    if shared_cores:
        os.environ["ZAGI_SPIN_S"] = "0"
    n, lock = claim_instance(base)
    try:
        return run_scenario(sc, Path(run_dir), n, progress=False, report=False, wall_limit=wall_limit)
    finally:
        lock.unlink(missing_ok=True)


#: a run folder's marker of a run that has begun (:func:`_fly_marked`): a worker that dies leaves
#: it behind, which tells its runs from those it had not started
STARTED = ".started"


def _fly_marked(sc, run_dir: str, base: int, wall_limit: float | None, engine: str) -> dict:
    """:func:`run_one` in a worker process of the local batch pool, the run folder marked begun."""
    Path(run_dir).mkdir(parents=True, exist_ok=True)
    (Path(run_dir) / STARTED).write_text(str(os.getpid()))
    try:
        return run_one(sc, run_dir, base, True, wall_limit, engine)
    finally:
        (Path(run_dir) / STARTED).unlink(missing_ok=True)


_watching = False


def _warm_worker(parent: int | None = None) -> None:
    """A worker process's start: a watch on its parent (the campaign's pid, given: it may have
    died before this runs), then the compiled kernels loaded once, for all its runs. A campaign
    killed (SIGTERM, SIGKILL: no clean-up of its pool) leaves no worker flying on (a killed
    fault-matrix run's two workers went on for minutes)."""
    global _watching
    if not _watching:
        _watching = True
        parent = os.getppid() if parent is None else parent

        def watch():
            while os.getppid() == parent:
                time.sleep(0.5)
            os._exit(1)
        threading.Thread(target=watch, name="parent-watch", daemon=True).start()
    from .stack import compile_kernels
    compile_kernels(say=lambda text: None)


def fly_chunk(runs: list, engine: str = "batch", base: int = 0, fetch: bool = True) -> list:
    """A Dask task: several runs ``(label, scenario, wall limit)`` flown one after another in this
    worker (its kernels loaded once), each in a folder of its own in the worker's temporary
    space. Returns per run ``(label, result, files)``: ``files`` the run folder's files as
    ``{name: bytes}`` when ``fetch`` (the client writes them under its ``--out``), else none;
    the worker keeps nothing."""
    import shutil
    _warm_worker()
    out = []
    for label, sc, limit in runs:
        tmp = Path(tempfile.mkdtemp(prefix=f"zagi-run-{os.getpid()}-"))
        try:
            result = run_one(sc, str(tmp / label), base, True, limit, engine)
            files = {}
            if fetch:
                for f in sorted((tmp / label).rglob("*")):
                    if f.is_file():
                        files[str(f.relative_to(tmp / label))] = f.read_bytes()
            out.append((label, result, files))
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return out


def _lost_result(sc, run_dir: str, why: str) -> dict:
    """The result of a run that never came back (its worker died twice under it)."""
    return {"scenario": sc.name, "seed": sc.seed, "params": sc.params, "run_dir": run_dir, "error": why,
            "passed": False, "mission_start": 0.0, "complete_at": None, "touchdown_at": None, "sim_time": 0.0,
            "wall_time": 0.0, "figures": {}, "faults": {}, "timeline": [], "checks": [], "detections": []}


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


ENGINES = ("batch", "stack")


def run_campaign(scenario: Path, seeds: int = 10, jobs: int = 2, vary=None, out: Path | None = None,
                 cluster: str | None = None, instance_base: int = 0, progress: bool = True,
                 first_seed: int = 0, run_limit: float | None = None, engine: str = "batch",
                 fetch_runs: bool = True, chunk: int | None = None, resume: bool = False) -> dict:
    """Run every (variant, seed); write runs.csv and table.md into ``out``; return the summary.

    ``engine``: "batch" (default) flies each run in one process (:mod:`groundstation.batch`),
    ``jobs`` worker processes at a time that each fly many runs; "stack" on the real two
    processes, ``jobs`` stacks at a time. ``cluster``: a Dask scheduler (or "local" for a
    LocalCluster of ``jobs`` workers) that gets tasks of ``chunk`` runs each (default: a few per
    worker); ``fetch_runs``: the run folders come back to ``out`` (else only their rows).
    ``run_limit``: wall-clock seconds one run may take before it fails (a row with an error, not a
    campaign held up); default :func:`wall_limit_for` the scenario. A run whose worker dies is
    flown again once, then reported as an error. ``resume``: runs ``out`` already holds are read
    back (:func:`fly_plan`)."""
    vary = vary or []
    if seeds < 1 or jobs < 1:
        raise CampaignError("--seeds and --jobs must be at least 1")
    if resume and out is None:
        raise CampaignError("--resume needs --out: the campaign folder whose runs to read back")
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
    name = plan[0][2].name
    out = Path(out) if out else Path("runs") / f"campaign-{datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')}-{name}"
    t0 = time.monotonic()
    results, mode = fly_plan([(run_label(v, s), sc) for v, s, sc in plan], out, jobs=jobs, cluster=cluster,
                             engine=engine, instance_base=instance_base, progress=progress, run_limit=run_limit,
                             fetch_runs=fetch_runs, chunk=chunk, label=f"campaign {name}:", resume=resume)
    wall = time.monotonic() - t0
    rows = [run_row(r, v, s, sc) for r, (v, s, sc) in zip(results, plan)]
    keys = [k.split(".")[-1] for k, _ in vary]
    with open(out / "runs.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    groups = aggregate(rows, keys)
    sim = sum(r.get("sim_time") or 0.0 for r in results)
    summary = {"scenario": name, "seeds": seeds, "runs": len(rows), "keys": keys, "mode": mode, "engine": engine,
               "groups": groups, "table": groups, "errors": sum(g["errors"] for g in groups),
               "csv": str(out / "runs.csv"), "wall_time": wall, "sim_time": sim,
               "flight_hours_per_hour": sim / wall if wall > 0 else 0.0}
    text = format_table(summary)
    (out / "table.md").write_text(text + "\n")
    summary["table"] = str(out / "table.md")
    summary["table_rows"] = groups
    return summary


def fly_plan(runs: list, out: Path, jobs: int = 2, cluster: str | None = None, engine: str = "batch",
             instance_base: int = 0, progress: bool = True, run_limit: float | None = None,
             fetch_runs: bool = True, chunk: int | None = None, label: str = "runs:",
             resume: bool = False) -> tuple[list, str]:
    """Fly ``runs`` -- ``(folder name, scenario)`` -- into folders of ``out``: the machinery of
    :func:`run_campaign` (batch worker processes, real stacks, or Dask tasks), which the
    closed-loop fault matrix uses too. Returns the results in the order of ``runs`` and a line
    saying how they were flown.

    ``resume``: a run whose folder already holds the result of the same scenario, seed and
    parameters, flown without an error (:func:`flown_result`), is read back instead of flown
    again -- a campaign stopped part-way goes on where it stopped."""
    if engine not in ENGINES:
        raise CampaignError(f"--engine {engine!r}: choose from {', '.join(ENGINES)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    kept = {}
    if resume:
        for i, (name, sc) in enumerate(runs):
            res = flown_result(sc, out / name)
            if res is not None:
                kept[i] = res
    todo = [i for i in range(len(runs)) if i not in kept]
    results, mode = _fly_plan([runs[i] for i in todo], out, jobs, cluster, engine, instance_base, progress,
                              run_limit, fetch_runs, chunk, label)
    merged = [None] * len(runs)
    for i, res in kept.items():
        merged[i] = res
    for i, res in zip(todo, results):
        merged[i] = res
    if kept:
        mode += f"; {len(kept)} of {len(runs)} runs read back from their folders (resumed)"
    return merged, mode


def flown_result(sc, run_dir: Path) -> dict | None:
    """The result a run folder already holds for scenario ``sc`` (its result.json: same scenario
    name, seed and parameters, no error), or None: such a run need not be flown again."""
    try:
        res = json.loads((Path(run_dir) / "result.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(res, dict) or (Path(run_dir) / STARTED).exists():
        return None
    same = (res.get("scenario") == sc.name and res.get("seed") == sc.seed
            and res.get("params") == json.loads(json.dumps(sc.params, default=str)))
    return res if same and res.get("error") is None else None


def _fly_plan(runs, out, jobs, cluster, engine, instance_base, progress, run_limit, fetch_runs, chunk,
              label) -> tuple[list, str]:
    """:func:`fly_plan` on the runs still to fly."""
    plan = [(None, None, sc) for _, sc in runs]
    labels = [name for name, _ in runs]
    dirs = [str((out / name).resolve()) for name in labels]
    limits = [run_limit if run_limit is not None else wall_limit_for(sc) for _, sc in runs]
    from .progress import ProgressBar
    bar = ProgressBar(len(plan), label, "runs", enabled=progress)
    if not plan:
        bar.close()
        return [], "nothing left to fly"
    if cluster:
        results, mode = _on_dask(cluster, jobs, plan, labels, dirs, limits, engine, instance_base, fetch_runs,
                                 chunk, bar)
    elif engine == "batch":
        results, mode = _on_processes(jobs, plan, dirs, limits, instance_base, bar), f"{jobs} local workers (batch)"
    else:
        mode = f"{jobs} local jobs"
        results = [None] * len(plan)
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(run_one, sc, d, instance_base, jobs > 1, limits[i]): i
                       for i, ((_, _, sc), d) in enumerate(zip(plan, dirs))}
            for done, fut in enumerate(as_completed(futures), 1):
                results[futures[fut]] = fut.result()
                bar.update(done)
    bar.close()
    return results, mode


def _on_processes(jobs: int, plan, dirs, limits, base: int, bar) -> list:
    """The batch engine on ``jobs`` worker processes of this machine, each flying many runs. A
    worker that dies takes down the pool: the runs that had begun in it (their folders marked
    :data:`STARTED`) count one attempt, the rest none, and all of them go to a new pool; a run
    that has begun twice without a result is reported lost."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool
    results: list = [None] * len(plan)
    attempts = [0] * len(plan)
    todo = list(range(len(plan)))
    done = 0
    ctx = multiprocessing.get_context("spawn")          # (no fork of a process holding threads)
    while todo:
        broken = False
        with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_warm_worker,
                                 initargs=(os.getpid(),)) as pool:
            futures = {pool.submit(_fly_marked, plan[i][2], dirs[i], base, limits[i], "batch"): i for i in todo}
            for fut in as_completed(futures):
                i = futures[fut]
                try:
                    results[i] = fut.result()
                except BrokenProcessPool:
                    broken = True
                    continue
                done += 1
                bar.update(done)
        left = [i for i in todo if results[i] is None]
        if not broken and left:                          # (an exception in a run is its row's error)
            raise RuntimeError(f"campaign: {len(left)} runs neither finished nor failed")
        todo = []
        for i in left:
            if (Path(dirs[i]) / STARTED).exists():
                (Path(dirs[i]) / STARTED).unlink(missing_ok=True)
                attempts[i] += 1
            if attempts[i] >= 2:
                results[i] = _lost_result(plan[i][2], dirs[i], "its worker process died twice during the run")
                done += 1
                bar.update(done)
            else:
                todo.append(i)
    return results


def dask_chunks(n: int, workers: int, chunk: int | None = None) -> list[list[int]]:
    """The run indices ``0..n-1`` as Dask tasks, in order: ``chunk`` runs each if given, else a
    multiple of ``workers`` tasks -- at least three a worker, at most four runs a task -- whose
    sizes differ by one at most, so that every worker gets as many runs (20 runs on 2 workers:
    4, 4, 3, 3, 3, 3, ten a worker; tasks of 4 gave one worker 12 and the other 8)."""
    if chunk:
        return [list(range(k, min(k + chunk, n))) for k in range(0, n, chunk)]
    workers = max(1, workers)
    count = min(n, workers * max(3, math.ceil(n / (4 * workers))))
    if count <= 0:
        return []
    size, extra = divmod(n, count)
    chunks, start = [], 0
    for k in range(count):
        end = start + size + (1 if k < extra else 0)
        chunks.append(list(range(start, end)))
        start = end
    return chunks


def _on_dask(cluster: str, jobs: int, plan, labels, dirs, limits, engine: str, base: int, fetch: bool,
             chunk: int | None, bar) -> tuple[list, str]:
    """The runs as Dask tasks of ``chunk`` runs each; results (and the run folders, with
    ``fetch``) gathered here. A task whose worker dies is submitted once more; if that one is lost
    too, its runs are reported as errors."""
    try:
        from dask.distributed import Client, LocalCluster
        from dask.distributed import as_completed as dask_completed
    except ImportError:
        raise CampaignError("--cluster needs Dask: pip install 'zagi-sitl-autopilot[cluster]'") from None
    import dask
    local = None
    if cluster == "local":
        # a task whose worker dies is rescheduled once by the scheduler, then ends as KilledWorker
        try:
            with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
                local = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None)
        except (RuntimeError, OSError, TimeoutError) as exc:
            raise CampaignError(f"--cluster local: the Dask workers did not start: {exc}") from None
        client = Client(local)
        mode = f"Dask LocalCluster of {jobs} workers ({engine})"
    else:
        try:
            client = Client(cluster, timeout=10)
        except (OSError, TimeoutError) as exc:
            raise CampaignError(f"--cluster {cluster}: cannot reach the scheduler: {exc}") from None
        mode = f"Dask cluster {cluster} ({engine})"
    results: list = [None] * len(plan)
    try:
        workers = max(1, len(client.scheduler_info().get("workers", {})) or jobs)
        chunks = dask_chunks(len(plan), workers, chunk)
        submit = lambda idx: client.submit(fly_chunk, [(labels[i], plan[i][2], limits[i]) for i in idx], engine,
                                           base, fetch, pure=False)
        futures = {submit(idx): (idx, 0) for idx in chunks}
        done = 0
        pending = dask_completed(list(futures))
        for fut in pending:
            idx, tries = futures.pop(fut)
            try:
                got = fut.result()
            except Exception as exc:                 # KilledWorker, a lost connection: the worker died
                if tries == 0:
                    again = submit(idx)
                    futures[again] = (idx, 1)
                    pending.add(again)
                    continue
                got = [(labels[i], _lost_result(plan[i][2], dirs[i], f"its Dask worker was lost twice ({type(exc).__name__})"),
                        {}) for i in idx]
            for i, (label, result, files) in zip(idx, got):
                for rel, data in files.items():
                    dest = Path(dirs[i]) / rel
                    dest.parent.mkdir(parents=True, exist_ok=True)
                    dest.write_bytes(data)
                result["run_dir"] = dirs[i]
                results[i] = result
                done += 1
                bar.update(done)
    finally:
        client.close()
        if local is not None:
            local.close()
    return results, mode
