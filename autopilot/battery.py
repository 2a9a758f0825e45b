"""The battery as the autopilot estimates it: no current sensor reaches it over HIL, so the current
is modelled from the throttle it commands (like ArduPilot's synthetic current sensor), and the
charge used is its integral in simulation time. The voltage follows a LiPo's resting curve, less
the sag of the internal resistance. What SYS_STATUS and BATTERY_STATUS report.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Battery"]

#: per cell: resting voltage full and empty (V), internal resistance (ohm)
CELL_FULL_V, CELL_EMPTY_V, CELL_R = 4.2, 3.5, 0.01
IDLE_A = 0.3              #: avionics and servos, A


@dataclass
class Battery:
    capacity_mah: float = 2200.0
    cells: int = 3
    max_current_a: float = 20.0
    used_mah: float = 0.0
    current_a: float = IDLE_A

    def step(self, throttle: float, dt: float) -> None:
        """Advance ``dt`` s at ``throttle`` (0..1): the propeller's power goes with throttle^1.5."""
        t = min(1.0, max(0.0, throttle))
        self.current_a = IDLE_A + self.max_current_a * t ** 1.5
        self.used_mah += self.current_a * dt / 3.6

    @property
    def remaining(self) -> float:
        """Charge left, 0..1."""
        return max(0.0, 1.0 - self.used_mah / self.capacity_mah)

    @property
    def voltage(self) -> float:
        rest = CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * self.remaining
        return self.cells * (rest - CELL_R * self.current_a)
