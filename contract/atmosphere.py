"""The standard atmosphere both ends of the HIL link agree on (Eq. 3.15, Sec. 3.6.3).

R = 287 J/(kg K), p0 = 29.92 inHg = 101325 Pa, T0 = 15 degC, lapse rate 0.0065 K/m, as the
book defines it; g = 9.80665 m/s^2 (the ISA's own). The barometer of the SITL produces
pressure with :func:`pressure_at`; the autopilot recovers height with :func:`altitude_from_pressure`.
"""

import math

R_AIR = 287.0
P0 = 101325.0
T0 = 288.15
LAPSE = 0.0065
G_ISA = 9.80665
_EXP = G_ISA / (R_AIR * LAPSE)


def pressure_at(altitude_msl: float, p0: float = P0, t0: float = T0) -> float:
    """Static pressure (Pa) at ``altitude_msl`` (m): Eq. 3.15 solved for p."""
    return p0 * (1.0 - LAPSE * altitude_msl / t0) ** _EXP


def temperature_at(altitude_msl: float, t0: float = T0) -> float:
    """Static temperature (K) at ``altitude_msl`` (m)."""
    return t0 - LAPSE * altitude_msl


def altitude_from_pressure(pressure: float, p0: float = P0, t0: float = T0) -> float:
    """Barometric altitude (m), Eq. 3.15: h = T0/T_grad [1 - (p/p0)^(T_grad R / g)]."""
    if not pressure > 0.0:
        return math.nan
    return t0 / LAPSE * (1.0 - (pressure / p0) ** (1.0 / _EXP))


def density_at(altitude_msl: float, p0: float = P0, t0: float = T0) -> float:
    """ISA density (kg/m^3) at ``altitude_msl``."""
    return pressure_at(altitude_msl, p0, t0) / (R_AIR * temperature_at(altitude_msl, t0))
