"""The SITL's side of the HIL link (shared/DESIGN.md): sensors out, actuator commands in.

Each sensor period the SITL sends one UDP datagram to the autopilot holding HIL_SENSOR
(``id`` 0, common.xml units, ``time_usec`` = simulation time, honest ``fields_updated``),
ZAGI_AIR_DATA and ZAGI_ATTITUDE_UNIT, and HIL_GPS when a GPS fix is due (5 Hz). The autopilot
answers each HIL_SENSOR with a HIL_ACTUATOR_CONTROLS carrying the same ``time_usec``.

Waiting for that answer busy-polls a non-blocking socket for a short while before it sleeps in
``select``: on loopback the scheduler's wake-up from a blocking receive costs more than the
whole simulation step (NOTES.md, "Speed facts").
"""

from __future__ import annotations

import math
import time

from contract.dialect import zagi
from contract.endpoint import MavEndpoint, WaitPolicy
from contract.modes import MAV_MODE_FLAG_SAFETY_ARMED
from contract.ports import SITL_COMPID, SITL_SYSID
from contract.signing import LINK_ID_HIL

from .sensors import SensorFrame


class LinkStats:
    """Counters of what arrived and what was dropped, for the exit summary and STATUSTEXT."""

    def __init__(self):
        self.sent = 0
        self.replies = 0
        self.stale = 0          # HIL_ACTUATOR_CONTROLS for another time_usec
        self.bad = 0            # malformed, truncated or non-MAVLink datagrams / bad CRC
        self.foreign = 0        # valid MAVLink that is not for us (other message, other dialect)
        self.rejected = 0       # HIL_ACTUATOR_CONTROLS with NaN or infinite controls
        self.resent = 0
        self.unsigned = 0       # replies without a valid signature while signing is on

    def as_dict(self) -> dict:
        return dict(vars(self))


def sensor_fields(frame: SensorFrame) -> list:
    """The messages of one sensor frame as ``(class, arguments)`` -- HIL_SENSOR, air data,
    attitude, maybe HIL_GPS -- written once for :func:`sensor_messages` and :meth:`HilLink.send_frame`."""
    out = [(zagi.MAVLink_hil_sensor_message, (
        frame.time_usec, frame.acc[0], frame.acc[1], frame.acc[2],
        frame.gyro[0], frame.gyro[1], frame.gyro[2], frame.mag[0], frame.mag[1], frame.mag[2],
        frame.abs_pressure_hpa, frame.diff_pressure_hpa, frame.pressure_alt, frame.temperature_c,
        frame.fields_updated, 0)),
        (zagi.MAVLink_zagi_air_data_message, (frame.time_usec, frame.aoa, frame.aos, frame.tas, frame.airdata_valid))]
    att = frame.attitude
    out.append((zagi.MAVLink_zagi_attitude_unit_message, (frame.time_usec, att[0], att[1], att[2],
                                                          frame.attitude_valid)))
    g = frame.gps
    if g is not None:
        out.append((zagi.MAVLink_hil_gps_message, (
            frame.time_usec, g["fix_type"], int(round(g["lat"] * 1e7)), int(round(g["lon"] * 1e7)),
            int(round(g["alt"] * 1000)), g["eph"], g["epv"], _clamp_u16(g["vel"] * 100),
            _clamp_i16(g["vn"] * 100), _clamp_i16(g["ve"] * 100), _clamp_i16(g["vd"] * 100),
            _clamp_u16(g["cog"] * 100, 35999), g["satellites"], 0, 0)))
    return out


def sensor_messages(mav, frame: SensorFrame) -> list:
    """The MAVLink messages of one sensor frame (HIL_SENSOR, air data, attitude, maybe HIL_GPS)."""
    return [cls(*args) for cls, args in sensor_fields(frame)]


def _clamp_u16(v, hi=65534):
    return max(0, min(hi, int(round(v))))


def _clamp_i16(v):
    return max(-32767, min(32767, int(round(v))))


class HilLink:
    """The HIL endpoint towards the autopilot's HIL port; packs frames and waits for lockstep replies."""

    def __init__(self, autopilot_addr: tuple[str, int], signing_key: bytes | None = None,
                 system: int = SITL_SYSID):
        self.addr = autopilot_addr
        self.policy = WaitPolicy()
        self.link = MavEndpoint(system, SITL_COMPID, bind=(autopilot_addr[0], 0), connect=autopilot_addr,
                                records=True)
        self.link.set_signing(signing_key, link_id=LINK_ID_HIL)   # frames signed, unsigned replies not flown
        self.mav = self.link.mav
        self.stats = LinkStats()
        self.last_datagram = b""
        self.last_controls: tuple | None = None    # (controls[0:4], armed) of the last valid reply

    def close(self):
        self.link.close()

    def send_frame(self, frame: SensorFrame) -> bytes:
        """Pack and send one frame as a single datagram; returns the bytes sent."""
        pack = self.link.pack_args
        data = b"".join(pack(cls, args) for cls, args in sensor_fields(frame))
        self.last_datagram = data
        self._send(data)
        return data

    def resend(self):
        self.stats.resent += 1
        self._send(self.last_datagram)

    def _send(self, data: bytes):
        if self.link.send_bytes(data):  # False while the autopilot is not there yet: keep going
            self.stats.sent += 1

    def poll(self, want_usec: int | None) -> bool:
        """Read every waiting datagram; True if a reply for ``want_usec`` arrived.

        Every HIL_ACTUATOR_CONTROLS with finite controls updates :attr:`last_controls`
        (realtime mode uses the newest); one for another time is counted stale in lockstep.
        """
        got = False
        st = self.stats
        for m, addr in self.link.receive():
            if addr != self.addr:            # only the autopilot's port commands the aircraft
                st.foreign += 1
                continue
            if m.get_msgId() != zagi.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS:
                st.foreign += 1
                continue
            controls = tuple(m.controls[:4])
            if not all(math.isfinite(c) for c in controls):
                st.rejected += 1
                if want_usec is not None and m.time_usec == want_usec:
                    got = True      # the reply came; the last valid command holds
                continue
            armed = bool(m.mode & MAV_MODE_FLAG_SAFETY_ARMED)
            if want_usec is None or m.time_usec == want_usec:
                self.last_controls = (controls, armed)
                st.replies += 1
                got = got or want_usec is not None
            else:
                st.stale += 1
        st.bad = self.link.bad
        if self.link.key is not None:
            self.link.take_refused()
            st.unsigned = self.link.unsigned
        return got

    def wait(self, want_usec: int, timeout: float) -> bool:
        """Wait up to ``timeout`` wall seconds for the reply carrying ``want_usec``: spin as long
        as :attr:`policy` allows, then sleep in ``select``."""
        spin = self.policy.begin()
        t0 = time.perf_counter()
        t_end = t0 + timeout
        spin_end = min(t_end, t0 + spin)
        while True:
            if self.poll(want_usec):
                self.policy.end()
                return True
            now = time.perf_counter()
            if now >= t_end:
                return False
            if now >= spin_end:
                self.link.wait(min(0.05, t_end - now))
