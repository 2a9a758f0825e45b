"""Test helpers: start the real zagi-sitl process and play the autopilot's side of the HIL link."""

import json
import socket
import subprocess
import sys

from contract.dialect import parse_datagram, zagi
from contract.endpoint import MavEndpoint
from contract.hil import HIL_ACTUATOR_LOCKSTEP_FLAG
from contract.modes import MAV_MODE_FLAG_SAFETY_ARMED
from contract.ports import GCS_COMPID, GCS_SYSID, HIL_PORT, HOST, SITL_COMPID, WORLD_PORT, port, vehicle_sysid


def start_sitl(instance, *args):
    """Start ``zagi-sitl run --instance N --json ARGS`` (stdout: the JSON summary at exit)."""
    cmd = [sys.executable, "-m", "sitl.cli", "run", "--instance", str(instance), "--json", *map(str, args)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(proc, timeout=60):
    """Wait for the SITL to exit; returns (returncode, summary dict or None, stderr)."""
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    try:
        summary = json.loads(out) if out.strip() else None
    except json.JSONDecodeError:
        summary = None
    return proc.returncode, summary, err


class HilPeer:
    """Binds the autopilot's HIL port; receives frames, records them, answers in lockstep."""

    def __init__(self, instance):
        self.link = MavEndpoint(vehicle_sysid(instance), 1, bind=(HOST, port(HIL_PORT, instance)))
        self.tx = self.link.mav
        self.raw = []            # every datagram received, in order
        self.addr = None

    def close(self):
        self.link.close()

    def receive(self, timeout=10.0):
        """One datagram: returns its parsed messages (socket.timeout if none comes)."""
        got = self.link.receive_raw(timeout)
        if got is None:
            raise socket.timeout(f"no datagram within {timeout} s")
        data, self.addr = got
        self.raw.append(data)
        return parse_datagram(self.link.rx, data)

    def reply(self, time_usec, channels, armed=True):
        controls = list(channels) + [0.0] * (16 - len(channels))
        self.link.send(self.tx.hil_actuator_controls_encode(time_usec, controls,
                                                            MAV_MODE_FLAG_SAFETY_ARMED if armed else 0,
                                                            HIL_ACTUATOR_LOCKSTEP_FLAG), self.addr)

    def send_raw(self, data):
        self.link.send_bytes(data, self.addr)

    def step(self, channels, armed=True, timeout=10.0):
        """Receive until a HIL_SENSOR arrives, answer it; returns (sensor, all messages)."""
        msgs_all = []
        while True:
            msgs = self.receive(timeout)
            msgs_all += msgs
            sensors = [m for m in msgs if m.get_msgId() == zagi.MAVLINK_MSG_ID_HIL_SENSOR]
            if sensors:
                self.reply(sensors[0].time_usec, channels, armed)
                return sensors[0], msgs_all


class WorldClient:
    """A ground-station-like peer of the SITL's world endpoint that keeps every message."""

    def __init__(self, instance):
        self.addr = (HOST, port(WORLD_PORT, instance))
        self.system = vehicle_sysid(instance)
        self.link = MavEndpoint(GCS_SYSID, GCS_COMPID, connect=self.addr)
        self.mav = self.link.mav
        self.messages = []

    def close(self):
        self.link.close()

    def send(self, msg):
        self.link.send(msg)

    def send_raw(self, data):
        self.link.send_bytes(data)

    def heartbeat(self):
        """Subscribe: the world endpoint streams to a peer once it has written twice (a one-shot
        sender gets answers, not the truth), as a client that keeps a 1 Hz heartbeat soon has."""
        for _ in range(2):
            self.send(self.mav.heartbeat_encode(zagi.MAV_TYPE_GCS, zagi.MAV_AUTOPILOT_INVALID, 0, 0, 0))

    def inject(self, unit, ftype, instance=0, mask=0.0, p5=0.0, p6=0.0, p7=0.0, target=None):
        target = target or (self.system, SITL_COMPID)
        self.send(self.mav.command_long_encode(target[0], target[1], zagi.MAV_CMD_INJECT_FAILURE, 0, unit, ftype,
                                               instance, mask, p5, p6, p7))

    def poll(self):
        got = [m for m, _ in self.link.receive()]
        self.messages += got
        return got

    def of_type(self, name):
        return [m for m in self.messages if m.get_type() == name]
