"""Aerodynamic and propulsive forces and moments of the Zagi (Table 2.2, stability-axis form).

Model (coefficients per radian, angles in radians):

- lift ``CL(alpha) = (1 - s) (CL0 + CL_alpha alpha) + s 2 sign(alpha) sin^2(alpha) cos(alpha)``,
  drag ``CD(alpha) = (1 - s) CD_att(alpha) + s 2 sin^2(alpha)``, where ``s`` is the stall blend
  ``(1 + e^{-M(a-a0)} + e^{M(a+a0)}) / ((1 + e^{-M(a-a0)}) (1 + e^{M(a+a0)}))``;
  ``CD_att = CD0 + CD_alpha |alpha|`` (Table 2.2's linear drag, kept positive for alpha < 0) or
  the polar ``CD_p + (CL0 + CL_alpha alpha)^2 / (pi e AR)`` for airframes that give one;
- body-axis coefficients ``CX = -CD cos(alpha) + CL sin(alpha)``,
  ``CZ = -CD sin(alpha) - CL cos(alpha)`` and likewise for the q and delta_e terms; the
  elevator drag term acts on ``|delta_e|`` (Table 2.2 has CD_de = 0; Beard & McLain's linear
  CD_de would make drag negative at their trim deflection);
- nondimensional rates ``p^ = b p / 2Va``, ``q^ = c q / 2Va``, ``r^ = b r / 2Va``;
- propulsion ``F = 1/2 rho S_prop C_prop [(k_motor delta_t)^2 - Va^2]`` along body x, floored at
  zero (the formula's negative branch is a windmilling prop it does not model).

Speed: this runs four times per RK4 step, hundreds of times per simulated second, so it is a
compiled kernel (:mod:`zagi_airframe.jit`): scalar math on the airframe's coefficients packed
once into a tuple (:func:`coefficients`). The module-level functions take an airframe and use
the cached tuple.
"""

from __future__ import annotations

import math

from .jit import njit

_CACHE: dict = {}

#: the order of the coefficient tuple the kernels take (drag_model polar as 1.0, linear as 0.0;
#: k_polar = 1 / (pi e AR), k_prop = rho S_prop C_prop / 2); the last eleven are the rigid body's
#: (:mod:`zagi_airframe.dynamics`)
COEFFICIENTS = ("rho", "S", "b", "c", "CL0", "CL_alpha", "CD0", "CD_alpha", "CL_q", "CD_q", "CL_de", "CD_de",
                "Cm0", "Cm_alpha", "Cm_q", "Cm_de", "CY0", "CY_beta", "CY_p", "CY_r", "CY_da", "CY_dr",
                "Cl0", "Cl_beta", "Cl_p", "Cl_r", "Cl_da", "Cl_dr", "Cn0", "Cn_beta", "Cn_p", "Cn_r", "Cn_da",
                "Cn_dr", "M", "alpha0", "polar", "CD_p", "k_polar", "k_prop", "k_motor",
                "g", "mass", "Jy", "gamma1", "gamma2", "gamma3", "gamma4", "gamma5", "gamma6", "gamma7", "gamma8")


def coefficients(af) -> tuple:
    """The airframe's coefficients as the kernels take them (:data:`COEFFICIENTS`), cached."""
    m = _CACHE.get(id(af))
    if m is None or m[0] is not af:
        derived = {"polar": 1.0 if af.drag_model == "polar" else 0.0,
                   "k_polar": 1.0 / (math.pi * af.e * af.aspect_ratio),
                   "k_prop": 0.5 * af.rho * af.S_prop * af.C_prop, "alpha0": af.alpha0}
        m = _CACHE[id(af)] = (af, tuple(float(derived[k] if k in derived else getattr(af, k))
                                        for k in COEFFICIENTS))
    return m[1]


@njit
def stall_blend_c(c, alpha):
    """Sigmoid blend s(alpha): 0 attached flow, 1 flat plate."""
    M, a0 = c[34], c[35]
    e_minus = math.exp(-M * (alpha - a0))
    e_plus = math.exp(M * (alpha + a0))
    return (1.0 + e_minus + e_plus) / ((1.0 + e_minus) * (1.0 + e_plus))


@njit
def lift_drag_c(c, alpha):
    """Static CL(alpha), CD(alpha) with the stall blend."""
    cl = c[4] + c[5] * alpha
    if c[36] > 0.5:                                  # the polar
        cd = c[37] + cl * cl * c[38]
    else:                                            # Table 2.2's linear drag on |alpha|
        cd = c[6] + c[7] * abs(alpha)
    s = stall_blend_c(c, alpha)
    sa = math.sin(alpha)
    return ((1.0 - s) * cl + s * 2.0 * math.copysign(1.0, alpha) * sa * sa * math.cos(alpha),
            (1.0 - s) * cd + s * 2.0 * sa * sa)


@njit
def thrust_c(c, va, dt):
    """Propeller thrust (N), floored at zero."""
    kd = c[40] * dt
    f = c[39] * (kd * kd - va * va)
    return f if f > 0.0 else 0.0


@njit
def forces_moments_c(c, ur, vr, wr, p, q, r, de, dt, da, dr, thrust_scale):
    """Forces (N, body) and moments (N m) without gravity, and (Va, alpha, beta)."""
    rho, S, b, cbar = c[0], c[1], c[2], c[3]
    va = math.sqrt(ur * ur + vr * vr + wr * wr)
    kd = c[40] * dt
    fprop = c[39] * (kd * kd - va * va)
    fprop = fprop * thrust_scale if fprop > 0.0 else 0.0
    if va < 1e-6:
        return fprop, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    alpha = math.atan2(wr, ur)
    x = vr / va
    beta = math.asin(1.0 if x > 1.0 else -1.0 if x < -1.0 else x)
    cl, cd = lift_drag_c(c, alpha)
    sa, ca = math.sin(alpha), math.cos(alpha)
    qbar_s = 0.5 * rho * va * va * S
    k = 0.5 / va
    ph, qh, rh = b * p * k, cbar * q * k, b * r * k
    ade = abs(de)                       # elevator drag acts on |delta_e|
    CLq, CDq, CLde, CDde = c[8], c[9], c[10], c[11]
    fx = qbar_s * (-cd * ca + cl * sa - CDde * ca * ade + (-CDq * ca + CLq * sa) * qh
                   + CLde * sa * de) + fprop
    fy = qbar_s * (c[16] + c[17] * beta + c[18] * ph + c[19] * rh + c[20] * da + c[21] * dr)
    fz = qbar_s * (-cd * sa - cl * ca - CDde * sa * ade + (-CDq * sa - CLq * ca) * qh
                   - CLde * ca * de)
    qsb = qbar_s * b
    l_mom = qsb * (c[22] + c[23] * beta + c[24] * ph + c[25] * rh + c[26] * da + c[27] * dr)
    m_mom = qbar_s * cbar * (c[12] + c[13] * alpha + c[14] * qh + c[15] * de)
    n_mom = qsb * (c[28] + c[29] * beta + c[30] * ph + c[31] * rh + c[32] * da + c[33] * dr)
    return fx, fy, fz, l_mom, m_mom, n_mom, va, alpha, beta


def air_data(ur: float, vr: float, wr: float) -> tuple[float, float, float]:
    """Airspeed, angle of attack and sideslip from the air-relative body velocity (Eqs. 3.4-3.6)."""
    va = math.sqrt(ur * ur + vr * vr + wr * wr)
    if va < 1e-9:
        return 0.0, 0.0, 0.0
    return va, math.atan2(wr, ur), math.asin(max(-1.0, min(1.0, vr / va)))


def stall_blend(af, alpha: float) -> float:
    return stall_blend_c(coefficients(af), float(alpha))


def lift_drag(af, alpha: float) -> tuple[float, float]:
    return lift_drag_c(coefficients(af), float(alpha))


def thrust(af, va: float, throttle: float) -> float:
    return thrust_c(coefficients(af), float(va), float(throttle))


def forces_moments(af, ur, vr, wr, p, q, r, de, dt, da, dr, thrust_scale=1.0):
    """Aerodynamic + propulsive forces (N, body axes) and moments (N m) without gravity.

    ``ur, vr, wr`` is the velocity relative to the air mass in body axes (m/s); ``de, da, dr``
    the effective deflections (rad) and ``dt`` the throttle (0..1). ``thrust_scale`` models
    motor faults (0 = motor off). Returns ``(Fx, Fy, Fz, L, M, N, Va, alpha, beta)``.
    """
    return forces_moments_c(coefficients(af), float(ur), float(vr), float(wr), float(p), float(q), float(r),
                            float(de), float(dt), float(da), float(dr), float(thrust_scale))
