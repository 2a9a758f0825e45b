"""Path following laws of Beard & McLain (Small Unmanned Aircraft, Ch. 10).

Straight line from ``r`` along unit direction ``q`` (Eq. 10.8)::

    chi_q = atan2(q_e, q_n),  e_py = -sin(chi_q)(p_n - r_n) + cos(chi_q)(p_e - r_e)
    chi_c = chi_q - chi_inf (2/pi) atan(k_path e_py)

Orbit of centre ``c``, radius ``rho``, direction ``lam`` (+1 clockwise, Eq. 10.13)::

    d = |p - c|,  varphi = atan2(p_e - c_e, p_n - c_n)
    chi_c = varphi + lam (pi/2 + atan(k_orbit (d - rho) / rho))
"""

from __future__ import annotations

import math


def _wrap_near(angle: float, ref: float) -> float:
    """``angle`` shifted by multiples of 2 pi to lie within pi of ``ref``."""
    return ref + (angle - ref + math.pi) % (2 * math.pi) - math.pi


def follow_line(pn, pe, chi, rn, re, qn, qe, chi_inf, k_path):
    """(chi_c, cross-track error e_py) for the line through (rn, re) along (qn, qe)."""
    chi_q = _wrap_near(math.atan2(qe, qn), chi)
    e_py = -math.sin(chi_q) * (pn - rn) + math.cos(chi_q) * (pe - re)
    return chi_q - chi_inf * (2.0 / math.pi) * math.atan(k_path * e_py), e_py


def follow_orbit(pn, pe, chi, cn, ce, rho, lam, k_orbit):
    """(chi_c, radial error d - rho) for the orbit about (cn, ce)."""
    d = math.hypot(pn - cn, pe - ce)
    varphi = _wrap_near(math.atan2(pe - ce, pn - cn), chi)
    return varphi + lam * (math.pi / 2 + math.atan(k_orbit * (d - rho) / rho)), d - rho
