"""Trim of the nonlinear Zagi model: wings-level, climbing or turning steady flight.

Given airspeed ``Va``, flight-path angle ``gamma`` and turn radius ``R`` (signed, + right,
``inf`` for straight flight), find the attitude, aerodynamic angles and inputs for which the
body rates and velocities are constant (Beard & McLain, Ch. 5, the trim the book's Ch. 2 and 8
linearisations assume). For an airframe with a rudder the turn is coordinated (beta = 0); an
elevon-only airframe (``has_rudder = false``) trims with delta_r = 0 and beta free.

Unknowns: alpha, phi, theta, delta_e, delta_t, delta_a and (delta_r or beta); equations:
udot = vdot = wdot = pdot = qdot = rdot = 0 and hdot = Va sin(gamma), with p, q, r from
Eq. 2.26a at phidot = thetadot = 0, psidot = Va cos(gamma) / R.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .airframe import Airframe, load_airframe
from .dynamics import euler_derivative


class TrimError(ValueError):
    """No steady flight within the airframe's input limits at the asked condition."""


@dataclass(frozen=True)
class Trim:
    """A trimmed flight condition (SI units, radians)."""
    airframe: str
    Va: float
    gamma: float
    radius: float
    alpha: float
    beta: float
    phi: float
    theta: float
    psi: float
    u: float
    v: float
    w: float
    p: float
    q: float
    r: float
    elevator: float
    throttle: float
    aileron: float
    rudder: float
    residual: float

    @property
    def euler_state(self) -> list[float]:
        """``[pn, pe, pd, u, v, w, phi, theta, psi, p, q, r]`` at the origin, pd = 0."""
        return [0.0, 0.0, 0.0, self.u, self.v, self.w, self.phi, self.theta, self.psi,
                self.p, self.q, self.r]

    @property
    def controls(self) -> tuple[float, float, float, float]:
        """``(delta_e, delta_t, delta_a, delta_r)`` (Eq. 4.31 order)."""
        return self.elevator, self.throttle, self.aileron, self.rudder

    def to_dict(self) -> dict:
        d = asdict(self)
        d["radius"] = None if math.isinf(self.radius) else self.radius
        return d


def _state(va, gamma, radius, alpha, beta, phi, theta):
    u = va * math.cos(alpha) * math.cos(beta)
    v = va * math.sin(beta)
    w = va * math.sin(alpha) * math.cos(beta)
    psidot = 0.0 if math.isinf(radius) else va * math.cos(gamma) / radius
    p = -math.sin(theta) * psidot                                    # Eq. 2.26a
    q = math.sin(phi) * math.cos(theta) * psidot
    r = math.cos(phi) * math.cos(theta) * psidot
    return [0.0, 0.0, 0.0, u, v, w, phi, theta, 0.0, p, q, r], psidot


def _unpack(af, z):
    alpha, phi, theta, de, dt, da, last = z
    beta, dr = (0.0, last) if af.has_rudder else (last, 0.0)
    return alpha, beta, phi, theta, de, dt, da, dr


def _residuals(af, va, gamma, radius, z):
    alpha, beta, phi, theta, de, dt, da, dr = _unpack(af, z)
    s, psidot = _state(va, gamma, radius, alpha, beta, phi, theta)
    d = euler_derivative(af, s, (de, dt, da, dr))
    return [d[3], d[4], d[5], d[9], d[10], d[11], -d[2] - va * math.sin(gamma)], d, psidot


def trim(airspeed: float = 10.0, gamma: float = 0.0, radius: float = math.inf,
         airframe: Airframe | str = "book") -> Trim:
    """Trim at airspeed (m/s), flight-path angle ``gamma`` (rad), turn radius (m, + right).

    Raises :class:`TrimError` when the solution needs throttle outside 0..1, a deflection beyond
    the airframe's limit, or the solver cannot reach a residual below 1e-6.
    """
    af = load_airframe(airframe) if isinstance(airframe, str) else airframe
    for name, value in (("airspeed", airspeed), ("gamma", gamma), ("radius", radius)):
        if not isinstance(value, (int, float)) or math.isnan(value):
            raise TrimError(f"{name} must be a number, got {value!r}")
    if not 1.0 <= airspeed <= 60.0:
        raise TrimError(f"airspeed {airspeed} m/s is outside 1..60 m/s")
    if abs(gamma) >= math.radians(45):
        raise TrimError(f"flight-path angle {math.degrees(gamma):.1f} deg is beyond +-45 deg")
    if not math.isinf(radius) and abs(radius) < 2.0 * af.b:
        raise TrimError(f"turn radius {radius} m is smaller than two spans")
    phi0 = 0.0 if math.isinf(radius) else math.atan(airspeed ** 2 / (af.g * radius))
    # first guess from the longitudinal balance: lift = weight, Cm = 0
    cl_req = 2.0 * af.mass * af.g / (af.rho * airspeed ** 2 * af.S * max(math.cos(phi0), 0.3))
    a_guess = max(-0.2, min(0.4, (cl_req - af.CL0) / af.CL_alpha))
    de_guess = max(-0.5, min(0.5, -(af.Cm0 + af.Cm_alpha * a_guess) / af.Cm_de))
    # (imported here: most processes never trim -- the autopilot without LQR -- and scipy.optimize
    # is a third of a second of every start)
    from scipy.optimize import least_squares
    fun = lambda z: _residuals(af, airspeed, gamma, radius, z)[0]
    best = None
    for dt_guess in (0.7, 0.5, 0.9, 0.3):
        z0 = [a_guess, phi0, a_guess + gamma, de_guess, dt_guess, 0.0, 0.0]
        sol = least_squares(fun, z0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
        if best is None or sol.cost < best.cost:
            best = sol
        if max(abs(v) for v in sol.fun) < 1e-9:
            break
    sol = best
    res, d, psidot = _residuals(af, airspeed, gamma, radius, sol.x)
    alpha, beta, phi, theta, de, dt, da, dr = _unpack(af, sol.x)
    # full residual: translational and rotational accelerations, Euler rates, climb rate, turn rate
    full = [abs(v) for v in res] + [abs(d[6]), abs(d[7]), abs(d[8] - psidot)]
    residual = max(full)
    where = f"Va={airspeed} m/s, gamma={math.degrees(gamma):.2f} deg, R={radius} m"
    if residual > 1e-6:
        raise TrimError(f"no trim at {where}: residual {residual:.2e} after {sol.nfev} "
                        "evaluations (steady flight may need throttle or deflection beyond the "
                        "limits here; try another airspeed)")
    lim = af.max_deflection
    if not (0.0 <= dt <= 1.0):
        raise TrimError(f"no trim at {where}: needs throttle {dt:.3f} outside 0..1")
    for name, val in (("elevator", de), ("aileron", da), ("rudder", dr)):
        if abs(val) > lim:
            raise TrimError(f"no trim at {where}: needs {name} {math.degrees(val):.1f} deg "
                            f"beyond +-{math.degrees(lim):.0f} deg")
    if abs(alpha) > af.alpha0:
        raise TrimError(f"no trim at {where}: alpha {math.degrees(alpha):.1f} deg is beyond stall")
    s, _ = _state(airspeed, gamma, radius, alpha, beta, phi, theta)
    vals = [float(v) for v in (alpha, beta, phi, theta, 0.0, s[3], s[4], s[5], s[9], s[10], s[11],
                               de, dt, da, dr)]
    return Trim(af.name, float(airspeed), float(gamma), float(radius), *vals, float(residual))


def trim_residual(tr: Trim, airframe: Airframe | str = "book") -> np.ndarray:
    """The Euler-form derivative at a trim (for checks): 12 entries, position rates included."""
    af = load_airframe(airframe) if isinstance(airframe, str) else airframe
    return np.array(euler_derivative(af, tr.euler_state, tr.controls))
