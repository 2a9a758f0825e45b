"""zagi-gcs against a real stack (zagi-sitl + zagi-autopilot on loopback): every subcommand,
and its refusals -- exit status 1 with the MAVLink result by name, 2 for bad input."""

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest

from groundstation import cli
from groundstation.stack import Stack, StackOptions

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.xdist_group("stack")


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    # one stack for the module, on an instance of its own (multiples of 7; see conftest)
    from groundstation.campaign import claim_instance      # the rule of conftest's instance fixture
    n, lock = claim_instance(7)
    run_dir = tmp_path_factory.mktemp("gcs")
    s = Stack(StackOptions(instance=n), run_dir).start()
    s.instance = n
    time.sleep(0.5)
    yield s
    s.stop()
    lock.unlink(missing_ok=True)


def gcs(stack, capsys, *args):
    rc = cli.main(["--instance", str(stack.instance), "--timeout", "20", *map(str, args)])
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def test_mission_upload_download_clear(stack, capsys, tmp_path):
    rc, out, err = gcs(stack, capsys, "mission", "upload", ROOT / "examples" / "square.plan")
    assert rc == 0 and "5 items uploaded: MAV_MISSION_ACCEPTED" in out, err
    dl = tmp_path / "back.plan"
    rc, out, _ = gcs(stack, capsys, "mission", "download", dl)
    assert rc == 0 and "5 items written" in out
    from groundstation.missionfile import read_mission
    assert [i.command for i in read_mission(dl)] == [i.command for i in read_mission(ROOT / "examples" / "square.plan")]
    rc, out, _ = gcs(stack, capsys, "--json", "mission", "download")
    assert rc == 0 and len(json.loads(out)["items"]) == 5
    rc, out, _ = gcs(stack, capsys, "mission", "clear")
    assert rc == 0 and "cleared" in out
    rc, out, _ = gcs(stack, capsys, "--json", "mission", "download")
    assert json.loads(out)["items"] == []


def test_mission_upload_refusals_keep_the_old_mission(stack, capsys, tmp_path):
    gcs(stack, capsys, "mission", "upload", ROOT / "examples" / "square.plan")
    bad = tmp_path / "bad.waypoints"
    bad.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.39\t8.54\t488\t1\n1\t0\t3\t16\t0\t0\t0\t0\tabc\t8.54\t100\t1\n")
    rc, _, err = gcs(stack, capsys, "mission", "upload", bad)
    assert rc == 2 and "bad.waypoints:3:" in err and err.count("\n") == 1
    fast = tmp_path / "fast.waypoints"                     # well-formed, but 99 m/s is no speed for a Zagi
    fast.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.39\t8.54\t488\t1\n"
                    "1\t0\t3\t16\t0\t0\t0\t0\t47.3985\t8.5460\t100\t1\n"
                    "2\t0\t2\t178\t0\t99\t-1\t0\t0\t0\t0\t1\n")
    rc, _, err = gcs(stack, capsys, "mission", "upload", fast)
    assert rc == 2 and "fast.waypoints" in err and "99" in err and err.count("\n") == 1
    rc, out, _ = gcs(stack, capsys, "--json", "mission", "download")
    assert len(json.loads(out)["items"]) == 5             # nothing half-uploaded


def test_arm_mode_goto_disarm(stack, capsys):
    gcs(stack, capsys, "mission", "upload", ROOT / "examples" / "square.plan")
    assert gcs(stack, capsys, "arm")[0] == 0
    rc, out, _ = gcs(stack, capsys, "mode", "mission")
    assert rc == 0 and "MAV_RESULT_ACCEPTED" in out
    rc, _, _ = gcs(stack, capsys, "goto", 47.3950, 8.5420, 80)
    assert rc == 0
    # the effect, not the answer: the aircraft flies there (and loiters round it) -- 400 m
    # south-west of home, where the square (north-east of home) never goes
    from contract import geodesy
    from groundstation.client import GcsClient
    client = GcsClient(stack.instance)
    try:
        def near(m):
            if m.get_type() != "GLOBAL_POSITION_INT":
                return False
            n, e, _ = geodesy.geodetic_to_ned(m.lat * 1e-7, m.lon * 1e-7, 0.0, (47.3950, 8.5420, 0.0))
            return math.hypot(n, e) < 150.0
        client.wait(near, 120, "the goto point reached")
    finally:
        client.close()
    rc, _, err = gcs(stack, capsys, "goto", 95, 8.5, 80)
    assert rc == 2 and "out of range" in err
    assert gcs(stack, capsys, "mode", "rtl")[0] == 0
    rc, out, _ = gcs(stack, capsys, "watch", "--once")
    assert rc == 0 and "mode rtl" in out and "ARMED" in out and "injected:" in out
    gcs(stack, capsys, "mission", "clear")
    rc, _, err = gcs(stack, capsys, "mode", "mission")
    assert rc == 1 and "MAV_RESULT_DENIED" in err and "no mission" in err


def test_param_list_get_set_and_refusals(stack, capsys):
    rc, out, _ = gcs(stack, capsys, "--json", "param", "list")
    values = json.loads(out)
    assert rc == 0 and len(values) > 50 and values["EST_TYPE"] == 5          # the RAKF-bank, the default
    rc, out, _ = gcs(stack, capsys, "param", "set", "NAV_K_PATH", 0.03)
    assert rc == 0 and "NAV_K_PATH = 0.03" in out
    rc, out, _ = gcs(stack, capsys, "param", "get", "NAV_K_PATH")
    assert rc == 0 and "0.03" in out
    rc, _, err = gcs(stack, capsys, "param", "set", "EST_TYPE", 7)
    assert rc == 1 and "not supported" in err
    rc, _, err = gcs(stack, capsys, "param", "get", "NO_SUCH")
    assert rc == 1 and "NO_SUCH" in err
    rc, out, _ = gcs(stack, capsys, "param", "get", "EST_TYPE")
    assert "EST_TYPE = 5" in out                          # the refused set changed nothing


def test_fault_inject_list_clear_and_refusals(stack, capsys):
    rc, out, _ = gcs(stack, capsys, "fault", "inject", "attitude", "bias", "--axis", "pitch", "--magnitude", 0.2)
    assert rc == 0 and "MAV_RESULT_ACCEPTED" in out
    rc, out, _ = gcs(stack, capsys, "fault", "inject", "airspeed", "stuck", "--instance", 1)
    assert rc == 0
    rc, out, _ = gcs(stack, capsys, "--json", "fault", "list")
    faults = json.loads(out)
    assert {(f["unit"], f["kind"]) for f in faults} == {("attitude", "bias"), ("airspeed", "freeze")}
    assert [f["axis"] for f in faults if f["unit"] == "attitude"] == [2]
    rc, _, err = gcs(stack, capsys, "fault", "inject", "attitude", "bias", "--instance", 5)
    assert rc == 1 and "MAV_RESULT_DENIED" in err and "instance 5" in err
    rc, _, err = gcs(stack, capsys, "fault", "inject", "warpcore", "bias")
    assert rc == 2 and "unknown fault unit" in err
    rc, _, err = gcs(stack, capsys, "fault", "inject", "gyro", "wobble")
    assert rc == 2 and "unknown fault type" in err
    rc, _, _ = gcs(stack, capsys, "fault", "clear", "airspeed")
    rc, out, _ = gcs(stack, capsys, "--json", "fault", "list")
    assert [f["unit"] for f in json.loads(out)] == ["attitude"]
    assert gcs(stack, capsys, "fault", "clear")[0] == 0
    rc, out, _ = gcs(stack, capsys, "fault", "list")
    assert "no active faults" in out


def test_udpout_link_and_disarm(stack, capsys):
    from contract.ports import AUTOPILOT_GCS_PORT
    from contract.ports import port
    url = f"udpout:127.0.0.1:{port(AUTOPILOT_GCS_PORT, stack.instance)}"
    # the shared stack's state decides the answer, and the answer must be that state's
    from groundstation.client import GcsClient
    client = GcsClient(stack.instance)
    try:
        ext = client.wait(lambda m: m.get_type() == "EXTENDED_SYS_STATE", 30, "EXTENDED_SYS_STATE")
    finally:
        client.close()
    flying = ext.landed_state == 2                    # MAV_LANDED_STATE_IN_AIR
    rc, out, err = gcs(stack, capsys, "--gcs", url, "disarm")
    if flying:                                        # plain disarm refused in flight, forced works
        assert rc == 1 and "MAV_RESULT_DENIED" in err and "refused in flight" in err
        rc, out, _ = gcs(stack, capsys, "--gcs", url, "disarm", "--force")
    assert rc == 0 and "disarmed" in out


def test_log_summary_of_the_stack_tlog_and_of_broken_files(stack, capsys, tmp_path):
    tlog = stack.run_dir / "gcs.tlog"
    rc, out, _ = gcs(stack, capsys, "--json", "log", "summary", tlog)
    s = json.loads(out)
    assert rc == 0 and s["messages"] > 100 and s["counts"]["HEARTBEAT"] > 0 and s["damaged_at"] is None
    cut = tmp_path / "cut.tlog"
    cut.write_bytes(tlog.read_bytes()[:3000] + b"\x00garbage")
    rc, out, _ = gcs(stack, capsys, "--json", "log", "summary", cut)
    assert rc == 0 and json.loads(out)["damaged_at"] is not None
    junk = tmp_path / "junk.tlog"
    junk.write_text("hello")
    rc, _, err = gcs(stack, capsys, "log", "summary", junk)
    assert rc == 2 and "junk.tlog" in err


def test_unreachable_endpoints_fail_in_one_line(capsys):
    rc = cli.main(["--instance", "0", "--gcs", "udpout:127.0.0.1:9", "--timeout", "0.5", "arm"])
    err = capsys.readouterr().err
    assert rc == 1 and "HEARTBEAT" in err and err.count("\n") == 1
    rc = cli.main(["--world", "udpout:127.0.0.1:9", "--timeout", "0.5", "fault", "list"])
    err = capsys.readouterr().err
    assert rc == 1 and "world endpoint" in err
    rc = cli.main(["--gcs", "tcp:1.2.3.4:5", "arm"])
    assert rc == 2 and "udpin:HOST:PORT" in capsys.readouterr().err


def test_help_of_every_subcommand(capsys):
    # the program itself once; its subcommands' parsers in this process (a process each cost
    # two seconds of a loaded CI machine's start-up, for the same parser)
    p = subprocess.run([sys.executable, "-m", "groundstation.cli", "--help"], capture_output=True, text=True)
    assert p.returncode == 0 and "usage:" in p.stdout
    for args in (["mission", "--help"], ["mission", "upload", "--help"], ["fault", "inject", "--help"],
                 ["param", "--help"], ["watch", "--help"], ["log", "summary", "--help"], ["run", "--help"],
                 ["campaign", "--help"], ["goto", "--help"], ["mode", "--help"]):
        with pytest.raises(SystemExit) as stop:
            cli.main(args)
        assert stop.value.code == 0 and "usage:" in capsys.readouterr().out, args


def test_a_stack_whose_autopilot_exits_at_start_is_reported_at_once_not_after_the_startup_wait(tmp_path, instance):
    """The start-up wait is long (a loaded machine starting several stacks), but it ends as soon
    as a process has exited, and says which and where its log is."""
    from groundstation.client import GcsClient, LinkError
    from groundstation.stack import STARTUP_TIMEOUT
    stack = Stack(StackOptions(instance=instance, model="no-such-airframe"), tmp_path)
    client = None
    try:
        stack.start_autopilot()
        client = GcsClient(instance)
        t0 = time.monotonic()
        with pytest.raises(LinkError, match="autopilot exited") as err:
            stack.wait_started(client)
        assert time.monotonic() - t0 < STARTUP_TIMEOUT / 2 and str(tmp_path) in str(err.value)
        assert "no-such-airframe" in (tmp_path / "autopilot.log").read_text()
    finally:
        stack.stop()
        if client is not None:
            client.close()
