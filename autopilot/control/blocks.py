"""Small discrete-time building blocks for the controllers."""

from __future__ import annotations


def clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class Integrator:
    """Integral with conditional anti-windup: it stops integrating while the output it feeds is
    saturated in the direction the error pushes."""

    __slots__ = ("value", "limit")

    def __init__(self, limit: float):
        self.value = 0.0
        self.limit = limit

    def step(self, gain_err_dt: float, saturated_high: bool, saturated_low: bool) -> float:
        if (gain_err_dt > 0 and saturated_high) or (gain_err_dt < 0 and saturated_low):
            return self.value
        self.value = clamp(self.value + gain_err_dt, -self.limit, self.limit)
        return self.value


class Washout:
    """s / (s + a), discretised by forward Euler on its state (Sec. 9.3.2: a = 5 1/s)."""

    __slots__ = ("z",)

    def __init__(self):
        self.z = 0.0

    def step(self, x: float, a: float, dt: float) -> float:
        y = x - a * self.z
        self.z += dt * y
        return y
