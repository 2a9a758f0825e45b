import os
import socket
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# pytest -n 2 runs stacks beside stacks on two cores: no busy-polling (see sitl/hil_link.py)
os.environ.setdefault("ZAGI_SPIN_S", "0")
sys.path.insert(0, str(ROOT / "tests"))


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
    """A port instance (``--instance N``) whose ports are free and cannot collide with another
    test's or campaign's: DESIGN.md's plan puts instance N's API port on instance N-1's QGC port
    and N+5/N+6 on N's world port, so tests claim multiples of 7 (differences never 1, 5 or 6)
    with a lock file per instance, shared by every xdist worker."""
    from groundstation.campaign import claim_instance
    try:
        n, lock = claim_instance(7)
    except RuntimeError:
        pytest.skip("no free port instance on loopback")
    yield n
    lock.unlink(missing_ok=True)
