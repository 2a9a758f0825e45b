"""Client of the SITL's world endpoint: ground truth in, fault commands out.

Test harnesses, ``zagi-run`` and (later) ``zagi-gcs fault`` use it; the autopilot never does.
:class:`TruthRecorder` writes the ZAGI_WORLD_STATE stream as CSV for the run folder.
"""

from __future__ import annotations

import csv
import socket
import time
from pathlib import Path

from contract.dialect import new_mavlink, parse_datagram, zagi
from contract.ports import GCS_COMPID, GCS_SYSID, HOST, SITL_COMPID, SITL_SYSID, WORLD_PORT, port

TRUTH_FIELDS = ["t", "pn", "pe", "pd", "vn", "ve", "vd", "airspeed", "alpha", "beta", "wind_n", "wind_e",
                "wind_d", "elevator", "throttle", "aileron", "rudder", "state", "faults", "roll", "pitch", "yaw"]


class WorldClient:
    def __init__(self, instance: int = 0):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((HOST, 0))
        self.sock.setblocking(False)
        self.addr = (HOST, port(WORLD_PORT, instance))
        self.mav = new_mavlink(GCS_SYSID, GCS_COMPID)
        self.rx = new_mavlink(GCS_SYSID, GCS_COMPID)
        self._next_hb = 0.0
        self.attitude = None           # last HIL_STATE_QUATERNION

    def close(self):
        self.sock.close()

    def send(self, msg):
        try:
            self.sock.sendto(msg.pack(self.mav), self.addr)
        except OSError:
            pass

    def keepalive(self):
        """A HEARTBEAT at most once a second keeps the truth stream coming (peer timeout 5 s)."""
        now = time.monotonic()
        if now >= self._next_hb:
            self._next_hb = now + 1.0
            self.send(self.mav.heartbeat_encode(zagi.MAV_TYPE_GCS, zagi.MAV_AUTOPILOT_INVALID, 0, 0, 0))

    def inject(self, unit, ftype, instance=0.0, mask=0.0, kind_axis=0.0, magnitude=float("nan"), duration=0.0):
        self.send(self.mav.command_long_encode(SITL_SYSID, SITL_COMPID, 420, 0, float(unit), float(ftype),
                                               float(instance), float(mask), float(kind_axis), float(magnitude),
                                               float(duration)))

    def poll(self):
        self.keepalive()
        out = []
        while True:
            try:
                data = self.sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                return out
            for m in parse_datagram(self.rx, data):
                if m.get_msgId() == zagi.MAVLINK_MSG_ID_HIL_STATE_QUATERNION:
                    self.attitude = m
                out.append(m)


class TruthRecorder:
    """Writes every ZAGI_WORLD_STATE (with the attitude of the latest HIL_STATE_QUATERNION)."""

    def __init__(self, path: Path):
        self.f = open(path, "w", newline="")
        self.w = csv.writer(self.f)
        self.w.writerow(TRUTH_FIELDS)

    def feed(self, msgs, attitude=None) -> None:
        """Write the ZAGI_WORLD_STATE rows of ``msgs``, each with the HIL_STATE_QUATERNION sent
        just before it (the SITL sends the pair together)."""
        import math
        for m in msgs:
            if m.get_msgId() == zagi.MAVLINK_MSG_ID_HIL_STATE_QUATERNION:
                attitude = m
                continue
            if m.get_msgId() != zagi.MAVLINK_MSG_ID_ZAGI_WORLD_STATE:
                continue
            roll = pitch = yaw = math.nan
            if attitude is not None:
                q0, q1, q2, q3 = attitude.attitude_quaternion
                roll = math.atan2(2 * (q0 * q1 + q2 * q3), 1 - 2 * (q1 * q1 + q2 * q2))
                pitch = math.asin(max(-1.0, min(1.0, 2 * (q0 * q2 - q3 * q1))))
                yaw = math.atan2(2 * (q0 * q3 + q1 * q2), 1 - 2 * (q2 * q2 + q3 * q3))
            row = [m.time_usec * 1e-6, *m.position, *m.velocity, m.airspeed, m.alpha, m.beta, *m.wind,
                   *m.controls, m.state, m.fault_count, roll, pitch, yaw]
            self.w.writerow([f"{v:.6g}" if isinstance(v, float) else v for v in row])

    def close(self):
        self.f.close()
