"""Scenario files: every shipped scenario reads; broken ones are refused with the place; the
expectation arithmetic on hand-made records."""

import math
from pathlib import Path

import pytest

from groundstation.scenario import ScenarioError, evaluate, load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))


def test_the_scenarios_folder_covers_the_book_cases():
    names = {p.stem for p in SCENARIOS}
    for must in ("baseline", "ch5_theta_spike", "ch5_theta_bias", "ch5_u_noise", "ch5_h_zero", "ch6_theta_bias",
                 "ch7_tas1_bias", "ch7_aoa3_bias", "ch7_aos1_bias", "gps_loss", "rakf_gyro_r_frozen", "elevon_stuck",
                 "motor_off"):
        assert must in names


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_every_scenario_reads_and_has_expectations(path):
    sc = load_scenario(path)
    assert sc.items and sc.expect
    assert all(a.at is not None or a.at_item is not None for a in sc.timeline)


BASE = {"mission": {"local": [[100, 0, 100]]}, "expect": [{"check": "mission_complete", "by": 60}]}


@pytest.mark.parametrize("change,message", [
    ({"colour": "red"}, "unknown key 'colour'"),
    ({"sim": {"turbulence": "storm"}}, "sim.turbulence"),
    ({"sim": {"wind": [1, 2]}}, "sim.wind"),
    ({"params": {"NOPE": 1}}, "unknown autopilot parameter 'NOPE'"),
    ({"params": {"EST_TYPE": 7}}, "EST_TYPE: 7 not supported"),
    ({"mission": {}}, "exactly one of"),
    ({"mission": {"waypoints": [[95, 0, 100]]}}, "mission.waypoints[0]: latitude/longitude out of range"),
    ({"timeline": [{"action": "explode", "at": 1}]}, "timeline[0].action"),
    ({"timeline": [{"action": "fault", "at": 1, "unit": "warp", "kind": "bias"}]}, "unknown fault unit 'warp'"),
    ({"timeline": [{"action": "fault", "at": 1, "unit": "gyro"}]}, "needs 'kind'"),
    ({"timeline": [{"action": "fault", "unit": "gyro", "kind": "bias"}]}, "exactly one of 'at'"),
    ({"timeline": [{"action": "mode", "at": 1, "mode": "acro"}]}, "timeline[0].mode"),
    ({"timeline": [{"action": "fault", "at_item": 9, "unit": "gyro", "kind": "bias"}]}, "timeline[0].at_item"),
    ({"expect": [{"check": "detected", "fault": "ghost", "within": 1}]}, "expect[0].fault: 'ghost'"),
    ({"expect": [{"check": "crosstrack_rms"}]}, "needs 'max'"),
    ({"expect": [{"check": "happiness", "max": 1}]}, "expect[0].check"),
    ({"name": "x/../../etc"}, "name: 'x/../../etc' is not a usable name"),        # writes stay in runs/
    ({"name": "../up"}, "is not a usable name"),
    ({"name": "a\0b"}, "is not a usable name"),
    ({"name": "n" * 200}, "is not a usable name"),
    ({"mission": {"file": "/etc/passwd"}}, "relative to the scenario's folder"),
    ({"mission": {"file": "../../../etc/passwd"}}, "leads outside the scenario's folder"),
    ({"mission": {"file": "a\0b.plan"}}, "relative to the scenario's folder"),
    ({"sim": {"airframe": "/etc/zagi.toml"}}, "sim.airframe: '/etc/zagi.toml': give a path relative"),
    ({"sim": {"sensors": "../../x.toml"}}, "sim.sensors: '../../x.toml' leads outside"),
    ({"sim": {"model": "a\0b"}}, "sim.model"),
])
def test_broken_scenarios_are_refused_with_the_place(change, message):
    doc = {**BASE, **change}
    with pytest.raises(ScenarioError, match=None) as err:
        parse_scenario(doc, "t", ROOT)
    assert message in str(err.value)


def test_a_toml_syntax_error_names_the_line(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('name = "x"\n[mission\n')
    with pytest.raises(ScenarioError, match=r"bad.toml: .*line 2"):
        load_scenario(p)


def test_a_missing_mission_file_names_the_file(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text('[mission]\nfile = "nowhere.plan"\n[[expect]]\ncheck = "mission_complete"\nby = 10\n')
    with pytest.raises(ScenarioError, match="nowhere.plan"):
        load_scenario(p)


def test_evaluate_times_detections_and_false_alarms():
    doc = {**BASE, "timeline": [{"action": "fault", "at": 10, "id": "f", "unit": "attitude", "kind": "bias"}],
           "expect": [{"check": "detected", "fault": "f", "within": 0.5, "as": "sensor"},
                      {"check": "no_false_alarm", "before": 10},
                      {"check": "mission_complete", "by": 50}]}
    sc = parse_scenario(doc, "t", ROOT)
    t0 = 1.0
    events = [(5.0, 2, "RAKF: actuator fault detected"), (11.3, 2, "RAKF: sensor fault detected (worst channel theta)")]
    checks = evaluate(sc, t0, [], [], events, {"f": 11.0}, 40.0, None, {})
    det, fa, done = checks
    assert det.passed and math.isclose(det.measured, 0.3, abs_tol=1e-9)
    assert not fa.passed and fa.measured == 1 and "actuator" in fa.note
    assert done.passed and math.isclose(done.measured, 39.0)
    late = evaluate(sc, t0, [], [], [(12.0, 2, "RAKF: sensor fault detected")], {"f": 11.0}, None, None, {})
    assert not late[0].passed and math.isclose(late[0].measured, 1.0)
    assert not late[2].passed and late[2].note == "not completed"


def test_detected_as_a_named_channel_matches_what_the_rakf_names():
    """`as = "sensor:theta"` / `"actuator:left elevon"` checks the channel the RAKF names, not only
    the verdict; the filters that point at a worst channel match too."""
    def check(as_, text):
        doc = {**BASE, "timeline": [{"action": "fault", "at": 10, "id": "f", "unit": "attitude", "kind": "bias"}],
               "expect": [{"check": "detected", "fault": "f", "within": 0.5, "as": as_}]}
        sc = parse_scenario(doc, "t", ROOT)
        return evaluate(sc, 1.0, [], [], [(11.1, 2, text)], {"f": 11.0}, None, None, {})[0].passed
    assert check("sensor:theta", "RAKF: sensor fault detected: theta")
    assert check("sensor:theta", "RKF_M: sensor fault detected (worst channel theta)")
    assert not check("sensor:theta", "RAKF: sensor fault detected: phi")
    assert not check("sensor:theta", "RAKF: actuator fault detected: left elevon")
    assert check("actuator:left elevon", "RAKF: actuator fault detected: left elevon")
    assert not check("actuator:left elevon", "RAKF: actuator fault detected: right elevon")
    assert check("actuator", "RAKF: actuator fault detected: throttle")
    # the delay measured is to the first report naming the channel, not to the first report
    doc = {**BASE, "timeline": [{"action": "fault", "at": 10, "id": "f", "unit": "attitude", "kind": "bias"}],
           "expect": [{"check": "detected", "fault": "f", "within": 3.0, "as": "sensor:theta"}]}
    sc = parse_scenario(doc, "t", ROOT)
    reports = [(11.5, 2, "RAKF: sensor fault detected: w"), (20.0, 2, "RAKF: sensor fault detected: theta")]
    late = evaluate(sc, 1.0, [], [], reports, {"f": 11.0}, None, None, {})[0]
    assert not late.passed and math.isclose(late.measured, 9.0) and "first report 0.5 s" in late.note
    never = evaluate(sc, 1.0, [], [], reports[:1], {"f": 11.0}, None, None, {})[0]
    assert not never.passed and never.measured == math.inf and "never named so" in never.note
