"""zagi-run, the README's main command: flies a mission file end to end and exits 0; refuses a
broken file with its place."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_zagi_run_flies_the_example_mission(instance, tmp_path):
    p = subprocess.run([sys.executable, "-m", "groundstation.run", "--mission", str(ROOT / "examples" / "square.plan"),
                        "--instance", str(instance), "--run-dir", str(tmp_path), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    summary = json.loads(p.stdout.strip().splitlines()[-1])
    assert summary["result"] == "complete" and summary["sim_time"] > 100
    assert summary["figures"]["crosstrack_rms"] < 5.0 and summary["figures"]["altitude_rms"] < 3.0
    for name in ("gcs.tlog", "flight.csv", "truth.csv", "sitl.log", "autopilot.log"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert "reached item 4 of 4" in p.stdout


def test_zagi_run_refuses_a_broken_mission_file(tmp_path):
    bad = tmp_path / "broken.plan"
    bad.write_text('{"fileType": "Plan", "mission": {"items": [\n  {"type": "SimpleItem", "command": 16,}\n]}}')
    p = subprocess.run([sys.executable, "-m", "groundstation.run", "--mission", str(bad)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and f"{bad}:2:" in p.stderr and p.stderr.count("\n") == 1


def test_help_of_every_command():
    for mod in ("groundstation.run", "autopilot.cli", "sitl.cli"):
        p = subprocess.run([sys.executable, "-m", mod, "--help"], capture_output=True, text=True)
        assert p.returncode == 0 and "usage:" in p.stdout
