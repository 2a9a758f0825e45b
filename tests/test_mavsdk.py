"""A MAVLink client that is not ours: MAVSDK-Python 4.x (its C++ core) connects over UDP, lists
the parameters (integers bytewise, as MAVSDK decodes them), uploads a mission (MISSION_ITEM_INT),
arms, starts it, and the aircraft flies every item in lockstep (the autopilot's tlog shows
MISSION_ITEM_REACHED for each); then every other plugin a user reaches for, each action's effect
observed in the flight."""

import math
import time

import pytest

from autopilot.params import ParamStore
from contract import geodesy
from contract.ports import GCS_API_PORT, port
from contract.tlog import read_tlog

mavsdk = pytest.importorskip("mavsdk", reason="mavsdk is in the test extra: pip install '.[test]'")

HOME = (47.397742, 8.545594, 488.0)


def _start_stack(instance, tmp_path):
    """zagi-autopilot and zagi-sitl as a user starts them, logging to procs.log."""
    import subprocess
    import sys
    home = ",".join(map(str, HOME))
    log = open(tmp_path / "procs.log", "w")
    ap = subprocess.Popen([sys.executable, "-m", "autopilot.cli", "--instance", str(instance), "--run-dir",
                           str(tmp_path), "--home", home], stdout=log, stderr=subprocess.STDOUT)
    sitl = subprocess.Popen([sys.executable, "-m", "sitl.cli", "run", "--instance", str(instance), "--home", home],
                            stdout=log, stderr=subprocess.STDOUT)
    return log, ap, sitl


def _stop_stack(log, *procs):
    for p in procs:
        p.terminate()
        p.wait(10)
    log.close()


def _poll(predicate, timeout, what):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def test_mavsdk_plugins_telemetry_param_geofence_missionraw_failure_mission_and_action(instance, tmp_path):
    """Every MAVSDK plugin a user reaches for, against the default stack: Telemetry before and
    after arming, Param (int, float, the PX4 names MAVSDK reads), Geofence and MissionRaw (fence
    and rally round trips), Failure (refused until SYS_FAILURE_EN, then forwarded to the SITL),
    Mission with speed and loiter items, and Action: arm, hold, goto, orbit, speed, RTL, land --
    which ends on the ground, disarmed."""
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.action import Action, OrbitYawBehavior
    from mavsdk.plugins.failure import Failure, FailureError, FailureType, FailureUnit
    from mavsdk.plugins.geofence import Circle, FenceType, Geofence, GeofenceData, Point, Polygon
    from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan
    from mavsdk.plugins.mission_raw import MissionItem as RawItem, MissionRaw
    from mavsdk.plugins.param import Param
    from mavsdk.plugins.telemetry import FlightMode, Telemetry

    log, ap, sitl = _start_stack(instance, tmp_path)
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))

    def ll(n, e):
        lat, lon, _ = geodesy.ned_to_geodetic(n, e, 0, HOME)
        return lat, lon

    try:
        m.add_any_connection(f"udpin://127.0.0.1:{port(GCS_API_PORT, instance)}")
        system = m.first_autopilot(20.0)
        assert system is not None
        tel, act, param = Telemetry(system), Action(system), Param(system)
        # -- Telemetry before arming: armable, a battery, a position, a PX4 mode name
        health = _poll(lambda: (h := tel.health()).is_armable and h.is_global_position_ok and h, 20, "is_armable")
        assert health.is_home_position_ok
        bat = tel.battery()
        assert 99.0 <= bat.remaining_percent <= 100.0 and 11.0 < bat.voltage_v < 12.7
        assert tel.flight_mode() == FlightMode.HOLD and not tel.armed()
        pos = tel.position()
        assert abs(pos.latitude_deg - HOME[0]) < 1e-3 and pos.relative_altitude_m == pytest.approx(100, abs=5)
        assert tel.scaled_pressure().absolute_pressure_hpa > 900
        # -- Param: the whole list (integers bytewise INT32, as MAVSDK decodes them, so EST_TYPE
        # reads its default), a set read back, PX4's names where MAVSDK reads them
        params = param.get_all_params()
        names = {p.name for p in params.int_params} | {p.name for p in params.float_params}
        assert names == set(ParamStore().names)
        ints = {p.name: p.value for p in params.int_params}
        assert ints["EST_TYPE"] == 5 and ints["FDI_WINDOW"] == ParamStore()["FDI_WINDOW"]
        assert param.get_param_float("PID_H_P") == pytest.approx(0.1794)
        param.set_param_int("FS_GCS_ENABLE", 2)
        assert param.get_param_int("FS_GCS_ENABLE") == 2
        param.set_param_int("FS_GCS_ENABLE", 1)
        act.set_takeoff_altitude(40.0)
        assert act.get_takeoff_altitude() == pytest.approx(40.0)
        assert param.get_param_float("NAV_TKO_ALT") == pytest.approx(40.0)
        assert act.get_return_to_launch_altitude() == pytest.approx(60.0)
        # -- Failure: MAVSDK reads SYS_FAILURE_EN when the plugin starts, as with PX4: refused at
        # 0, forwarded to the SITL at 1
        with pytest.raises(FailureError):
            _poll(lambda: Failure(system).inject(FailureUnit.SENSOR_AIRSPEED, FailureType.STUCK, 1) or True, 0.1, "")
        param.set_param_int("SYS_FAILURE_EN", 1)
        time.sleep(0.5)
        fail = Failure(system)
        fail.inject(FailureUnit.SENSOR_AIRSPEED, FailureType.STUCK, 1)
        fail.inject(FailureUnit.SENSOR_AIRSPEED, FailureType.OK, 0)
        # -- Geofence (polygon + circle) and MissionRaw's fence and rally downloads
        square = [Point(*ll(n, e)) for n, e in ((-2000, -2000), (2000, -2000), (2000, 2000), (-2000, 2000))]
        Geofence(system).upload_geofence(GeofenceData(
            [Polygon(square, FenceType.INCLUSION)], [Circle(Point(*ll(1500, 1500)), 100.0, FenceType.EXCLUSION)]))
        raw = MissionRaw(system)
        fence = raw.download_geofence()
        assert [it.command for it in fence] == [5001] * 4 + [5004] and fence[-1].param1 == pytest.approx(100.0)
        lat, lon = ll(-300, 0)
        raw.upload_rally_points([RawItem(0, 6, 5100, 0, 1, 0, 0, 0, 0, int(lat * 1e7), int(lon * 1e7), 70.0, 2)])
        assert [it.command for it in raw.download_rallypoints()] == [5100]
        # -- Mission with a speed and a loiter-time item (DO_CHANGE_SPEED with NaN, NAV_LOITER_TIME)
        items = []
        for k, (n, e) in enumerate([(300, 0), (300, 300), (0, 300)]):
            lat, lon = ll(n, e)
            items.append(MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=100.0,
                                     speed_m_s=12.0 if k == 0 else float("nan"), is_fly_through=k != 1,
                                     loiter_time_s=5.0 if k == 1 else float("nan")))
        mission = Mission(system)
        mission.upload_mission(MissionPlan(items))
        act.arm()
        mission.start_mission()
        _poll(mission.is_mission_finished, 120, "the mission to finish")
        assert tel.in_air() and tel.armed()
        # -- Action: hold, goto, orbit, speed, RTL, land
        act.hold()
        _poll(lambda: tel.flight_mode() == FlightMode.HOLD, 10, "Hold")
        lat, lon = ll(200, -200)

        def off(n, e):
            p = tel.position()
            pn, pe, _ = geodesy.geodetic_to_ned(p.latitude_deg, p.longitude_deg, HOME[2], HOME)
            return math.hypot(pn - n, pe - e)
        # each action's effect on the flight, not only its acknowledgement: goto flies there (and
        # loiters round it), orbit circles it at the radius asked, the speed is flown
        act.goto_location(lat, lon, HOME[2] + 90.0, float("nan"))
        _poll(lambda: off(200, -200) < 120, 60, "the goto point reached")
        act.do_orbit(110.0, 10.0, OrbitYawBehavior.HOLD_FRONT_TANGENT_TO_CIRCLE, lat, lon, HOME[2] + 90.0)

        def circling(radius, tol=25.0, samples=5):
            for _ in range(samples):                 # on the circle at each of a few moments
                if abs(off(200, -200) - radius) >= tol:
                    return False
                time.sleep(0.3)
            return True
        _poll(lambda: circling(110.0), 60, "circling at 110 m")
        # at the altitude asked: do_orbit's absolute_altitude_m arrives AMSL in a COMMAND_INT of
        # frame GLOBAL_RELATIVE_ALT, and is read as PX4 reads it (AMSL), not as 578 m above home
        time.sleep(3.0)
        assert tel.position().relative_altitude_m == pytest.approx(90.0, abs=12.0)
        act.set_current_speed(13.5)                  # (no other command of this flight asks for 13.5)
        _poll(lambda: abs(tel.fixedwing_metrics().airspeed_m_s - 13.5) < 0.6, 60, "13.5 m/s flown")
        act.return_to_launch()
        _poll(lambda: tel.flight_mode() == FlightMode.RETURN_TO_LAUNCH, 10, "Return")
        act.land()
        _poll(lambda: tel.flight_mode() == FlightMode.LAND, 10, "Land")
        _poll(lambda: not tel.armed(), 240, "landed and disarmed")
        assert tel.position().relative_altitude_m < 2.0
    finally:
        m.destroy()
        _stop_stack(log, sitl, ap)
    msgs = [msg for _, msg in read_tlog(tmp_path / "gcs.tlog")]
    reached = [msg.seq for msg in msgs if msg.get_type() == "MISSION_ITEM_REACHED"]
    assert reached[:3] == [0, 1, 2], reached                 # every item of the mission
    assert sum(msg.get_type() == "MISSION_ITEM_INT" for msg in msgs) >= 3
    texts = [msg.text for msg in msgs if msg.get_type() == "STATUSTEXT"]
    assert "landed" in texts and "disarmed" in texts, texts[-10:]
    assert any("SITL: " in t for t in texts)              # the SITL's word on the forwarded injection
