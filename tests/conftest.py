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
    """A port instance (``--instance N``) whose HIL and world ports are free, distinct per
    xdist worker so parallel tests never share a port."""
    from contract.ports import GCS_API_PORT, GCS_QGC_PORT, HIL_PORT, WORLD_PORT, port
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    base = 10 + 20 * (int(worker[2:]) if worker[2:].isdigit() else 0)
    for n in list(range(base, min(base + 20, 100))) + list(range(90, 100)):
        if n in _used:
            continue
        try:
            ports = [port(b, n) for b in (HIL_PORT, WORLD_PORT, GCS_QGC_PORT, GCS_API_PORT)]
        except ValueError:
            break
        if all(_free(p) for p in ports):
            _used.add(n)
            return n
    pytest.skip("no free port instance on loopback")
