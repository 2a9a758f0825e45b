"""Test helper: the real zagi-autopilot (and zagi-sitl) processes on loopback, and a client."""

import subprocess
import sys

from groundstation.client import GcsClient

HOME = "47.397742,8.545594,488"


class Stack:
    def __init__(self, instance, run_dir, sitl=True, sitl_args=(), ap_args=()):
        self.instance = instance
        self.client = GcsClient(instance)           # listen on the API port first
        self.log_path = run_dir / "autopilot.log"
        self._log = open(self.log_path, "w")
        self.ap = subprocess.Popen([sys.executable, "-m", "autopilot.cli", "--instance", str(instance),
                                    "--run-dir", str(run_dir), "--home", HOME, *map(str, ap_args)],
                                   stdout=self._log, stderr=subprocess.STDOUT)
        self.sitl = None
        if sitl:
            self.start_sitl(*sitl_args)
        self.client.wait_heartbeat(20)

    def start_sitl(self, *args):
        self.sitl = subprocess.Popen([sys.executable, "-m", "sitl.cli", "run", "--instance", str(self.instance),
                                      "--home", HOME, *map(str, args)],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def stop_sitl(self):
        if self.sitl and self.sitl.poll() is None:
            self.sitl.terminate()
            self.sitl.wait(10)

    def close(self):
        self.client.close()
        for p in (self.sitl, self.ap):
            if p is not None and p.poll() is None:
                p.terminate()
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        self._log.close()

    def log(self) -> str:
        return self.log_path.read_text()

    def wait_position(self, timeout=20):
        return self.client.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT", timeout, "a position")
