"""Closed loop on the SITL: faults injected in the middle of a mission, flown with EST_TYPE 3
(RAKF) and 0 (OKF, air-data FDI off) by the batch engine -- the flights the real stack flies,
record for record (tests/test_batch.py); scripts/closed_loop_faults.py flies them on real stacks
and prints the table."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
from closed_loop_faults import FAULTS, fly  # noqa: E402

# a group of their own (the module flies its fault-free reference once), not the "stack" group:
# that one worker flew every scenario, and the suite waited for it while the other was idle
pytestmark = pytest.mark.xdist_group("fault_flights")
#: the estimate each fault corrupts
WATCH = {"TAS1 frozen": "airspeed_estimate_rms",
         "AoA1 +5 deg": "pitch_estimate_rms", "elevator at 30 %": "pitch_estimate_rms"}


@pytest.fixture(scope="module")
def fault_free(tmp_path_factory):
    return fly("none", 3, 0, tmp_path_factory.mktemp("none"), engine="batch")


# (the attitude pitch bias is flown with the same two filters in tests/test_autopilot_core.py,
# test_rakf_in_flight_rejects_an_attitude_pitch_bias_the_okf_follows)
@pytest.mark.parametrize("fault", [f for f in FAULTS if f not in ("none", "pitch bias 0.2 rad")])
def test_rakf_keeps_the_path_and_the_okf_degrades(fault, fault_free, tmp_path):
    rakf = fly(fault, 3, 0, tmp_path / "rakf", engine="batch")
    okf = fly(fault, 0, 0, tmp_path / "okf", engine="batch")
    assert fault_free["completed"] and rakf["completed"], rakf
    assert rakf["crosstrack_rms"] <= 2.0 * fault_free["crosstrack_rms"], (rakf, fault_free)
    key = WATCH[fault]
    assert okf[key] >= 3.0 * fault_free[key], (key, okf, fault_free)
    if fault in ("TAS1 frozen", "AoA1 +5 deg"):        # the air-data FDI replaces the sensor
        assert rakf[key] <= 1.5 * fault_free[key], (key, rakf, fault_free)


def test_no_fault_report_after_a_long_hold_and_none_for_single_gusty_steps():
    """Two fault-free cases that used to raise "RAKF: ... fault detected": the first
    filter step after arming following a long hold (its input averaged over the idle hold), and
    moderate turbulence, whose single steps just over the chi-square threshold are now adapted
    to but not reported (EST_CONFIRM); a theta spike is still reported in its step (EST_ALPHA_HI)."""
    from contract.modes import Mode
    from groundstation.missionfile import read_mission
    from sitl.faults import make_fault
    from zagi_lab import Bench
    items = read_mission(ROOT / "examples" / "ten_minutes.plan")
    for hold, kw in ((55.6, {}), (3.0, {"turbulence": "moderate", "wind_ned": (0, 4, 0)})):
        b = Bench(sensors="default", **kw)
        b.run(hold)
        b.core.set_mission(items)
        assert b.core.arm(True)[0] and b.core.set_mode(Mode.MISSION)[0]
        b.run(12.0 if hold > 10 else 120.0)
        assert not [t for _, t in b.core.events if "fault" in t], b.core.events
    b = Bench(sensors="default")
    b.world.faults.add(make_fault("attitude", 1, "spike", 0.5, axis=1, start=20.0, duration=0.1))
    b.run(3.0)
    b.core.set_mission(items)
    b.core.arm(True), b.core.set_mode(Mode.MISSION)
    b.run(18.5)
    assert any("sensor fault detected" in t for _, t in b.core.events)
