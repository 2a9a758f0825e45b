"""Controller families: one interface, switchable in flight by ``CTRL_TYPE``.

A family turns the guidance command (:class:`Command`) and the navigation estimate into the
book's inputs (delta_e, delta_t, delta_a, delta_r; Eq. 4.31) and is told when it takes over
(:meth:`ControllerFamily.engage`) so it can start from the current commands (bumpless transfer).
The elevon mixer (:func:`autopilot.control.mixer.to_channels`) turns those into the HIL channels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol


@dataclass
class Command:
    """What guidance asks of the controllers."""
    h: float = 100.0          # height above home, m
    airspeed: float = 10.0    # m/s
    chi: float = 0.0          # course, rad
    phi: float | None = None  # direct roll command (rad), overrides the course loop when set
    theta: float | None = None  # direct pitch command (rad), overrides the altitude loop
    throttle: float | None = None  # direct throttle (0..1), overrides the speed loop


@dataclass
class Surfaces:
    elevator: float = 0.0
    throttle: float = 0.0
    aileron: float = 0.0
    rudder: float = 0.0

    def as_tuple(self):
        return self.elevator, self.throttle, self.aileron, self.rudder


class ControllerFamily(Protocol):
    """Interface of a controller family (see :mod:`autopilot.control.pid`)."""

    name: str

    def engage(self, nav, last: Surfaces | None) -> None:
        """Take over from outputs ``last`` without a jump (None: start fresh at trim)."""

    def step(self, nav, cmd: Command, dt: float) -> Surfaces:
        """One control step of ``dt`` seconds."""


def make_controller(kind: int, params) -> ControllerFamily:
    """The family ``CTRL_TYPE`` selects: 0 PID (Ch. 9), 1 LQR, 2 LQG (Ch. 10), 3 fuzzy (Ch. 11)."""
    from .lqr import LqgFamily, LqrFamily
    from .pid import PidFamily
    families = {0: PidFamily, 1: LqrFamily, 2: LqgFamily}
    try:
        from .fuzzy import FuzzyFamily
        families[3] = FuzzyFamily
    except ImportError:
        pass
    if int(kind) not in families:
        raise ValueError(f"CTRL_TYPE {kind} is not available (have {sorted(families)})")
    return families[int(kind)](params)
