"""Start and stop a SITL and an autopilot process as one stack (like ArduPilot's sim_vehicle.py).

``zagi-run``, the scenario runner and campaigns use it. Each process writes its log into the run
folder; :meth:`Stack.stop` ends both (SIGTERM, then SIGKILL after 5 s).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from contract.cmdline import option
from contract.geodesy import DEFAULT_HOME


@dataclass
class StackOptions:
    """What the two processes are started with (the flags of ``zagi-sitl run`` and ``zagi-autopilot``)."""
    instance: int = 0
    seed: int = 0
    airframe: str = "book"
    model: str | None = None        # the autopilot's airframe model (--model); None: the airframe flown
    sensors: str = "default"
    wind: tuple = (0.0, 0.0, 0.0)
    turbulence: str = "none"
    start: str = "air"
    home: tuple = DEFAULT_HOME
    faults: Path | None = None
    params: Path | None = None
    realtime: bool = False
    speedup: float = 1.0
    hold: bool = False
    autopilot_type: str = "px4"
    signing_key: Path | None = None     # MAVLink 2 signing key file for both processes (--signing-key)
    state: Path | None = None           # the autopilot's state folder (--state): mission, home, the flight
    truth: Path | None = None           # the SITL writes the ground truth here (--truth: truth.csv)
    extra_sitl: list = field(default_factory=list)
    extra_autopilot: list = field(default_factory=list)

    def sitl_command(self) -> list[str]:
        # vectors as --opt=VALUE: a negative first number must not read as an option (contract.cmdline)
        cmd = [sys.executable, "-m", "sitl.cli", "run", "--instance", str(self.instance), "--seed", str(self.seed),
               "--airframe", str(self.airframe), "--sensors", str(self.sensors),
               option("--wind", self.wind), "--turbulence", self.turbulence,
               "--start", self.start, option("--home", self.home)]
        if self.faults:
            cmd += ["--faults", str(self.faults)]
        if self.realtime:
            cmd += ["--realtime", "--speedup", str(self.speedup)]
        if self.hold:
            cmd += ["--hold"]
        if self.truth:
            cmd += ["--truth", str(self.truth)]
        if self.signing_key:
            cmd += ["--signing-key", str(self.signing_key)]
        return cmd + list(self.extra_sitl)

    def autopilot_command(self, run_dir: Path) -> list[str]:
        cmd = [sys.executable, "-m", "autopilot.cli", "--instance", str(self.instance), "--run-dir", str(run_dir),
               option("--home", self.home), "--autopilot-type", self.autopilot_type,
               "--model", str(self.model or self.airframe)]
        if self.params:
            cmd += ["--params", str(self.params)]
        if self.signing_key:
            cmd += ["--signing-key", str(self.signing_key)]
        if self.state:
            cmd += ["--state", str(self.state)]
        return cmd + list(self.extra_autopilot)


_KERNELS_READY = False
#: how long a stack's processes may take to come up (Python's imports, numba's cache) before its
#: first HEARTBEAT is given up on: a second on an idle machine, but a loaded two-core machine
#: starting three stacks at once took more than 15 s (``zagi-run --count 3`` in the test suite)
STARTUP_TIMEOUT = 60.0
#: the second half of the kernels, compiled by a helper process (:func:`compile_kernels`)
_HALF_ONE = "from sitl import World; from autopilot import warm_up_kernels; warm_up_kernels(World().af, part=1)"


def wait_started(client, dead, logs, timeout: float = STARTUP_TIMEOUT):
    """Wait for the autopilot's first HEARTBEAT on ``client`` while ``dead()`` (the names of the
    stack's processes that have exited) is empty: :class:`LinkError` as soon as one has exited,
    or after ``timeout`` s; ``logs`` is where their logs are, for the message."""
    from .client import LinkError
    t_end = time.monotonic() + timeout
    while True:
        gone = dead()
        if gone:
            raise LinkError(f"{' and '.join(gone)} exited before the autopilot's first HEARTBEAT; "
                            f"see the logs in {logs}")
        left = t_end - time.monotonic()
        if left <= 0:
            raise LinkError(f"timed out after {timeout:g} s waiting for the autopilot's HEARTBEAT; "
                            f"see the logs in {logs}")
        try:
            return client.wait_heartbeat(min(1.0, left))
        except LinkError:
            continue


def compile_kernels(say=None) -> float:
    """Load numba's compiled kernels of both processes here first, once per process (the first
    time on a machine this compiles them, about half a minute, and caches them next to the
    sources): then the processes of a stack start in a second and do not stall mid-flight, and
    no heartbeat wait runs out. Returns the seconds it took."""
    global _KERNELS_READY
    if _KERNELS_READY:
        return 0.0
    from zagi_airframe import jit
    if not jit.ENABLED:
        _KERNELS_READY = True
        return 0.0
    from autopilot import kernels_cached, warm_up_kernels
    from sitl import World
    say = say or (lambda text: print(text, file=sys.stderr, flush=True))
    cold = not kernels_cached()
    if cold:
        say("zagi: compiling the flight kernels (numba; the first run on this machine, about half a minute, once)")
    t0 = time.monotonic()
    # cold, the kernels compile in two processes at once (numba takes 2-11 s a kernel, about a
    # minute in all on a slow two-core machine); numba writes each cache file whole
    helper = subprocess.Popen([sys.executable, "-c", _HALF_ONE]) if cold else None
    world = World(turbulence="light")                 # (the gust filters are a kernel too)
    warm_up_kernels(world.af, part=0 if cold else None)
    world.sample()                                      # frozen: the truth's Python path
    world.set_controls([0.0, 0.0, 0.0, 0.5], True)
    world.step()
    world.sample()                                      # in flight: the truth's kernel
    world.step()                                        # the compiled sub-steps and sensor frame (the
    world.sample()                                      # step before drew their noise's first blocks)
    if helper is not None:
        helper.wait()
        warm_up_kernels(world.af)                     # loads what the helper compiled (or compiles it)
    _KERNELS_READY = True
    took = time.monotonic() - t0
    if cold:
        say(f"zagi: kernels compiled in {took:.0f} s and cached")
    return took


class Stack:
    """The two processes of one instance; a context manager that always stops them."""

    def __init__(self, options: StackOptions, run_dir: Path):
        self.options = options
        self.run_dir = Path(run_dir)
        self.procs: list[tuple[subprocess.Popen, object, str]] = []

    def start_autopilot(self) -> None:
        compile_kernels()
        self._popen("autopilot", self.options.autopilot_command(self.run_dir))

    def start_sitl(self) -> None:
        self._popen("sitl", self.options.sitl_command())

    def start(self) -> "Stack":
        self.start_autopilot()
        self.start_sitl()
        return self

    def _popen(self, name, cmd):
        self.run_dir.mkdir(parents=True, exist_ok=True)
        f = open(self.run_dir / f"{name}.log", "w")
        p = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, start_new_session=True)
        self.procs.append((p, f, name))

    def dead(self) -> list[str]:
        """Names of the processes that have exited."""
        return [name for p, _, name in self.procs if p.poll() is not None]

    def wait_started(self, client, timeout: float = STARTUP_TIMEOUT):
        """Wait for the autopilot's first HEARTBEAT on ``client`` (a :class:`GcsClient`) while the
        processes live (:func:`wait_started`)."""
        return wait_started(client, self.dead, self.run_dir, timeout)

    def stop(self) -> None:
        for p, _, _ in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        t_end = time.monotonic() + 5
        for p, f, _ in self.procs:
            try:
                p.wait(max(0.1, t_end - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            f.close()
        self.procs = []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
