"""Missions and command lines as the user wrote them: DO_JUMP targets in QGC WPL 110 and .plan
files (read, flown on a real stack, written back), vectors with negative numbers on every command
line, and zagi-run's cross-track figure against the legs the executor flew."""

import json
import math
from dataclasses import replace
import subprocess
import sys

import pytest

from contract import geodesy
from contract import mission as mi
from contract.cmdline import parse_args
from contract.flightlog import MODE_CODES, load_flight
from contract.geodesy import DEFAULT_HOME
from groundstation.missionfile import MissionFileError, read_mission, write_plan, write_wpl
from contract.truthfile import read_truth

#: a square of 200 m sides, north then east, back to the start, at 100 m: the corners (n, e)
CORNERS = [(200.0, 0.0), (200.0, 200.0), (0.0, 200.0), (0.0, 0.0)]
SOUTH_WEST_HOME = (-34.6, -58.4, 25.0)


def _latlon(n, e, home):
    lat, lon, _ = geodesy.ned_to_geodetic(n, e, 0.0, home)
    return lat, lon


def looped_wpl(home=DEFAULT_HOME, repeat=1) -> str:
    """The square as QGroundControl and MAVProxy write it: line 0 the home, the corners 1-4, then a
    DO_JUMP to line 1 (the first corner) repeated ``repeat`` times."""
    lines = ["QGC WPL 110", f"0\t1\t0\t16\t0\t0\t0\t0\t{home[0]:.7f}\t{home[1]:.7f}\t{home[2]:.2f}\t1"]
    for k, (n, e) in enumerate(CORNERS, 1):
        lat, lon = _latlon(n, e, home)
        lines.append(f"{k}\t0\t3\t16\t0\t0\t0\t0\t{lat:.7f}\t{lon:.7f}\t100.00\t1")
    lines.append(f"5\t0\t0\t177\t1\t{repeat}\t0\t0\t0\t0\t0\t1")
    return "\n".join(lines) + "\n"


def looped_plan(home=DEFAULT_HOME, repeat=1) -> str:
    """The same square as QGroundControl saves it: doJumpId 1-4 on the corners, the DO_JUMP's
    params[0] the doJumpId of its target (the first corner)."""
    items = []
    for k, (n, e) in enumerate(CORNERS, 1):
        lat, lon = _latlon(n, e, home)
        items.append({"type": "SimpleItem", "command": 16, "frame": 3, "doJumpId": k, "autoContinue": True,
                      "params": [0, 0, 0, None, lat, lon, 100]})
    items.append({"type": "SimpleItem", "command": 177, "frame": 2, "doJumpId": 5, "autoContinue": True,
                  "params": [1, repeat, 0, 0, 0, 0, 0]})
    return json.dumps({"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
                       "mission": {"version": 2, "items": items, "plannedHomePosition": list(home)},
                       "geoFence": {"version": 2, "circles": [], "polygons": []},
                       "rallyPoints": {"version": 2, "points": []}}, indent=4)


# -- reading and writing ---------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix,text", [(".waypoints", looped_wpl), (".plan", looped_plan)])
def test_a_jump_targets_the_item_the_file_means(tmp_path, suffix, text):
    f = tmp_path / f"loop{suffix}"
    f.write_text(text())
    items = read_mission(f)
    assert [it.command for it in items] == [16, 16, 16, 16, 177]
    jump = items[4]
    assert (jump.param1, jump.param2) == (0.0, 1.0)            # the first corner, once more
    assert items[0].lat == pytest.approx(_latlon(*CORNERS[0], DEFAULT_HOME)[0], abs=1e-7)


def test_files_written_and_read_back_keep_their_jumps(tmp_path):
    (tmp_path / "a.waypoints").write_text(looped_wpl())
    items = read_mission(tmp_path / "a.waypoints")
    for name, write in (("b.waypoints", write_wpl), ("b.plan", write_plan)):
        write(items, tmp_path / name, DEFAULT_HOME)
        assert read_mission(tmp_path / name) == items, name
    # the WPL writer numbers as the file did: the jump goes to line 1 again
    assert (tmp_path / "b.waypoints").read_text().splitlines()[6].split("\t")[:6] == ["5", "0", "0", "177", "1", "1"]
    plan = json.loads((tmp_path / "b.plan").read_text())["mission"]["items"]
    assert plan[4]["params"][0] == plan[0]["doJumpId"] == 1


def test_a_jump_nowhere_is_refused_with_its_place(tmp_path):
    wpl = looped_wpl().replace("177\t1\t", "177\t0\t")          # to line 0: the home line
    (tmp_path / "home.waypoints").write_text(wpl)
    with pytest.raises(MissionFileError, match=r"home\.waypoints:7:5: DO_JUMP to line 0, the home line"):
        read_mission(tmp_path / "home.waypoints")
    doc = json.loads(looped_plan())
    doc["mission"]["items"][4]["params"][0] = 9
    (tmp_path / "nine.plan").write_text(json.dumps(doc))
    with pytest.raises(MissionFileError, match=r"item 4: DO_JUMP to doJumpId 9, which no item of the plan has"):
        read_mission(tmp_path / "nine.plan")


# -- negative vectors on every command line ---------------------------------------------------------------
def test_every_command_line_takes_negative_vectors_as_written():
    from autopilot.cli import build_parser as autopilot
    from groundstation.cli import build_parser as gcs
    from groundstation.run import build_parser as run
    from sitl.cli import build_parser as sitl
    a = parse_args(run(), ["--wind", "-3,0,0", "--home", "-33.9,-151.2,20"])
    assert a.wind == (-3.0, 0.0, 0.0) and a.home == (-33.9, -151.2, 20.0)
    a = parse_args(sitl(), ["run", "--wind", "-3,-1,0.5", "--home", "-33.9,151.2,20", "--heading", "-90"])
    assert a.wind == (-3.0, -1.0, 0.5) and a.home == (-33.9, 151.2, 20.0) and a.heading == -90.0
    a = parse_args(autopilot(), ["--home", "-0.5,-0.5,-10"])
    assert a.home == (-0.5, -0.5, -10.0)
    a = parse_args(gcs(), ["goto", "-33.9", "-151.2", "20"])
    assert (a.lat, a.lon, a.alt) == (-33.9, -151.2, 20.0)
    a = parse_args(gcs(), ["fault", "inject", "attitude", "bias", "--axis", "pitch", "--magnitude", "-0.2"])
    assert a.magnitude == -0.2
    with pytest.raises(SystemExit):                  # still refused when it is no vector
        parse_args(run(), ["--wind", "-3,x,0"])
    from groundstation.stack import StackOptions
    cmd = StackOptions(wind=(-3.0, 0.0, 0.0), home=SOUTH_WEST_HOME).sitl_command()
    assert "--wind=-3.0,0.0,0.0" in cmd and "--home=-34.6,-58.4,25.0" in cmd


# -- flown on a real stack ----------------------------------------------------------------------------
def _zagi_run(mission, instance, run_dir, *extra):
    p = subprocess.run([sys.executable, "-m", "groundstation.run", "--mission", str(mission), "--instance",
                        str(instance), "--run-dir", str(run_dir), "--json", *extra],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def _laps(run_dir, home):
    """The items the executor flew (the flight record's mission item, in Mission mode, each once
    per visit) and the corners the true track passed within 40 m of, in order."""
    f = load_flight(run_dir)
    seqs = [int(s) for s, m in zip(f["mission_seq"].tolist(), f["mode"].tolist()) if m == MODE_CODES["mission"]]
    flown = [s for k, s in enumerate(seqs) if k == 0 or s != seqs[k - 1]]
    passed = []
    for r in read_truth(run_dir / "truth.csv"):
        for k, (n, e) in enumerate(CORNERS):
            if math.hypot(r["pn"] - n, r["pe"] - e) < 40.0 and (not passed or passed[-1] != k):
                passed.append(k)
    # (from the first corner on: the climb-out from home may pass near the last one first)
    return flown, passed[passed.index(0):] if 0 in passed else passed


def _two_laps(flown) -> bool:
    """Items 0-3 twice, in order; then the jump (4), current once the mission is complete, if the
    record still has a row after completion (zagi-run stops the stack when it reads "complete",
    which a 25 Hz row may or may not follow: a matter of wall-clock timing, not of the mission)."""
    return flown[:8] == [0, 1, 2, 3, 0, 1, 2, 3] and flown[8:] in ([], [4])


def _rms_to_flown_legs(run_dir):
    """Cross-track RMS computed here from truth.csv alone: the distance of every true position,
    from the mission start to its completion, to the nearest of the legs a looped square flies
    (the start at home to the first corner, then round and round)."""
    f = load_flight(run_dir)
    t0 = f["t"][f["mode"] == MODE_CODES["mission"]][0]
    events = (run_dir / "events.csv").read_text().splitlines()
    t1 = next(float(line.split(",")[0]) for line in events if line.endswith(",mission complete"))
    legs = [((0.0, 0.0), CORNERS[0])] + list(zip(CORNERS, CORNERS[1:] + CORNERS[:1]))

    def dist(p, a, b):
        dn, de = b[0] - a[0], b[1] - a[1]
        s = max(0.0, min(1.0, ((p[0] - a[0]) * dn + (p[1] - a[1]) * de) / (dn * dn + de * de)))
        return math.hypot(p[0] - a[0] - s * dn, p[1] - a[1] - s * de)
    d = [min(dist((r["pn"], r["pe"]), a, b) for a, b in legs) for r in read_truth(run_dir / "truth.csv")
         if t0 <= r["t"] <= t1 and r["state"] == 1]
    return math.sqrt(sum(x * x for x in d) / len(d))


def test_a_looped_waypoints_file_flies_every_corner_in_order_on_every_lap(instance, tmp_path):
    """zagi-run with a QGC WPL file whose DO_JUMP goes back to line 1, in a wind from the north
    (``--wind -3,0,0``): every corner on every lap, and the cross-track figure it prints is the
    distance to the legs flown."""
    (tmp_path / "loop.waypoints").write_text(looped_wpl())
    out = _zagi_run(tmp_path / "loop.waypoints", instance, tmp_path / "run", "--wind", "-3,0,0")
    flown, passed = _laps(tmp_path / "run", DEFAULT_HOME)
    assert _two_laps(flown), flown
    assert passed[:8] == [0, 1, 2, 3, 0, 1, 2, 3], passed
    assert out["figures"]["crosstrack_rms"] == pytest.approx(_rms_to_flown_legs(tmp_path / "run"), abs=1.0)
    assert out["figures"]["crosstrack_rms"] < 10.0


def test_a_looped_plan_flies_its_laps_at_a_south_western_home(instance, tmp_path):
    """The .plan form (doJumpId), flown from a home at a southern latitude and western longitude
    (``--home -34.6,-58.4,25``)."""
    (tmp_path / "loop.plan").write_text(looped_plan(SOUTH_WEST_HOME))
    out = _zagi_run(tmp_path / "loop.plan", instance, tmp_path / "run", "--home", "-34.6,-58.4,25")
    assert out["result"] == "complete"
    flown, passed = _laps(tmp_path / "run", SOUTH_WEST_HOME)
    assert _two_laps(flown) and passed[:8] == [0, 1, 2, 3, 0, 1, 2, 3], (flown, passed)


def test_a_scenario_with_a_negative_wind_and_a_south_western_home_flies_and_reports(instance, tmp_path):
    sc = tmp_path / "southwest.toml"
    sc.write_text(f"""name = "southwest"
duration = 40
[sim]
wind = [-3, 0, 0]
home = [{SOUTH_WEST_HOME[0]}, {SOUTH_WEST_HOME[1]}, {SOUTH_WEST_HOME[2]}]
[mission]
local = [[300, 0, 100], [300, 300, 100]]
[[expect]]
check = "altitude_min"
min = 90
""")
    p = subprocess.run([sys.executable, "-m", "groundstation.cli", "--json", "--instance", str(instance), "run",
                        str(sc), "--run-dir", str(tmp_path / "run"), "--no-report"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    result = json.loads(p.stdout)
    assert result["passed"] and result["error"] is None
    rows = read_truth(tmp_path / "run" / "truth.csv")
    assert rows[-1]["pn"] > 100.0                                # it flew north, into the wind
    assert any(r["wind_n"] == pytest.approx(-3.0, abs=0.01) for r in rows)


def test_upload_download_write_gives_the_same_file(instance, tmp_path):
    """``zagi-gcs mission upload F`` then ``mission download G``: G is F (a WPL file and a .plan,
    both with a jump), the home line / plannedHomePosition from the vehicle's HOME_POSITION."""
    from stack import Stack
    (tmp_path / "loop.waypoints").write_text(looped_wpl())
    items = read_mission(tmp_path / "loop.waypoints")
    # a speed change after the first corner, and the jump to the second corner (index 2)
    items = items[:1] + [mi.MissionItem(1, mi.FRAME_MISSION, mi.DO_CHANGE_SPEED, 0.0, 11.3, -1.0)] + [
        it.with_seq(k + 2) for k, it in enumerate(items[1:])]
    items[-1] = replace(items[-1], param1=2.0)
    st = Stack(instance, tmp_path, sitl=False)
    try:
        for name, write in (("m.waypoints", write_wpl), ("m.plan", write_plan)):
            write(items, tmp_path / name, DEFAULT_HOME)
            gcs = [sys.executable, "-m", "groundstation.cli", "--instance", str(instance), "mission"]
            up = subprocess.run(gcs + ["upload", str(tmp_path / name)], capture_output=True, text=True, timeout=60)
            assert up.returncode == 0, up.stderr
            back = tmp_path / f"back-{name}"
            down = subprocess.run(gcs + ["download", str(back)], capture_output=True, text=True, timeout=60)
            assert down.returncode == 0, down.stderr
            assert back.read_text() == (tmp_path / name).read_text(), name
    finally:
        st.close()
