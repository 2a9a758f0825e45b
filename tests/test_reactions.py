"""The fault reactions' arithmetic (autopilot.guidance.reactions): the authority a named actuator
leaves, and the speed a flying wing must fly at when its elevons have travel taken by a balance."""

import math

import pytest

from autopilot.control.mixer import lateral_trim
from autopilot.guidance.reactions import Reactions, authority
from autopilot.params import ParamStore
from zagi_airframe import load_airframe
from zagi_airframe.trim import trim

M = 0.5235988


def test_a_rudder_offset_takes_the_ailerons_balance_from_roll_and_pitch():
    """A rudder stuck 0.4 rad away: the aileron that balances it (lateral_trim) takes its share of
    both elevons' travel; its effectiveness alone takes nothing (a flying wing rolls and pitches
    with its elevons); without a rudder balance on the model the rudder leaves all."""
    lat = lateral_trim(load_airframe("book"))
    a = authority({"rudder": (1.0, 0.4)}, M, 0.5, lat.da_per_dr)
    taken = abs(lat.da_per_dr) * 0.4 / M
    assert 0.5 < taken < 0.7
    assert a.roll == pytest.approx(1.0 - taken) and a.pitch == pytest.approx(1.0 - taken)
    for a in (authority({"rudder": (0.1, 0.0)}, M, 0.5, lat.da_per_dr), authority({"rudder": (1.0, 0.4)}, M, 0.5)):
        assert (a.roll, a.pitch) == (1.0, 1.0) and not a.healthy
    # an elevon as before: half the roll and pitch for its effectiveness, half its offset's share
    e = authority({"left elevon": (0.0, 0.1)}, M, 0.5, lat.da_per_dr)
    assert e.roll == pytest.approx(0.5 - 0.5 * 0.1 / M)


def test_with_the_pitch_travel_short_the_minimum_speed_is_where_the_trim_fits():
    """trim_airspeed: the slowest speed whose level trim takes no more elevator than the table's
    share of the travel a rudder's balance leaves -- 0 with none held; with a rudder hard over,
    faster than cruise."""
    p = ParamStore()
    r = Reactions(p, load_airframe("book"))
    assert r.trim_airspeed() == 0.0 and r.min_airspeed() == p["FW_AIRSPD_MIN"]
    r.authority = authority({"rudder": (1.0, 0.41)}, M, 0.5, r._da_per_dr)
    v = r.trim_airspeed()
    room = r.table["limits"]["trim_share"] * (1.0 - r.authority.balance) * p["CTRL_MAX_DEFL"]
    assert r.authority.balance == pytest.approx(1.0 - r.authority.pitch)
    assert p["NAV_CRUISE_SPD"] < v <= p["FW_AIRSPD_MAX"]
    assert abs(trim(v).elevator) <= room < abs(trim(v - 0.5).elevator)
    assert r.min_airspeed() == v
    # a failed elevon is balanced by the rudder: no speed for it
    r.authority = authority({"left elevon": (0.0, 0.45)}, M, 0.5, r._da_per_dr)
    assert r.trim_airspeed() == 0.0
    # with the whole travel held no speed is enough: the fastest
    r.authority = authority({"rudder": (1.0, 1.0)}, M, 0.5, r._da_per_dr)
    assert r.trim_airspeed() == p["FW_AIRSPD_MAX"] and math.isfinite(r.min_airspeed())
