"""Test helper: the real zagi-autopilot (and zagi-sitl) processes on loopback, and a client."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.client import GcsClient
from groundstation.stack import wait_started

HOME = "47.397742,8.545594,488"


class Stack:
    def __init__(self, instance, run_dir, sitl=True, sitl_args=(), ap_args=()):
        self.instance = instance
        self.client = GcsClient(instance)           # listen on the API port first
        self.log_path = run_dir / "autopilot.log"
        self._log = open(self.log_path, "w")
        self.ap_cmd = [sys.executable, "-m", "autopilot.cli", "--instance", str(instance),
                       "--run-dir", str(run_dir), "--home", HOME, *map(str, ap_args)]
        self.ap = subprocess.Popen(self.ap_cmd, stdout=self._log, stderr=subprocess.STDOUT)
        self.sitl = None
        if sitl:
            self.start_sitl(*sitl_args)
        self.wait_started()

    def wait_started(self):
        """The autopilot's first HEARTBEAT, waited for while its process lives."""
        return wait_started(self.client, lambda: [] if self.ap.poll() is None else ["autopilot"],
                            self.log_path.parent)

    def start_sitl(self, *args):
        self.sitl = subprocess.Popen([sys.executable, "-m", "sitl.cli", "run", "--instance", str(self.instance),
                                      "--home", HOME, *map(str, args)],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def kill_autopilot(self):
        """SIGKILL the autopilot (no clean-up of any kind) and start it again with the same flags."""
        self.ap.kill()
        self.ap.wait(10)
        self.ap = subprocess.Popen(self.ap_cmd, stdout=self._log, stderr=subprocess.STDOUT)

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


def external_program(name: str, hint: str) -> str:
    """The path of a real program a test needs: on PATH, or beside this Python (the virtual
    environment's bin, also when it is not activated). Missing, it fails the test in CI (``CI``
    set, as ``.ci/run`` sets it) with the install hint, and skips it only in a developer's partial
    environment."""
    found = shutil.which(name) or shutil.which(name, path=str(Path(sys.executable).parent))
    if found is None:
        (pytest.fail if os.environ.get("CI") else pytest.skip)(f"{name} not found: {hint}")
    return found
