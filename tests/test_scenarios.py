"""Every scenario of scenarios/ meets its expectations -- flown by the batch engine, which flies
them as the real stack does (byte-identical records: tests/test_batch.py, which checks the
expectations of the scenarios it flies on both engines; the ten-minute fault-free flight is
scripts/fault_free_campaign.py's, 80 times), and model_mismatch on the real stack,
whose two processes each say which airframe they fly; a failing expectation makes ``zagi-gcs
run`` exit 1 and name the row; runs repeat exactly."""

import json
from pathlib import Path

import pytest
from test_batch import BOTH_ENGINES

from groundstation import cli
from groundstation.runner import run_scenario
from groundstation.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
#: flown by a script, not the suite: the scenario and what flies it
LONG = {"fault_free_ten_minutes": "fault_free_campaign.py"}     # 700 s of flight, 80 times there
SCENARIOS = sorted(p for p in (ROOT / "scenarios").glob("*.toml") if p.stem not in BOTH_ENGINES + tuple(LONG))


def test_a_long_scenario_the_suite_leaves_out_is_flown_by_its_script():
    for name, script in LONG.items():
        assert (ROOT / "scenarios" / f"{name}.toml").exists()
        assert f'"{name}.toml"' in (ROOT / "scripts" / script).read_text(), (name, script)
# no xdist group: the batch engine's flights are one process each and share the cores as any test
# does (pinned to the "stack" group's worker, they made it the suite's longest by minutes)


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_scenario_passes(path, request, tmp_path):
    on_stack = path.stem == "model_mismatch"
    instance = request.getfixturevalue("instance") if on_stack else 0
    result = run_scenario(load_scenario(path), tmp_path, instance, progress=False, report=False,
                          engine="stack" if on_stack else "batch")
    failed = [c for c in result["checks"] if not c["passed"]]
    assert result["error"] is None, result["error"]
    assert not failed, failed
    assert (tmp_path / "flight.ulg").stat().st_size > 0 and (tmp_path / "truth.csv").exists()
    if on_stack:                                    # each process flew with its own airframe
        assert (tmp_path / "gcs.tlog").stat().st_size > 0
        assert "airframe book," in (tmp_path / "sitl.log").read_text()
        assert "airframe model zagi-e1;" in (tmp_path / "autopilot.log").read_text()


def test_a_failing_expectation_exits_nonzero_and_names_the_row(instance, tmp_path, capsys):
    rc = cli.main(["--instance", str(instance), "run", "--quiet", "--no-report", "--run-dir", str(tmp_path),
                   str(ROOT / "tests" / "data" / "failing.toml")])
    out = capsys.readouterr().out
    assert rc == 1
    assert "scenario failing: FAIL" in out
    row = [line for line in out.splitlines() if "crosstrack_max" in line][0]
    assert "FAIL" in row and "0.001" in row
    assert [line for line in out.splitlines() if "mission_complete" in line][0].rstrip().endswith("pass")
    saved = json.loads((tmp_path / "result.json").read_text())
    assert saved["passed"] is False


def test_a_broken_scenario_file_is_refused_before_anything_starts(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[mission]\nlocal = [[100, 0, 100]]\n[[timeline]]\nat = 1\naction = "fault"\nunit = "warp"\nkind = "bias"\n')
    rc = cli.main(["run", str(bad)])
    err = capsys.readouterr().err
    assert rc == 2 and "bad.toml" in err and "timeline[0]" in err and "warp" in err


def test_the_same_scenario_flies_the_same_flight(instance, tmp_path):
    """Twice on the real stack: the same records, as the processes write them (the SITL its
    truth.csv, the autopilot its events and flight record: nothing read off a UDP stream)."""
    sc = load_scenario(ROOT / "tests" / "data" / "short_fault.toml")
    a = run_scenario(sc, tmp_path / "a", instance, progress=False, report=False)
    b = run_scenario(sc, tmp_path / "b", instance, progress=False, report=False)
    for name in ("truth.csv", "events.csv", "flight.ulg"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert a["checks"] == b["checks"] and a["passed"]
