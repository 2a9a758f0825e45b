"""A short version of the closed-loop fault matrix (zagi_lab.closed_loop; the whole one is
``python scripts/fault_matrix.py --closed-loop``): two sensor rows whose coupled channels once took
the name (a yaw-rate gyro bias, not p; an attitude-unit heading drift, not the accelerometer x),
an actuator row (the rudder hard over, the hardest: named, then flown in a slip and brought home)
and the motor off, flown on the
SITL with the default estimator, each judged as the matrix judges it -- the mission completed, a
return or a safe landing where the autopilot chose, the fault named right, no report before it."""

from pathlib import Path

import pytest

from groundstation.campaign import fly_plan
from zagi_lab import closed_loop as cl

#: one worker flies the module's four flights (each worker would otherwise fly them again)
pytestmark = pytest.mark.xdist_group("closed_loop")

ROWS = ("gyro r bias", "attitude psi drift", "rudder stuck hard over", "motor off")


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory):
    out = tmp_path_factory.mktemp("closed_loop")
    rows = [r for r in cl.rows() if r.name in ROWS]
    assert len(rows) == len(ROWS)
    plan = [(r.name.replace(" ", "_"), cl.scenario(r, 0, 5)) for r in rows]
    results, _ = fly_plan(plan, out, jobs=1, progress=False)      # (the suite keeps the other core busy)
    return {r.name: cl.outcome(r, res, Path(res["run_dir"])) for r, res in zip(rows, results)}


@pytest.mark.parametrize("row", ROWS)
def test_the_default_estimator_names_the_fault_and_brings_the_aircraft_home(outcomes, row):
    o = outcomes[row]
    assert o["error"] == "", o
    assert o["status"] in ("completed", "landed", "returned"), o
    assert o["named"] and o["false_alarms"] == 0, o


def test_the_matrix_scores_what_it_flew():
    """summarise and scorecard count the seeds as the table reports them."""
    fake = [{"row": "x", "est": 5, "status": s, "named": n, "delay": 1.0, "false_alarms": 0, "height_lost": 2.0,
             "crosstrack_rms": 3.0, "seed": k} for k, (s, n) in enumerate([("completed", True), ("landed", True),
                                                                           ("lost", False)])]
    (g,) = cl.summarise(fake)
    assert (g["completed"], g["landed"], g["lost"], g["seeds"]) == (1, 1, 1, 3)
    assert abs(g["named"] - 2 / 3) < 1e-12
