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
    for name in ("gcs.tlog", "flight.ulg", "truth.csv", "sitl.log", "autopilot.log"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert "reached item 4 of 4" in p.stdout
    # the flight record exports to the CSV of earlier versions, a row every 40 ms (25 Hz) armed
    e = subprocess.run([sys.executable, "-m", "groundstation.cli", "--json", "log", "export", "--csv", str(tmp_path)],
                       capture_output=True, text=True, timeout=60)
    assert e.returncode == 0, e.stderr
    out = json.loads(e.stdout)
    lines = (tmp_path / "flight.csv").read_text().splitlines()
    assert lines[0].startswith("t,mode,armed,phi") and len(lines) == out["rows"] + 1 > 20 * summary["sim_time"]
    assert any(",mission,1," in line for line in lines[-100:])


def test_zagi_run_ends_quietly_and_stops_its_stack_when_its_reader_goes(instance, tmp_path):
    """``zagi-run --mission F | head -2``: exit 141 (128 + SIGPIPE) without a traceback, and the
    SITL and autopilot it started are stopped (they used to be left with a BrokenPipeError)."""
    p = subprocess.Popen([sys.executable, "-m", "groundstation.run", "--mission", str(ROOT / "examples" / "square.plan"),
                          "--instance", str(instance), "--run-dir", str(tmp_path)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().startswith("zagi-run: SITL and autopilot started")
    p.stdout.close()                              # the reader goes
    err = p.stderr.read()
    assert p.wait(120) == 141 and "Traceback" not in err, err
    ps = subprocess.run(["ps", "-ww", "-eo", "args"], capture_output=True, text=True).stdout   # -ww: whole lines
    assert f"--run-dir {tmp_path}" not in ps, ps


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


def test_zagi_run_count_3_is_three_vehicles_in_one_qgc_listener_flying_at_once(instance, tmp_path):
    """``zagi-run --count 3``: systems N+1..N+3 (instance N+k is system 1+N+k), every one streaming
    to QGroundControl's one port 14550, each flying the mission; tlogs stamped on simulation time."""
    import socket
    import threading
    from contract.dialect import new_mavlink, parse_datagram
    from contract.geodesy import DEFAULT_HOME
    from contract.tlog import read_tlog
    from groundstation.missionfile import write_plan
    from contract import geodesy, mission as mi

    qgc = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        qgc.bind(("127.0.0.1", 14550))
    except OSError:
        import pytest
        pytest.skip("UDP 14550 is taken (a QGroundControl running here?)")
    qgc.settimeout(0.2)
    seen, stop = set(), threading.Event()

    def listen():
        rx = new_mavlink(255, 190)
        while not stop.is_set():
            try:
                data, _ = qgc.recvfrom(65535)
            except socket.timeout:
                continue
            seen.update(m.get_srcSystem() for m in parse_datagram(rx, data) if m.get_type() == "HEARTBEAT")

    items = []
    for n, e in ((250, 0), (250, 150)):
        lat, lon, _ = geodesy.ned_to_geodetic(n, e, 0, DEFAULT_HOME)
        items.append(mi.MissionItem(len(items), mi.FRAME_GLOBAL_RELATIVE_ALT_INT, mi.NAV_WAYPOINT,
                                    x=round(lat * 1e7), y=round(lon * 1e7), z=100.0))
    plan = tmp_path / "short.plan"
    write_plan(items, plan, DEFAULT_HOME)
    t = threading.Thread(target=listen, daemon=True)
    t.start()
    try:
        p = subprocess.run([sys.executable, "-m", "groundstation.run", "--mission", str(plan), "--count", "3",
                            "--instance", str(instance), "--run-dir", str(tmp_path / "run"), "--json"],
                           capture_output=True, text=True, timeout=400)
    finally:
        stop.set()
        t.join(2)
        qgc.close()
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr
    summary = json.loads(p.stdout.strip().splitlines()[-1])
    systems = [v["system"] for v in summary["vehicles"]]
    assert systems == [instance + 1, instance + 2, instance + 3]
    assert all(v["result"] == "complete" for v in summary["vehicles"])
    assert set(systems) <= seen, seen
    tlog = [(ts, m) for ts, m in read_tlog(tmp_path / "run" / f"vehicle{instance + 1}" / "gcs.tlog")
            if m.get_type() == "GLOBAL_POSITION_INT"]
    (t0, m0), (t1, m1) = tlog[0], tlog[-1]
    assert abs((t1 - t0) - (m1.time_boot_ms - m0.time_boot_ms) / 1000) < 0.5     # replays at the flight's pace
