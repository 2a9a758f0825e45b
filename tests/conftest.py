import os
import socket
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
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


_used: set = set()


@pytest.fixture
def instance():
    """A port instance (``--instance N``) whose ports are free and cannot collide with another
    test's: DESIGN.md's plan puts instance N's API port on instance N-1's QGC port and N+5/N+6 on
    N's world port, so tests use multiples of 7 (differences never 1, 5 or 6), split between
    the xdist workers."""
    from contract.ports import GCS_API_PORT, GCS_QGC_PORT, HIL_PORT, WORLD_PORT, port
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    index = int(worker[2:]) if worker[2:].isdigit() else 0
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    candidates = [7 * i for i in range(1, 15) if (i - 1) % workers == index % workers]
    for n in candidates:
        if n in _used:
            continue
        ports = [port(b, n) for b in (HIL_PORT, WORLD_PORT, GCS_QGC_PORT, GCS_API_PORT, 18570)]
        if all(_free(p) for p in ports):
            _used.add(n)
            return n
    _used.clear()                       # every candidate used once in this worker: reuse them
    for n in candidates:
        ports = [port(b, n) for b in (HIL_PORT, WORLD_PORT, GCS_QGC_PORT, GCS_API_PORT, 18570)]
        if all(_free(p) for p in ports):
            _used.add(n)
            return n
    pytest.skip("no free port instance on loopback")
