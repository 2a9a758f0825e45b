"""The port plan of contract/ports.py: instances 0..MAX_INSTANCE never share a port, and every
instance streams to QGroundControl's one port (the PX4 SITL way)."""

import pytest

from contract.ports import (AUTOPILOT_GCS_PORT, GCS_API_PORT, GCS_QGC_PORT, HIL_PORT, MAX_INSTANCE, WORLD_PORT,
                            port, vehicle_sysid)

BOUND = (HIL_PORT, AUTOPILOT_GCS_PORT, GCS_API_PORT, WORLD_PORT)   # the ports some process binds, per instance


def test_no_two_instances_0_to_63_and_on_to_the_last_share_a_port():
    seen = {}
    for n in range(MAX_INSTANCE + 1):
        for base in BOUND:
            p = port(base, n)
            assert p not in seen, f"instance {n}'s {base} is {seen.get(p)}'s too: {p}"
            assert p != GCS_QGC_PORT
            seen[p] = (n, base)
    assert MAX_INSTANCE >= 63


def test_every_instance_streams_to_qgroundcontrols_one_port_and_is_its_own_system():
    assert {port(GCS_QGC_PORT, n) for n in range(MAX_INSTANCE + 1)} == {14550}
    assert [vehicle_sysid(n) for n in range(4)] == [1, 2, 3, 4]
    assert [port(GCS_API_PORT, n) for n in (0, 1, 9, 10, 11)] == [14540, 14541, 14549, 14551, 14552]
    assert port(HIL_PORT, 3) == 4563 and port(AUTOPILOT_GCS_PORT, 3) == 18573 and port(WORLD_PORT, 3) == 14703


@pytest.mark.parametrize("bad", [-1, MAX_INSTANCE + 1, 2.5])
def test_an_instance_out_of_the_plan_is_refused(bad):
    with pytest.raises(ValueError, match="instance must be"):
        port(HIL_PORT, bad)
