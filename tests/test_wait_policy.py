"""The lockstep wait strategy (contract.endpoint.WaitPolicy): spin while the answer comes within
the peer's usual time and the spin gets its CPU; sleep when answers come late (the spin holds a
core the peer needs) or the spin is descheduled; ask again now and then."""

import time

import pytest

from contract import endpoint
from contract.endpoint import WaitPolicy


class _Clock:
    """Wall and CPU clocks the test moves by hand."""

    def __init__(self):
        self.wall = self.cpu = 0.0

    def advance(self, wall, cpu_share):
        self.wall += wall
        self.cpu += wall * cpu_share


@pytest.fixture
def clock(monkeypatch):
    c = _Clock()
    monkeypatch.setattr(endpoint.time, "perf_counter", lambda: c.wall)
    monkeypatch.setattr(endpoint.time, "process_time", lambda: c.cpu)
    return c


def _wait(p, clock, answer_s, cpu_share=1.0):
    """One wait whose answer comes after ``answer_s``: spun through if the spin lasts, else slept."""
    spin = p.begin()
    clock.advance(answer_s, cpu_share if answer_s <= spin else 0.0)
    p.end()
    return spin


def test_quick_answers_keep_it_spinning_three_times_the_answer_time(clock):
    p = WaitPolicy(0.002)
    for _ in range(100):
        _wait(p, clock, 0.0005)
    assert p.spins == 100 and p.sleeps == 0 and not p.sleeping
    assert p.budget == pytest.approx(3 * 0.0005)


def test_every_tenth_answer_several_times_slower_is_no_reason_to_sleep(clock):
    """The autopilot's 10 Hz filter frames: 0.2 ms answers, every tenth 0.8 ms."""
    p = WaitPolicy(0.002)
    for k in range(1000):
        _wait(p, clock, 0.0008 if k % 10 == 0 else 0.0002)
    assert p.sleeps == 0 and not p.sleeping and p.budget == WaitPolicy.MIN_SPIN_S


def test_late_answers_turn_it_to_sleep_and_a_probe_asks_again(clock):
    p = WaitPolicy(0.002)
    for _ in range(30):
        _wait(p, clock, 0.0003)
    for _ in range(30):                 # the peer has no core while this one spins: answers come late
        _wait(p, clock, 0.003)
    assert p.sleeping and p.budget == 0.0
    spins = [_wait(p, clock, 0.003) for _ in range(WaitPolicy.PROBE_EVERY)]
    assert sum(1 for s in spins if s > 0) == 1          # one probe in PROBE_EVERY waits
    for _ in range(20 * WaitPolicy.PROBE_EVERY):       # the machine is quiet again
        _wait(p, clock, 0.0003)
        if not p.sleeping:
            break
    assert not p.sleeping and p.budget > 0


def test_a_descheduled_spin_turns_it_to_sleep(clock):
    p = WaitPolicy(0.002)
    for _ in range(20):
        _wait(p, clock, 0.0003, cpu_share=0.2)
    assert p.sleeping and p.share < WaitPolicy.CONTENDED


def test_no_spin_when_told_so(clock):
    p = WaitPolicy(0.0)
    for _ in range(5):
        assert _wait(p, clock, 0.001) == 0.0
    assert p.spins == 0 and p.sleeps == 5 and p.figures()["waited_s"] > 0


def test_a_real_spin_on_this_machine_measures_its_cpu_share():
    p = WaitPolicy(0.01)
    p.begin()
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < 0.002:
        pass
    p.end()
    assert p.spins == 1 and 0.0 < p.share <= 1.0
