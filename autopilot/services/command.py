"""The command protocol: a COMMAND_ACK for every COMMAND_LONG and COMMAND_INT addressed to us.

Supported: COMPONENT_ARM_DISARM (400), DO_SET_MODE (176, PX4 encoding), MISSION_START (300),
NAV_RETURN_TO_LAUNCH (20), NAV_LOITER_UNLIM (17, hold), NAV_TAKEOFF (22, param7 altitude AMSL),
NAV_LAND (21, Land mode), DO_LAND_START (189), DO_REPOSITION (192; without a position: pause, or
change altitude), DO_ORBIT (34, param7 AMSL in every frame, as PX4), DO_CHANGE_SPEED (178), DO_SET_HOME (179), DO_SET_MISSION_CURRENT (224), SET_MESSAGE_INTERVAL
(511), GET_MESSAGE_INTERVAL (510), REQUEST_MESSAGE (512), REQUEST_AUTOPILOT_CAPABILITIES (520).
Anything else: UNSUPPORTED. Refusals are DENIED with a STATUSTEXT that says why.
"""

from __future__ import annotations

import math

from contract import modes
from contract.dialect import zagi
from contract.modes import Mode
from contract.severity import SEV_INFO, SEV_WARNING

INT32_MAX = 2 ** 31 - 1
ACCEPTED, DENIED, UNSUPPORTED, FAILED = (zagi.MAV_RESULT_ACCEPTED, zagi.MAV_RESULT_DENIED,
                                         zagi.MAV_RESULT_UNSUPPORTED, zagi.MAV_RESULT_FAILED)


class CommandService:
    def __init__(self, link, core, telemetry, log=print):
        self.link = link
        self.core = core
        self.telemetry = telemetry
        self.log = log

    def handle(self, m, addr) -> bool:
        kind = m.get_type()
        if kind not in ("COMMAND_LONG", "COMMAND_INT"):
            if kind == "SET_MODE":                 # the message form (no ACK exists for it): say why
                if m.target_system not in (0, self.link.mav.srcSystem):
                    return True
                mode = modes.decode(m.custom_mode)
                if mode is None:
                    self.link.statustext(SEV_WARNING, modes.refusal((m.custom_mode >> 16) & 0xFF,
                                                                     (m.custom_mode >> 24) & 0xFF), addr)
                    return True
                ok, why = self.core.set_mode(mode)
                if not ok:
                    self.link.statustext(SEV_WARNING, why, addr)
                return True
            return False
        if m.target_system not in (0, self.link.mav.srcSystem) or m.target_component not in (0, 1):
            return True                          # for another system: not ours to answer
        is_int = kind == "COMMAND_INT"
        params = [m.param1, m.param2, m.param3, m.param4]
        if is_int:
            # x, y 0 or INT32_MAX: "not given" (mavlink.io, COMMAND_INT), like NaN in COMMAND_LONG
            params += [m.x * 1e-7 if m.x not in (0, INT32_MAX) else math.nan,
                       m.y * 1e-7 if m.y not in (0, INT32_MAX) else math.nan, m.z]
        else:
            params += [m.param5, m.param6, m.param7]
        try:
            result, why = self.dispatch(m.command, params, is_int, getattr(m, "frame", None), addr)
        except Exception as exc:                 # a bug must not take the link down
            result, why = FAILED, f"command {m.command} failed: {exc}"
        self.link.send(self.link.mav.command_ack_encode(m.command, result, 0, 0, m.get_srcSystem(),
                                                        m.get_srcComponent()), addr)
        if why:
            self.link.statustext(SEV_WARNING if result != ACCEPTED else SEV_INFO, why, addr)
        return True

    def _relative_alt(self, alt, is_int, frame) -> float | None:
        """An altitude of a command as height above home: AMSL (MAV_FRAME_GLOBAL, and every
        COMMAND_LONG) or relative (COMMAND_INT in a relative frame); None for NaN or no home.
        ``frame=None`` reads it as AMSL whatever the message's frame (DO_ORBIT, below)."""
        home = self.core.nav.home
        if not math.isfinite(alt) or home is None:
            return None
        relative = is_int and frame in (zagi.MAV_FRAME_GLOBAL_RELATIVE_ALT, zagi.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
        return alt if relative else alt - home[2]

    #: the commands whose param7 is an altitude (NaN: unchanged; an infinity is refused, not read
    #: as NaN -- a fuzzer's -inf orbit was flown at the height the aircraft had)
    ALTITUDE_PARAM7 = (zagi.MAV_CMD_NAV_TAKEOFF, zagi.MAV_CMD_NAV_LAND, zagi.MAV_CMD_DO_REPOSITION,
                       zagi.MAV_CMD_DO_ORBIT)

    def dispatch(self, cmd, p, is_int, frame, addr):
        core = self.core
        if cmd in self.ALTITUDE_PARAM7 and math.isinf(p[6]):
            return DENIED, f"command {cmd}: param7 must be an altitude in m (NaN: unchanged), got {p[6]:g}"
        if cmd == zagi.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0):
                return DENIED, f"arm/disarm: param1 must be 0 or 1, got {p[0]:g}"
            ok, why = core.arm(p[0] == 1.0, force=p[1] == modes.FORCE_ARM_DISARM)
            return (ACCEPTED if ok else DENIED), why
        if cmd == zagi.MAV_CMD_DO_SET_MODE:
            if not all(math.isfinite(v) for v in p[:3]):
                return DENIED, "set mode: params 1-3 must be numbers"
            if not int(p[0]) & modes.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return DENIED, "set mode: only custom modes (base mode flag 1)"
            mode = modes.from_set_mode(p[1], p[2])
            if mode is None:
                return DENIED, modes.refusal(p[1], p[2])
            ok, why = core.set_mode(mode)
            return (ACCEPTED if ok else DENIED), why
        if cmd == zagi.MAV_CMD_MISSION_START:
            if not core.executor.items:
                return DENIED, "mission start refused: no mission uploaded"
            first = int(p[0]) if math.isfinite(p[0]) else 0
            if first:
                ok, why = core.set_current(first)
                if not ok:
                    return DENIED, why
            ok, why = core.set_mode(Mode.MISSION)
            return (ACCEPTED if ok else DENIED), why
        if cmd == zagi.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            ok, why = core.set_mode(Mode.RTL)
            return (ACCEPTED if ok else DENIED), why
        if cmd == zagi.MAV_CMD_NAV_LOITER_UNLIM:
            ok, why = core.set_mode(Mode.HOLD)
            return (ACCEPTED if ok else DENIED), why
        if cmd == zagi.MAV_CMD_NAV_TAKEOFF:
            # PX4 (and QGC's PX4 plugin) put the takeoff altitude, AMSL, in param7; NaN: MIS_TAKEOFF_ALT
            rel = self._relative_alt(p[6], is_int, frame)
            ok, why = core.takeoff(rel)
            return (ACCEPTED if ok else DENIED), why
        if cmd == zagi.MAV_CMD_NAV_LAND:
            # the glide is straight ahead (the Zagi lands where its glide ends): a position given
            # is not flown to, but one that is no position is refused, not obeyed
            if not ((math.isnan(p[4]) or -90 <= p[4] <= 90) and (math.isnan(p[5]) or -180 <= p[5] <= 180)):
                return DENIED, "land: latitude/longitude out of range (NaN: here)"
            ok, why = core.set_mode(Mode.LAND)       # what PX4 does with it: Land mode
            return (ACCEPTED if ok else DENIED), why
        if cmd == zagi.MAV_CMD_DO_LAND_START:
            ok, why = core.land_start()
            return (ACCEPTED if ok else DENIED), why
        if cmd == zagi.MAV_CMD_DO_REPOSITION:
            lat, lon, alt = p[4], p[5], p[6]
            rel = self._relative_alt(alt, is_int, frame)
            if math.isnan(lat) and math.isnan(lon):
                # no position: QGC's PX4 "pause" (everything NaN) and "change altitude" (only z)
                ok, why = core.pause() if rel is None else core.change_altitude(rel)
                return (ACCEPTED if ok else DENIED), why
            if not (math.isfinite(lat) and math.isfinite(lon)):
                return DENIED, "reposition: latitude and longitude required (or both NaN to hold here)"
            ok, why = core.reposition(lat, lon, rel)
            return (ACCEPTED if ok else DENIED), why
        if cmd == zagi.MAV_CMD_DO_ORBIT:
            radius = p[0] if math.isfinite(p[0]) and p[0] != 0 else None
            if math.isinf(p[4]) or math.isinf(p[5]):
                return DENIED, "orbit: centre latitude/longitude must be numbers (NaN: here)"
            # param7 is AMSL in every frame, as PX4 reads it: MAVSDK's do_orbit puts its
            # absolute_altitude_m there in a COMMAND_INT of frame GLOBAL_RELATIVE_ALT
            ok, why = core.orbit(p[4], p[5], self._relative_alt(p[6], is_int, None), radius)
            return (ACCEPTED if ok else DENIED), why
        if cmd == zagi.MAV_CMD_DO_CHANGE_SPEED:
            if p[1] == -1:                       # -1: speed unchanged (mavlink.io)
                return ACCEPTED, ""
            if not math.isfinite(p[1]) or p[1] <= 0:
                return DENIED, "change speed: param2 must be a speed in m/s"
            ok, why = core.change_speed(p[1])    # airspeed or ground speed (param1): flown as airspeed
            return (ACCEPTED if ok else DENIED), why
        if cmd == zagi.MAV_CMD_DO_SET_HOME:
            if p[0] == 1:
                n = core.nav
                ok, why = core.set_home(n.lat, n.lon, n.alt - n.h) if n.home else (False, "no position yet")
            else:
                ok, why = core.set_home(p[4], p[5], p[6], force=p[1] == modes.FORCE_ARM_DISARM)
            return (ACCEPTED if ok else DENIED), why
        if cmd == zagi.MAV_CMD_DO_SET_MISSION_CURRENT:
            ok, why = core.set_current(int(p[0]) if math.isfinite(p[0]) else -1)
            self.link.send_mission_current()
            return (ACCEPTED if ok else DENIED), why
        if cmd == zagi.MAV_CMD_SET_MESSAGE_INTERVAL:
            ok, why = self.telemetry.set_interval(p[0], p[1])
            return (ACCEPTED if ok else DENIED), why
        if cmd == zagi.MAV_CMD_GET_MESSAGE_INTERVAL:
            ok, interval = self.telemetry.get_interval(p[0])
            if not ok:
                return DENIED, f"get interval: message {p[0]:g} not streamed"
            self.link.send(self.link.mav.message_interval_encode(int(p[0]), interval), addr)
            return ACCEPTED, ""
        if cmd == zagi.MAV_CMD_REQUEST_MESSAGE:
            ok, why = self.telemetry.send_once(p[0], addr)
            # a message this autopilot simply does not have is refused quietly (the ACK says it):
            # ground stations probe several at connect, and a warning for each is noise
            return (ACCEPTED if ok else DENIED), ""
        if cmd == zagi.MAV_CMD_REQUEST_PROTOCOL_VERSION:
            self.telemetry.send_once(zagi.MAVLINK_MSG_ID_PROTOCOL_VERSION, addr)
            return ACCEPTED, ""
        if cmd == zagi.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.telemetry.send_once(zagi.MAVLINK_MSG_ID_AUTOPILOT_VERSION, addr)
            return ACCEPTED, ""
        return UNSUPPORTED, ""
