"""Replay (groundstation/replay.py, ``zagi-gcs replay``): the estimators re-run on a flight recorded
with the estimator-replay profile reproduce the flight's own estimates bit for bit; another
EST_TYPE gives its own; a fault put into the recorded stream is named as in flight; a record
without the replay topics and faults a replay cannot make are refused with the reason."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from contract.flightlog import ESTIMATE_TOPICS, load_topics
from autopilot.navigation import group
from groundstation.replay import ReplayError, compare, parse_inject, read_stream, replay, replay_many
from groundstation.runner import run_scenario
from groundstation.scenario import load_scenario

#: one worker flies the module's shared recorded flight (each worker would otherwise fly it again)
pytestmark = pytest.mark.xdist_group("replay")

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = """
name = "replay_flight"
duration = 45
timeout = 120
[sim]
seed = 1
turbulence = "light"
[params]
SDLOG_PROFILE = {profile}
[mission]
local = [[300, 0, 100], [300, 300, 100], [0, 300, 100], [0, 0, 100]]
"""


def _fly(tmp_path, profile: int) -> Path:
    path = tmp_path / f"replay_{profile}.toml"
    path.write_text(SCENARIO.format(profile=profile))
    run = tmp_path / f"run{profile}"
    result = run_scenario(load_scenario(path), run, progress=False, report=False, engine="batch")
    assert result["error"] is None, result["error"]
    return run


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    return _fly(tmp_path_factory.mktemp("replay"), 3)


def _same(a: dict, b: dict) -> list:
    """The topics of ``a`` whose samples differ from ``b``'s in any bit."""
    out = []
    for name in ESTIMATE_TOPICS:
        da, db = a[name], b[name]
        if set(da) != set(db) or any(da[k].tobytes() != db[k].tobytes() for k in da):
            out.append(name)
    return out


def test_a_replay_with_the_flights_parameters_gives_the_flights_estimates_bit_for_bit(flown, tmp_path):
    stream = read_stream(flown)
    assert len(stream.frames) > 4000 and stream.mission_start is not None
    replay(stream, out=tmp_path / "again.ulg")
    flight, again = load_topics(flown, ESTIMATE_TOPICS), load_topics(tmp_path / "again.ulg", ESTIMATE_TOPICS)
    assert len(flight["vehicle_attitude"]["timestamp"]) > 2000
    assert _same(flight, again) == []
    # another estimator on the same frames is another estimate (the replay is not a copy)
    replay(stream, est_type=3, out=tmp_path / "rakf.ulg")
    other = load_topics(tmp_path / "rakf.ulg", ESTIMATE_TOPICS)
    assert "zagi_book_filter" in _same(flight, other)
    assert np.array_equal(flight["vehicle_attitude"]["timestamp"], other["vehicle_attitude"]["timestamp"])


def test_a_fault_put_into_the_stream_is_named_after_its_onset_and_not_before(flown):
    cmp = compare(flown, [5], inject=["unit=attitude,kind=bias,axis=pitch,magnitude=0.2,at=20"], jobs=1)
    row = cmp["table"]["EST_TYPE5"]
    assert cmp["fault_at"] == pytest.approx(cmp["mission_start"] + 20)
    assert row["false_alarms"] == 0 and row["first_report"] is not None
    delay = row["first_report"] - cmp["fault_at"]
    assert 0 <= delay < 1.0, row["reports"]
    assert "theta" in row["reports"][0][1]
    assert set(row["rms"]) >= {"roll", "pitch", "h", "airspeed"}


def test_estimators_replayed_together_give_each_its_own_estimates_bit_for_bit(flown, monkeypatch):
    # one pass shares the navigation filter among the estimators that feed it alike; one that
    # substitutes an isolated pitch (the book's RAKF, the gate) goes on with a copy of its own
    left = []
    leave = group.EstimatorGroup._leave
    monkeypatch.setattr(group.EstimatorGroup, "_leave", lambda self, est: (left.append(est.name), leave(self, est)))
    stream = read_stream(flown)
    faults = parse_inject("unit=attitude,kind=bias,axis=pitch,magnitude=0.2,at=20", stream.mission_start)
    kinds = [0, 3, 4, 9, 5]
    together = replay_many(stream, kinds, inject=faults)
    assert {"rakf", "gating"} <= set(left) and "okf" not in left
    for k, res in zip(kinds, together):
        alone = replay(stream, k, inject=faults)
        assert alone["reports"] == res["reports"], k
        assert all(np.array_equal(alone["series"][a], res["series"][a], equal_nan=True) for a in res["series"]), k
    assert any("theta" in text for _, _, text in together[1]["reports"])


def test_what_a_replay_cannot_do_is_refused_with_the_reason(flown, tmp_path):
    default = _fly(tmp_path, 1)
    with pytest.raises(ReplayError, match="SDLOG_PROFILE 3"):
        read_stream(default)
    with pytest.raises(ReplayError, match="no flight record"):
        read_stream(tmp_path / "nowhere")
    (tmp_path / "junk.ulg").write_bytes(b"not a ULog at all")
    for kinds in ([0], [0, 5]):                  # (alone; and read in a child process, the kernels loading)
        with pytest.raises(ReplayError, match="not a readable flight record"):
            compare(tmp_path / "junk.ulg", kinds, jobs=2)
        with pytest.raises(ReplayError, match="SDLOG_PROFILE 3"):
            compare(default, kinds, jobs=2)
    for spec, why in (("unit=servo,kind=stuck,instance=1", "sensors only"),
                      ("unit=gyro,kind=noise_increment,magnitude=10", "noise"),
                      ("unit=attitude,kind=bias,axis=sideways", "axis"),
                      ("unit=attitude,bias", "KEY=VALUE"),
                      ("kind=bias", "unit= and kind=")):
        with pytest.raises(ReplayError, match=why):
            parse_inject(spec)
    with pytest.raises(ReplayError, match="EST_TYPE"):
        replay(read_stream(flown), est_type=7)


def test_zagi_gcs_replay_prints_the_comparison_and_writes_its_files(flown, tmp_path):
    cmd = [sys.executable, "-c", "import sys; from groundstation.cli import main; sys.exit(main())",
           "--json", "replay", str(flown), "--est-type", "0,5", "--out", str(tmp_path / "out"), "--no-plot"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    assert set(summary["table"]) == {"EST_TYPE0", "EST_TYPE5"}
    assert summary["table"]["EST_TYPE5"]["estimator"] == "rakf_bank" and summary["table"]["EST_TYPE0"]["estimator"] == "okf"
    assert (tmp_path / "out" / "EST_TYPE5.ulg").stat().st_size > 1000 and (tmp_path / "out" / "replay.json").exists()
    bad = subprocess.run(cmd[:4] + ["replay", str(flown), "--param", "NOPE=1"], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and "NOPE" in bad.stderr and "Traceback" not in bad.stderr
