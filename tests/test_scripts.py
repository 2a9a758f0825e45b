"""The scripts users run: --help, and the reproduction and control analysis on small inputs."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted(p.name for p in (ROOT / "scripts").glob("*.py"))


@pytest.mark.parametrize("script", SCRIPTS)
def test_every_script_has_help(script):
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / script), "--help"], capture_output=True, text=True)
    assert p.returncode == 0 and "usage:" in p.stdout


def test_reproduce_book_writes_tables_csv_json_and_figures(tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "reproduce_book.py"), "--monte-carlo", "1",
                        "--cases", "ch5_bias", "--out", str(tmp_path), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout[p.stdout.index("{"):])
    assert set(res["ch5_bias"]) == {"okf", "rkf_single", "rkf_multiple"}
    for name in ("tables.md", "ch5_bias.csv", "results.json", "ch5_bias.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert "[23.091]" in (tmp_path / "tables.md").read_text()          # the book's number beside ours


def test_reproduce_book_flies_the_ch7_cases_with_and_without_isolation(tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "reproduce_book.py"), "--monte-carlo", "1",
                        "--cases", "ch7_aoa3", "--out", str(tmp_path), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout[p.stdout.index("{"):])["ch7_aoa3"]
    ours = res["ours"][0]
    assert ours["right"] and ours["delay"] <= 2.0 and ours["false"] == 0
    assert res["none"][0]["aoa"] > 3 * ours["aoa"]          # Fig. 7.13: diverges without isolation
    for name in ("ch7_aoa3.csv", "ch7_aoa3.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert "| with our twin confirmation and vote | 1/1 |" in (tmp_path / "tables.md").read_text()


def test_control_analysis_finds_our_loops_stable():
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "control_analysis.py"), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    loops = {r["loop"]: r for r in res["ours"]}
    for name in ("pitch", "altitude", "speed", "roll", "heading"):
        assert loops[name]["stable"], name
        assert loops[name]["phase_margin_deg"] > 30, name


def test_fuzzy_surface_plots_the_membership_functions_and_the_surface(tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "fuzzy_surface.py"), "--out", str(tmp_path), "--json"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    for name in ("fuzzy_membership.png", "fuzzy_surface.png"):
        assert (tmp_path / name).stat().st_size > 5000


def test_estimator_campaign_short_run_compares_the_gate_and_the_bank_on_a_fault_scenario(tmp_path):
    """The short version of the campaign table over every fault scenario: one scenario, one seed,
    the RAKF-bank, on a real stack; the family table names its family, and ``--report`` prints
    the tables again from the run's folder without flying."""
    script = str(ROOT / "scripts" / "estimator_campaign.py")
    p = subprocess.run([sys.executable, script, "--only", "rakf_gyro_q_bias", "--seeds", "1", "--types", "5",
                        "--out", str(tmp_path), "--json"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout)
    fams = {(r["family"], r["EST_TYPE"]): r for r in out["families"]}
    assert set(fams) == {("rate gyros", 5)}
    bank = fams["rate gyros", 5]
    assert bank["completed"] == 1 and bank["detected"] == 1 and bank["isolation_accuracy"] == 1.0
    again = subprocess.run([sys.executable, script, "--report", str(tmp_path)], capture_output=True, text=True)
    assert again.returncode == 0 and "| rate gyros | RAKF-bank | 1 | 1 | 1 |" in again.stdout, again.stdout
    bad = subprocess.run([sys.executable, str(ROOT / "scripts" / "estimator_campaign.py"), "--types", "7"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "--types" in bad.stderr


def test_the_scenario_table_row_says_what_each_check_measured():
    """scripts/scenario_table.py: a description's first sentence (not cut at "Ch. 5"), every
    check with what it measured (a failing one marked), a ``|`` of the text escaped."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import scenario_table as st
    from groundstation.scenario import parse_scenario
    assert st.first_sentence("Ch. 5 noise: the TAS (Eq. 4.30). Then more.") == "Ch. 5 noise: the TAS (Eq. 4.30)."
    sc = parse_scenario({"name": "x", "description": "A bias. More.", "params": {"EST_TYPE": 3},
                         "mission": {"local": [[300, 0, 100]]}}, "x", Path("."))
    result = {"passed": False, "error": None, "detections": [{"t": 0.25, "text": "TAS1|TAS2"}],
              "checks": [{"label": "crosstrack_rms (max 6)", "measured": 1.714, "passed": True},
                         {"label": "detected f as sensor (within 1)", "measured": None, "passed": False}]}
    line = st.row(Path("x.toml"), sc, result)
    assert line.startswith("| `x` | A bias. | RAKF (the book's) | **FAIL** | crosstrack_rms (max 6): 1.71; ")
    assert "detected f as sensor (within 1): - **(fail)**" in line and "0.2 s: TAS1\\|TAS2 |" in line
    assert line.count(" | ") == 5
