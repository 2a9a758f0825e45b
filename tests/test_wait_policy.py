"""The lockstep wait strategy (contract.endpoint.WaitPolicy): spin while the process has a core
to itself, sleep when spinning only takes CPU time from others, and ask again now and then."""

import time

from contract import endpoint
from contract.endpoint import WaitPolicy


class _Clock:
    """Wall and CPU clocks the test moves by hand."""

    def __init__(self):
        self.wall = self.cpu = 0.0

    def advance(self, wall, cpu_share):
        self.wall += wall
        self.cpu += wall * cpu_share


def _fake(monkeypatch):
    c = _Clock()
    monkeypatch.setattr(endpoint.time, "perf_counter", lambda: c.wall)
    monkeypatch.setattr(endpoint.time, "process_time", lambda: c.cpu)
    return c


def test_uncontended_spins_keep_the_full_budget(monkeypatch):
    c = _fake(monkeypatch)
    p = WaitPolicy(0.002)
    for _ in range(50):
        assert p.begin() == 0.002
        c.advance(0.0003, 1.0)          # the answer came while spinning, with all the CPU time
        p.end()
    assert p.spins == 50 and p.sleeps == 0 and p.budget == 0.002


def test_contended_spins_turn_into_sleeps_and_a_probe_asks_again(monkeypatch):
    c = _fake(monkeypatch)
    p = WaitPolicy(0.002)
    for _ in range(10):                 # spinning, but descheduled most of the time
        p.begin()
        c.advance(0.0008, 0.2)
        p.end()
    assert p.budget == 0.0
    budgets = []
    for _ in range(WaitPolicy.PROBE_EVERY):
        budgets.append(p.begin())
        c.advance(0.003, 0.0)           # slept in select until the answer came
        p.end()
    assert budgets.count(0.002) == 1 and budgets.count(0.0) == WaitPolicy.PROBE_EVERY - 1   # one probe
    assert p.sleeps >= WaitPolicy.PROBE_EVERY
    for _ in range(10):                 # the machine is quiet again: probes that spin at full share
        for _ in range(WaitPolicy.PROBE_EVERY):
            s = p.begin()
            c.advance(0.0003 if s else 0.003, 1.0 if s else 0.0)
            p.end()
            if p.budget:
                break
        if p.budget:
            break
    assert p.budget == 0.002


def test_no_spin_when_told_so(monkeypatch):
    c = _fake(monkeypatch)
    p = WaitPolicy(0.0)
    for _ in range(5):
        assert p.begin() == 0.0
        c.advance(0.001, 0.0)
        p.end()
    assert p.spins == 0 and p.sleeps == 5 and p.figures()["waited_s"] > 0


def test_a_real_spin_on_this_machine_measures_its_cpu_share():
    p = WaitPolicy(0.01)
    p.begin()
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < 0.002:
        pass
    p.end()
    assert p.spins == 1 and 0.0 < p.share <= 1.0
