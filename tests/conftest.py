import os
import socket
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# pytest -n 2 runs stacks beside stacks on two cores: no busy-polling (see sitl/hil_link.py)
os.environ.setdefault("ZAGI_SPIN_S", "0")
sys.path.insert(0, str(ROOT / "tests"))


def pytest_configure(config):
    """Compile the project's bytecode and numba's kernels once, here in the controller, before the
    xdist workers and the processes they start.

    The suite starts several hundred processes (stacks, batch flights, scripts), each importing the
    packages from this checkout. Where ``PYTHONDONTWRITEBYTECODE`` is set, Python writes no
    ``__pycache__`` on import, and each of them would compile every module again (the generated
    dialect alone, 25,000 lines, takes 0.4 s): ``compileall`` writes the bytecode whatever the
    variable says, and every process then loads it. numba's kernels would likewise compile in
    every process at once on a fresh clone (zagi_airframe/jit.py; the cache is written next to
    the sources)."""
    if hasattr(config, "workerinput"):
        return
    import compileall
    for package in sorted(p for p in ROOT.iterdir() if (p / "__init__.py").exists()):
        compileall.compile_dir(str(package), quiet=1)
    from groundstation.stack import compile_kernels
    compile_kernels()


def _free(port: int) -> bool:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


@pytest.fixture
def instance():
    """A port instance (``--instance N``) whose ports are free, claimed with a lock file per
    instance shared by every xdist worker. The port plan (contract/ports.py) has no collisions;
    tests claim multiples of 7 so that N+1 and N+2 stay free for ``zagi-run --count 3``."""
    from groundstation.campaign import claim_instance
    try:
        n, lock = claim_instance(7)
    except RuntimeError:
        pytest.skip("no free port instance on loopback")
    yield n
    lock.unlink(missing_ok=True)

