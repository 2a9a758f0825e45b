"""6-DOF rigid-body equations of the Zagi (Ch. 2) and their RK4 integration.

State (13 floats, NED about home, body x forward / y right / z down)::

    x = [pn, pe, pd, u, v, w, e0, e1, e2, e3, p, q, r]

- translational dynamics, Eq. 2.24 force equations: ``F = m (Vdot + omega x V)``;
- rotational dynamics, Eq. 2.24 moment equations with the Table 2.1 inertia (``Jxz`` coupling),
  solved for ``pdot, qdot, rdot`` with the usual inertia combinations ``gamma1..gamma8``;
- position kinematics, Eq. 2.25 (as a quaternion rotation; the book's third row misprints
  ``s(theta)c(theta)`` for ``s(phi)c(theta)``);
- attitude kinematics: the quaternion form of Eq. 2.26 (normalised after every RK4 step).

Inputs held constant over a step (zero-order hold): effective deflections, throttle, steady wind
(NED) and gust (body). The derivative and the RK4 step are compiled kernels
(:mod:`zagi_airframe.jit`) on the airframe's coefficient tuple
(:func:`zagi_airframe.aerodynamics.coefficients`).
"""

from __future__ import annotations

import math

from .aerodynamics import coefficients, forces_moments_c
from .jit import njit

N_STATE = 13
PN, PE, PD, U, V, W, E0, E1, E2, E3, P, Q, R = range(N_STATE)


@njit
def euler_to_quaternion(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """3-2-1 Euler angles (Sec. 2.2) -> unit quaternion (e0 scalar first)."""
    cph, sph = math.cos(phi / 2), math.sin(phi / 2)
    cth, sth = math.cos(theta / 2), math.sin(theta / 2)
    cps, sps = math.cos(psi / 2), math.sin(psi / 2)
    return (cps * cth * cph + sps * sth * sph,
            cps * cth * sph - sps * sth * cph,
            cps * sth * cph + sps * cth * sph,
            sps * cth * cph - cps * sth * sph)


@njit
def quaternion_to_euler(e0: float, e1: float, e2: float, e3: float) -> tuple[float, float, float]:
    """Unit quaternion -> 3-2-1 Euler angles (phi, theta, psi), psi in (-pi, pi]."""
    phi = math.atan2(2.0 * (e0 * e1 + e2 * e3), e0 * e0 + e3 * e3 - e1 * e1 - e2 * e2)
    theta = math.asin(max(-1.0, min(1.0, 2.0 * (e0 * e2 - e1 * e3))))
    psi = math.atan2(2.0 * (e0 * e3 + e1 * e2), e0 * e0 + e1 * e1 - e2 * e2 - e3 * e3)
    return phi, theta, psi


@njit
def rotation_body_to_ned(e0, e1, e2, e3):
    """Direction cosine matrix C_b^n (rows: N, E, D) of Eq. 2.25, from the quaternion (a compiled
    kernel, shared by the derivative and the sensors' truth)."""
    return ((e1 * e1 + e0 * e0 - e2 * e2 - e3 * e3, 2 * (e1 * e2 - e3 * e0), 2 * (e1 * e3 + e2 * e0)),
            (2 * (e1 * e2 + e3 * e0), e2 * e2 + e0 * e0 - e1 * e1 - e3 * e3, 2 * (e2 * e3 - e1 * e0)),
            (2 * (e1 * e3 - e2 * e0), 2 * (e2 * e3 + e1 * e0), e3 * e3 + e0 * e0 - e1 * e1 - e2 * e2))


@njit
def derivative_c(c, x, de, dt, da, dr, wind_n, wind_e, wind_d, gust_u, gust_v, gust_w, thrust_scale):
    """The 13-state derivative on the coefficient tuple ``c``: ``(xdot, specific_force, air)``:
    the 13-tuple derivative, the non-gravitational force per unit mass in body axes, and
    (Va, alpha, beta)."""
    g, inv_m, inv_jy = c[41], 1.0 / c[42], 1.0 / c[43]
    g1, g2, g3, g4, g5, g6, g7, g8 = c[44], c[45], c[46], c[47], c[48], c[49], c[50], c[51]
    pn, pe, pd, u, v, w, e0, e1, e2, e3, p, q, r = x
    (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = rotation_body_to_ned(e0, e1, e2, e3)   # Eq. 2.25
    # wind in body axes: C_n^b w_ned + gust (Beard & McLain, Sec. 4.4)
    wu = c00 * wind_n + c10 * wind_e + c20 * wind_d + gust_u
    wv = c01 * wind_n + c11 * wind_e + c21 * wind_d + gust_v
    ww = c02 * wind_n + c12 * wind_e + c22 * wind_d + gust_w
    fx, fy, fz, l_mom, m_mom, n_mom, va, alpha, beta = forces_moments_c(
        c, u - wu, v - wv, w - ww, p, q, r, de, dt, da, dr, thrust_scale)
    ax, ay, az = fx * inv_m, fy * inv_m, fz * inv_m
    xdot = (c00 * u + c01 * v + c02 * w,                 # Eq. 2.25
            c10 * u + c11 * v + c12 * w,
            c20 * u + c21 * v + c22 * w,
            r * v - q * w + ax + g * c20,                 # Eq. 2.24, forces
            p * w - r * u + ay + g * c21,
            q * u - p * v + az + g * c22,
            0.5 * (-p * e1 - q * e2 - r * e3),            # Eq. 2.26, quaternion form
            0.5 * (p * e0 + r * e2 - q * e3),
            0.5 * (q * e0 - r * e1 + p * e3),
            0.5 * (r * e0 + q * e1 - p * e2),
            g1 * p * q - g2 * q * r + g3 * l_mom + g4 * n_mom,   # Eq. 2.24, moments
            g5 * p * r - g6 * (p * p - r * r) + m_mom * inv_jy,
            g7 * p * q - g1 * q * r + g4 * l_mom + g8 * n_mom)
    return xdot, (ax, ay, az), (va, alpha, beta)


@njit
def _axpy(x, h, k):
    """x + h k on 13-tuples."""
    return (x[0] + h * k[0], x[1] + h * k[1], x[2] + h * k[2], x[3] + h * k[3], x[4] + h * k[4],
            x[5] + h * k[5], x[6] + h * k[6], x[7] + h * k[7], x[8] + h * k[8], x[9] + h * k[9],
            x[10] + h * k[10], x[11] + h * k[11], x[12] + h * k[12])


@njit
def rk4_step_c(c, x, h, de, dt, da, dr, wn, we, wd, gu, gv, gw, thrust_scale):
    """One classical Runge-Kutta step of length ``h`` on the 13-tuple ``x``; the quaternion is
    renormalised. Returns the new 13-tuple."""
    k1 = derivative_c(c, x, de, dt, da, dr, wn, we, wd, gu, gv, gw, thrust_scale)[0]
    h2 = 0.5 * h
    k2 = derivative_c(c, _axpy(x, h2, k1), de, dt, da, dr, wn, we, wd, gu, gv, gw, thrust_scale)[0]
    k3 = derivative_c(c, _axpy(x, h2, k2), de, dt, da, dr, wn, we, wd, gu, gv, gw, thrust_scale)[0]
    k4 = derivative_c(c, _axpy(x, h, k3), de, dt, da, dr, wn, we, wd, gu, gv, gw, thrust_scale)[0]
    h6 = h / 6.0
    s = (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0], k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1],
         k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2], k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3],
         k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4], k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5],
         k1[6] + 2.0 * (k2[6] + k3[6]) + k4[6], k1[7] + 2.0 * (k2[7] + k3[7]) + k4[7],
         k1[8] + 2.0 * (k2[8] + k3[8]) + k4[8], k1[9] + 2.0 * (k2[9] + k3[9]) + k4[9],
         k1[10] + 2.0 * (k2[10] + k3[10]) + k4[10], k1[11] + 2.0 * (k2[11] + k3[11]) + k4[11],
         k1[12] + 2.0 * (k2[12] + k3[12]) + k4[12])
    o = _axpy(x, h6, s)
    n = 1.0 / math.sqrt(o[6] * o[6] + o[7] * o[7] + o[8] * o[8] + o[9] * o[9])
    return (o[0], o[1], o[2], o[3], o[4], o[5], o[6] * n, o[7] * n, o[8] * n, o[9] * n, o[10], o[11], o[12])


@njit
def flight_outputs_c(c, x, de, dt, da, dr, wn, we, wd, gu, gv, gw, thrust_scale):
    """What sensors see of the 13-state ``x`` in flight: ``(phi, theta, psi, vn, ve, vd, fx, fy,
    fz, va, alpha, beta, C_b^n)`` -- Euler angles, NED velocity (Eq. 2.25), the specific force in
    body axes (the aerodynamic and propulsive force per unit mass, Eq. 2.24 without gravity) and
    the air data (Eqs. 3.4-3.6) against the air mass moving with the wind and gust."""
    pn, pe, pd, u, v, w, e0, e1, e2, e3, p, q, r = x
    dcm = rotation_body_to_ned(e0, e1, e2, e3)
    (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = dcm
    phi, theta, psi = quaternion_to_euler(e0, e1, e2, e3)
    wu = c00 * wn + c10 * we + c20 * wd + gu
    wv = c01 * wn + c11 * we + c21 * wd + gv
    ww = c02 * wn + c12 * we + c22 * wd + gw
    f = forces_moments_c(c, u - wu, v - wv, w - ww, p, q, r, de, dt, da, dr, thrust_scale)
    m = c[42]
    return (phi, theta, psi, c00 * u + c01 * v + c02 * w, c10 * u + c11 * v + c12 * w,
            c20 * u + c21 * v + c22 * w, f[0] / m, f[1] / m, f[2] / m, f[6], f[7], f[8], dcm)


def _state(x) -> tuple:
    return tuple(float(v) for v in x)


def derivative(af, x, de, dt, da, dr, wind_n=0.0, wind_e=0.0, wind_d=0.0, gust_u=0.0,
               gust_v=0.0, gust_w=0.0, thrust_scale=1.0):
    """Time derivative of the 13-state ``x`` (quaternion form). Returns a 13-tuple."""
    return derivative_c(coefficients(af), _state(x), float(de), float(dt), float(da), float(dr),
                        float(wind_n), float(wind_e), float(wind_d), float(gust_u), float(gust_v),
                        float(gust_w), float(thrust_scale))[0]


def rk4_step(af, x, h, de, dt, da, dr, wind_ned=(0.0, 0.0, 0.0), gust_body=(0.0, 0.0, 0.0),
             thrust_scale=1.0):
    """One classical Runge-Kutta step of length ``h``; the quaternion is renormalised.
    Returns the new state as a 13-tuple."""
    wn, we, wd = wind_ned
    gu, gv, gw = gust_body
    return rk4_step_c(coefficients(af), _state(x), float(h), float(de), float(dt), float(da), float(dr),
                      float(wn), float(we), float(wd), float(gu), float(gv), float(gw), float(thrust_scale))


@njit
def euler_derivative_c(c, s, de, dt, da, dr, wn, we, wd):
    """The derivative in Euler-angle form on the 12-tuple ``s`` (see :func:`euler_derivative`)."""
    pn, pe, pd, u, v, w, phi, theta, psi, p, q, r = s
    e0, e1, e2, e3 = euler_to_quaternion(phi, theta, psi)
    d = derivative_c(c, (pn, pe, pd, u, v, w, e0, e1, e2, e3, p, q, r), de, dt, da, dr, wn, we, wd,
                     0.0, 0.0, 0.0, 1.0)[0]
    sph, cph = math.sin(phi), math.cos(phi)
    tth, cth = math.tan(theta), math.cos(theta)
    return (d[0], d[1], d[2], d[3], d[4], d[5],
            p + sph * tth * q + cph * tth * r,       # Eq. 2.26b
            cph * q - sph * r,
            (sph * q + cph * r) / cth,
            d[10], d[11], d[12])


@njit
def _axpy12(x, h, k):
    """x + h k on 12-tuples."""
    return (x[0] + h * k[0], x[1] + h * k[1], x[2] + h * k[2], x[3] + h * k[3], x[4] + h * k[4],
            x[5] + h * k[5], x[6] + h * k[6], x[7] + h * k[7], x[8] + h * k[8], x[9] + h * k[9],
            x[10] + h * k[10], x[11] + h * k[11])


@njit
def euler_rk4_c(c, s, h, de, dt, da, dr):
    """One classical Runge-Kutta step of length ``h`` of the Euler-angle form, calm air (the
    book filters' model prediction, Eq. 4.30 over their 0.1 s step). Returns a 12-tuple."""
    k1 = euler_derivative_c(c, s, de, dt, da, dr, 0.0, 0.0, 0.0)
    h2 = 0.5 * h
    k2 = euler_derivative_c(c, _axpy12(s, h2, k1), de, dt, da, dr, 0.0, 0.0, 0.0)
    k3 = euler_derivative_c(c, _axpy12(s, h2, k2), de, dt, da, dr, 0.0, 0.0, 0.0)
    k4 = euler_derivative_c(c, _axpy12(s, h, k3), de, dt, da, dr, 0.0, 0.0, 0.0)
    t = (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0], k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1],
         k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2], k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3],
         k1[4] + 2 * k2[4] + 2 * k3[4] + k4[4], k1[5] + 2 * k2[5] + 2 * k3[5] + k4[5],
         k1[6] + 2 * k2[6] + 2 * k3[6] + k4[6], k1[7] + 2 * k2[7] + 2 * k3[7] + k4[7],
         k1[8] + 2 * k2[8] + 2 * k3[8] + k4[8], k1[9] + 2 * k2[9] + 2 * k3[9] + k4[9],
         k1[10] + 2 * k2[10] + 2 * k3[10] + k4[10], k1[11] + 2 * k2[11] + 2 * k3[11] + k4[11])
    return _axpy12(s, h / 6.0, t)


def euler_derivative(af, s, controls, wind_ned=(0.0, 0.0, 0.0)):
    """Derivative in Euler-angle form for trim and linearisation.

    ``s = [pn, pe, pd, u, v, w, phi, theta, psi, p, q, r]``, ``controls = (de, dt, da, dr)``.
    Attitude rates follow Eq. 2.26b. Returns a 12-list.
    """
    de, dt, da, dr = controls
    wn, we, wd = wind_ned
    return list(euler_derivative_c(coefficients(af), _state(s), float(de), float(dt), float(da), float(dr),
                                   float(wn), float(we), float(wd)))
