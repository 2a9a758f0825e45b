"""HEARTBEAT and streamed telemetry; SET_MESSAGE_INTERVAL and REQUEST_MESSAGE.

HEARTBEAT goes at 1 Hz of wall clock (link supervision, DESIGN.md "Time"); the streams are
scheduled in simulation time at the default rates of :data:`DEFAULT_HZ`, changed per message by
MAV_CMD_SET_MESSAGE_INTERVAL (interval in us; -1 stops, 0 restores the default).
"""

from __future__ import annotations

import math
import time

from contract import modes
from contract.dialect import zagi
from contract.hil import ABS_PRESSURE, ACC_BITS, DIFF_PRESSURE, GYRO_BITS, MAG_BITS, TEMPERATURE
from zagi_airframe.dynamics import euler_to_quaternion

from ..navigation.estimator import solution_status

MSG = zagi
S = zagi  # enum access
#: the streams' phases: this many groups, this far apart (us; two frames of the lockstep)
STREAM_GROUPS, GROUP_US = 5, 20_000
#: the most one telemetry datagram carries (below the 1500-byte Ethernet MTU, as MAVLink routers do)
DATAGRAM_BYTES = 1200

DEFAULT_HZ = {
    MSG.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    MSG.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    MSG.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    MSG.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
    MSG.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    MSG.MAVLINK_MSG_ID_ALTITUDE: 2.0,
    MSG.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    MSG.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    MSG.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: 2.0,
    MSG.MAVLINK_MSG_ID_WIND_COV: 1.0,
    MSG.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 1.0,
    MSG.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    MSG.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    MSG.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 5.0,
    MSG.MAVLINK_MSG_ID_ODOMETRY: 5.0,
    MSG.MAVLINK_MSG_ID_HIGHRES_IMU: 5.0,
    MSG.MAVLINK_MSG_ID_SCALED_PRESSURE: 2.0,
    MSG.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    MSG.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
}

SENSOR_BITS = {"gyro": S.MAV_SYS_STATUS_SENSOR_3D_GYRO, "accel": S.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
               "mag": S.MAV_SYS_STATUS_SENSOR_3D_MAG, "baro": S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
               "airspeed": S.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE, "gps": S.MAV_SYS_STATUS_SENSOR_GPS,
               "attitude": S.MAV_SYS_STATUS_AHRS}
CONTROL_BITS = (S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                | S.MAV_SYS_STATUS_SENSOR_YAW_POSITION | S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                | S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)

CAPABILITIES = (S.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | S.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | S.MAV_PROTOCOL_CAPABILITY_MISSION_INT | S.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | S.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | S.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | S.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | S.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
#: AUTOPILOT_VERSION.flight_sw_version: the PX4 release whose MAVLink interface this autopilot
#: follows (modes, commands, parameters QGC reads), 1.14.0 -- QGroundControl's PX4 plugin warns
#: below 1.4.1 and reads nothing else from it. Our own version travels in middleware_sw_version
#: and, as text, in flight_custom_version. Layout: major << 24 | minor << 16 | patch << 8 | type.
PX4_INTERFACE_VERSION = (1 << 24) | (14 << 16) | (0 << 8) | 255
OWN_VERSION = (0 << 24) | (2 << 16) | (0 << 8) | 255     # zagi-autopilot 0.2.0
VENDOR_ID, PRODUCT_ID = 0x5A47, 0x0001                    # "ZG": no USB ids; unique within MAVLink ids
UID_BASE = 0x5A41_4749_0000_0000                          # "ZAGI" << 32, plus the system id
MAX_INTERVAL_US = 2 ** 31 - 1                         # MESSAGE_INTERVAL.interval_us is int32


def _finite(v, default=0.0):
    return v if math.isfinite(v) else default


def _i16(v):
    return max(-32767, min(32767, int(round(v))))


def _u16(v, hi=65534):
    return max(0, min(hi, int(round(v))))


class TelemetryService:
    def __init__(self, link, core, autopilot_type: int = S.MAV_AUTOPILOT_GENERIC):
        self.link = link
        self.core = core
        self.autopilot_type = autopilot_type
        self.interval_us = {mid: int(1e6 / hz) for mid, hz in DEFAULT_HZ.items()}
        #: each stream's phase: the streams go out in STREAM_GROUPS groups, GROUP_US apart. With
        #: one phase for all, every stream fell due in the same frame of ten (at 1 Hz all of
        #: them), 100-140 us of packing in one frame, which outlasted the SITL's step and held the
        #: lockstep; with a phase each, a datagram went out every frame, which cost more in all
        self.phase_usec = {mid: (k % STREAM_GROUPS) * GROUP_US for k, mid in enumerate(DEFAULT_HZ)}
        self.next_usec = {}
        self.restart_clocks()
        self.last_gps = None           # the raw HIL_GPS of the last fix (GPS_RAW_INT)
        self.epoch0 = time.time()      # SYSTEM_TIME: Unix time of simulation time 0 (the shell's start)
        self.sensors_lost = False      # SITL link lost: every sensor unhealthy
        self.builders = {
            MSG.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            MSG.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            MSG.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            MSG.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            MSG.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            MSG.MAVLINK_MSG_ID_ALTITUDE: self.altitude,
            MSG.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            MSG.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            MSG.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: self.nav_controller_output,
            MSG.MAVLINK_MSG_ID_WIND_COV: self.wind_cov,
            MSG.MAVLINK_MSG_ID_ESTIMATOR_STATUS: self.estimator_status,
            MSG.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            MSG.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self.attitude_quaternion,
            MSG.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            MSG.MAVLINK_MSG_ID_ODOMETRY: self.odometry,
            MSG.MAVLINK_MSG_ID_HIGHRES_IMU: self.highres_imu,
            MSG.MAVLINK_MSG_ID_SCALED_PRESSURE: self.scaled_pressure,
            MSG.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            MSG.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            MSG.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
            MSG.MAVLINK_MSG_ID_PROTOCOL_VERSION: self.protocol_version,
            MSG.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
        }

    def restart_clocks(self) -> None:
        """Every stream due at its phase again (a new SITL: its clock starts afresh)."""
        self.next_usec = {mid: self.phase_usec[mid] % abs(self.interval_us[mid]) for mid in DEFAULT_HZ}

    # -- configuration -------------------------------------------------------------------------
    def set_interval(self, msg_id, interval):
        if not (math.isfinite(msg_id) and math.isfinite(interval)):
            return False, "set interval: params must be numbers"
        mid = int(msg_id)
        if mid not in DEFAULT_HZ:
            return False, f"set interval: message {mid} is not streamed"
        if interval == -1:
            self.interval_us[mid] = -1
        elif interval == 0:
            self.interval_us[mid] = int(1e6 / DEFAULT_HZ[mid])
        elif interval < 10_000:
            return False, f"set interval: {interval:g} us is faster than 100 Hz"
        elif interval > MAX_INTERVAL_US:
            return False, f"set interval: {interval:g} us is longer than MESSAGE_INTERVAL can say ({MAX_INTERVAL_US} us)"
        else:
            self.interval_us[mid] = int(interval)
        self.next_usec[mid] = 0
        return True, ""

    def get_interval(self, msg_id):
        mid = int(msg_id) if math.isfinite(msg_id) else -1
        if mid not in self.interval_us:
            return False, 0
        return True, self.interval_us[mid]

    def send_once(self, msg_id, addr=None):
        mid = int(msg_id) if math.isfinite(msg_id) else -1
        build = self.builders.get(mid)
        if build is None:
            return False, f"request message: {mid} not available"
        msg = build()
        if msg is None:
            return False, f"request message: {mid} not available yet"
        self.link.send(msg, addr)
        return True, ""

    # -- scheduling ----------------------------------------------------------------------------
    def stream(self, time_usec: int) -> None:
        """Send every stream that is due at simulation time ``time_usec``: the messages of one
        step go out together, one datagram per ground station up to :data:`DATAGRAM_BYTES` -- a
        system call per step instead of one per message."""
        due = []
        nxt = self.next_usec
        for mid, interval in self.interval_us.items():
            if interval < 0 or time_usec < nxt[mid]:
                continue
            # the next time of this stream's phase (t = phase mod interval) after this one
            phase = self.phase_usec[mid] % interval
            nxt[mid] = time_usec + interval - (time_usec - phase) % interval
            msg = self.builders[mid]()
            if msg is not None:
                due.append(msg)
        self.link.send_many(due, max_bytes=DATAGRAM_BYTES)

    # -- messages ------------------------------------------------------------------------------
    def heartbeat(self):
        c = self.core
        status = S.MAV_STATE_ACTIVE if c.armed else S.MAV_STATE_STANDBY
        if c.armed:
            # flying on what a named fault left: CRITICAL; gliding to a forced landing: EMERGENCY
            status = {"degraded": S.MAV_STATE_CRITICAL, "emergency": S.MAV_STATE_EMERGENCY}.get(c.reactions.state, status)
        return self.link.mav.heartbeat_encode(S.MAV_TYPE_FIXED_WING, self.autopilot_type,
                                              modes.base_mode(c.armed), modes.custom_mode(c.mode), status)

    def protocol_version(self):
        """MAVLink 2 spoken (version 200, 1.0 understood): QGroundControl asks for this at connect
        and drops to MAVLink 1 for the session when it is refused."""
        return self.link.mav.protocol_version_encode(200, 100, 200, b"\0" * 8, b"\0" * 8)

    def autopilot_version(self):
        sysid = self.link.mav.srcSystem
        uid2 = list(b"zagi-autopilot") + [0, 0, 0, sysid & 0xFF]
        return self.link.mav.autopilot_version_encode(CAPABILITIES, PX4_INTERFACE_VERSION, OWN_VERSION, 0, 0,
                                                      b"zagi0.2\0", b"\0" * 8, b"\0" * 8, VENDOR_ID, PRODUCT_ID,
                                                      UID_BASE + sysid, uid2)

    def sys_status(self):
        n = self.core.nav
        present = 0
        health = 0
        for name, bit in SENSOR_BITS.items():
            present |= bit
            if n.sensor_ok(name) and not self.sensors_lost:
                health |= bit
        present |= CONTROL_BITS
        if self.core.armed:
            health |= CONTROL_BITS
            if self.core.estimator.status.verdict == "actuator":
                # the RAKF holds an actuator (an elevon, the motor) faulty
                health &= ~S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        enabled = present if self.core.armed else present & ~CONTROL_BITS
        health |= ~enabled & present & CONTROL_BITS
        # the pre-arm check, as PX4 reports it: MAVSDK's health.is_armable reads this bit
        present |= S.MAV_SYS_STATUS_PREARM_CHECK
        enabled |= S.MAV_SYS_STATUS_PREARM_CHECK
        if self.core.arming_check()[0]:
            health |= S.MAV_SYS_STATUS_PREARM_CHECK
        if self.core.fence_items:
            present |= S.MAV_SYS_STATUS_GEOFENCE
            enabled |= S.MAV_SYS_STATUS_GEOFENCE
        if self.core.fence_breach is None:
            # healthy unless breached, fence or none: MAVProxy starts from "healthy" and calls a
            # cleared bit a breach, whether or not a fence is present
            health |= S.MAV_SYS_STATUS_GEOFENCE
        b = self.core.battery
        return self.link.mav.sys_status_encode(present, enabled, health, 0, _u16(b.voltage * 1000),
                                               _i16(b.current_a * 100), int(round(b.remaining * 100)),
                                               0, 0, 0, 0, 0, 0)

    def battery_status(self):
        b = self.core.battery
        cells = [_u16(b.voltage / b.cells * 1000)] * b.cells + [65535] * (10 - b.cells)
        return self.link.mav.battery_status_encode(0, S.MAV_BATTERY_FUNCTION_ALL, S.MAV_BATTERY_TYPE_LIPO, 32767,
                                                   cells[:10], _i16(b.current_a * 100), int(b.used_mah), -1,
                                                   int(round(b.remaining * 100)))

    def attitude(self):
        n = self.core.nav
        return self.link.mav.attitude_encode(int(n.t * 1000) & 0xFFFFFFFF, n.phi, n.theta, n.psi, n.p, n.q, n.r)

    def global_position_int(self):
        n = self.core.nav
        if n.home is None:
            return None
        hdg = _u16(math.degrees(n.psi) % 360 * 100, 35999)
        return self.link.mav.global_position_int_encode(
            int(n.t * 1000) & 0xFFFFFFFF, int(round(n.lat * 1e7)), int(round(n.lon * 1e7)),
            int(round(n.alt * 1000)), int(round(n.h * 1000)), _i16(n.vn * 100), _i16(n.ve * 100),
            _i16(n.vd * 100), hdg)

    def gps_raw_int(self):
        g = self.last_gps
        if g is None:
            return self.link.mav.gps_raw_int_encode(int(self.core.nav.t * 1e6), 0, 0, 0, 0, 65535, 65535, 65535,
                                                    65535, 255)
        return self.link.mav.gps_raw_int_encode(g.time_usec, g.fix_type, g.lat, g.lon, g.alt, g.eph, g.epv,
                                                g.vel, g.cog, g.satellites_visible)

    def vfr_hud(self):
        n = self.core.nav
        heading = int(round(math.degrees(n.psi))) % 360
        return self.link.mav.vfr_hud_encode(n.airspeed, n.groundspeed, heading,
                                            _u16(self.core.surfaces.throttle * 100, 100), n.alt, -n.vd)

    def altitude(self):
        n = self.core.nav
        if n.home is None:
            return None
        return self.link.mav.altitude_encode(int(n.t * 1e6), n.alt, n.alt, -(-n.h), n.h, math.nan, math.nan)

    def home_position(self):
        home = self.core.nav.home
        if home is None:
            return None
        return self.link.mav.home_position_encode(int(round(home[0] * 1e7)), int(round(home[1] * 1e7)),
                                                  int(round(home[2] * 1000)), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                                  0.0, 0.0, 0.0, int(self.core.nav.t * 1e6))

    def extended_sys_state(self):
        c = self.core
        if c.on_ground:
            landed = S.MAV_LANDED_STATE_TAKEOFF if c.armed and c.mode == modes.Mode.TAKEOFF else S.MAV_LANDED_STATE_ON_GROUND
        elif c.mode == modes.Mode.LAND:
            landed = S.MAV_LANDED_STATE_LANDING
        else:
            landed = S.MAV_LANDED_STATE_IN_AIR
        return self.link.mav.extended_sys_state_encode(S.MAV_VTOL_STATE_UNDEFINED, landed)

    def nav_controller_output(self):
        c = self.core
        n, cmd, tgt = c.nav, c.command, c.target
        ctrl = c.controller
        dist = 0
        bearing = 0
        if tgt is not None:
            dist = _u16(math.hypot(tgt.n - n.pn, tgt.e - n.pe))
            bearing = _i16(math.degrees(math.atan2(tgt.e - n.pe, tgt.n - n.pn)))
        return self.link.mav.nav_controller_output_encode(
            math.degrees(_finite(ctrl.phi_ref)), math.degrees(_finite(ctrl.theta_ref)),
            _i16(math.degrees(cmd.chi)), bearing, dist, cmd.h - n.h, cmd.airspeed - n.airspeed, c.crosstrack)

    def wind_cov(self):
        """The wind estimate; NaN (unknown, as the spec allows) until armed: before release the
        aircraft is held with airspeed and no ground speed, which no wind explains."""
        c = self.core
        n = c.nav
        if not c.armed:
            nan = math.nan
            return self.link.mav.wind_cov_encode(int(n.t * 1e6), nan, nan, nan, nan, nan, n.alt, nan, nan)
        return self.link.mav.wind_cov_encode(int(n.t * 1e6), n.wind_n, n.wind_e, n.wind_d, 0.25, 0.1,
                                             n.alt, 0.5, 0.3)

    def _quaternion(self):
        n = self.core.nav
        return euler_to_quaternion(n.phi, n.theta, n.psi)

    def attitude_quaternion(self):
        n = self.core.nav
        q = self._quaternion()
        return self.link.mav.attitude_quaternion_encode(int(n.t * 1000) & 0xFFFFFFFF, *q, n.p, n.q, n.r)

    def local_position_ned(self):
        n = self.core.nav
        if n.home is None:
            return None
        return self.link.mav.local_position_ned_encode(int(n.t * 1000) & 0xFFFFFFFF, n.pn, n.pe, -n.h,
                                                       n.vn, n.ve, n.vd)

    def odometry(self):
        """Pose in the local NED frame about home, velocity in body axes (FRD), covariances unknown."""
        n = self.core.nav
        if n.home is None:
            return None
        e0, e1, e2, e3 = self._quaternion()
        # NED velocity to body axes: the transpose of the body->NED rotation of the quaternion
        c = ((e0 * e0 + e1 * e1 - e2 * e2 - e3 * e3, 2 * (e1 * e2 - e0 * e3), 2 * (e1 * e3 + e0 * e2)),
             (2 * (e1 * e2 + e0 * e3), e0 * e0 - e1 * e1 + e2 * e2 - e3 * e3, 2 * (e2 * e3 - e0 * e1)),
             (2 * (e1 * e3 - e0 * e2), 2 * (e2 * e3 + e0 * e1), e0 * e0 - e1 * e1 - e2 * e2 + e3 * e3))
        v = (n.vn, n.ve, n.vd)
        vb = [c[0][i] * v[0] + c[1][i] * v[1] + c[2][i] * v[2] for i in range(3)]
        unknown = [math.nan] + [0.0] * 20
        return self.link.mav.odometry_encode(int(n.t * 1e6), S.MAV_FRAME_LOCAL_NED, S.MAV_FRAME_BODY_FRD,
                                             n.pn, n.pe, -n.h, [e0, e1, e2, e3], *vb, n.p, n.q, n.r,
                                             unknown, unknown, 0, S.MAV_ESTIMATOR_TYPE_NAIVE, 0)

    def highres_imu(self):
        """The sensors of the last frame as the autopilot got them (SI; pressures in hPa)."""
        m = self.core.last_meas
        if m is None:
            return None
        fields = ((ACC_BITS if m.acc_ok else 0) | (GYRO_BITS if m.gyro_ok else 0) | (MAG_BITS if m.mag_ok else 0)
                  | (ABS_PRESSURE | TEMPERATURE if m.baro_ok else 0) | (DIFF_PRESSURE if m.diff_ok else 0))
        return self.link.mav.highres_imu_encode(int(m.t * 1e6), *m.acc, *m.gyro, *m.mag, m.pressure / 100.0,
                                                m.diff_pressure / 100.0, self.core.nav.alt, m.temperature,
                                                fields, 0)

    def scaled_pressure(self):
        m = self.core.last_meas
        if m is None or not m.baro_ok:
            return None
        return self.link.mav.scaled_pressure_encode(int(m.t * 1000) & 0xFFFFFFFF, m.pressure / 100.0,
                                                    m.diff_pressure / 100.0, int(round(m.temperature * 100)))

    def system_time(self):
        t = self.core.nav.t
        return self.link.mav.system_time_encode(int((self.epoch0 + t) * 1e6), int(t * 1000) & 0xFFFFFFFF)

    def estimator_status(self):
        n = self.core.nav
        st = self.core.estimator.status
        flags = solution_status(n, st)
        return self.link.mav.estimator_status_encode(
            int(n.t * 1e6), flags, st.vel_ratio, st.gps_ratio, 0.0, st.heading_ratio, 0.0, st.tas_ratio,
            st.pos_horiz_accuracy, st.pos_vert_accuracy)

    def mission_current(self):
        c = self.core
        total = len(c.executor.items)
        seq = c.executor.current if total else 0
        mission_mode = 1 if c.mode == modes.Mode.MISSION else 0
        return self.link.mav.mission_current_encode(seq, total, c.mission_state(), mission_mode)
