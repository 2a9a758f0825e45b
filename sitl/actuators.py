"""Servos and motor: first-order lags, deflection and rate limits, and actuator faults.

Commands arrive as the HIL_ACTUATOR_CONTROLS channels (:mod:`contract.channels`). The elevon
pair is un-mixed into the book's delta_e and delta_a (Eq. 4.31), each lagged with its own time
constant (elevator 0.1 s, aileron 0.05 s, rudder 0.05 s, throttle 0.5 s by default) and rate
limit, then mixed back into the two physical surfaces so that a fault on one elevon (stuck or
lost effectiveness) moves both delta_e and delta_a, as on the aircraft.
"""

from __future__ import annotations

import math

from contract.channels import unmix
from zagi_airframe.jit import njit

from .faults import FaultTable


@njit
def lag_step(x0, x1, x2, x3, c0, c1, c2, c3, k0, k1, k2, k3, rate, lim):
    """The lags of (delta_e, throttle, delta_a, delta_r) one sub-step towards their commands
    ``c``, with gains ``k`` = 1 - exp(-h / tau): the surfaces rate-limited (``rate`` per step), the
    motor not; then the physical surfaces, each within +-``lim``. Returns (de, dt, da, dr, left,
    right, rudder). (Conditionals: min/max calls cost more in Python, which runs it too.)"""
    d = (c0 - x0) * k0
    de = x0 + (rate if d > rate else -rate if d < -rate else d)
    dt = x1 + (c1 - x1) * k1
    d = (c2 - x2) * k2
    da = x2 + (rate if d > rate else -rate if d < -rate else d)
    d = (c3 - x3) * k3
    dr = x3 + (rate if d > rate else -rate if d < -rate else d)
    left, right = de + da, de - da
    left = lim if left > lim else -lim if left < -lim else left
    right = lim if right > lim else -lim if right < -lim else right
    rud = lim if dr > lim else -lim if dr < -lim else dr
    return de, dt, da, dr, left, right, rud


class Actuators:
    """Actuator state: lagged generalised deflections (rad) and throttle (0..1)."""

    def __init__(self, af, elevator=0.0, throttle=0.0, aileron=0.0, rudder=0.0):
        self.af = af
        self.state = [elevator, throttle, aileron, rudder]     # Eq. 4.31 order
        self.command = list(self.state)
        self.effective = list(self.state)
        self.surfaces = [elevator + aileron, elevator - aileron, rudder]   # left, right, rudder (rad)
        self.thrust_scale = 1.0
        self._tau = (af.tau_elevator, af.tau_throttle, af.tau_aileron, af.tau_rudder)
        self._gain_cache: dict = {}
        self._lim = af.max_deflection

    def set_channels(self, left: float, right: float, rudder: float, throttle: float,
                     armed: bool) -> None:
        """Commands from the channel map; disarmed means surfaces neutral and throttle 0."""
        if not armed:
            self.command = [0.0, 0.0, 0.0, 0.0]
            return
        lim = self.af.max_deflection
        de, da = unmix(max(-1.0, min(1.0, left)), max(-1.0, min(1.0, right)))
        self.command = [de * lim, max(0.0, min(1.0, throttle)), da * lim,
                        max(-1.0, min(1.0, rudder)) * lim if self.af.has_rudder else 0.0]

    def _gains(self, h: float) -> tuple:
        """1 - exp(-h / tau) of each lag (the exact discretisation) and the rate limit per step, for ``h``."""
        g = self._gain_cache.get(h)
        if g is None:
            g = self._gain_cache[h] = (tuple(1.0 - math.exp(-h / tau) for tau in self._tau), self.af.rate_limit * h)
        return g

    def lag_inputs(self, h: float) -> tuple:
        """What :func:`lag_step` takes of sub-steps of ``h`` s besides the state: ``(command,
        gains, rate limit per step, deflection limit)``."""
        gains, rate = self._gains(h)
        return tuple(self.command), gains, rate, self._lim

    def step(self, h: float, t: float, faults: FaultTable) -> tuple[float, float, float, float]:
        """Advance the lags by ``h`` s; returns the effective (de, dt, da, dr) for the dynamics."""
        (k0, k1, k2, k3), rate = self._gains(h)
        c, x = self.command, self.state
        de, dt, da, dr, left, right, rud = lag_step(x[0], x[1], x[2], x[3], c[0], c[1], c[2], c[3],
                                                    k0, k1, k2, k3, rate, self._lim)
        if faults.faults:
            return self.settle(de, dt, da, dr, faults.surface(1, t, left), faults.surface(2, t, right),
                               faults.surface(3, t, rud), faults.thrust_scale(t))
        return self.settle(de, dt, da, dr, left, right, rud)

    def settle(self, de, dt, da, dr, left, right, rud, thrust_scale: float = 1.0) -> tuple:
        """What a sub-step leaves (:meth:`step`, or the world's compiled fault-free sub-steps):
        the lags, the surfaces as they are and the motor's thrust factor; returns the effective
        (de, dt, da, dr) the dynamics take."""
        self.state = [de, dt, da, dr]
        self.thrust_scale = thrust_scale
        self.surfaces = [left, right, rud]
        eff = (0.5 * (left + right), dt, 0.5 * (left - right), rud)
        self.effective = list(eff)
        return eff
