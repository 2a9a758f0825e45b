"""WGS-84 conversions between the local NED frame about home and latitude/longitude/altitude.

Home is (lat0, lon0, alt0) in degrees and metres MSL; the flat-Earth tangent plane uses the
WGS-84 meridian and prime-vertical radii at home, which is exact to millimetres over the few
kilometres a Zagi mission covers.
"""

import functools
import math

#: Where a stack starts unless told (``--home``): PX4 SITL's default home (Zurich, 488 m MSL), so
#: maps and replays of the two line up.
DEFAULT_HOME = (47.397742, 8.545594, 488.0)

WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)


@functools.lru_cache(maxsize=64)      # (the navigation filter converts about one home 100 times a second)
def radii(lat_deg: float) -> tuple[float, float]:
    """Meridian (north) and prime-vertical (east) radii of curvature (m) at ``lat_deg``."""
    s = math.sin(math.radians(lat_deg))
    d = 1.0 - WGS84_E2 * s * s
    rn = WGS84_A / math.sqrt(d)
    rm = rn * (1.0 - WGS84_E2) / d
    return rm, rn


def ned_to_geodetic(north: float, east: float, down: float, home) -> tuple[float, float, float]:
    """NED offset (m) from ``home = (lat, lon, alt)`` -> (lat deg, lon deg, alt m MSL)."""
    lat0, lon0, alt0 = home
    lat = lat0 + math.degrees(north / radii(lat0)[0])
    lon = lon0 + math.degrees(east / _parallel_radius(lat0))
    return lat, lon, alt0 - down


@functools.lru_cache(maxsize=64)
def _parallel_radius(lat_deg: float) -> float:
    """The radius of the parallel at ``lat_deg`` (m): east metres per radian of longitude."""
    return radii(lat_deg)[1] * math.cos(math.radians(lat_deg))


def geodetic_to_ned(lat: float, lon: float, alt: float, home) -> tuple[float, float, float]:
    """(lat deg, lon deg, alt m MSL) -> NED offset (m) from ``home``."""
    lat0, lon0, alt0 = home
    rm, rn = radii(lat0)
    dlon = (lon - lon0 + 180.0) % 360.0 - 180.0
    return (math.radians(lat - lat0) * rm,
            math.radians(dlon) * rn * math.cos(math.radians(lat0)),
            alt0 - alt)


def validate_home(home) -> tuple[float, float, float]:
    """Check a home position; returns it as floats or raises ValueError saying what is wrong."""
    try:
        lat, lon, alt = (float(v) for v in home)
    except (TypeError, ValueError):
        raise ValueError(f"home must be LAT,LON,ALT, got {home!r}") from None
    if not all(math.isfinite(v) for v in (lat, lon, alt)):
        raise ValueError(f"home must be finite, got {home!r}")
    if not -85.0 <= lat <= 85.0:
        raise ValueError(f"home latitude {lat} is outside -85..85 deg")
    if not -180.0 <= lon <= 180.0:
        raise ValueError(f"home longitude {lon} is outside -180..180 deg")
    if not -500.0 <= alt <= 9000.0:
        raise ValueError(f"home altitude {alt} m is outside -500..9000 m")
    return lat, lon, alt
