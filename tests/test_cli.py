"""zagi-sitl's command line: --help everywhere, clear refusals of bad options."""

import subprocess
import sys

import pytest

CLI = [sys.executable, "-m", "sitl.cli"]


@pytest.mark.parametrize("sub", [[], ["run"], ["trim"], ["linearize"]])
def test_help(sub):
    p = subprocess.run(CLI + sub + ["--help"], capture_output=True, text=True)
    assert p.returncode == 0 and "usage: zagi-sitl" in p.stdout


def test_run_help_documents_every_option():
    out = subprocess.run(CLI + ["run", "--help"], capture_output=True, text=True).stdout
    for opt in ("--seed", "--airframe", "--sensors", "--wind", "--turbulence", "--faults", "--start",
                "--home", "--realtime", "--speedup", "--instance", "--rate", "--duration", "--json"):
        assert opt in out


@pytest.mark.parametrize("args,needle", [
    (["run", "--wind", "1,2"], "three finite numbers"),
    (["run", "--home", "95,0,0"], "latitude 95.0 is outside"),
    (["run", "--turbulence", "storm"], "invalid choice"),
    (["run", "--airframe", "nonesuch", "--duration", "0.1"], "no airframe 'nonesuch'"),
    (["run", "--sensors", "nonesuch", "--duration", "0.1"], "no sensor preset"),
    (["run", "--faults", "/nonexistent.toml", "--duration", "0.1"], "no such file"),
    (["run", "--rate", "1000", "--duration", "0.1"], "sensor rate must be 50..250"),
    (["run", "--instance", "-1"], "instance must be 0..99"),
])
def test_bad_options_are_refused(args, needle):
    p = subprocess.run(CLI + args, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and needle in p.stderr


def test_every_data_file_is_packaged():
    """A non-editable install must carry every data file the code reads (airframes, sensor presets,
    the parameter table, the dialect XML): each must match a package-data pattern."""
    from pathlib import Path
    try:
        import tomllib
    except ModuleNotFoundError:
        import tomli as tomllib
    root = Path(__file__).resolve().parents[1]
    data = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    for package in ("sitl", "autopilot", "contract", "groundstation"):
        for f in (root / package).rglob("*"):
            if f.suffix in (".toml", ".xml", ".json") and "__pycache__" not in f.parts:
                rel = f.relative_to(root / package)
                assert any(rel.match(pat) for pat in data.get(package, [])), f"{package}/{rel} is not in package-data"
