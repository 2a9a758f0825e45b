"""An independent implementation of the Zagi equations for checking the simulator (tests only).

Written from the equations, not from ``sitl``: Euler-angle 6-DOF (Eqs. 2.24-2.26) with the
moment equations solved as the 2x2 inertia system, forces from Table 2.2 in stability-axis form,
and exact Jacobians by sympy's symbolic differentiation.
"""

import sympy as sp

STATE = sp.symbols("u v w p q r phi theta psi h")
INPUT = sp.symbols("d_e d_t d_a d_r")


def equations(af):
    """Symbolic xdot for [u v w p q r phi theta psi h] with book-style parameters ``af``."""
    u, v, w, p, q, r, phi, theta, psi, h = STATE
    de, dt, da, dr = INPUT
    va = sp.sqrt(u ** 2 + v ** 2 + w ** 2)
    alpha = sp.atan(w / u)
    beta = sp.asin(v / va)
    M, a0 = af["M"], af["alpha0"]
    sig = (1 + sp.exp(-M * (alpha - a0)) + sp.exp(M * (alpha + a0))) / (
        (1 + sp.exp(-M * (alpha - a0))) * (1 + sp.exp(M * (alpha + a0))))
    cl = (1 - sig) * (af["CL0"] + af["CL_alpha"] * alpha) + sig * 2 * sp.sin(alpha) ** 2 * sp.cos(alpha)
    cd = (1 - sig) * (af["CD0"] + af["CD_alpha"] * alpha) + sig * 2 * sp.sin(alpha) ** 2
    qbar = sp.Rational(1, 2) * af["rho"] * va ** 2 * af["S"]
    b, c = af["b"], af["c"]
    ph, qh, rh = b * p / (2 * va), c * q / (2 * va), b * r / (2 * va)
    lift = qbar * (cl + af["CL_q"] * qh + af["CL_de"] * de)
    drag = qbar * (cd + af["CD_q"] * qh + af["CD_de"] * de)
    thrust = sp.Rational(1, 2) * af["rho"] * af["S_prop"] * af["C_prop"] * ((af["k_motor"] * dt) ** 2 - va ** 2)
    m, g = af["mass"], af["g"]
    fx = -drag * sp.cos(alpha) + lift * sp.sin(alpha) + thrust - m * g * sp.sin(theta)
    fz = -drag * sp.sin(alpha) - lift * sp.cos(alpha) + m * g * sp.cos(theta) * sp.cos(phi)
    fy = qbar * (af["CY0"] + af["CY_beta"] * beta + af["CY_p"] * ph + af["CY_r"] * rh
                 + af["CY_da"] * da + af["CY_dr"] * dr) + m * g * sp.cos(theta) * sp.sin(phi)
    L = qbar * b * (af["Cl0"] + af["Cl_beta"] * beta + af["Cl_p"] * ph + af["Cl_r"] * rh
                    + af["Cl_da"] * da + af["Cl_dr"] * dr)
    Mm = qbar * c * (af["Cm0"] + af["Cm_alpha"] * alpha + af["Cm_q"] * qh + af["Cm_de"] * de)
    N = qbar * b * (af["Cn0"] + af["Cn_beta"] * beta + af["Cn_p"] * ph + af["Cn_r"] * rh
                    + af["Cn_da"] * da + af["Cn_dr"] * dr)
    Ixx, Iyy, Izz, Ixz = af["Jx"], af["Jy"], af["Jz"], af["Jxz"]
    # Eq. 2.24 force equations: F = m (Vdot + omega x V)
    udot = fx / m - q * w + r * v
    vdot = fy / m - r * u + p * w
    wdot = fz / m - p * v + q * u
    # moment equations (Nelson): [Ixx -Ixz; -Ixz Izz] [pdot rdot] = ...
    rhs_l = L - q * r * (Izz - Iyy) + p * q * Ixz
    rhs_n = N - p * q * (Iyy - Ixx) - q * r * Ixz
    det = Ixx * Izz - Ixz ** 2
    pdot = (Izz * rhs_l + Ixz * rhs_n) / det
    rdot = (Ixz * rhs_l + Ixx * rhs_n) / det
    qdot = (Mm + p * r * (Izz - Ixx) - (p ** 2 - r ** 2) * Ixz) / Iyy
    phidot = p + (q * sp.sin(phi) + r * sp.cos(phi)) * sp.tan(theta)      # Eq. 2.26b
    thetadot = q * sp.cos(phi) - r * sp.sin(phi)
    psidot = (q * sp.sin(phi) + r * sp.cos(phi)) / sp.cos(theta)
    hdot = u * sp.sin(theta) - v * sp.sin(phi) * sp.cos(theta) - w * sp.cos(phi) * sp.cos(theta)
    return sp.Matrix([udot, vdot, wdot, pdot, qdot, rdot, phidot, thetadot, psidot, hdot])


def linear_blocks(af, trim):
    """(xdot at trim, A_lon, B_lon, A_lat, B_lat) of the reference model, in the ordering
    lon (u, w, q, theta, h; d_e, d_t) and lat (v, p, r, phi, psi; d_a, d_r)."""
    import numpy as np
    f = equations(af)
    u, v, w, p, q, r, phi, theta, psi, h = STATE
    de, dt, da, dr = INPUT
    point = {u: trim.u, v: trim.v, w: trim.w, p: trim.p, q: trim.q, r: trim.r, phi: trim.phi,
             theta: trim.theta, psi: trim.psi, h: 0.0, de: trim.elevator, dt: trim.throttle,
             da: trim.aileron, dr: trim.rudder}
    rows = {"u": 0, "v": 1, "w": 2, "p": 3, "q": 4, "r": 5, "phi": 6, "theta": 7, "psi": 8, "h": 9}

    def block(states, inputs):
        fs = sp.Matrix([f[rows[s]] for s in states])
        a = fs.jacobian([STATE[rows[s]] for s in states]).subs(point).evalf()
        b = fs.jacobian(inputs).subs(point).evalf()
        return np.array(a.tolist(), dtype=float), np.array(b.tolist(), dtype=float)

    xdot = np.array(f.subs(point).evalf().tolist(), dtype=float).ravel()
    a_lon, b_lon = block(("u", "w", "q", "theta", "h"), [de, dt])
    a_lat, b_lat = block(("v", "p", "r", "phi", "psi"), [da, dr])
    return xdot, a_lon, b_lon, a_lat, b_lat
