"""The batch engine (groundstation/batch.py) flies a scenario as the real two-process stack does:
the same truth.csv, events.csv and flight.ulg byte for byte -- a fault-free, a sensor-fault and
an actuator-fault scenario of scenarios/, and one with every kind of timeline action."""

from pathlib import Path

import pytest

from groundstation.runner import run_scenario
from groundstation.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
RECORDS = ("truth.csv", "events.csv", "flight.ulg")


#: the scenarios of scenarios/ flown here on both engines: their expectations are checked here
#: (tests/test_scenarios.py does not fly them again), and ch6_theta_bias's report with its plots
BOTH_ENGINES = ("baseline", "ch6_theta_bias", "rakf_right_elevon_stuck")


@pytest.mark.parametrize("path", [ROOT / "scenarios" / f"{name}.toml" for name in BOTH_ENGINES]
                         + [ROOT / "tests" / "data" / "every_action.toml"], ids=lambda p: p.stem)
def test_batch_and_stack_write_the_same_records(path, instance, tmp_path):
    sc = load_scenario(path)
    report = path.stem == "ch6_theta_bias"
    batch = run_scenario(sc, tmp_path / "batch", progress=False, report=report, engine="batch")
    stack = run_scenario(sc, tmp_path / "stack", instance, progress=False, report=False, engine="stack")
    assert batch["error"] is None and stack["error"] is None, (batch["error"], stack["error"])
    for name in RECORDS:
        a, b = (tmp_path / "batch" / name).read_bytes(), (tmp_path / "stack" / name).read_bytes()
        assert len(a) > 50 and a == b, name
    assert batch["checks"] == stack["checks"] and batch["passed"] and stack["passed"], \
        [c for c in batch["checks"] if not c["passed"]]
    if report:                                      # the report with its plots
        text = (tmp_path / "batch" / "report.md").read_text()
        assert "PASS" in text and "beta.png" in text
        for png in ("track.png", "altitude_airspeed.png", "estimate.png", "beta.png"):
            assert (tmp_path / "batch" / png).stat().st_size > 5000
    assert batch["engine"] == "batch" and not (tmp_path / "batch" / "gcs.tlog").exists()
    if path.stem == "every_action":                 # every action was applied, at its time
        applied = [e["what"] for e in batch["timeline"]]
        assert len(applied) == 6 and applied == [e["what"] for e in stack["timeline"]]


def test_a_refused_action_fails_the_run_in_both_engines_alike(instance, tmp_path):
    """An action the vehicle refuses (a parameter outside its range, sent from outside the
    scenario file's checks) ends the run with the same error in both engines."""
    sc = load_scenario(ROOT / "tests" / "data" / "short_fault.toml")
    sc.timeline[0].kind, sc.timeline[0].name, sc.timeline[0].value = "param", "NAV_CRUISE_SPD", 99.0
    errors = [run_scenario(sc, tmp_path / eng, instance, progress=False, report=False, engine=eng)["error"]
              for eng in ("batch", "stack")]
    assert all(e and "NAV_CRUISE_SPD" in e for e in errors), errors
