"""Closed loop on the SITL (issue 4): faults injected through the SITL's world endpoint in the
middle of a mission, flown with EST_TYPE 3 (RAKF) and 0 (OKF) on real stacks in lockstep."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
from closed_loop_faults import FAULTS, fly  # noqa: E402

pytestmark = pytest.mark.xdist_group("stack")


@pytest.fixture(scope="module")
def fault_free(tmp_path_factory):
    from groundstation.campaign import claim_instance
    n, lock = claim_instance(7)
    try:
        return fly("none", 3, n, tmp_path_factory.mktemp("none"))
    finally:
        lock.unlink(missing_ok=True)


@pytest.mark.parametrize("fault", [f for f in FAULTS if f != "none"])
def test_rakf_completes_within_twice_the_fault_free_path_error(fault, fault_free, instance, tmp_path):
    rakf = fly(fault, 3, instance, tmp_path / "rakf")
    assert fault_free["completed"] and rakf["completed"], rakf
    assert rakf["crosstrack_rms"] <= 2.0 * fault_free["crosstrack_rms"], (rakf, fault_free)
    if fault == "pitch bias 0.2 rad":       # the fault the book filter itself must catch
        okf = fly(fault, 0, instance, tmp_path / "okf")
        assert okf["altitude_rms"] > 3.0 * rakf["altitude_rms"], (okf, rakf)
