"""State that survives: parameters written atomically, whatever moment the process is killed."""

import contextlib
import subprocess
import sys
import time

import pytest

from autopilot.params import ParamStore
from contract.ports import AUTOPILOT_GCS_PORT, port, vehicle_sysid
from groundstation.client import GcsClient, LinkError

pytestmark = pytest.mark.xdist_group("stack")



def test_sigkill_during_parameter_bursts_never_leaves_an_unreadable_file(instance):
    """scripts/kill_params.py with 5 kills (the 25-kill run is in docs/reliability.md): every restart
    finds, for each parameter, its old or its new value, never an empty or torn file (it used to be
    empty in 16 of 25)."""
    import json
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    p = subprocess.run([sys.executable, str(root / "scripts" / "kill_params.py"), "--trials", "5", "--instance",
                        str(instance), "--json"], capture_output=True, text=True, timeout=600)
    assert p.stdout.strip(), p.stderr                 # a verdict, even when a start fails (then its reason)
    result = json.loads(p.stdout)
    assert p.returncode == 0 and result["ok"], (result.get("error"), [t for t in result["trials"] if t["problem"]])
    assert len(result["trials"]) == 5 and sum(t["param_sets"] for t in result["trials"]) > 30


def test_kill_params_names_an_autopilot_that_cannot_start_in_its_json_verdict(instance):
    """The script's --json output is a verdict even when no autopilot starts (its port taken)."""
    import json
    import socket
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", port(AUTOPILOT_GCS_PORT, instance)))
    try:
        p = subprocess.run([sys.executable, str(root / "scripts" / "kill_params.py"), "--trials", "1", "--instance",
                            str(instance), "--json"], capture_output=True, text=True, timeout=120)
    finally:
        taken.close()
    result = json.loads(p.stdout)
    assert p.returncode == 2 and result["ok"] is False and "did not start" in result["error"], (p.stdout, p.stderr)
    assert "try --instance N" in p.stderr


def test_an_empty_parameter_file_is_refused_loudly(tmp_path):
    params = tmp_path / "p.params"
    params.write_text("\n")
    p = subprocess.run([sys.executable, "-m", "autopilot.cli", "--params", str(params), "--duration", "0.1"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "holds no parameters" in p.stderr


def _square(n):
    from contract import geodesy
    from contract import mission as mi
    items = []
    for k in range(n):
        lat, lon, _ = geodesy.ned_to_geodetic(200 * (k % 4 in (1, 2)), 200 * (k % 4 >= 2), 0, (47.397742, 8.545594, 488))
        items.append(mi.MissionItem(k, mi.FRAME_GLOBAL_RELATIVE_ALT, mi.NAV_WAYPOINT, x=int(lat * 1e7),
                                    y=int(lon * 1e7), z=100.0 + k))
    return items


def test_mission_upload_through_a_lossy_link_completes_and_a_failure_keeps_the_old_mission(instance, tmp_path):
    """Through a proxy losing 30 % of the datagrams each way a 20-item upload completes (the client
    never restarts from item 0; lost items are nudged); at 90 % it fails within its deadline and
    the mission uploaded before is still there, item for item."""
    from stack import Stack
    from zagi_lab.lossy_proxy import LossyProxy
    s = Stack(instance, tmp_path, sitl=False)
    try:
        direct = GcsClient(connect=("127.0.0.1", port(AUTOPILOT_GCS_PORT, instance)))
        direct.wait_heartbeat(10)
        old = _square(5)
        direct.upload_mission(old)
        for loss, seed in ((0.3, 1), (0.3, 2)):
            proxy = LossyProxy(("127.0.0.1", port(AUTOPILOT_GCS_PORT, instance)), loss, seed)
            lossy = GcsClient(connect=proxy.address)
            try:
                lossy.upload_mission(_square(20))          # within the client's own retries
                assert proxy.dropped > 5
            finally:
                lossy.close()
                proxy.close()
            assert [it.z for it in direct.download_mission()] == [100.0 + k for k in range(20)]
        direct.upload_mission(old)
        proxy = LossyProxy(("127.0.0.1", port(AUTOPILOT_GCS_PORT, instance)), 0.9, 3)
        lossy = GcsClient(connect=proxy.address)
        try:
            with pytest.raises(LinkError, match="previous mission is unchanged"):
                lossy.upload_mission(_square(20), deadline=6.0)
        finally:
            lossy.close()
            proxy.close()
        time.sleep(1.6)                                 # the vehicle's own upload timeout frees it
        assert [it.z for it in direct.download_mission()] == [100.0 + k for k in range(5)]
        # a stranger's MISSION_COUNT followed by silence holds the upload for one protocol timeout only
        from contract.endpoint import MavEndpoint
        stranger = MavEndpoint(99, 190, connect=("127.0.0.1", port(AUTOPILOT_GCS_PORT, instance)))
        stranger.send(stranger.mav.mission_count_encode(vehicle_sysid(instance), 1, 20, 0))
        stranger.close()
        time.sleep(1.6)
        # freed: the upload goes through at once, in a few retries of the client's 0.25 s
        direct.upload_mission(_square(3), retries=4)
    finally:
        direct.close()
        s.close()


def test_sigkill_of_the_autopilot_mid_mission_and_restart_resumes_and_completes_the_mission(instance, tmp_path):
    """The state folder (--state) holds the mission, home and the flight; an autopilot killed with
    SIGKILL while flying the second leg and started again with the same flags finds the SITL still
    flying that flight (lockstep held it), resumes armed in mission mode at the saved item, says so,
    and the mission completes."""
    from contract.dialect import zagi
    from stack import Stack
    items = _square(4)
    st = Stack(instance, tmp_path, ap_args=["--state", tmp_path / "state"])
    c = st.client
    try:
        c.upload_mission(items)
        st.wait_position(30)
        c.arm(True)
        c.command_ok(zagi.MAV_CMD_MISSION_START, 0, 0, what="mission start")
        c.wait(lambda m: m.get_type() == "MISSION_ITEM_REACHED" and m.seq == 1, 120, "item 1 reached")
        # a reached item is saved before it is reported: a kill now loses no progress
        import json
        assert json.loads((tmp_path / "state" / "vehicle.json").read_text())["current"] == 2
        st.kill_autopilot()
        c.wait(lambda m: m.get_type() == "STATUSTEXT" and "resumed the saved flight" in m.text, 30, "the resume")
        assert any("mode mission, mission item 2" in t for t in c.statustexts), c.statustexts[-5:]
        hb = c.wait(lambda m: m.get_type() == "HEARTBEAT", 5, "a heartbeat")
        assert hb.base_mode & zagi.MAV_MODE_FLAG_SAFETY_ARMED
        c.wait(lambda m: m.get_type() == "MISSION_ITEM_REACHED" and m.seq == 3, 180, "the last item reached")
        assert (hb.custom_mode >> 16) & 0xFF == 4                  # PX4 main mode AUTO
    finally:
        st.close()
    assert "internal error" not in st.log()


def test_an_unreadable_state_file_is_refused_and_a_new_flight_is_not_resumed(tmp_path):
    from autopilot import state as vstate
    from autopilot.core import FlightCore
    sd = tmp_path / "state"
    sd.mkdir()
    (sd / vstate.STATE_FILE).write_text("{ torn")
    p = subprocess.run([sys.executable, "-m", "autopilot.cli", "--state", str(sd), "--duration", "0.1"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "state file" in p.stderr and "move it away" in p.stderr
    core = FlightCore(ParamStore(), home=(47.397742, 8.545594, 488.0))
    core.set_mission(_square(4))
    from contract import mission as mi
    corner = _square(4)[1]
    fence = [mi.MissionItem(0, mi.FRAME_GLOBAL, mi.FENCE_CIRCLE_INCLUSION, 2000.0, x=corner.x, y=corner.y)]
    rally = [mi.MissionItem(0, mi.FRAME_GLOBAL_RELATIVE_ALT, mi.RALLY_POINT, x=corner.x, y=corner.y, z=50.0)]
    core.set_fence(fence)
    core.set_rally(rally)
    core.armed = True
    snap = vstate.snapshot(core, 50_000_000)
    vstate.save(sd, snap)
    again = vstate.load(sd)
    assert [i.x for i in again["mission"]] == [i.x for i in _square(4)] and again["armed"]
    fresh = FlightCore(ParamStore())
    vstate.restore(fresh, again)
    assert len(fresh.executor.items) == 4 and fresh.nav.home == (47.397742, 8.545594, 488.0)
    assert fresh.fence_items == fence and fresh.rally_items == rally       # the fence and rally points too
    ok, why = vstate.resume(fresh, again, 0)                    # a restarted SITL: time went back
    assert not ok and "new flight" in why and not fresh.armed


@pytest.mark.parametrize("signing", [False, True], ids=["open", "signing"])
def test_fuzz_links_short_run_harms_nothing(instance, tmp_path, signing):
    """The CI version of scripts/fuzz_links.py (the 1,000,000-datagram runs are in
    docs/reliability.md): every kind on every port of both processes while a mission flies,
    open and with signing on."""
    import json
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    p = subprocess.run([sys.executable, str(root / "scripts" / "fuzz_links.py"), "--packets", "8000", "--batch", "4000",
                        "--mission", str(root / "examples" / "square.plan"), "--instance", str(instance),
                        "--run-dir", str(tmp_path), "--json"] + (["--signing"] if signing else []),
                       capture_output=True, text=True, timeout=600)
    result = json.loads(p.stdout)
    assert p.returncode == 0 and result["ok"], result["failures"]
    assert len(result["ports"]) == 4 and result["sent"] == 8000 and result["missions_completed"] >= 1
    counted = result["counted"]["autopilot"]
    assert counted["errors"] == 0 and counted["hil_stranger"] > 0
    if signing:
        assert counted["gcs_unsigned"] > 0 and result["skipped_writes"] == 0


@contextlib.contextmanager
def _world_peer(answer):
    """A stand-in for the SITL's world endpoint on a real UDP socket: ``answer(peer, ack, addr,
    n)`` for the n-th COMMAND_LONG (``ack(result)`` encodes its COMMAND_ACK), in a thread; yields
    the list of the commands' param1 and a WorldClient connected to it."""
    import threading
    from contract.dialect import zagi
    from contract.endpoint import MavEndpoint
    from contract.ports import HOST, SITL_COMPID
    from groundstation.world_client import WorldClient
    peer = MavEndpoint(vehicle_sysid(0), SITL_COMPID, bind=(HOST, 0))
    asked, stop = [], threading.Event()

    def serve():
        while not stop.is_set():
            for m, addr in peer.receive(timeout=0.2):
                if m.get_msgId() == zagi.MAVLINK_MSG_ID_COMMAND_LONG:
                    asked.append(m.param1)
                    ack = lambda r, m=m: peer.mav.command_ack_encode(m.command, r, 0, 0, m.get_srcSystem(),
                                                                     m.get_srcComponent())
                    answer(peer, ack, addr, len(asked))

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    client = WorldClient(addr=peer.address)
    try:
        yield asked, client
    finally:
        stop.set()
        client.close()
        thread.join(5)
        peer.close()


def test_a_final_ack_in_the_same_datagram_as_in_progress_is_not_missed():
    """MAV_CMD_ZAGI_SIM_RUN_UNTIL answers IN_PROGRESS, then ACCEPTED when the simulation holds. A
    ground station that read both in one poll used to return on the first and wait an hour for the
    second (a fault-free campaign run held for good at t = 0.04 s). A peer on a real UDP socket
    answers both in one datagram; and, the second time, drops the final ACK: the resend brings it."""
    from contract.dialect import zagi

    def answer(peer, ack, addr, n):
        if n == 2:                            # the final ACK lost on the way
            peer.send(ack(zagi.MAV_RESULT_IN_PROGRESS), addr)
        else:                                 # both answers in one datagram (asked again: held already)
            peer.send_many([ack(zagi.MAV_RESULT_IN_PROGRESS), ack(zagi.MAV_RESULT_ACCEPTED)], addr)

    with _world_peer(answer) as (asked, client):
        client.in_progress_resend_s = 0.5
        client.run_until(1.0)
        client.run_until(2.0)
        assert asked == [1.0, 2.0, 2.0]                # each asked again only while its answer was lost


def test_a_run_past_its_wall_clock_limit_fails_instead_of_waiting_on():
    """A campaign run the SITL never answers (IN_PROGRESS, then silence) used to be asked again
    every 10 s for an hour, holding the campaign. With a deadline the wait fails with
    DeadlineReached -- not retried -- as soon as it passes; a real UDP peer that never finishes."""
    from contract.dialect import zagi
    from groundstation.world_client import DeadlineReached

    with _world_peer(lambda peer, ack, addr, n: peer.send(ack(zagi.MAV_RESULT_IN_PROGRESS), addr)) as (asked, client):
        client.in_progress_resend_s = 0.3
        t0 = time.monotonic()
        client.deadline = t0 + 1.5
        with pytest.raises(DeadlineReached, match="wall-clock limit"):
            client.run_until(1.0)
        assert 1.5 <= time.monotonic() - t0 < 30.0     # not before the deadline (a loaded machine: later)
        assert len(asked) >= 2                       # resent while the deadline had not passed
