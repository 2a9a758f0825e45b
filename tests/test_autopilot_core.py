"""The autopilot's flight code without sockets: parameters, mission rules and files, guidance
laws, the PID family, mode logic, and closed-loop flights on the in-process SITL."""

import math

import pytest

from autopilot.control import Command, Surfaces
from autopilot.control.pid import PidFamily
from autopilot.core import FlightCore
from autopilot.guidance.mission import MissionExecutor
from autopilot.guidance.path import follow_line, follow_orbit
from autopilot.navigation import NavState
from autopilot.params import ParamError, ParamStore
from contract import geodesy
from contract import mission as mi
from contract.flightlog import MODE_CODES
from contract.modes import Mode, custom_mode, decode, from_px4
from groundstation.missionfile import MissionFileError, read_mission, write_plan, write_wpl
from groundstation.track import flight_figures
from zagi_lab import Bench

HOME = (47.397742, 8.545594, 488.0)


def wp(seq, n, e, h=100.0, command=mi.NAV_WAYPOINT, **kw):
    lat, lon, _ = geodesy.ned_to_geodetic(n, e, 0, HOME)
    return mi.MissionItem(seq, mi.FRAME_GLOBAL_RELATIVE_ALT, command, x=int(round(lat * 1e7)),
                          y=int(round(lon * 1e7)), z=h, **kw)


# -- parameters ---------------------------------------------------------------------------------
def test_parameter_table_is_complete_and_valid():
    p = ParamStore()
    assert len(p.names) >= 40
    for name, spec in p.specs.items():
        assert len(name) <= 16 and name == name.upper() and spec.description
        # our groups, and PX4's names where QGroundControl and MAVSDK read them (FW_, RTL_, MIS_, GF_, SYS_,
        # SDLOG_)
        assert name.split("_")[0] in ("EST", "FDI", "ASPD", "CTRL", "PID", "LQR", "FZ", "NAV", "FS", "FT", "BAT",
                                      "FW", "RTL", "MIS", "GF", "SYS", "COM", "SDLOG")
    assert p["PID_H_P"] == 0.1794 and p["PID_H_D"] == 0.132 and p["PID_P_P"] == 0.165


def test_parameter_refusals_change_nothing(tmp_path):
    p = ParamStore()
    for name, value, needle in (("PID_H_P", 99.0, "out of range"), ("NOPE", 1.0, "unknown"),
                                ("CTRL_TYPE", 0.5, "integer"), ("EST_TYPE", 7, "not supported"),
                                ("PID_H_P", float("nan"), "finite")):
        before = dict(p.values)
        with pytest.raises(ParamError, match=needle):
            p.set(name, value)
        assert p.values == before
    f = tmp_path / "p.params"
    f.write_text("PID_H_P 0.2\nPID_H_D 77\n")
    with pytest.raises(ParamError, match=r"p.params:2: PID_H_D: 77 out of range"):
        p.load_file(f)
    assert p["PID_H_P"] == 0.1794               # all or nothing
    p.set("PID_H_P", 0.25)
    p.save_file(f)
    q = ParamStore()
    assert q.load_file(f) == len(q.values) and q["PID_H_P"] == 0.25      # every value once (no alias lines)
    assert not [x for x in tmp_path.iterdir() if x.name != "p.params"]      # no temporary file left
    f.write_text("")
    with pytest.raises(ParamError, match="holds no parameters"):         # an emptied file is not "defaults"
        q.load_file(f)


def test_an_exact_limit_sent_as_float32_is_accepted():
    """PARAM_SET carries float32: 0.2 arrives as 0.20000000298 and used to be refused as > 0.2."""
    import struct
    f32 = lambda x: struct.unpack("<f", struct.pack("<f", x))[0]
    p = ParamStore()
    for name in p.names:
        spec = p.specs[name]
        for limit in (spec.minimum, spec.maximum):
            assert p.set(name, f32(limit)) == limit, name
    assert p.set("EST_TYPE", f32(3.0)) == 3.0
    with pytest.raises(ParamError, match="out of range"):
        p.set("FDI_ALPHA", 0.2001)


# -- modes ----------------------------------------------------------------------------------------
def test_mode_encoding_is_px4_layout():
    assert custom_mode(Mode.MISSION) == (4 << 16) | (4 << 24)
    assert decode(custom_mode(Mode.RTL)) == Mode.RTL and from_px4(4, 3) == Mode.HOLD
    assert from_px4(1, 0) is None


# -- missions ------------------------------------------------------------------------------------
def test_mission_rules():
    good = [wp(0, 300, 0), wp(1, 300, 300)]
    assert mi.check_mission(good)[0] == mi.ACCEPTED
    cases = [
        ([wp(0, 300, 0, command=31)], mi.UNSUPPORTED),         # NAV_LOITER_TO_ALT
        ([mi.MissionItem(0, 1, mi.NAV_WAYPOINT, x=1, y=1, z=100)], mi.UNSUPPORTED_FRAME),
        ([mi.MissionItem(0, 3, mi.NAV_WAYPOINT, x=950_000_000, y=1, z=100)], mi.INVALID_PARAM5_X),
        ([mi.MissionItem(0, 3, mi.NAV_WAYPOINT, param1=float("nan"), x=47 * 10**7, y=8 * 10**7, z=100)],
         mi.INVALID_PARAM1),
        ([wp(0, 300, 0), mi.MissionItem(1, 2, mi.DO_JUMP, param1=5, param2=1)], mi.INVALID_PARAM1),
        ([wp(1, 300, 0)], mi.INVALID_SEQUENCE),
        ([wp(i, 300, i) for i in range(mi.MAX_ITEMS + 1)], mi.NO_SPACE),
    ]
    for items, code in cases:
        assert mi.check_mission(items)[0] == code


def test_mission_items_as_qgc_and_mavsdk_write_them_with_nan_where_the_spec_allows():
    """MAVSDK's speed item is DO_CHANGE_SPEED with z NaN; QGC writes yaw NaN on takeoff and loiters
    (mavlink.io: NaN = unchanged/default). Those are accepted; a NaN where a value is needed is not."""
    nan = float("nan")
    ok = [wp(0, 0, 0, command=mi.NAV_TAKEOFF, param1=nan, param4=nan, h=30.0),
          mi.MissionItem(1, mi.FRAME_MISSION, mi.DO_CHANGE_SPEED, 1.0, 12.0, -1.0, 0.0, 0, 0, nan),
          wp(2, 300, 0, command=mi.NAV_LOITER_TIME, param1=20.0, param4=nan),
          wp(3, 300, 300, command=mi.NAV_LOITER_UNLIM, param4=nan)]
    assert mi.check_mission(ok) == (mi.ACCEPTED, "")
    for bad in (wp(0, 300, 0, h=nan), wp(0, 300, 0, command=mi.NAV_LOITER_TIME, param1=nan),
                mi.MissionItem(0, mi.FRAME_MISSION, mi.DO_CHANGE_SPEED, 1.0, nan, -1.0, 0.0)):
        assert mi.check_mission([bad])[0] != mi.ACCEPTED


def test_mission_items_out_of_sane_range_and_endless_jump_loops_are_refused():
    """Acceptance radius 3.4e38 and hold time -1e30 used to be accepted; a DO_JUMP that repeats
    forever through no NAV item made MISSION_START recurse until the process died."""
    jump = lambda seq, to, repeat: mi.MissionItem(seq, 2, mi.DO_JUMP, param1=to, param2=repeat)   # noqa: E731
    cases = [
        ([wp(0, 300, 0, param2=3.4e38)], mi.INVALID_PARAM2, "acceptance radius"),
        ([wp(0, 300, 0, param1=-1e30)], mi.INVALID_PARAM1, "hold time"),
        ([wp(0, 300, 0, param3=1e9)], mi.INVALID_PARAM3, "pass radius"),
        ([jump(0, 0, -1)], mi.INVALID_PARAM1, "repeats forever"),
        ([wp(0, 300, 0), jump(1, 2, -1), jump(2, 1, -1)], mi.INVALID_PARAM1, "repeats forever"),
    ]
    for items, code, why in cases:
        assert mi.check_mission(items)[0] == code and why in mi.check_mission(items)[1]
    # an endless loop through a waypoint is a patrol, and a jump to itself with a finite repeat ends
    assert mi.check_mission([wp(0, 300, 0), jump(1, 0, -1)])[0] == mi.ACCEPTED
    bench, reached, _ = _fly([wp(0, 300, 0), jump(1, 1, 20), wp(2, 0, 0)], 120)
    assert reached[:1] == [0] and 2 in reached


def test_mission_files_round_trip_and_refuse_with_the_place(tmp_path):
    items = [wp(0, 300, 0), wp(1, 300, 300), wp(2, 0, 300)]
    write_plan(items, tmp_path / "m.plan", HOME)
    write_wpl(items, tmp_path / "m.waypoints", HOME)
    (tmp_path / "m.csv").write_text("lat,lon,alt,speed\n" + "\n".join(
        f"{it.lat:.7f},{it.lon:.7f},{it.z},11" for it in items) + "\n")
    a = read_mission(tmp_path / "m.plan")
    b = read_mission(tmp_path / "m.waypoints")
    c = read_mission(tmp_path / "m.csv")
    assert [(i.command, i.x, i.y, i.z) for i in a] == [(i.command, i.x, i.y, i.z) for i in b]
    assert c[0].command == mi.DO_CHANGE_SPEED and [i.x for i in c[1:]] == [i.x for i in a]
    bad = tmp_path / "bad.plan"
    bad.write_text('{"fileType": "Plan",\n "mission": {"items": [\n  {"type": "SimpleItem" "command": 16}]}}')
    with pytest.raises(MissionFileError, match=r"bad.plan:3:\d+: Expecting ','"):
        read_mission(bad)
    bad.write_text('{"fileType": "Plan", "mission": {"items": [{"type": "ComplexItem"}]}}')
    with pytest.raises(MissionFileError, match="surveys"):
        read_mission(bad)
    w = tmp_path / "bad.waypoints"
    w.write_text("QGC WPL 110\n0\t0\t3\t16\t0\t0\t0\t0\t47.4\tEIGHT\t100\t1\n")
    with pytest.raises(MissionFileError, match=r"bad.waypoints:2:10: 'EIGHT' is not a number"):
        read_mission(w)
    cs = tmp_path / "bad.csv"
    cs.write_text("47.4,8.5,100\n47.4,8.5\n")
    with pytest.raises(MissionFileError, match=r"bad.csv:2:1: expected lat, lon, alt"):
        read_mission(cs)
    cs.write_text("95,8.5,100\n")
    with pytest.raises(MissionFileError, match=r"bad.csv:1:1: latitude 95 out of range"):
        read_mission(cs)


# -- guidance laws -------------------------------------------------------------------------------
def test_line_following_turns_towards_the_line():
    chi, e = follow_line(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.05, 0.05)
    assert chi == pytest.approx(0.0) and e == pytest.approx(0.0)
    chi_r, e_r = follow_line(0.0, 20.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.05, 0.05)   # 20 m right of a north line
    assert e_r == pytest.approx(20.0) and chi_r < 0                            # head left, back to it
    chi_far, _ = follow_line(0.0, 1e6, 0.0, 0.0, 0.0, 1.0, 0.0, 1.05, 0.05)
    assert chi_far == pytest.approx(-1.05, abs=1e-3)                           # at most chi_inf


def test_orbit_following_is_tangent_on_the_circle():
    chi, err = follow_orbit(0.0, 40.0, 0.0, 0.0, 0.0, 40.0, 1, 2.0)   # east of the centre, clockwise
    assert err == pytest.approx(0.0) and chi == pytest.approx(math.pi, abs=1e-9)   # heading south
    chi_out, _ = follow_orbit(0.0, 80.0, math.pi, 0.0, 0.0, 40.0, 1, 2.0)
    assert chi_out > math.pi                                          # outside: turn in (to the west)


# -- the PID family ------------------------------------------------------------------------------
def test_pid_engage_is_bumpless_and_integrators_stop_at_saturation():
    p = ParamStore()
    nav = NavState(h=100.0, airspeed=10.0, theta=p["CTRL_TRIM_THETA"])
    cmd = Command(h=100.0, airspeed=10.0, chi=0.0)
    fam = PidFamily(p)
    fam.engage(nav, Surfaces(0.2, 0.8, 0.0, 0.0))
    out = fam.step(nav, cmd, 0.01)
    assert out.elevator == pytest.approx(0.2, abs=0.01) and out.throttle == pytest.approx(0.8, abs=0.01)
    fam.engage(nav, None)
    far = Command(h=500.0, airspeed=20.0, chi=0.0)
    for _ in range(3000):
        out = fam.step(nav, far, 0.01)
    assert out.throttle == 1.0 and fam.i_v.value < 0.3 + 1e-9
    assert abs(out.elevator) <= p["CTRL_ELEV_LIM"] + 1e-12


# -- mode logic and mission execution --------------------------------------------------------------
def test_core_refuses_what_it_cannot_do():
    core = FlightCore(ParamStore())
    assert core.arm(True)[0] is False                      # no home yet
    assert core.set_mode(Mode.MISSION)[0] is False         # no mission
    assert core.set_mode(Mode.REPOSITION)[0] is False
    core = FlightCore(ParamStore(), home=HOME)
    assert core.arm(True)[0] is True
    assert core.reposition(95.0, 0.0, 100.0)[0] is False
    assert core.change_speed(30.0)[0] is False and core.params["NAV_CRUISE_SPD"] == 10.0


def _record(b, truth, flown):
    """A truth row of the bench's world and the flight record's mode and mission item beside it
    (what groundstation.track.flight_figures reads from a run folder)."""
    t = b.world.truth()
    truth.append({"t": b.world.t, "pn": t.pn, "pe": t.pe, "pd": t.pd, "airspeed": t.va})
    flown["t"].append(b.world.t)
    flown["mode"].append(MODE_CODES[b.core.mode.value])
    flown["mission_seq"].append(b.core.executor.current)


def _fly(items, seconds, **bench_kw):
    bench = Bench(sensors=bench_kw.pop("sensors", "default"), **bench_kw)
    bench.core.set_mission(items)
    bench.step()
    assert bench.core.arm(True)[0]
    assert bench.core.set_mode(Mode.MISSION)[0]
    reached, truth = [], []
    bench.flown = {"t": [], "mode": [], "mission_seq": []}

    def every(b):
        reached.extend(b.core.take_reached())
        if int(round(b.world.t * 100)) % 4 == 0:
            _record(b, truth, b.flown)
    end = bench.world.t + seconds
    while bench.world.t < end and not bench.core.executor.complete:
        bench.step()
        every(bench)
    return bench, reached, truth


def test_flies_a_square_mission_in_process():
    items = [wp(0, 350, 0), wp(1, 350, 350), wp(2, 0, 350), wp(3, 0, 0), wp(4, 350, 0)]
    bench, reached, truth = _fly(items, 400)
    assert reached == [0, 1, 2, 3, 4] and bench.core.executor.complete
    f = flight_figures(truth, items, HOME, bench.flown)
    assert f["crosstrack_rms"] < 5.0 and f["altitude_rms"] < 3.0 and f["airspeed_err_max"] < 1.0


def test_a_climb_to_the_first_waypoint_is_not_a_level_leg():
    """A hand launch's climb from the ground to the first waypoint is judged for its track, not
    for its height; an air start at the waypoint's height flies a level first leg."""
    items = [wp(0, 300, 0), wp(1, 300, 300)]
    for start in (0.0, 100.0):
        truth, flown = [], {"t": [], "mode": [], "mission_seq": []}
        for k in range(601):                        # 300 m north in 30 s, then 300 m east at 100 m
            t, first = k * 0.1, k <= 300
            n, e = (10.0 * t, 0.0) if first else (300.0, 10.0 * (t - 30.0))
            h = start + (100.0 - start) * t / 30.0 if first else 100.0
            truth.append({"t": t, "pn": n, "pe": e, "pd": -h, "airspeed": 10.0})
            flown["t"].append(t)
            flown["mode"].append(MODE_CODES["mission"])
            flown["mission_seq"].append(0 if first else 1)
        f = flight_figures(truth, items, HOME, flown)
        assert f["altitude_rms"] == pytest.approx(0.0, abs=1e-9), (start, f)
        assert f["crosstrack_rms"] < 0.05 and f["legs"] == 2          # (the items hold 1e-7 deg)


def test_do_change_speed_do_jump_and_loiter_time():
    items = [wp(0, 200, 0), mi.MissionItem(1, mi.FRAME_MISSION, mi.DO_CHANGE_SPEED, param1=0, param2=12.0),
             wp(2, 200, 200), mi.MissionItem(3, mi.FRAME_MISSION, mi.DO_JUMP, param1=0, param2=1),
             wp(4, 0, 0, command=mi.NAV_LOITER_TIME, param1=30.0, param3=40.0)]
    bench, reached, truth = _fly(items, 600)
    assert reached == [0, 1, 2, 3, 0, 1, 2, 3, 4]          # the jump repeats 0..2 once, then passes
    assert bench.core.executor.speed == 12.0
    assert truth[-1]["airspeed"] == pytest.approx(12.0, abs=0.7)


def test_rtl_and_hold_orbit_where_they_should():
    bench, _, _ = _fly([wp(0, 400, 0)], 20)
    assert bench.core.set_mode(Mode.RTL)[0]
    bench.run(60)                                   # (home and NAV_RTL_ALT reached in 20-30 s)
    t = bench.world.truth()
    assert math.hypot(t.pn, t.pe) < 80 and -t.pd == pytest.approx(60.0, abs=5)   # NAV_RTL_ALT
    bench.core.set_mode(Mode.HOLD)
    here = (t.pn, t.pe)
    bench.run(40)
    t = bench.world.truth()
    assert math.hypot(t.pn - here[0], t.pe - here[1]) < 100


def test_a_reposition_to_an_absurd_altitude_is_refused_and_changes_nothing():
    """DO_REPOSITION's altitude is checked as change_altitude's is (a fuzzed FLT_MAX was flown)."""
    bench = _flying_bench()
    core = bench.core
    mode = core.mode
    lat, lon = HOME[0], HOME[1]
    for alt in (3.4028235e38, math.inf, 501.0):
        ok, why = core.reposition(lat, lon, alt)
        assert not ok and "above 500 m" in why and core.mode == mode
    assert core.reposition(lat, lon, 120.0)[0] and core.mode == Mode.REPOSITION


def test_a_command_with_a_position_that_is_no_position_is_refused_and_changes_nothing():
    """What the open fuzz run found flown: an orbit with one coordinate NaN and the other 3.4e38
    (flown "here"), an orbit at -inf (flown at the height the aircraft had), a land with an
    infinite latitude. Each is DENIED with the reason and the mode stays; NaN for "not given"
    (a pause, an orbit here, a land straight ahead) is still obeyed."""
    from autopilot.services.command import ACCEPTED, DENIED, CommandService
    from contract.dialect import zagi
    nan, inf, big = math.nan, math.inf, 3.4028234663852886e38
    bench = _flying_bench()
    core = bench.core
    svc = CommandService(None, core, None)
    lat, lon = HOME[0], HOME[1]
    hostile = [
        (zagi.MAV_CMD_DO_ORBIT, [nan, 10.0, 0, nan, nan, big, nan]),
        (zagi.MAV_CMD_DO_ORBIT, [nan, 10.0, 0, nan, 1e30, nan, nan]),
        (zagi.MAV_CMD_DO_ORBIT, [nan, nan, nan, nan, nan, nan, -inf]),
        (zagi.MAV_CMD_DO_ORBIT, [80.0, 10.0, 0, nan, lat, lon, inf]),
        (zagi.MAV_CMD_DO_REPOSITION, [-1, 1, 0, nan, lat, lon, -inf]),
        (zagi.MAV_CMD_DO_REPOSITION, [-1, 1, 0, nan, nan, nan, inf]),
        (zagi.MAV_CMD_NAV_TAKEOFF, [0, 0, 0, nan, nan, nan, -inf]),
        (zagi.MAV_CMD_NAV_LAND, [big, nan, -1e30, nan, inf, 1e30, -inf]),
        (zagi.MAV_CMD_NAV_LAND, [0, 0, 0, nan, inf, 1e30, nan]),
        (zagi.MAV_CMD_NAV_LAND, [0, 0, 0, nan, 95.0, lon, nan]),
    ]
    for cmd, params in hostile:
        mode = core.mode
        result, why = svc.dispatch(cmd, params, False, None, None)
        assert result == DENIED and why and core.mode == mode, (cmd, params, result, why)
    assert svc.dispatch(zagi.MAV_CMD_DO_ORBIT, [nan, nan, nan, nan, nan, nan, nan], False, None, None)[0] == ACCEPTED
    assert core.mode == Mode.REPOSITION
    assert svc.dispatch(zagi.MAV_CMD_DO_REPOSITION, [-1, 1, 0, nan, nan, nan, nan], False, None, None)[0] == ACCEPTED
    assert core.mode == Mode.HOLD
    assert svc.dispatch(zagi.MAV_CMD_NAV_LAND, [0, 0, 0, nan, nan, nan, nan], False, None, None)[0] == ACCEPTED
    assert core.mode == Mode.LAND


def test_the_rtl_line_ends_at_home_when_the_aircraft_passes_it_wide():
    """A return that passes home wider than the orbit (a turn it could not tighten: a rudder hard
    over) orbits home from there; it does not follow the line on, away."""
    bench = _flying_bench()
    core = bench.core
    assert core.set_mode(Mode.RTL)[0]
    core._rtl_dest, core._rtl_start = (0.0, 0.0), (400.0, 0.0)
    wide = 3.0 * core.params["NAV_LOITER_RAD"]
    core._guidance(NavState(pn=100.0, pe=wide, h=60.0, chi=math.pi, airspeed=10.0), 0.0)
    assert core.target.kind == "line"                     # short of home: the line
    core._guidance(NavState(pn=-10.0, pe=wide, h=60.0, chi=math.pi, airspeed=10.0), 0.0)
    assert core.target.kind == "orbit" and (core.target.n, core.target.e) == (0.0, 0.0)
    core._guidance(NavState(pn=-300.0, pe=wide, h=60.0, chi=math.pi, airspeed=10.0), 0.0)
    assert core.target.kind == "orbit"                    # and it stays so


def test_hand_launch_takeoff_then_mission():
    items = [mi.MissionItem(0, mi.FRAME_GLOBAL_RELATIVE_ALT, mi.NAV_TAKEOFF, z=30.0), wp(1, 300, 0, h=50.0)]
    bench, reached, truth = _fly(items, 300, start="ground")
    assert reached == [0, 1]
    assert any("hand launch" in e for e in bench.world.events) and bench.world.landed is None


def test_air_data_fdi_in_flight_isolates_a_biased_tas_and_keeps_the_true_airspeed():
    from sitl.faults import make_fault
    items = [wp(0, 500, 0), wp(1, 500, 500), wp(2, 0, 500)]

    def flight(fdi):
        bench = Bench(sensors="default", params={"FDI_ENABLE": fdi})
        bench.world.faults.add(make_fault("airspeed", 1, "bias", 5.144, start=30.0))   # TAS1 +10 kn
        bench.core.set_mission(items)
        bench.step()
        bench.core.arm(True)
        bench.core.set_mode(Mode.MISSION)
        events, speeds = [], []
        while bench.world.t < 120:
            bench.step()
            events += bench.core.events[-1:] if bench.core.events and bench.core.events[-1] not in events else []
            if bench.world.t > 40:
                speeds.append(bench.world.truth().va)
        return bench, events, sum(speeds) / len(speeds)

    bench, events, va = flight(1)
    assert any("TAS1 faulty" in text for _, text in events)
    assert va == pytest.approx(10.0, abs=0.5)                 # flies the commanded airspeed
    assert not bench.core.nav.healthy["airspeed"]             # SYS_STATUS: the pitot is unhealthy
    _, _, va_plain = flight(0)
    assert va_plain < va - 1.0                                # the mean of the three is pulled by TAS1


def _bias_flight(est, switch_at=None):
    """Two legs of 600 m with the attitude unit's pitch biased by 0.2 rad from 40 s."""
    from sitl.faults import make_fault
    items = [wp(0, 600, 0), wp(1, 600, 600)]
    bench = Bench(sensors="default", params={"EST_TYPE": 9 if switch_at else est})
    bench.world.faults.add(make_fault("attitude", 1, "bias", 0.2, "pitch", start=40.0))   # Chs. 5-6
    bench.core.set_mission(items)
    bench.step()
    bench.core.arm(True)
    bench.core.set_mode(Mode.MISSION)
    truth, flown = [], {"t": [], "mode": [], "mission_seq": []}
    while not bench.core.executor.complete and bench.world.t < 400 and bench.world.landed is None:
        if switch_at is not None and abs(bench.world.t - switch_at) < 0.005:
            bench.params.set("EST_TYPE", est)
        bench.step()
        if int(round(bench.world.t * 100)) % 4 == 0:
            _record(bench, truth, flown)
    return bench, flight_figures(truth, items, HOME, flown)


def test_rakf_in_flight_rejects_an_attitude_pitch_bias_the_okf_follows():
    okf, f_okf = _bias_flight(0)
    rakf, f_rakf = _bias_flight(3)
    assert okf.core.executor.complete and rakf.core.executor.complete
    assert f_rakf["altitude_rms"] < 0.5 * f_okf["altitude_rms"]
    assert any("RAKF: sensor fault detected" in text for _, text in rakf.core.events)


def test_the_rakf_names_a_failed_elevon_and_clears_the_health_bit_of_a_failed_sensor():
    """In flight the RAKF-bank (EST_TYPE 5) tells the two elevons apart (through the elevon mixer)
    and says which one failed; a named sensor's family loses its health bit while it is held
    faulty, but its data is not "lost": no "gyro: no valid data" for a gyro it holds faulty (the
    health watcher said so of every verdict on a gyro, before its own report confirmed it)."""
    from sitl.faults import make_fault

    def flight(fault, seconds, family="attitude"):
        bench = Bench(sensors="default", params={"NAV_CRUISE_SPD": 12.0, "CTRL_ELEV_LIM": 0.45, "EST_TYPE": 5})
        bench.world.faults.add(fault)
        bench.core.set_mission([wp(0, 400, 0), wp(1, 400, 400), wp(2, 0, 400)])
        bench.step()
        assert bench.core.arm(True)[0] and bench.core.set_mode(Mode.MISSION)[0]
        unhealthy = []
        while bench.world.t < seconds:
            bench.step()
            if bench.world.t > 22.0 and int(round(bench.world.t * 100)) % 10 == 0:
                unhealthy.append(not bench.core.nav.sensor_ok(family))
                assert bench.core.nav.healthy[family]       # valid data all along
        return [t for _, t in bench.core.events if "fault detected" in t or "fault cleared" in t], unhealthy

    texts, _ = flight(make_fault("servo", 2, "loe", 0.3, start=20.0), 40.0)
    assert texts and texts[0] == "RAKF-bank: actuator fault detected: right elevon", texts
    texts, unhealthy = flight(make_fault("attitude", 1, "bias", 0.15, axis=1, start=20.0), 40.0)
    assert texts and texts[0] == "RAKF-bank: sensor fault detected: phi", texts
    assert sum(unhealthy) > 0.9 * len(unhealthy)
    texts, unhealthy = flight(make_fault("gyro", 1, "freeze", axis="z", start=20.0), 30.0, family="gyro")
    assert texts == ["RAKF-bank: sensor fault detected: r"], texts
    assert sum(unhealthy) > 0.5 * len(unhealthy)


def test_the_climb_rate_the_rakf_bank_predicts_its_height_with_is_not_the_barometers():
    """The barometer drifts 0.8 m/s upwards while the accelerometers and the GPS say the
    aircraft holds its height: the navigation filter's fused climb rate takes three quarters of
    the drift (its height is the barometer's), the barometer-free one takes none. The RAKF-bank
    predicts h with the barometer-free one, so a drifting barometer shows in its innovation
    (scenarios/rakf_baro_drift) instead of being predicted."""
    from autopilot.navigation.nav_filter import NavFilter
    from autopilot.navigation.state import Measurements
    from contract import atmosphere
    nf = NavFilter(ParamStore())
    for k in range(3000):
        t = k * 0.01
        gps = ({"lat": 47.0, "lon": 8.0, "alt": 500.0, "vn": 0.0, "ve": 0.0, "vd": 0.0, "fix_type": 3}
               if k % 20 == 0 else None)
        drift = 0.8 * max(0.0, t - 10.0)
        nav = nf.step(Measurements(t=t, acc=(0.0, 0.0, -9.81), acc_ok=True, gyro_ok=True, attitude_ok=True,
                                   pressure=atmosphere.pressure_at(500.0 + drift), baro_ok=True, gps=gps))
    assert nav.h > 10.0 and nav.vd < -0.4                  # the fused height and climb follow the drift
    assert abs(nav.vd_inertial) < 0.01


def test_only_the_rakf_bank_predicts_its_height_without_the_barometer():
    """EST_TYPE 5's height row is its prediction's (h carries itself: no other state and no input
    moves it) and its Q for h is the barometer-free climb rate's; the book's RAKF keeps the
    calm-air row (dh/dtheta = u dt) and its Q, as it flew before (docs/estimation.md)."""
    import numpy as np
    from autopilot.navigation.book_filter import BookFilter
    from zagi_airframe import DEFAULT_AIRFRAME, load_airframe
    model = load_airframe(DEFAULT_AIRFRAME)
    x0 = np.array([12.0, 1.0, 0.0, 0.08, 100.0, 0.0, 0.0, 0.0, 0.0])
    u = np.array([0.1, 0.7, 0.0, 0.0])
    rows = {}
    for kind in (3, 5):
        bf = BookFilter(ParamStore(), kind, model)
        bf._build(x0)
        F, B = bf._jacobians(x0, u)
        rows[kind] = (F[4], B[4], bf.filter.Q[4, 4], bf.inertial_height)
    assert np.array_equal(rows[5][0], np.eye(9)[4]) and not rows[5][1].any() and rows[5][3]
    assert rows[3][0][3] == pytest.approx(12.0 * 0.1, rel=0.05) and not rows[3][3]
    assert rows[5][2] == pytest.approx(rows[3][2] / 25)


def test_est_type_switches_live():
    bench, f = _bias_flight(3, switch_at=20.0)
    assert bench.core.estimator.name == "rakf" and bench.core.executor.complete
    assert any("estimator rakf" in text for _, text in bench.core.events)
    assert f["altitude_rms"] < 1.0


def test_estimator_status_is_all_the_rest_reads():
    """One status for telemetry, logs and the core: the book filter's statistic, verdict and the
    channel it names, innovations with their variances, accuracies; the nav filter alone has none."""
    from sitl.faults import make_fault
    p = ParamStore()
    p.set("EST_TYPE", 9)
    st = FlightCore(p, home=HOME).estimator.status
    assert st.kind == "nav" and st.verdict is None and math.isnan(st.beta) and st.innovation is None
    bench = Bench(sensors="default", params={"EST_TYPE": 3})
    bench.world.faults.add(make_fault("attitude", 1, "bias", 0.2, "pitch", start=10.0))
    bench.core.set_mission([wp(0, 600, 0)])
    bench.step()
    bench.core.arm(True)
    bench.core.set_mode(Mode.MISSION)
    seen = set()
    while bench.world.t < 14.0:
        bench.step()
        st = bench.core.estimator.status
        if st.verdict is not None:
            seen.add((st.verdict, st.channel))
            assert st.innovation.shape == st.innovation_var.shape == st.variance.shape == (9,)
            assert (st.innovation_var > 0).all() and st.threshold > 0 and st.kind == "rakf"
    assert ("sensor", "theta") in seen
    assert st.events >= 1 and st.pos_horiz_accuracy > 0 and st.pos_vert_accuracy > 0


@pytest.mark.parametrize("unit,kind,magnitude", [("gyro", "bias", 35.0), ("accel", "bias", -160.0),
                                                  ("gyro", "drift", 35.0), ("attitude", "bias", 3.1416),
                                                  ("baro", "bias", 80_000.0), ("gps", "bias", 100_000.0)])
def test_an_extreme_fault_the_sitl_accepts_leaves_the_flight_core_alive(unit, kind, magnitude):
    """The largest fault the SITL accepts (the sensor's full range, contract.faults.SENSOR_RANGE)
    must not end the autopilot: a filter restarts itself on a numerical failure and says so once."""
    import warnings
    from sitl.faults import make_fault
    bench = Bench(sensors="default")
    bench.world.faults.add(make_fault(unit, 1, kind, magnitude, 0, start=4.0))
    bench.step()
    assert bench.core.arm(True)[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)        # overflow in the truth's own equations
        while bench.world.t < 9.0:
            bench.step()
    texts = [t for _, t in bench.core.events]
    assert sum("numerical failure" in t for t in texts) <= 3, texts
    if unit != "gps":                      # a 100 km GPS jump is not reported yet (an open gap)
        assert any("fault" in t for t in texts), texts


def test_a_message_interval_longer_than_int32_microseconds_is_refused():
    """MESSAGE_INTERVAL.interval_us is int32: an interval it cannot carry is refused at set time
    (it used to be accepted, and GET_MESSAGE_INTERVAL then failed)."""
    from autopilot.services.telemetry import MAX_INTERVAL_US, TelemetryService
    from contract.dialect import zagi
    t = TelemetryService(None, None)
    ok, why = t.set_interval(zagi.MAVLINK_MSG_ID_ATTITUDE, 2 ** 31)
    assert not ok and "longer" in why
    assert t.set_interval(zagi.MAVLINK_MSG_ID_ATTITUDE, MAX_INTERVAL_US) == (True, "")
    assert t.get_interval(zagi.MAVLINK_MSG_ID_ATTITUDE) == (True, MAX_INTERVAL_US)


def test_a_plain_disarm_in_flight_is_refused_the_forced_one_works():
    bench = Bench(sensors="default")
    bench.step()
    assert bench.core.arm(True)[0]
    bench.run(3.0)
    assert bench.core.in_flight()
    ok, why = bench.core.arm(False)
    assert not ok and "refused in flight" in why and bench.core.armed
    assert bench.core.arm(False, force=True) == (True, "") and not bench.core.armed
    assert any("disarmed in flight (forced)" in t for _, t in bench.core.events)


@pytest.mark.parametrize("start", ["ground", "air"])
def test_arming_is_refused_while_the_attitude_unit_and_the_accelerometers_disagree(start):
    """The pre-arm check (COM_ARM_ATT_ACC): a pitch bias of the attitude unit present before
    arming is refused with the disagreement's size, not flown into; a fault-free aircraft arms; the
    check can be turned off."""
    from sitl.faults import make_fault
    for bias, limit, armable in ((0.0, 5.0, True), (0.1, 5.0, False), (-0.1, 5.0, False), (0.1, 0.0, True)):
        bench = Bench(sensors="default", start=start, params={"COM_ARM_ATT_ACC": limit})
        if bias:
            bench.world.faults.add(make_fault("attitude", 1, "bias", bias, "pitch", start=0.0))
        bench.run(2.0)
        ok, why = bench.core.arm(True)
        assert ok == armable and bench.core.armed == armable, (bias, limit, why)
        if not armable:
            said = float(why.split("disagree on pitch by ")[1].split(" deg")[0])
            assert abs(said - math.degrees(bias)) < 0.3, why


def test_the_telemetry_mavsdk_and_qgc_subscribe_to_is_built_and_sane():
    """ATTITUDE_QUATERNION, LOCAL_POSITION_NED, ODOMETRY, HIGHRES_IMU, SCALED_PRESSURE, SYSTEM_TIME
    streamed by default; WIND_COV says "unknown" (NaN) before arming instead of the held start's -10 m/s."""
    from autopilot.services.telemetry import DEFAULT_HZ, TelemetryService
    from contract.dialect import parse_datagram, zagi
    from contract.endpoint import MavEndpoint
    link = MavEndpoint(1, 1)
    try:
        bench = Bench(sensors="default")
        tel = TelemetryService(link, bench.core)
        bench.step()
        assert math.isnan(tel.wind_cov().wind_x)
        bench.core.arm(True)
        bench.run(2.0)
        for mid in (zagi.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, zagi.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                    zagi.MAVLINK_MSG_ID_ODOMETRY, zagi.MAVLINK_MSG_ID_HIGHRES_IMU,
                    zagi.MAVLINK_MSG_ID_SCALED_PRESSURE, zagi.MAVLINK_MSG_ID_SYSTEM_TIME):
            assert mid in DEFAULT_HZ
            (msg,) = parse_datagram(link.rx, link.pack(tel.builders[mid]()))       # packs, and decodes
        n = bench.core.nav
        q = tel.attitude_quaternion()
        assert abs(q.q1 ** 2 + q.q2 ** 2 + q.q3 ** 2 + q.q4 ** 2 - 1) < 1e-9
        lp = tel.local_position_ned()
        assert (lp.x, lp.y, lp.z) == pytest.approx((n.pn, n.pe, -n.h))
        od = tel.odometry()
        assert od.vx == pytest.approx(n.groundspeed, abs=1.5) and math.isnan(od.pose_covariance[0])
        imu = tel.highres_imu()
        assert imu.zacc == pytest.approx(-9.8, abs=3) and imu.abs_pressure > 900 and imu.fields_updated & 0x3F
        assert abs(tel.wind_cov().wind_x) < 5
        assert tel.system_time().time_unix_usec > 1.6e15
    finally:
        link.close()


def test_finish_says_which_frames_had_a_slow_step():
    """The server defers a frame's telemetry when its slow steps ran (both together outlasted
    the SITL's step): in flight the RAKF's and the air-data FDI's 10 Hz steps, each in two
    halves, are four frames of ten, apart, and finish says so on those and only those (the book's
    RAKF: the RAKF-bank's step is one call, three frames of ten)."""
    bench = _flying_bench(EST_TYPE=3)
    marks = []
    for _ in range(100):
        bench.step()
        marks.append(bench.slow)
    assert sum(marks) == 40, marks
    assert [k for k, v in enumerate(marks[:10]) if v] == [k for k, v in enumerate(marks[10:20]) if v]
    bench = _flying_bench()
    marks = []
    for _ in range(100):
        bench.step()
        marks.append(bench.slow)
    assert sum(marks) == 30, marks


def test_the_streams_keep_their_rates_and_are_spread_over_the_frames():
    """Each stream at its rate, in five groups two frames apart: with one phase for all, every
    stream fell due in one frame of ten (100-140 us of packing there, which held the lockstep)."""
    import socket
    from collections import Counter
    from autopilot.services.telemetry import DEFAULT_HZ, TelemetryService
    from contract.dialect import new_mavlink, parse_datagram, zagi
    from contract.endpoint import MavEndpoint
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setblocking(False)
    link = MavEndpoint(1, 1, connect=rx.getsockname())
    try:
        bench = Bench(sensors="default")
        bench.step()
        tel = TelemetryService(link, bench.core)
        mav = new_mavlink(255, 190)
        per_type, per_frame = Counter(), []
        for k in range(1, 301):                       # 3 s of frames, from 10 ms
            tel.stream(k * 10_000)
            names = []
            while True:                               # a loopback datagram is queued when sendto returns
                try:
                    names += [m.get_type() for m in parse_datagram(mav, rx.recv(65535))]
                except BlockingIOError:
                    break
            per_frame.append(len(names))
            per_type.update(names)
        for mid, hz in DEFAULT_HZ.items():
            name = zagi.mavlink_map[mid].msgname
            assert abs(per_type[name] - 3.0 * hz) <= 1, (name, per_type[name], hz)
        assert max(per_frame) <= 6, per_frame              # of 19 streams
    finally:
        link.close()
        rx.close()


def test_the_book_filters_step_waits_a_frame_when_it_falls_with_the_fdis():
    """Two slow halves in one frame outlasted the SITL's step: when the RAKF's step (its first
    half, :meth:`BookFilter.finish`) falls in a frame of the air-data FDI's, it waits for the next
    frame's gap -- never before a frame's reply, never two halves in one frame (the book's RAKF,
    whose step is in two halves)."""
    bench = _flying_bench(EST_TYPE=3)
    est = bench.core.estimator
    book, nf = est.book, est.nav_filter

    def fly(frames):
        order = []
        for _ in range(frames):
            fdi_before, book_before = nf.fdi_result, book.result
            bench.step()
            order.append(("F" if nf.fdi_result is not fdi_before else "")
                         + ("B" if book.result is not book_before else "") + ("s" if bench.slow else ""))
        return order

    order = fly(20)                 # F: the FDI's result, B: the RAKF's, s: a frame with a slow half
    fdi = [k for k, o in enumerate(order) if "F" in o]
    rakf = [k for k, o in enumerate(order) if "B" in o]
    assert all(order[k - 1] == "s" for k in fdi + rakf if k > 0), order      # each in two halves
    book._count -= (rakf[-1] - fdi[-1]) % 10             # now their first halves fall in one frame
    fly(20)
    order = fly(100)
    assert order.count("Fs") == order.count("Bs") == 10 and order.count("s") == 20, order
    assert all(order[k - 1:k + 3] == ["s", "Fs", "s", "Bs"] for k, o in enumerate(order[1:-2], 1) if o == "Fs"), order


def test_a_far_home_in_flight_needs_the_force_flag():
    """DO_SET_HOME(0, 0, 0) in flight used to be taken, and RTL flew the aircraft into terrain."""
    bench, _, _ = _fly([wp(0, 400, 0)], 10)
    core = bench.core
    ok, why = core.set_home(0.0, 0.0, 0.0)
    assert not ok and "21196" in why and core.nav.home == pytest.approx(HOME)
    lat, lon, _ = geodesy.ned_to_geodetic(300.0, 0.0, 0.0, HOME)
    assert core.set_home(lat, lon, HOME[2])[0]                      # near: fine
    assert core.set_home(0.0, 0.0, 0.0, force=True)[0] and core.nav.home == (0.0, 0.0, 0.0)


def test_hil_fields_beyond_the_sensor_range_are_not_valid():
    """A finite but impossible reading (a gyro at 1e30 rad/s, a pressure of 0.001 hPa, a TAS of
    3e38) is treated like a NaN: not valid, reported, never fed to the estimator."""
    from autopilot.hil_decode import measurements_from_messages
    from contract.dialect import new_mavlink
    from contract.hil import ABS_PRESSURE, ACC_BITS, GYRO_BITS, MAG_BITS
    ALL = ABS_PRESSURE | ACC_BITS | GYRO_BITS | MAG_BITS
    mav = new_mavlink(1, 200)
    good = dict(acc=(0.0, 0.0, -9.8), gyro=(0.01, 0.0, 0.0), mag=(0.2, 0.0, 0.4), p=950.0)

    def frame(acc, gyro, mag, p, tas=10.0):
        return [mav.hil_sensor_encode(1000, *acc, *gyro, *mag, p, 0.5, 500.0, 15.0, ALL, 0),
                mav.zagi_air_data_encode(1000, [0.05] * 3, [0.0] * 2, [tas, 10.0, 10.0], 0xFF)]

    m, _, bad, _ = measurements_from_messages(frame(**good))
    assert m.gyro_ok and m.acc_ok and m.mag_ok and m.baro_ok and m.airdata_valid == 0xFF and not bad
    for change, flag in ((dict(gyro=(1e30, 0.0, 0.0)), "gyro_ok"), (dict(acc=(0.0, 0.0, -3e5)), "acc_ok"),
                         (dict(mag=(0.0, 1e9, 0.0)), "mag_ok"), (dict(p=0.001), "baro_ok")):
        m, _, bad, _ = measurements_from_messages(frame(**{**good, **change}))
        assert not getattr(m, flag) and bad, change
    m, _, bad, _ = measurements_from_messages(frame(**good, tas=3e38))
    assert m.airdata_valid == 0xFF & ~(1 << 5) and bad


def test_px4_parameter_names_are_aliases_of_ours_one_value_two_ids(tmp_path):
    """QGroundControl reads RTL_RETURN_ALT, MIS_TAKEOFF_ALT and FW_AIRSPD_TRIM: they name the
    values of NAV_RTL_ALT, NAV_TKO_ALT and NAV_CRUISE_SPD, so setting either id changes both."""
    p = ParamStore()
    assert p["RTL_RETURN_ALT"] == p["NAV_RTL_ALT"] == 60.0
    p.set("RTL_RETURN_ALT", 80.0)
    assert p["NAV_RTL_ALT"] == 80.0
    p.set("NAV_TKO_ALT", 25.0)
    assert p["MIS_TAKEOFF_ALT"] == 25.0
    assert p.names_of("FW_AIRSPD_TRIM") == ["NAV_CRUISE_SPD", "FW_AIRSPD_TRIM"]
    with pytest.raises(ParamError, match="out of range"):
        p.set("RTL_RETURN_ALT", 5.0)                # the range of what it names
    f = tmp_path / "p.params"
    p.save_file(f)
    assert "RTL_RETURN_ALT" not in f.read_text()     # saved once, under our id
    q = ParamStore()
    q.load_file(f)
    assert q["RTL_RETURN_ALT"] == 80.0


def test_fence_plans_are_checked_and_breaches_found():
    from autopilot.guidance.fence import fence_from_items
    home = HOME

    def vertex(seq, n, e, cmd=mi.FENCE_POLYGON_INCLUSION, count=4):
        lat, lon, _ = geodesy.ned_to_geodetic(n, e, 0, home)
        return mi.MissionItem(seq, mi.FRAME_GLOBAL, cmd, float(count), x=int(round(lat * 1e7)), y=int(round(lon * 1e7)))

    square = [vertex(0, -500, -500), vertex(1, 500, -500), vertex(2, 500, 500), vertex(3, -500, 500)]
    lat, lon, _ = geodesy.ned_to_geodetic(200, 200, 0, home)
    hole = mi.MissionItem(4, mi.FRAME_GLOBAL, mi.FENCE_CIRCLE_EXCLUSION, 50.0, x=int(round(lat * 1e7)),
                          y=int(round(lon * 1e7)))
    plan = square + [hole]
    assert mi.check_fence(plan) == (mi.ACCEPTED, "")
    fence = fence_from_items(plan, home)
    assert fence.breach(0, 0) is None
    assert "outside" in fence.breach(600, 0)
    assert "exclusion circle" in fence.breach(210, 190)
    # a polygon whose vertex count does not match its run, a circle without radius: refused
    assert mi.check_fence(square[:3])[0] == mi.INVALID_PARAM1
    bad_circle = mi.MissionItem(0, mi.FRAME_GLOBAL, mi.FENCE_CIRCLE_INCLUSION, 0.0, x=hole.x, y=hole.y)
    assert mi.check_fence([bad_circle])[0] == mi.INVALID_PARAM1
    assert mi.check_rally([mi.MissionItem(0, mi.FRAME_GLOBAL, mi.NAV_WAYPOINT, x=hole.x, y=hole.y)])[0] == mi.UNSUPPORTED
    # a path: through the hole, past it, grazing it (within the margin), out of the square
    assert "exclusion circle" in fence.path_breach(0, 0, 400, 400)
    assert fence.path_breach(0, 0, 400, 0) is None
    assert fence.path_breach(0, 135, 400, 135, margin=0.0) is None
    assert "within 30 m" in fence.path_breach(0, 135, 400, 135, margin=30.0)
    assert "outside" in fence.path_breach(0, 0, 0, 700)


def test_a_wpl_home_line_is_kept_but_not_flown():
    """MAVProxy's ``wp load`` sends a QGC WPL file's line 0 (home, absolute frame, current) as
    item 0; flying it took the aircraft down to the file's ground altitude."""
    home_line = mi.MissionItem(0, mi.FRAME_GLOBAL, mi.NAV_WAYPOINT, x=473977420, y=85455940, z=488.0, current=1)
    mission = [home_line, wp(1, 300, 0), wp(2, 300, 300)]
    assert mi.has_home_line(mission)
    assert not mi.has_home_line([wp(0, 300, 0), wp(1, 300, 300)])
    assert not mi.has_home_line([mi.MissionItem(0, mi.FRAME_GLOBAL, mi.NAV_WAYPOINT, x=1, y=1, z=400.0, current=1),
                                 mi.MissionItem(1, mi.FRAME_GLOBAL, mi.NAV_WAYPOINT, x=1, y=2, z=400.0)])
    ex = MissionExecutor(mission, ParamStore())
    assert ex.current == 1
    ex.set_current(0)
    assert ex.current == 1


def _flying_bench(**params):
    bench = Bench(sensors="default", params=params)
    bench.step()
    assert bench.core.arm(True)[0]
    bench.run(3.0)
    return bench


def test_land_mode_glides_flares_and_rests_disarmed_and_refuses_on_the_ground():
    """Land (PX4's AUTO_LAND): a straight glide at NAV_LND_ANG, a flare, a belly landing the SITL
    records gently, then 'landed' and the auto-disarm (NAV_LND_DISARM)."""
    bench = _flying_bench(NAV_LND_ANG=6.0)
    assert bench.core.set_mode(Mode.LAND) == (True, "")
    for _ in range(200):
        bench.run(1.0)
        if not bench.core.armed:
            break
    td = bench.world.landed
    assert td is not None and td["speed"] < 12.0 and td["vertical_speed"] < 1.5 and abs(td["roll"]) < 0.2
    texts = [t for _, t in bench.core.events]
    assert "landed" in texts and texts[-1] == "disarmed" and bench.core.on_ground
    ok, why = bench.core.set_mode(Mode.LAND)
    assert not ok and "not flying" in why


def _events_until_disarmed(bench, limit: float = 200.0) -> list:
    """Fly on (at most ``limit`` s) until the autopilot disarms; the texts of its events."""
    for _ in range(int(limit)):
        bench.run(1.0)
        if not bench.core.armed:
            break
    return [t for _, t in bench.core.events]


def test_land_mode_turns_its_glide_away_from_an_exclusion_zone_on_the_present_course():
    """The glide of Land mode goes along the present course unless that crosses the geofence:
    then along the nearest course that does not (the QGC replay once glided through an
    exclusion circle, depending on where the aircraft was when Land came)."""
    bench = _flying_bench(NAV_LND_ANG=6.0, GF_ACTION=1)
    core, n = bench.core, bench.core.nav
    run = max(n.h, 0.0) / math.tan(math.radians(6.0))
    cn, ce = n.pn + 0.5 * run * math.cos(n.chi), n.pe + 0.5 * run * math.sin(n.chi)
    lat, lon, _ = geodesy.ned_to_geodetic(cn, ce, 0, HOME)
    core.set_fence([mi.MissionItem(0, mi.FRAME_GLOBAL, mi.FENCE_CIRCLE_EXCLUSION, 30.0, x=int(round(lat * 1e7)),
                                   y=int(round(lon * 1e7)))])
    chi0 = n.chi
    assert core.set_mode(Mode.LAND) == (True, "")
    glide = core._land
    course = math.atan2(glide.e - glide.start_e, glide.n - glide.start_n)
    assert abs(math.degrees(math.remainder(course - chi0, 2 * math.pi))) == pytest.approx(30.0, abs=0.5)
    assert any("turning" in t and "geofence" in t for _, t in core.events)
    texts = _events_until_disarmed(bench)
    assert "landed" in texts and not any("geofence breached" in t for t in texts), texts


def test_land_mode_keeps_the_flare_float_inside_an_inclusion_fence():
    """The flare floats the aircraft past the glide's end (72 m in the QGC replay, which then came
    to rest outside its inclusion polygon): a fence edge 30 m past the end on the present course
    turns the glide, and the aircraft lands inside."""
    bench = _flying_bench(NAV_LND_ANG=6.0, GF_ACTION=1)
    core, n = bench.core, bench.core.nav
    run = max(n.h, 0.0) / math.tan(math.radians(6.0))
    c, s_ = math.cos(n.chi), math.sin(n.chi)
    corners = [(-2000.0, -2000.0), (run + 30.0, -2000.0), (run + 30.0, 2000.0), (-2000.0, 2000.0)]
    items = []
    for k, (a, b) in enumerate(corners):                # along, across the present course
        lat, lon, _ = geodesy.ned_to_geodetic(n.pn + a * c - b * s_, n.pe + a * s_ + b * c, 0, HOME)
        items.append(mi.MissionItem(k, mi.FRAME_GLOBAL, mi.FENCE_POLYGON_INCLUSION, 4.0, x=int(round(lat * 1e7)),
                                    y=int(round(lon * 1e7))))
    core.set_fence(items)
    assert core.set_mode(Mode.LAND) == (True, "")
    assert any("turning" in t and "geofence" in t for _, t in core.events)
    texts = _events_until_disarmed(bench)
    assert "landed" in texts and not any("geofence breached" in t for t in texts), texts


def test_pause_change_altitude_orbit_and_takeoff_altitude():
    bench = _flying_bench()
    core = bench.core
    assert core.pause() == (True, "") and core.mode == Mode.HOLD
    assert core.change_altitude(120.0) == (True, "")
    assert core.mode == Mode.REPOSITION and core._reposition.h == 120.0
    assert not core.change_altitude(1.0)[0]                       # below NAV_MIN_ALT: refused, unchanged
    assert core._reposition.h == 120.0
    lat, lon, _ = geodesy.ned_to_geodetic(300, 300, 0, HOME)
    assert core.orbit(lat, lon, 90.0, -70.0) == (True, "")
    t = core._reposition
    assert (round(t.n), round(t.e), t.h, t.radius, t.direction) == (300, 300, 90.0, 70.0, -1)
    assert not core.orbit(lat, lon, 90.0, 5.0)[0]                 # tighter than the Zagi turns
    assert core.takeoff(45.0) == (True, "") and core._takeoff_h == 45.0
    assert not core.takeoff(1000.0)[0]


def test_rtl_goes_to_the_nearest_rally_point_and_a_fence_breach_acts_as_gf_action():
    bench = _flying_bench(GF_ACTION=2)
    core = bench.core

    def place(n, e, cmd, seq, p1=0.0, frame=mi.FRAME_GLOBAL):
        lat, lon, _ = geodesy.ned_to_geodetic(n, e, 0, HOME)
        return mi.MissionItem(seq, frame, cmd, p1, x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=60.0)

    n0, e0 = core.nav.pn, core.nav.pe
    assert math.hypot(n0, e0) > 20                             # home is 20+ m away, the first rally point 10
    core.set_rally([place(n0 + 10, e0, mi.RALLY_POINT, 0, frame=mi.FRAME_GLOBAL_RELATIVE_ALT),
                    place(-3000, 0, mi.RALLY_POINT, 1, frame=mi.FRAME_GLOBAL_RELATIVE_ALT)])
    assert core.set_mode(Mode.RTL) == (True, "")
    bench.step()
    assert abs(core._rtl_dest[0] - (n0 + 10)) < 1 and abs(core._rtl_dest[1] - e0) < 1
    # a fence the aircraft is already outside of: the breach is reported once, and GF_ACTION 2 holds
    core.set_fence([place(-1000, -1000, mi.FENCE_POLYGON_INCLUSION, 0, 3.0),
                    place(-1000, -900, mi.FENCE_POLYGON_INCLUSION, 1, 3.0),
                    place(-900, -1000, mi.FENCE_POLYGON_INCLUSION, 2, 3.0)])
    bench.run(0.5)
    breaches = [t for _, t in core.events if "geofence breached" in t]
    assert len(breaches) == 1 and "action hold" in breaches[0] and core.mode == Mode.HOLD
    assert core.fence_breach is not None


def test_the_battery_estimate_drains_with_throttle():
    from autopilot.battery import Battery
    b = Battery(2200.0, 3, 20.0)
    assert b.remaining == 1.0 and 12.5 < b.voltage < 12.6
    for _ in range(300):
        b.step(1.0, 1.0)                # five minutes at full throttle: 20.3 A x 300 s = 1692 mAh
    assert b.used_mah == pytest.approx(1691.7, abs=1) and 0.2 < b.remaining < 0.25 and b.voltage < 11.0
