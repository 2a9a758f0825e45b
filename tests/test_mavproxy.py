"""MAVProxy (1.8.74, the real program) drives the autopilot without a terminal: ``wp load`` of a
QGC WPL 110 file (whose home line it sends as item 0), ``param``, ``arm throttle`` and ``mode
AUTO``/``RTL``/``LOITER``. MAVProxy's ``mode NAME`` sends ArduPlane's numbers to a vehicle that
is not PX4 and fails inside pymavlink for one that is (``set_mode_px4`` gets a tuple), so this
runs the generic flavour; MAVProxy names the PX4 flavour's modes right (last test)."""

import re
import subprocess
import threading
import time
from pathlib import Path

from contract.ports import AUTOPILOT_GCS_PORT, port
from contract.tlog import read_tlog
from stack import Stack, external_program

ROOT = Path(__file__).resolve().parents[1]


class MavProxy:
    """mavproxy.py on a pipe: commands in, its console out (kept, searchable)."""

    def __init__(self, instance, cwd):
        program = external_program("mavproxy.py", "MAVProxy is in the test extra: pip install '.[test]'")
        self.p = subprocess.Popen([program, f"--master=udpout:127.0.0.1:{port(AUTOPILOT_GCS_PORT, instance)}",
                                   "--source-system=250", "--no-state", "--default-modules=wp,mode,arm,param,fence"],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                  cwd=cwd)
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.p.stdout:
            self.lines.append(line.rstrip("\n"))

    def cmd(self, text):
        self.p.stdin.write(text + "\n")
        self.p.stdin.flush()

    def expect(self, pattern, timeout=20.0, start=0):
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            for line in self.lines[start:]:
                if re.search(pattern, line):
                    return line
            time.sleep(0.05)
        raise AssertionError(f"MAVProxy never printed {pattern!r}; its last lines:\n" + "\n".join(self.lines[-25:]))

    def close(self):
        self.p.terminate()
        try:
            self.p.wait(10)
        except subprocess.TimeoutExpired:
            self.p.kill()


def test_mavproxy_flies_a_waypoints_file_as_written_and_changes_modes(instance, tmp_path):
    """``wp load`` of a looped square (a DO_JUMP to line 1, once more): MAVProxy sends the home line
    as item 0, which the autopilot keeps and does not fly, so the file's jump target is right as
    it stands -- every corner on both laps."""
    from test_missions_as_written import looped_wpl
    mission = tmp_path / "loop.waypoints"
    mission.write_text(looped_wpl())
    st = Stack(instance, tmp_path, ap_args=("--autopilot-type", "generic"))
    mp = MavProxy(instance, tmp_path)
    try:
        mp.expect(r"online system \d+", 20)
        mp.expect(r"Received \d+ parameters", 30)      # MAVProxy fetches them all at connect
        n = len(mp.lines)
        mp.cmd(f"wp load {mission}")
        mp.expect(r"TYPE_MISSION: ACCEPTED", 20, n)
        mp.cmd("param set NAV_CRUISE_SPD 11")
        for _ in range(20):                             # the set's PARAM_VALUE echo updates MAVProxy's copy
            mp.cmd("param show NAV_CRUISE_SPD")
            time.sleep(0.25)
            if any(re.search(r"NAV_CRUISE_SPD\s+11", line) for line in mp.lines[n:]):
                break
        mp.expect(r"NAV_CRUISE_SPD\s+11", 1, n)
        mp.cmd("arm throttle")
        mp.expect(r"(?<!DIS)ARMED", 10, n)
        n = len(mp.lines)
        mp.cmd("mode AUTO")
        mp.expect(r"AP: mode mission", 10, n)
        mp.expect(r"AP: mission complete", 240, n)
        n = len(mp.lines)
        mp.cmd("mode RTL")
        mp.expect(r"AP: mode rtl", 10, n)
        mp.cmd("mode LOITER")
        mp.expect(r"AP: mode hold", 10, n)
        assert not any("fence breach" in line for line in mp.lines)     # no fence, no breach
    finally:
        mp.close()
        st.close()
    msgs = [m for _, m in read_tlog(tmp_path / "gcs.tlog")]
    reached = [m.seq for m in msgs if m.get_type() == "MISSION_ITEM_REACHED"]
    # the home line (item 0) is not flown; the jump (item 5) goes back to the first corner
    assert reached[:10] == [1, 2, 3, 4, 5, 1, 2, 3, 4, 5], reached
    # the corners at the file's 100 m above home, on both laps (it used to dive to the file's
    # ground level): the heights between the first corner reached and the last
    at = [i for i, m in enumerate(msgs) if m.get_type() == "MISSION_ITEM_REACHED"]
    heights = [m.relative_alt / 1000 for m in msgs[at[0]:at[-1]] if m.get_type() == "GLOBAL_POSITION_INT"]
    assert min(heights) > 90.0, min(heights)


def test_mavproxy_names_the_px4_flavours_modes():
    """pymavlink (MAVProxy's prompt, mavlogdump, MAVExplorer) decodes the default HEARTBEAT's
    custom_mode as PX4's: the tlogs read MISSION, LOITER, RTL, LAND, TAKEOFF."""
    from pymavlink import mavutil
    from contract.modes import Mode, custom_mode
    names = {mode: mavutil.interpret_px4_mode(0, custom_mode(mode)) for mode in Mode}
    assert names == {Mode.TAKEOFF: "TAKEOFF", Mode.HOLD: "LOITER", Mode.MISSION: "MISSION", Mode.RTL: "RTL",
                     Mode.REPOSITION: "LOITER", Mode.LAND: "LAND"}
