"""The measurement frame and the navigation state (SI units, NED about home, radians)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Measurements:
    """One sensor frame (HIL_SENSOR, and what came with it). Flags say what is valid."""
    t: float
    gyro: tuple = (0.0, 0.0, 0.0)
    acc: tuple = (0.0, 0.0, 0.0)
    mag: tuple = (0.0, 0.0, 0.0)
    pressure: float = 101325.0        # Pa
    temperature: float = 15.0         # degC
    gyro_ok: bool = False
    acc_ok: bool = False
    mag_ok: bool = False
    baro_ok: bool = False
    diff_pressure: float = 0.0        # Pa
    diff_ok: bool = False
    aoa: tuple = (0.0, 0.0, 0.0)
    aos: tuple = (0.0, 0.0)
    tas: tuple = (0.0, 0.0, 0.0)
    airdata_valid: int = 0            # bits 0-2 AoA, 3-4 AoS, 5-7 TAS
    attitude: tuple = (0.0, 0.0, 0.0)
    attitude_ok: bool = False
    gps: dict | None = None           # a new fix this frame: lat, lon, alt, vn, ve, vd, fix_type


@dataclass
class NavState:
    """The autopilot's estimate. ``h`` is height above home; ``u, v, w`` air-relative body
    velocity (Eq. 3.7); ``chi`` course over ground."""
    t: float = 0.0
    phi: float = 0.0
    theta: float = 0.0
    psi: float = 0.0
    p: float = 0.0
    q: float = 0.0
    r: float = 0.0
    pn: float = 0.0
    pe: float = 0.0
    h: float = 0.0
    h_baro: float = 0.0               # the navigation filter's height, before the book filter
    vn: float = 0.0
    ve: float = 0.0
    vd: float = 0.0
    vd_inertial: float = 0.0          # the climb rate of accelerometers and GPS, without the barometer
    lat: float = 0.0
    lon: float = 0.0
    alt: float = 0.0                  # m MSL
    airspeed: float = 0.0
    alpha: float = 0.0
    beta: float = 0.0
    u: float = 0.0
    v: float = 0.0
    w: float = 0.0
    wind_n: float = 0.0
    wind_e: float = 0.0
    wind_d: float = 0.0
    groundspeed: float = 0.0
    chi: float = 0.0
    home: tuple | None = None         # (lat, lon, alt MSL) once the first GPS fix set it
    healthy: dict = field(default_factory=dict)   # sensor name -> bool (valid recently)
    # sensor families whose valid data the estimator holds faulty now (the book filter's sensor
    # verdict): their SYS_STATUS health bit is cleared, but their data is not "lost"
    distrusted: frozenset = frozenset()

    def sensor_ok(self, name: str) -> bool:
        """What SYS_STATUS says of a sensor family: valid recently and not held faulty."""
        return bool(self.healthy.get(name, False)) and name not in self.distrusted

    def book_states(self) -> list[float]:
        """The book's 9 states (Eq. 4.30), absolute values: u w q theta h beta p r phi."""
        return [self.u, self.w, self.q, self.theta, self.h, self.beta, self.p, self.r, self.phi]
