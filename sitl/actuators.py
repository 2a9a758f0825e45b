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

from .faults import FaultTable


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
        clip = lambda v: max(-1.0, min(1.0, v))
        de, da = unmix(clip(left), clip(right))
        self.command = [de * lim, max(0.0, min(1.0, throttle)), da * lim,
                        clip(rudder) * lim if self.af.has_rudder else 0.0]

    def _gains(self, h: float) -> tuple:
        """1 - exp(-h / tau) of each lag (the exact discretisation) and the rate limit per step, for ``h``."""
        g = self._gain_cache.get(h)
        if g is None:
            g = self._gain_cache[h] = (tuple(1.0 - math.exp(-h / tau) for tau in self._tau), self.af.rate_limit * h)
        return g

    def step(self, h: float, t: float, faults: FaultTable) -> tuple[float, float, float, float]:
        """Advance the lags by ``h`` s; returns the effective (de, dt, da, dr) for the dynamics."""
        (k0, k1, k2, k3), rate = self._gains(h)
        c, x = self.command, self.state
        # surfaces are rate-limited, the motor is not (conditionals: min/max calls cost more here)
        d = (c[0] - x[0]) * k0
        de = x[0] + (rate if d > rate else -rate if d < -rate else d)
        dt = x[1] + (c[1] - x[1]) * k1
        d = (c[2] - x[2]) * k2
        da = x[2] + (rate if d > rate else -rate if d < -rate else d)
        d = (c[3] - x[3]) * k3
        dr = x[3] + (rate if d > rate else -rate if d < -rate else d)
        self.state = [de, dt, da, dr]
        lim = self._lim
        left, right = de + da, de - da
        left = lim if left > lim else -lim if left < -lim else left
        right = lim if right > lim else -lim if right < -lim else right
        rud = lim if dr > lim else -lim if dr < -lim else dr
        if faults.faults:
            left = faults.surface(1, t, left)
            right = faults.surface(2, t, right)
            rud = faults.surface(3, t, rud)
            self.thrust_scale = faults.thrust_scale(t)
        else:
            self.thrust_scale = 1.0
        self.surfaces = [left, right, rud]
        eff = (0.5 * (left + right), dt, 0.5 * (left - right), rud)
        self.effective = list(eff)
        return eff
