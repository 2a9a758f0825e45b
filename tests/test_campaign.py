"""zagi-gcs campaign: variants x seeds on parallel stacks, and the same runs as Dask tasks on a
LocalCluster give the same table."""

import csv
import json
import tempfile
import time
from pathlib import Path

import pytest

from groundstation import cli
from groundstation.campaign import CampaignError, dask_chunks, parse_vary, variants

ROOT = Path(__file__).resolve().parents[1]
SHORT = ROOT / "tests" / "data" / "short_fault.toml"
pytestmark = pytest.mark.xdist_group("stack")


def test_parse_vary_and_variants():
    vary = parse_vary(["params.EST_TYPE=0,3", "sim.turbulence=none,light"])
    assert vary == [("params.EST_TYPE", [0, 3]), ("sim.turbulence", ["none", "light"])]
    assert len(variants(vary)) == 4 and variants([]) == [{}]
    with pytest.raises(CampaignError, match="KEY=V1,V2"):
        parse_vary(["EST_TYPE"])
    # a list value (the wind vector), its run folder name, and its group in the table
    from groundstation.campaign import aggregate, run_label
    wind = parse_vary(["sim.wind=0:0:0,0:4:0"])
    assert wind == [("sim.wind", [[0, 0, 0], [0, 4, 0]])]
    assert run_label({"sim.wind": [0, 4, 0]}, 2) == "wind0_4_0-seed2"
    row = {"sim.wind": [0, 4, 0], "completed": 1, "passed": 1, "crosstrack_rms": 1.0, "altitude_rms": 0.1,
           "detected": 0, "detection_delay": None, "isolation_correct": None, "false_alarms": 0, "error": ""}
    groups = aggregate([row, dict(row)], ["sim.wind"])
    assert len(groups) == 1 and groups[0]["runs"] == 2


def test_dask_tasks_give_every_worker_as_many_runs():
    """Every run once, in order; a multiple of the workers' count of tasks whose sizes differ by
    one at most (so no worker waits on the other's extra task); --chunk as given."""
    for n in range(0, 60):
        for workers in (1, 2, 3, 8):
            chunks = dask_chunks(n, workers)
            assert [i for c in chunks for i in c] == list(range(n))
            sizes = [len(c) for c in chunks]
            assert all(sizes) and (not sizes or max(sizes) - min(sizes) <= 1), (n, workers, sizes)
            if n >= 3 * workers:
                assert len(chunks) % workers == 0 and len(chunks) >= 3 * workers and max(sizes) <= 4, (n, workers, sizes)
    assert [len(c) for c in dask_chunks(20, 2)] == [4, 4, 3, 3, 3, 3]
    assert [len(c) for c in dask_chunks(10, 2, chunk=3)] == [3, 3, 3, 1]


def test_bad_vary_key_is_refused(capsys):
    rc = cli.main(["campaign", str(SHORT), "--seeds", "1", "--vary", "colour=red"])
    assert rc == 2 and "sim.KEY or params.NAME" in capsys.readouterr().err


def _rows(path):
    with open(path) as f:
        return [{k: v for k, v in r.items() if k != "run_dir"} for r in csv.DictReader(f)]


def test_the_batch_engine_dask_and_the_stack_give_the_same_runs(tmp_path, capsys):
    """The same campaign three ways -- the batch engine on local worker processes (the default),
    on a Dask LocalCluster (the run folders brought back to --out), and on real stacks -- gives
    the same rows: the flights are the same flights."""
    args = ["--json", "campaign", str(SHORT), "--seeds", "1", "--jobs", "2", "--vary", "params.EST_TYPE=0,3"]
    rc = cli.main(args + ["--out", str(tmp_path / "local")])
    local = json.loads(capsys.readouterr().out)
    assert rc == 0 and local["runs"] == 2 and local["mode"] == "2 local workers (batch)"
    by_type = {g["EST_TYPE"]: g for g in local["table_rows"]}
    assert by_type[3]["detected"] == 1 and by_type[3]["isolation_accuracy"] == 1.0
    assert by_type[3]["completed"] == 1
    rc = cli.main(args + ["--out", str(tmp_path / "dask"), "--cluster", "local"])
    dask = json.loads(capsys.readouterr().out)
    assert rc == 0 and dask["mode"].startswith("Dask LocalCluster")
    rc = cli.main(["--instance", "63"] + args + ["--out", str(tmp_path / "stack"), "--engine", "stack"])
    stack = json.loads(capsys.readouterr().out)
    assert rc == 0 and stack["mode"] == "2 local jobs"
    rows = {way: _rows(tmp_path / way / "runs.csv") for way in ("local", "dask", "stack")}
    assert rows["local"] == rows["dask"] == rows["stack"]
    for way in ("local", "dask"):                 # the run folders are where the client is
        assert (tmp_path / way / "EST_TYPE3-seed0" / "flight.ulg").stat().st_size > 1000, way
        assert (tmp_path / way / "EST_TYPE3-seed0" / "truth.csv").read_bytes() == \
            (tmp_path / "stack" / "EST_TYPE3-seed0" / "truth.csv").read_bytes(), way
    assert "| EST_TYPE |" in (tmp_path / "local" / "table.md").read_text()


def _children(pid: int) -> list[tuple[int, str]]:
    """(pid, command line) of ``pid``'s child processes, from /proc (``ps`` cuts its lines to
    $COLUMNS, and a long interpreter path pushes the part that tells a worker out of them)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            if int(fields[1]) == pid:
                args = (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
                found.append((int(stat.parent.name), args))
        except (OSError, IndexError, ValueError):
            continue                                 # a process that ended while we looked
    return found


@pytest.mark.parametrize("cluster", [None, "local"], ids=["local workers", "dask"])
def test_a_worker_killed_mid_campaign_loses_only_its_runs(tmp_path, cluster):
    """SIGKILL one of the two worker processes while its runs fly: the campaign still ends (its
    runs flown again on a worker that lives, or reported), every run is a row, none hangs."""
    import os
    import signal
    import subprocess
    import sys
    out = tmp_path / "c"
    cmd = [sys.executable, "-m", "groundstation.cli", "--json", "campaign", str(SHORT), "--seeds", "6", "--jobs", "2",
           "--out", str(out)] + (["--cluster", cluster, "--chunk", "3"] if cluster else [])
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        workers = []
        t_end = time.monotonic() + 120
        while time.monotonic() < t_end and not workers:
            time.sleep(0.5)
            # the worker processes are the campaign's children that multiprocessing spawned
            workers = [pid for pid, args in _children(p.pid) if "spawn_main" in args]
            # ... flying: a run folder marked begun (local workers), a Dask worker's run folder
            if cluster:
                workers = [w for w in workers if list(Path(tempfile.gettempdir()).glob(f"zagi-run-{w}-*"))]
            elif not list(out.glob("*/.started")):
                workers = []
        assert workers, "no worker process seen flying"
        os.kill(workers[0], signal.SIGKILL)
        stdout, stderr = p.communicate(timeout=300)
    finally:
        if p.poll() is None:
            p.kill()
    summary = json.loads(stdout)
    assert summary["runs"] == 6, stderr[-2000:]
    rows = _rows(out / "runs.csv")
    assert len(rows) == 6 and all(r["error"] or r["completed"] == "1" for r in rows)
    assert sum(1 for r in rows if r["completed"] == "1") >= 3          # the other worker's runs at least


def test_a_campaign_killed_leaves_no_worker_flying(tmp_path):
    """SIGKILL the campaign itself while its worker processes fly: they end within seconds (no
    pool clean-up runs; each worker watches its parent)."""
    import os
    import signal
    import subprocess
    import sys
    out = tmp_path / "c"
    cmd = [sys.executable, "-m", "groundstation.cli", "campaign", str(SHORT), "--seeds", "4", "--jobs", "2",
           "--out", str(out)]
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        workers = []
        t_end = time.monotonic() + 120
        while time.monotonic() < t_end and not (workers and list(out.glob("*/.started"))):
            time.sleep(0.2)
            workers = [pid for pid, args in _children(p.pid) if "spawn_main" in args]
        assert workers, "no worker process seen flying"
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=10)
        t_end = time.monotonic() + 10
        while time.monotonic() < t_end and any(Path(f"/proc/{w}").exists() for w in workers):
            time.sleep(0.2)
        alive = [w for w in workers if Path(f"/proc/{w}").exists()
                 and Path(f"/proc/{w}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"]
        assert not alive, f"workers {alive} still running after their campaign was killed"
    finally:
        if p.poll() is None:
            p.kill()


def test_a_run_folder_name_cannot_lead_outside_the_campaign_folder():
    from groundstation.campaign import run_label
    assert run_label({"params.EST_TYPE": 3}, 2) == "EST_TYPE3-seed2"
    for hostile in ("../../etc", "/abs/path", "a\0b", "x" * 500):
        name = run_label({"sim.sensors": hostile}, 0)
        assert "/" not in name and "\0" not in name and not name.startswith(".") and len(name) <= 120


def test_a_campaign_run_past_its_limit_is_a_row_with_an_error(tmp_path):
    """The real stack on a free instance: a 10-minute flight given 15 wall-clock seconds ends
    as a failed run whose error names the limit, and the stack is stopped."""
    from groundstation.campaign import run_one, wall_limit_for
    from groundstation.scenario import load_scenario
    sc = load_scenario(ROOT / "scenarios" / "fault_free_ten_minutes.toml", {"sim.seed": 0})
    assert wall_limit_for(sc) > 600                  # the default leaves a real flight alone
    t0 = time.monotonic()
    result = run_one(sc, str(tmp_path / "run"), base=60, shared_cores=True, wall_limit=15.0)
    assert time.monotonic() - t0 < 60
    assert not result["passed"] and "wall-clock limit" in (result["error"] or ""), result["error"]
    assert result["sim_time"] < 600


def test_the_campaign_table_over_every_fault_scenario_groups_them_by_fault_family():
    """scripts/estimator_campaign.py: a scenario's family is the unit its first fault breaks, and
    a family's cross-track RMS is the mean of its scenarios' means (each weighs the same,
    whatever its number of runs); counts are summed."""
    from groundstation.campaign import fault_family, family_table
    from groundstation.scenario import load_scenario
    root = ROOT / "scenarios"
    assert fault_family(load_scenario(root / "rakf_gyro_q_bias.toml")) == "rate gyros"
    assert fault_family(load_scenario(root / "ch7_aoa3_bias.toml")) == "air data"
    assert fault_family(load_scenario(root / "rakf_compound.toml")) == "attitude unit"
    assert fault_family(load_scenario(root / "fault_free_ten_minutes.toml")) is None
    assert fault_family(load_scenario(root / "rakf_right_elevon_stuck.toml")) == "elevons"
    from groundstation.scenario import parse_scenario
    rudder = parse_scenario({"name": "r", "mission": {"local": [[100, 0, 100]]},
                             "timeline": [{"at": 5, "action": "fault", "id": "f", "unit": "servo", "instance": 3,
                                           "kind": "stuck"}]}, "r", ROOT)
    assert fault_family(rudder) == "rudder"
    g = lambda fam, t, xt, runs, iso: {"family": fam, "EST_TYPE": t, "runs": runs, "completed": runs, "detected": 1,
                                       "false_alarms": 0, "crosstrack_rms_mean": xt, "isolation_accuracy": iso}
    rows = family_table([g("elevons", 3, 2.0, 3, 1.0), g("elevons", 3, 4.0, 1, 0.0), g("elevons", 4, 5.0, 3, None),
                         g("GPS", 3, None, 2, None)])
    by = {(r["family"], r["EST_TYPE"]): r for r in rows}
    assert by["elevons", 3]["crosstrack_rms_mean"] == 3.0 and by["elevons", 3]["runs"] == 4
    assert by["elevons", 3]["scenarios"] == 2 and by["elevons", 3]["isolation_accuracy"] == 0.5
    assert by["elevons", 4]["isolation_accuracy"] is None and by["GPS", 3]["crosstrack_rms_mean"] is None


def test_a_resumed_campaign_reads_back_the_runs_it_has_and_flies_the_rest(tmp_path, capsys):
    """``--resume``: the run a stopped campaign left in its folder is read back, not flown again
    (its result.json untouched), and the rest are flown."""
    out = tmp_path / "camp"
    base = ["--json", "campaign", str(SHORT), "--jobs", "1", "--out", str(out)]
    assert cli.main(base + ["--seeds", "1"]) == 0
    capsys.readouterr()
    (first,) = [p for p in out.iterdir() if p.is_dir()]
    stamp = (first / "result.json").stat().st_mtime_ns
    assert cli.main(base + ["--seeds", "2", "--resume"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert "1 of 2 runs read back" in summary["mode"], summary["mode"]
    assert (first / "result.json").stat().st_mtime_ns == stamp
    assert summary["runs"] == 2 and summary["errors"] == 0
    assert len([p for p in out.iterdir() if p.is_dir()]) == 2


def test_only_a_finished_run_of_the_same_scenario_seed_and_parameters_is_read_back(tmp_path):
    """flown_result: a run folder's result is the run's only if it names the same scenario, seed
    and parameters, ended without an error and is not marked begun (a worker died in it)."""
    from groundstation.campaign import STARTED, flown_result
    from groundstation.scenario import load_scenario
    sc = load_scenario(SHORT, {"sim.seed": 3, "params.EST_TYPE": 0})
    good = {"scenario": sc.name, "seed": 3, "params": json.loads(json.dumps(sc.params)), "error": None,
            "passed": True}
    cases = {"same": good, "error": {**good, "error": "its worker process died twice during the run"},
             "seed": {**good, "seed": 4}, "params": {**good, "params": {**good["params"], "EST_TYPE": 5.0}},
             "name": {**good, "scenario": "other"}, "begun": good}
    for name, res in cases.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "result.json").write_text(json.dumps(res))
    (tmp_path / "begun" / STARTED).write_text("1")
    (tmp_path / "torn").mkdir()
    (tmp_path / "torn" / "result.json").write_text('{"scenario": ')
    assert flown_result(sc, tmp_path / "same") == good
    for name in ("error", "seed", "params", "name", "begun", "torn", "missing"):
        assert flown_result(sc, tmp_path / name) is None, name


def test_resume_without_a_campaign_folder_is_refused(capsys):
    assert cli.main(["campaign", str(SHORT), "--resume"]) == 2
    assert "--resume needs --out" in capsys.readouterr().err
