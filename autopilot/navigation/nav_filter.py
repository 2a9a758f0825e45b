"""The navigation filter: attitude, position, velocity, air data and wind from the sensors.

It always runs (every EST_TYPE): the book's filters of :mod:`autopilot.navigation.book_filter`
correct its output, they do not replace it (:class:`autopilot.navigation.FlightEstimator`).

- attitude: Euler rates from the gyros (Eq. 2.26b), pulled towards the attitude reference unit
  with time constant ``EST_ATT_TAU`` (a complementary filter); gyro-only while the unit is out;
- position and velocity: a Kalman filter per NED axis on [position, velocity], driven by the
  accelerometers' specific force rotated to NED plus gravity, updated by GPS position and
  velocity (north, east) and by barometric height and GPS vertical velocity (down); the down
  axis once more without the barometer (``vd_inertial``: the climb rate the RAKF-bank predicts
  its barometric height with, which must not already follow the barometer);
- height above home from the barometer: pressure altitude (Eq. 3.15, standard setting) minus
  the home altitude (given, or the first GPS fix's);
- air data: the Ch. 7 air-data FDI with federated fusion (:class:`autopilot.estimation.AirDataFDI`,
  ``FDI_*`` parameters) against the velocity estimate: a faulty TAS, AoA or AoS sensor is
  isolated and replaced by its twin, and the fused air data and wind feed the controllers; with
  ``FDI_ENABLE = 0`` or without a GPS fix, the mean of the valid sensors and a low-passed wind
  (``EST_WIND_TAU``); u, v, w by Eq. 3.7.

This is the navigation core the fault-tolerant filters of Chs. 4-7 (EST_TYPE 0-3) sit on.
"""

from __future__ import annotations

import math

from numpy.linalg import LinAlgError

from contract import atmosphere, geodesy
from contract.hil import AOA_BIT, AOS_BIT, TAS_BIT, TAS_BITS
from contract.severity import SEV_CRITICAL, SEV_NOTICE

from ..estimation import AirDataFDI
from ..estimation.airspeed_check import AirspeedCheck
from .state import Measurements, NavState

__all__ = ["AxisKF", "NavFilter"]

G = 9.81


class AxisKF:
    """Kalman filter on [position, velocity] of one axis with an acceleration input."""

    __slots__ = ("x", "v", "p11", "p12", "p22", "q")

    def __init__(self, accel_sd: float):
        self.x = self.v = 0.0
        self.p11, self.p12, self.p22 = 100.0, 0.0, 25.0
        self.q = accel_sd * accel_sd

    def predict(self, a: float, dt: float):
        self.x += self.v * dt + 0.5 * a * dt * dt
        self.v += a * dt
        q, dt2 = self.q, dt * dt
        p11 = self.p11 + dt * (2 * self.p12 + dt * self.p22) + q * dt2 * dt2 / 4
        p12 = self.p12 + dt * self.p22 + q * dt2 * dt / 2
        self.p11, self.p12, self.p22 = p11, p12, self.p22 + q * dt2

    def update_pos(self, z: float, r: float):
        s = self.p11 + r
        k1, k2 = self.p11 / s, self.p12 / s
        e = z - self.x
        self.x += k1 * e
        self.v += k2 * e
        self.p11, self.p12, self.p22 = (1 - k1) * self.p11, (1 - k1) * self.p12, self.p22 - k2 * self.p12

    def update_vel(self, z: float, r: float):
        s = self.p22 + r
        k1, k2 = self.p12 / s, self.p22 / s
        e = z - self.v
        self.x += k1 * e
        self.v += k2 * e
        self.p11, self.p12, self.p22 = self.p11 - k1 * self.p12, (1 - k2) * self.p12, (1 - k2) * self.p22


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class NavFilter:
    """See the module docstring. ``step(meas)`` returns the updated :class:`NavState`.

    ``events`` collects (severity, text) of the air-data FDI's isolations; ``tas_ratio`` is the
    FDI's largest set statistic over its threshold at its last step (0 before).
    """

    def __init__(self, params):
        self.params = params
        self.nav = NavState()
        self._t = None
        self._att_init = False
        self._kf = [AxisKF(params["EST_ACC_SD"]) for _ in range(3)]
        # the down axis once more without the barometer: the climb rate the RAKF-bank predicts
        # its height with must not carry the barometer it then tests (NavState.vd_inertial)
        self._kd_inertial = AxisKF(params["EST_ACC_SD"])
        self._gps_init = False
        self._baro_init = False
        self.fdi = None                 # built at the first air-data frame (parameters may change before)
        self.fdi_result = None
        self._fdi_pending = None        # (m, c, dt, v_ned) of a step for finish()
        self._fdi_half = None           # its first half's result (AirDataFDI.filter_step)
        #: the pending step's second half waits for the next frame's finish
        self.deferred = False
        self._fdi_hold = -1.0           # no FDI before this time (s): see restart_fdi
        self._fdi_count = -1
        self.tas_ratio = 0.0
        self.aspd = None                # common-mode airspeed check, built at the first use
        self.events: list[tuple[int, str]] = []
        self._last_ok: dict = {}

    def _fdi_step(self, m, c, dt, v_ned, half=None) -> None:
        r = self._airdata_fdi(m, c, dt, v_ned, half)
        nav = self.nav
        nav.wind_n, nav.wind_e, nav.wind_d = (float(v) for v in r.wind)

    def _fdi_failed(self, exc) -> None:
        self.events.append((SEV_CRITICAL, f"air-data FDI: numerical failure ({exc}); restarted"))
        self.fdi, self.fdi_result, self._fdi_pending, self._fdi_half = None, None, None, None

    def finish(self, split: bool = True) -> bool:
        """The work of the last frame that its reply need not wait for: the air-data FDI's step
        at its FDI_DIV rate (lockstep is serial; after the reply it overlaps the SITL's step).
        True if there was one. With ``split``, in two frames' gaps: its filters, then its
        decisions (:meth:`AirDataFDI.decide`) -- the whole step outlasted the SITL's step; its
        isolations and wind apply 10 ms later."""
        self.deferred = False
        if self._fdi_pending is None:
            return False
        pending = self._fdi_pending
        try:
            if self._fdi_half is None:
                m, c, dt, v_ned = pending
                self._fdi_half = self.fdi.filter_step(m.tas, m.aoa, m.aos, v_ned, c, m.airdata_valid)
                if split:
                    self.deferred = True              # the decisions at the next frame's finish
                    return True
            half, self._fdi_pending, self._fdi_half = self._fdi_half, None, None
            self._fdi_step(*pending, half=half)
        except (ArithmeticError, ValueError, LinAlgError) as exc:
            self._fdi_failed(exc)
        return True

    def step(self, m: Measurements) -> NavState:
        if not self.deferred:
            self.finish(split=False)    # if the caller did not (a test stepping the filter alone)
        self.deferred = False           # (a deferred half: at this frame's finish)
        nav, prm = self.nav, self.params
        dt = 0.01 if self._t is None else max(1e-4, min(0.1, m.t - self._t))
        self._t = m.t
        nav.t = m.t
        t, last, healthy = m.t, self._last_ok, nav.healthy
        for name, ok in (("gyro", m.gyro_ok), ("accel", m.acc_ok), ("mag", m.mag_ok),
                         ("baro", m.baro_ok), ("airspeed", bool(m.airdata_valid & TAS_BITS)),
                         ("attitude", m.attitude_ok)):
            if ok:                      # healthy: valid data within the last 0.5 s
                last[name] = t
            healthy[name] = t - last.get(name, -1e9) < 0.5
        if m.gps is not None and m.gps.get("fix_type", 0) >= 3:
            self._last_ok["gps_fix"] = m.t
        nav.healthy["gps"] = m.t - self._last_ok.get("gps_fix", -1e9) < 1.0
        if self.fdi is not None and ("tas", 0) in self.fdi.replaced:
            nav.healthy["airspeed"] = False          # the pitot (TAS1) is isolated by the FDI
        # -- attitude: complementary filter (Eq. 2.26b + attitude unit) --
        if m.gyro_ok:
            nav.p, nav.q, nav.r = m.gyro
        if not self._att_init and m.attitude_ok:
            nav.phi, nav.theta, nav.psi = m.attitude
            self._att_init = True
        else:
            sph, cph = math.sin(nav.phi), math.cos(nav.phi)
            cth = math.cos(nav.theta)
            cth = cth if abs(cth) > 1e-3 else 1e-3
            tth = math.sin(nav.theta) / cth
            p, q, r = nav.p, nav.q, nav.r
            nav.phi += dt * (p + (q * sph + r * cph) * tth)
            nav.theta += dt * (q * cph - r * sph)
            nav.psi += dt * (q * sph + r * cph) / cth
            if m.attitude_ok:
                k = min(1.0, dt / prm["EST_ATT_TAU"])
                nav.phi += k * _wrap(m.attitude[0] - nav.phi)
                nav.theta += k * (m.attitude[1] - nav.theta)
                nav.psi += k * _wrap(m.attitude[2] - nav.psi)
            nav.phi, nav.psi = _wrap(nav.phi), _wrap(nav.psi)
        # -- position / velocity --
        cph, sph = math.cos(nav.phi), math.sin(nav.phi)
        cth, sth = math.cos(nav.theta), math.sin(nav.theta)
        cps, sps = math.cos(nav.psi), math.sin(nav.psi)
        c = ((cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps),   # Eq. 2.25
             (cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps),
             (-sth, sph * cth, cph * cth))
        if m.acc_ok:
            f = m.acc
            a_ned = [c[i][0] * f[0] + c[i][1] * f[1] + c[i][2] * f[2] for i in range(3)]
            a_ned[2] += G
        else:
            a_ned = [0.0, 0.0, 0.0]
        kn, ke, kd = self._kf
        for kf, a in zip(self._kf, a_ned):
            kf.predict(a, dt)
        kdi = self._kd_inertial
        kdi.predict(a_ned[2], dt)
        if m.gps is not None and m.gps.get("fix_type", 0) >= 3:
            g = m.gps
            if nav.home is None:
                nav.home = (g["lat"], g["lon"], g["alt"])
            if not self._gps_init:
                self._gps_init = True
                kn.x, ke.x, _ = geodesy.geodetic_to_ned(g["lat"], g["lon"], g["alt"], nav.home)
                kn.v, ke.v, kd.v = g["vn"], g["ve"], g["vd"]
            n, e, _ = geodesy.geodetic_to_ned(g["lat"], g["lon"], g["alt"], nav.home)
            rp = prm["EST_GPS_POS_SD"] ** 2
            rv = prm["EST_GPS_VEL_SD"] ** 2
            kn.update_pos(n, rp)
            ke.update_pos(e, rp)
            kn.update_vel(g["vn"], rv)
            ke.update_vel(g["ve"], rv)
            kd.update_vel(g["vd"], rv)
            kdi.update_vel(g["vd"], rv)
        if m.baro_ok and nav.home is not None:
            # height above home: pressure altitude (Eq. 3.15, standard sea-level setting) - home MSL
            alt_p = atmosphere.altitude_from_pressure(m.pressure)
            if math.isfinite(alt_p):
                if not self._baro_init:
                    self._baro_init = True
                    kd.x, kd.p11 = -(alt_p - nav.home[2]), 1.0
                kd.update_pos(-(alt_p - nav.home[2]), 0.5 ** 2)
        nav.pn, nav.pe, nav.h = kn.x, ke.x, -kd.x
        nav.h_baro = nav.h
        nav.vn, nav.ve, nav.vd = kn.v, ke.v, kd.v
        # without a GPS fix there is no climb rate independent of the barometer: then the fused one
        nav.vd_inertial = kdi.v if nav.healthy["gps"] else kd.v
        if nav.home is not None:
            nav.lat, nav.lon, nav.alt = geodesy.ned_to_geodetic(nav.pn, nav.pe, kd.x, nav.home)
        nav.groundspeed = math.hypot(nav.vn, nav.ve)
        nav.chi = math.atan2(nav.ve, nav.vn) if nav.groundspeed > 1.0 else nav.psi
        # -- air data (Eq. 3.7) and wind --
        valid = m.airdata_valid
        tas = [m.tas[i] for i in range(3) if valid & (1 << (TAS_BIT + i))]
        if int(prm["ASPD_CHECK"]) and self._airspeed_failed(m.t, tas):
            tas = []                    # all TAS isolated together: fly on the synthetic airspeed
            nav.healthy["airspeed"] = False
        aoa = [m.aoa[i] for i in range(3) if valid & (1 << (AOA_BIT + i))]
        aos = [m.aos[i] for i in range(2) if valid & (1 << (AOS_BIT + i))]
        fused = False
        if (tas and aoa and aos and prm["FDI_ENABLE"] and nav.healthy.get("gps") and self._gps_init
                and m.t >= self._fdi_hold):
            self._fdi_count += 1
            div = int(prm["FDI_DIV"])
            try:
                if self.fdi is None:
                    self._fdi_step(m, c, dt * div, (nav.vn, nav.ve, nav.vd))
                elif (self._fdi_count + div // 2) % div == 0:
                    # the FDI's own step runs after this frame's reply (finish): its isolations
                    # and wind apply from the next frame, 10 ms later. Half a period after its
                    # first step, so its steps fall between the book filter's (both at 10 Hz):
                    # each fits in the time the SITL takes to step, together they did not
                    self._fdi_pending = (m, c, dt * div, (nav.vn, nav.ve, nav.vd))
                nav.airspeed, nav.alpha, nav.beta = self.fdi.fused(m.tas, m.aoa, m.aos, m.airdata_valid)
                fused = True
            except (ArithmeticError, ValueError, LinAlgError) as exc:   # restart the FDI, fly on the mean
                self._fdi_failed(exc)
        else:
            if aoa:
                nav.alpha = sum(aoa) / len(aoa)
            if aos:
                nav.beta = sum(aos) / len(aos)
            if tas:
                nav.airspeed = sum(tas) / len(tas)
            else:                       # no airspeed: ground velocity minus the wind estimate
                vb = [c[0][i] * (nav.vn - nav.wind_n) + c[1][i] * (nav.ve - nav.wind_e)
                      + c[2][i] * (nav.vd - nav.wind_d) for i in range(3)]
                nav.airspeed = math.sqrt(vb[0] ** 2 + vb[1] ** 2 + vb[2] ** 2)
        va, ca, cb = nav.airspeed, math.cos(nav.alpha), math.cos(nav.beta)
        nav.u, nav.v, nav.w = va * ca * cb, va * math.sin(nav.beta), va * math.sin(nav.alpha) * cb
        if tas and not fused:
            k = min(1.0, dt / prm["EST_WIND_TAU"])
            air = [c[i][0] * nav.u + c[i][1] * nav.v + c[i][2] * nav.w for i in range(3)]
            nav.wind_n += k * (nav.vn - air[0] - nav.wind_n)
            nav.wind_e += k * (nav.ve - air[1] - nav.wind_e)
            nav.wind_d += k * (nav.vd - air[2] - nav.wind_d)
        return nav

    def _airspeed_failed(self, t: float, tas: list) -> bool:
        """The common-mode airspeed check (:mod:`autopilot.estimation.airspeed_check`)."""
        nav, prm = self.nav, self.params
        if self.aspd is None:
            self.aspd = AirspeedCheck(prm["ASPD_FS_INNOV"], prm["ASPD_FS_INTEG"], prm["ASPD_STUCK_T"],
                                      prm["ASPD_FS_T_START"])
        st, event = self.aspd.step(t, tas, (nav.vn, nav.ve, nav.vd), (nav.wind_n, nav.wind_e, nav.wind_d),
                                   bool(nav.healthy.get("gps")) and self._gps_init)
        if event is not None:
            self.events.append((SEV_CRITICAL if event[0] else SEV_NOTICE, event[1]))
        return st.failed

    def restart_fdi(self, t: float, hold: float = 2.0) -> None:
        """Start the air-data FDI afresh ``hold`` s after ``t`` (arming). Its wind states are
        the difference of ground and air velocity: a release from the hand (or the SITL's frozen
        airborne start) changes that difference at once, which is no sensor's fault."""
        self.fdi = None
        self.fdi_result = None
        self._fdi_pending = self._fdi_half = None
        self._fdi_count = -1
        self._fdi_hold = t + hold

    def _airdata_fdi(self, m, c, dt, v_ned, half=None):
        prm = self.params
        if self.fdi is None:
            self.fdi = AirDataFDI(prm["FDI_TAS_SD"], prm["FDI_AOA_SD"], prm["FDI_AOS_SD"], prm["FDI_VEL_SD"],
                                  dt, airspeed=prm["NAV_CRUISE_SPD"], alpha=prm["FDI_ALPHA"],
                                  window=int(prm["FDI_WINDOW"]), sigma_attitude=(prm["FDI_ATT_SD"],) * 3,
                                  wind_sigma=prm["FDI_WIND_SD"], correlation_time=prm["FDI_WIND_TAU"],
                                  confirm_alpha=prm["FDI_CONF_ALPHA"])
        r = (self.fdi.step(m.tas, m.aoa, m.aos, v_ned, c, m.airdata_valid) if half is None
             else self.fdi.decide(half))
        for what, sensor, twin in r.events:
            if what == "isolated":
                self.events.append((SEV_CRITICAL, f"air-data FDI: {sensor} faulty, isolated; using {twin}"))
            else:
                self.events.append((SEV_NOTICE, f"air-data FDI: {sensor} healthy again, restored"))
        self.fdi_result = r
        self.tas_ratio = max(r.set_beta) / r.threshold
        return r

    def position_accuracy(self) -> tuple[float, float]:
        """1-sigma horizontal and vertical position accuracy (m) of the axis filters."""
        kn, ke, kd = self._kf
        return math.sqrt(kn.p11 + ke.p11), math.sqrt(kd.p11)
