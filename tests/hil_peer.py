"""Test helpers: start the real zagi-sitl process and play the autopilot's side of the HIL link."""

import json
import socket
import subprocess
import sys

from contract.channels import HIL_ACTUATOR_LOCKSTEP_FLAG, MAV_MODE_FLAG_SAFETY_ARMED
from contract.dialect import new_mavlink, zagi
from contract.ports import HIL_PORT, WORLD_PORT, port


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
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port(HIL_PORT, instance)))
        self.sock.settimeout(10.0)
        self.rx = new_mavlink(1, 1)
        self.tx = new_mavlink(1, 1)
        self.raw = []            # every datagram received, in order
        self.addr = None

    def close(self):
        self.sock.close()

    def receive(self, timeout=10.0):
        """One datagram: returns its parsed messages."""
        self.sock.settimeout(timeout)
        data, self.addr = self.sock.recvfrom(65535)
        self.raw.append(data)
        return self.rx.parse_buffer(data) or []

    def reply(self, time_usec, channels, armed=True):
        controls = list(channels) + [0.0] * (16 - len(channels))
        m = self.tx.hil_actuator_controls_encode(time_usec, controls,
                                                 MAV_MODE_FLAG_SAFETY_ARMED if armed else 0,
                                                 HIL_ACTUATOR_LOCKSTEP_FLAG)
        self.sock.sendto(m.pack(self.tx), self.addr)

    def send_raw(self, data):
        self.sock.sendto(data, self.addr)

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
    """A ground-station-like peer of the SITL's world endpoint."""

    def __init__(self, instance):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.addr = ("127.0.0.1", port(WORLD_PORT, instance))
        self.mav = new_mavlink(255, 190)
        self.rx = new_mavlink(255, 190)
        self.messages = []

    def close(self):
        self.sock.close()

    def send(self, msg):
        self.sock.sendto(msg.pack(self.mav), self.addr)

    def heartbeat(self):
        self.send(self.mav.heartbeat_encode(zagi.MAV_TYPE_GCS, zagi.MAV_AUTOPILOT_INVALID, 0, 0, 0))

    def inject(self, unit, ftype, instance=0, mask=0.0, p5=0.0, p6=0.0, p7=0.0, target=(1, 200)):
        self.send(self.mav.command_long_encode(target[0], target[1], 420, 0, unit, ftype, instance,
                                               mask, p5, p6, p7))

    def poll(self):
        got = []
        while True:
            try:
                data = self.sock.recv(65535)
            except BlockingIOError:
                break
            got += self.rx.parse_buffer(data) or []
        self.messages += got
        return got

    def of_type(self, name):
        return [m for m in self.messages if m.get_type() == name]
