"""Wind: a steady NED component plus Dryden turbulence in body axes (Beard & McLain, Sec. 4.4).

Dryden transfer functions (low altitude; NOTES.md)::

    H_u(s) = sigma_u sqrt(2 Va / (pi L_u)) / (s + Va/L_u)
    H_v(s) = sigma_v sqrt(3 Va / (pi L_v)) (s + Va/(sqrt(3) L_v)) / (s + Va/L_v)^2
    H_w(s) = sigma_w sqrt(3 Va / (pi L_w)) (s + Va/(sqrt(3) L_w)) / (s + Va/L_w)^2

Driven by unit-intensity white noise these filters have variance sigma^2 / pi (the PSD
convention of the Dryden spectrum is one-sided), so the discrete white noise here has variance
pi / Ts: the gusts then have the standard deviations sigma_u, sigma_v, sigma_w whatever the step
Ts. Integration is exact for H_u (first order) and a forward step for the second-order filters
(Va/L * Ts < 0.01 at the rates used).
"""

from __future__ import annotations

import math

import numpy as np

from zagi_airframe.jit import njit

#: Turbulence presets (Beard & McLain, low altitude): sigma_u, sigma_v, sigma_w (m/s), L_u, L_v, L_w (m)
TURBULENCE = {
    "none": (0.0, 0.0, 0.0, 200.0, 200.0, 50.0),
    "light": (1.06, 1.06, 0.7, 200.0, 200.0, 50.0),
    "moderate": (2.12, 2.12, 1.4, 200.0, 200.0, 50.0),
}


@njit
def _second_order(x1, x2, a, gain, n, ts):
    """One step of gain (s + a/sqrt3) / (s + a)^2 in controllable form, input n: the new
    states and the output (of the states before the step)."""
    dx2 = -a * a * x1 - 2.0 * a * x2 + n
    return x1 + ts * x2, x2 + ts * dx2, gain * (x2 + a / math.sqrt(3.0) * x1)


@njit
def dryden_step(x, noise, ts, va, sigmas, scales):
    """One step of the three gust filters: ``x`` = (x_u, x_v1, x_v2, x_w1, x_w2), ``noise`` three
    unit normals, ``sigmas`` and ``scales`` the preset's sigma_u,v,w and L_u,v,w. Returns the new
    states and the body gust (u, v, w)."""
    su, sv, sw = sigmas
    lu, lv, lw = scales
    nu, nv, nw = noise
    k = math.sqrt(math.pi / ts)
    # u: first-order Gauss-Markov, exact discretisation with stationary std sigma_u
    phi_u = math.exp(-(va / lu) * ts)
    xu = phi_u * x[0] + su * math.sqrt(1.0 - phi_u * phi_u) * nu
    v1, v2, gv = _second_order(x[1], x[2], va / lv, sv * math.sqrt(3.0 * va / (math.pi * lv)), k * nv, ts)
    w1, w2, gw = _second_order(x[3], x[4], va / lw, sw * math.sqrt(3.0 * va / (math.pi * lw)), k * nw, ts)
    return (xu, v1, v2, w1, w2), (xu, gv, gw)


class Wind:
    """Steady wind (NED, m/s) plus seeded Dryden gusts (body axes, m/s)."""

    def __init__(self, steady_ned=(0.0, 0.0, 0.0), turbulence: str = "none",
                 rng: np.random.Generator | None = None):
        if turbulence not in TURBULENCE:
            raise ValueError(f"turbulence must be one of {', '.join(TURBULENCE)}, got {turbulence!r}")
        steady = [float(v) for v in steady_ned]
        if len(steady) != 3 or not all(math.isfinite(v) for v in steady):
            raise ValueError(f"steady wind must be three finite numbers N,E,D, got {steady_ned!r}")
        self.steady_ned = tuple(steady)
        self.turbulence = turbulence
        self.su, self.sv, self.sw, self.lu, self.lv, self.lw = TURBULENCE[turbulence]
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self._buf = np.empty(0)
        self._block = self._buf
        self._i = 0
        self._x = (0.0, 0.0, 0.0, 0.0, 0.0)        # the filters' states: x_u, x_v (2), x_w (2)
        self.gust_body = (0.0, 0.0, 0.0)

    @property
    def active(self) -> bool:
        return self.su > 0 or self.sv > 0 or self.sw > 0

    def set_steady(self, steady_ned) -> None:
        steady = tuple(float(v) for v in steady_ned)
        if len(steady) != 3 or not all(math.isfinite(v) for v in steady):
            raise ValueError(f"steady wind must be three finite numbers N,E,D, got {steady_ned!r}")
        self.steady_ned = steady

    def _normals(self):
        if self._i + 3 > len(self._buf):
            self._block = self._rng.standard_normal(3000)
            self._buf = self._block.tolist()       # plain floats for the kernel
            self._i = 0
        i = self._i
        self._i += 3
        return self._buf[i], self._buf[i + 1], self._buf[i + 2]

    def normals_ahead(self, steps: int):
        """``(block, index)`` of the unit normals the next ``steps`` gust steps take, when they lie
        in the present block (compiled sub-steps read them there and hand the index back with
        :meth:`took`); None when a step would start the next block."""
        if self._i + 3 * steps > len(self._buf):
            return None
        return self._block, self._i

    def took(self, x, gust, index: int) -> None:
        """The filters' states, the body gust and the block's index after compiled gust steps."""
        self._x, self.gust_body, self._i = x, gust, index

    def step(self, ts: float, va: float) -> tuple[float, float, float]:
        """Advance the gust filters by ``ts`` seconds at airspeed ``va``; returns the body gust."""
        if not self.active:
            return self.gust_body
        self._x, self.gust_body = dryden_step(self._x, self._normals(), float(ts), max(float(va), 1.0),
                                              (self.su, self.sv, self.sw), (self.lu, self.lv, self.lw))
        return self.gust_body
