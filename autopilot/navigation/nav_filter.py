"""The navigation filter: attitude, position, velocity, air data and wind from the sensors.

It always runs (every EST_TYPE): the book's filters of :mod:`autopilot.navigation.book_filter`
correct its output, they do not replace it (:class:`autopilot.navigation.FlightEstimator`).

- attitude: Euler rates from the gyros (Eq. 2.26b), pulled towards the attitude reference unit
  with time constant ``EST_ATT_TAU`` (a complementary filter); gyro-only while the unit is out;
  without the gyros, the rates from the attitude unit (a Kalman filter on each Euler angle);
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

import functools
import math

import numpy as np
from numpy.linalg import LinAlgError

from contract import atmosphere, geodesy
from contract.hil import AOA_BIT, AOS_BIT, TAS_BIT, TAS_BITS
from contract.severity import SEV_CRITICAL, SEV_NOTICE

from ..estimation import AirDataFDI
from ..estimation.aid_checks import (AttitudeCheck, GpsHeightCheck, GpsPositionCheck, HeadingCheck,
                                     NoiseCheck)
from ..estimation.airspeed_check import AirspeedCheck
from .state import Measurements, NavState

__all__ = ["AxisKF", "NavFilter"]

G = 9.81
_NONE: frozenset = frozenset()
#: the families whose health is "valid data within the last 0.5 s", in the order of the frame's flags
_HEALTH_FAMILIES = ("gyro", "accel", "mag", "baro", "airspeed", "attitude")
#: the sensor family (SYS_STATUS health bit) of each channel the checks name
FAMILY_OF = {"p": "gyro", "q": "gyro", "r": "gyro", "phi": "attitude", "theta": "attitude", "psi": "attitude",
             "h": "baro", "accelerometer x": "accel", "accelerometer y": "accel", "accelerometer z": "accel",
             "magnetometer x": "mag", "magnetometer y": "mag", "magnetometer z": "mag",
             **{f"{s}{i}": "airspeed" for s in ("TAS", "AoA", "AoS") for i in (1, 2, 3)}}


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


@functools.lru_cache(maxsize=256)       # (a frame's valid bits are one of a few patterns)
def _air_selected(valid: int) -> tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]]:
    """The TAS, AoA and AoS sensors (indices) the air-data valid bits ``valid`` say are valid."""
    return (tuple(i for i in range(3) if valid & (1 << (TAS_BIT + i))),
            tuple(i for i in range(3) if valid & (1 << (AOA_BIT + i))),
            tuple(i for i in range(2) if valid & (1 << (AOS_BIT + i))))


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
        self._euler_kf = None           # [angle, rate] filters on the attitude unit while the gyros are out
        self._kf = [AxisKF(params["EST_ACC_SD"]) for _ in range(3)]
        # the down axis once more without the barometer: the climb rate the RAKF-bank predicts
        # its height with must not carry the barometer it then tests (NavState.vd_inertial)
        self._kd_inertial = AxisKF(params["EST_ACC_SD"])
        self._gps_init = False
        self._baro_init = False
        self._baro_rejected = None      # t since when the barometer's height has been beyond its gate
        self._baro_h = 0.0              # the height it said then (m above home)
        self._alt_p: float | None = None  # the barometer's last pressure altitude (m MSL)
        self._alt_of = (math.nan, math.nan)  # (pressure, its altitude) of this frame's barometer
        self.baro_witness: GpsHeightCheck | None = None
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
        #: the aid-source checks (estimation.aid_checks): GPS position against the inertial
        #: prediction, the heading sources against each other and GPS course; built by
        #: :meth:`enable_checks` (the estimator that names faults runs them)
        self.gps_check: GpsPositionCheck | None = None
        self.gps_height_check: GpsHeightCheck | None = None
        self.heading_check: HeadingCheck | None = None
        self.attitude_check: AttitudeCheck | None = None
        self.noise_check: NoiseCheck | None = None
        self._noise_masks: dict = {}    # the noise check's validity masks, by the frame's flags
        #: the checks' steps of this frame, run after its reply (:meth:`run_checks`): lockstep is
        #: serial, and a check's verdict (seconds in the making) can wait 10 ms
        self.pending_checks: list = []
        self._dpsi = 0.0                # the gyros' heading change since the heading check's last update
        self._dv_ins = [0.0, 0.0, 0.0]  # the accelerometers' velocity change since the last GPS fix
        self._fix = None                # (t, vn, ve, vd) of the last GPS fix
        self.fixes = 0                  # GPS fixes flown on (the checks judge at each)
        #: measured states the book filter holds faulty this frame (set by the flight estimator):
        #: the checks leave those to it
        self.held: set[str] = set()

    def enable_checks(self, on: bool) -> None:
        """Run the aid-source checks (or not): each named fault is done without (a GPS fix beyond
        its gate is not used; a heading source held faulty no longer steers psi; accelerometers
        held faulty no longer drive the inertial prediction)."""
        if not on:
            self.gps_check = self.gps_height_check = self.baro_witness = self.heading_check = self.attitude_check = self.noise_check = None
            return
        prm = self.params
        if self.gps_check is None:
            self.gps_check = GpsPositionCheck(prm["EST_GPS_GATE"], drift_gate=prm["EST_GPS_DR_GATE"])
        if self.gps_height_check is None:
            self.gps_height_check = GpsHeightCheck(prm["EST_GPS_HGT_GATE"])
            # the same test of GPS height against the barometer's: the barometer's witness (the
            # two share nothing), read by the book filter before it names h; its own verdicts
            # name nothing
            self.baro_witness = GpsHeightCheck(prm["EST_GPS_HGT_GATE"])
        if self.heading_check is None:
            self.heading_check = HeadingCheck(sigma_att=prm["EST_ATTU_PSI_SD"], sigma_mag=prm["EST_MAG_PSI_SD"])
        if self.attitude_check is None:
            self.attitude_check = AttitudeCheck(sigma_att=prm["EST_ATTU_SD"], sigma_vel=prm["EST_GPS_VEL_SD"],
                                                att_tau=prm["EST_ATT_TAU"], sigma_psi=prm["EST_ATTU_PSI_SD"])
        if self.noise_check is None:
            self.noise_check = NoiseCheck(self._noise_floors(), angles=("phi", "psi"))

    def _rates_from_attitude(self, att, dt: float) -> tuple[float, float, float]:
        """The body rates without the gyros: per Euler angle a Kalman filter on [angle, rate]
        (:class:`AxisKF`, white angular acceleration ``EST_RATE_ACC_SD``) on the attitude unit,
        the rates by Eq. 2.26b inverted. It runs once a gap outlasts the sample hold
        (:mod:`.sample_hold`: shorter ones are the last reading), from the rates the gyros gave
        last."""
        prm, nav = self.params, self.nav
        kfs = self._euler_kf
        r_att, r_psi = prm["EST_ATTU_SD"] ** 2, prm["EST_ATTU_PSI_SD"] ** 2
        if kfs is None:
            sph, cph = math.sin(nav.phi), math.cos(nav.phi)
            cth = max(1e-3, math.cos(nav.theta))
            qr = nav.q * sph + nav.r * cph
            euler = (nav.p + qr * math.tan(nav.theta), nav.q * cph - nav.r * sph, qr / cth)
            kfs = self._euler_kf = [AxisKF(prm["EST_RATE_ACC_SD"]) for _ in range(3)]
            for kf, angle, rate, rr in zip(kfs, (nav.phi, nav.theta, nav.psi), euler, (r_att, r_att, r_psi)):
                kf.x, kf.v = angle, rate
                kf.p11, kf.p12, kf.p22 = rr, 0.0, (prm["EST_GYRO_SD"] * 10.0) ** 2
        for kf, z, rr in zip(kfs, att, (r_att, r_att, r_psi)):
            kf.predict(0.0, dt)
            kf.update_pos(kf.x + _wrap(z - kf.x), rr)     # roll and heading wrap at +-pi
            kf.x = _wrap(kf.x)
        (phi, dphi), (theta, dtheta), dpsi = (kfs[0].x, kfs[0].v), (kfs[1].x, kfs[1].v), kfs[2].v
        sph, cph, cth = math.sin(phi), math.cos(phi), math.cos(theta)
        return (dphi - dpsi * math.sin(theta), dtheta * cph + dpsi * sph * cth, -dtheta * sph + dpsi * cph * cth)

    def _noise_floors(self) -> dict:
        """The channels the noise check watches, with the noise each has at least (1 sigma)."""
        prm = self.params
        g, a, att, psi = prm["EST_GYRO_SD"], prm["EST_ACC_NOISE"], prm["EST_ATTU_SD"], prm["EST_ATTU_PSI_SD"]
        return {"p": g, "q": g, "r": g, "accelerometer x": a, "accelerometer y": a, "accelerometer z": a,
                "phi": att, "theta": att, "psi": psi, "magnetometer x": prm["EST_MAG_NOISE"],
                "magnetometer y": prm["EST_MAG_NOISE"], "magnetometer z": prm["EST_MAG_NOISE"],
                "h": prm["EST_BARO_SD"], **{f"TAS{i}": prm["FDI_TAS_SD"] for i in (1, 2, 3)},
                **{f"AoA{i}": prm["FDI_AOA_SD"] for i in (1, 2, 3)}, **{f"AoS{i}": prm["FDI_AOS_SD"] for i in (1, 2)}}

    def _noise_ok(self, key) -> np.ndarray:
        """The noise check's validity flags, channel by channel, for the frame's flags ``key``
        (gyro, accelerometer, attitude, magnetometer, barometer ok; the air-data valid bits)."""
        gyro, acc, att, mag, baro, valid = key
        ok = ((gyro,) * 3 + (acc,) * 3 + (att,) * 3 + (mag,) * 3 + (baro,)
              + tuple(bool(valid & (1 << (TAS_BIT + i))) for i in range(3))
              + tuple(bool(valid & (1 << (AOA_BIT + i))) for i in range(3))
              + tuple(bool(valid & (1 << (AOS_BIT + i))) for i in range(2)))
        return np.array(ok, dtype=np.bool_)

    def _noise_step(self, m, held) -> None:
        if not m.baro_ok:
            alt = math.nan
        elif m.pressure == self._alt_of[0]:
            alt = self._alt_of[1]           # (the frame the navigation filter flew on had the same)
        else:
            alt = atmosphere.altitude_from_pressure(m.pressure)
        values = (*m.gyro, *m.acc, *m.attitude, *m.mag, alt, *m.tas, *m.aoa, *m.aos)
        # (a frame's flags are one of a few combinations: their mask is built once each)
        key = (m.gyro_ok, m.acc_ok, m.attitude_ok, m.mag_ok, m.baro_ok, m.airdata_valid)
        ok = self._noise_masks.get(key)
        if ok is None:
            ok = self._noise_masks[key] = self._noise_ok(key)
        for failed, name, text in self.noise_check.step(values, ok, m.t):
            if name in held and name in self.noise_check.frozen:
                continue                 # the book filter has named it (its own freeze test): one report
            self.events.append((SEV_CRITICAL if failed else SEV_NOTICE, text))

    def baro_agrees(self) -> bool:
        """Whether GPS height bears the barometer out: learnt (past its warm-up) and within its
        gate now."""
        return self.baro_witness is not None and self.baro_witness.agrees

    def distrusted(self) -> frozenset[str]:
        """The sensor families the aid-source checks hold faulty now (SYS_STATUS health bits)."""
        nc, ac = self.noise_check, self.attitude_check
        if nc is None or not (nc.failed or nc.frozen or ac.failed or self.gps_check.status.failed
                              or self.heading_check.status.failed):
            return _NONE                # (the checks are built together, or not at all)
        out = set()
        if self.gps_check is not None and self.gps_check.status.failed:
            out.add("gps")
        hc = self.heading_check
        if hc is not None and hc.status.failed:
            out.add({"attitude psi": "attitude", "magnetometer": "mag", "GPS course": "gps"}[hc.status.culprit])
        ac = self.attitude_check
        if ac is not None and ac.failed:
            out.add(FAMILY_OF.get(ac.failed, "accel"))
        out.update(FAMILY_OF[name] for name in (*nc.failed, *nc.frozen))
        return frozenset(out)

    @property
    def accel_failed(self) -> bool:
        """Whether the accelerometers are held faulty (the inertial prediction does without them):
        named by the attitude check, or one frozen."""
        ac, nc = self.attitude_check, self.noise_check
        return (ac is not None and ac.failed.startswith("accelerometer")) or (
            nc is not None and bool(nc.frozen) and any(n.startswith("accelerometer") for n in nc.frozen))

    @property
    def accel_error(self) -> bool:
        """Whether an accelerometer is held faulty: by the attitude check, or for its noise
        (ESTIMATOR_STATUS ACCEL_ERROR)."""
        nc = self.noise_check
        if nc is None or not (nc.failed or nc.frozen or self.attitude_check.failed):
            return False
        return self.accel_failed or (bool(nc.failed) and any(n.startswith("accelerometer") for n in nc.failed))

    def _check_event(self, event) -> None:
        if event is not None:
            self.events.append((SEV_CRITICAL if event[0] else SEV_NOTICE, event[-1]))

    def _inertial_residual(self, m, c) -> None:
        """At a GPS fix: GPS velocity's change since the last fix less the accelerometers'
        integral over the interval, per second, turned to body axes (the attitude check)."""
        g, last = m.gps, self._fix
        self._fix = (m.t, g["vn"], g["ve"], g["vd"])
        dv, self._dv_ins = self._dv_ins, [0.0, 0.0, 0.0]
        if last is None or not (0.05 < m.t - last[0] < 1.0) or m.t < self._fdi_hold or self.nav.airspeed < 3.0:
            return
        fix_dt = m.t - last[0]
        r = [(g["vn"] - last[1] - dv[0]) / fix_dt, (g["ve"] - last[2] - dv[1]) / fix_dt,
             (g["vd"] - last[3] - dv[2]) / fix_dt]
        body = [c[0][i] * r[0] + c[1][i] * r[1] + c[2][i] * r[2] for i in range(3)]     # C^T r
        # a heading error dpsi turns the horizontal acceleration a (GPS velocity's change) the
        # prediction integrates by dpsi: it leaves dpsi (a_e, -a_n) in the residual -- judged
        # only while psi is the attitude unit's (else it is the heading check's, and its own)
        hc = self.heading_check
        if hc is None or not hc.status.failed:
            an, ae = (g["vn"] - last[1]) / fix_dt, (g["ve"] - last[2]) / fix_dt
            reg = [c[0][i] * ae - c[1][i] * an for i in range(3)]
        else:
            reg = None
        self.pending_checks.append((self._attitude_fix, (self.attitude_check, m.t, fix_dt, body, reg)))

    def _attitude_fix(self, ac, t, fix_dt, body, reg) -> None:
        self._check_event(ac.fix(t, fix_dt, body, reg))

    def _attitude_frame(self, ac, held, *args) -> None:
        ac.held = held
        self._check_event(ac.frame(*args))

    def _heading_reference(self, m) -> float | None:
        """What psi is pulled towards: the attitude unit's, or -- while the heading check holds it
        faulty -- the check's heading from the other sources, carried on by the gyros."""
        hc = self.heading_check
        if hc is not None and hc.status.failed and hc.status.culprit == "attitude psi":
            return _wrap(hc.psi + self._dpsi)
        ac = self.attitude_check
        if hc is not None and hc.x is not None and ac is not None and ac.failed == "psi":
            # the attitude check names the attitude unit's heading: the heading check's filter
            # without it (the magnetometer's and GPS course's heading)
            return _wrap(hc.heading_without("attitude psi") + self._dpsi)
        return m.attitude[2] if m.attitude_ok else None

    def _magnetic_heading(self, m) -> float | None:
        """psi of the magnetometer (Eq. 3.19 turned back by roll and pitch, plus the declination)."""
        if not m.mag_ok:
            return None
        nav = self.nav
        mx, my, mz = m.mag
        sph, cph, sth, cth = math.sin(nav.phi), math.cos(nav.phi), math.sin(nav.theta), math.cos(nav.theta)
        # the level frame: R_y(theta) R_x(phi) m_body
        y_l = cph * my - sph * mz
        x_l = cth * mx + sth * (sph * my + cph * mz)
        if x_l * x_l + y_l * y_l < 1e-8:
            return None
        return _wrap(math.atan2(-y_l, x_l) + math.radians(self.params["EST_MAG_DECL"]))

    def _heading_check_step(self, m) -> None:
        """At a GPS fix: the heading check's update (its sources at this frame), run after the
        frame's reply with the attitude check's verdict of this frame: while the rate gyros or
        roll and pitch are in doubt (a fault held on them, or being judged) the heading sources
        cannot be judged -- the magnetometer's heading leans on roll and pitch, every heading
        filter on the gyros between fixes."""
        hc, nav = self.heading_check, self.nav
        g = m.gps
        sph, cph, sth, cth = math.sin(nav.phi), math.cos(nav.phi), math.sin(nav.theta), math.cos(nav.theta)
        u, v, w = nav.u, nav.v, nav.w
        # the air velocity in the level frame (turned by roll, then pitch: R_y(theta) R_x(phi))
        y_l = cph * v - sph * w
        x_l = cth * u + sth * (sph * v + cph * w)
        att = m.attitude[2] if m.attitude_ok else None
        v_gps = (g["vn"], g["ve"]) if nav.airspeed > 3.0 else None
        self.pending_checks.append((self._heading_update, (
            hc, bool(self.held & {"phi", "theta", "p", "q", "r"}), m.t, self._dpsi, att, self._magnetic_heading(m),
            v_gps, (x_l, y_l), (nav.wind_n, nav.wind_e))))
        self._dpsi = 0.0

    def _heading_update(self, hc, held, t, dpsi, att, mag_psi, v_gps, air, wind) -> None:
        ac = self.attitude_check
        doubt = held or (ac is not None and (ac.doubtful or ac.failed not in ("", "psi")))
        hc.doubt = doubt
        event = hc.step(t, dpsi, att, None if doubt else mag_psi, v_gps, air, wind)
        if event is not None:
            self.events.append((SEV_CRITICAL if event[0] else SEV_NOTICE, event[1]))

    def run_checks(self) -> None:
        """The aid-source checks' steps of the last frame (:attr:`pending_checks`), in their order."""
        pending, self.pending_checks = self.pending_checks, []
        for check, args in pending:
            check(*args)

    def _fdi_step(self, m, c, dt, v_ned, half=None) -> None:
        r = self._airdata_fdi(m, c, dt, v_ned, half)
        nav = self.nav
        nav.wind_n, nav.wind_e, nav.wind_d = (float(v) for v in r.wind)

    def _fdi_failed(self, exc) -> None:
        self.events.append((SEV_CRITICAL, f"air-data FDI: numerical failure ({exc}); restarted"))
        self.fdi, self.fdi_result, self._fdi_pending, self._fdi_half = None, None, None, None

    def finish(self, split: bool = True) -> bool:
        """The work of the last frame that its reply need not wait for: the aid-source checks'
        steps (:meth:`run_checks`) and the air-data FDI's at its FDI_DIV rate (lockstep is
        serial; after the reply they overlap the SITL's step). True if the FDI's ran. With ``split``, in two frames' gaps: its filters, then its
        decisions (:meth:`AirDataFDI.decide`) -- the whole step outlasted the SITL's step; its
        isolations and wind apply 10 ms later."""
        self.deferred = False
        if self.pending_checks:
            self.run_checks()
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

    def step(self, m: Measurements, raw: Measurements | None = None) -> NavState:
        """One frame. ``m`` is what the navigation filter flies on (the book filter's substitute
        for an isolated attitude); ``raw`` the sensors as they read (default ``m``), which the
        aid-source checks judge."""
        raw = m if raw is None else raw
        if self.pending_checks:
            self.run_checks()           # the last frame's, if the caller did not finish it
        if not self.deferred:
            self.finish(split=False)    # if the caller did not (a test stepping the filter alone)
        self.deferred = False           # (a deferred half: at this frame's finish)
        nav, prm = self.nav, self.params
        dt = 0.01 if self._t is None else max(1e-4, min(0.1, m.t - self._t))
        self._t = m.t
        nav.t = m.t
        t, last, healthy = m.t, self._last_ok, nav.healthy
        for name, ok in zip(_HEALTH_FAMILIES, (m.gyro_ok, m.acc_ok, m.mag_ok, m.baro_ok, m.airdata_valid & TAS_BITS,
                                               m.attitude_ok)):
            if ok:                      # healthy: valid data within the last 0.5 s
                last[name] = t
                healthy[name] = True
            else:
                healthy[name] = t - last.get(name, -1e9) < 0.5
        if m.gps is not None and m.gps.get("fix_type", 0) >= 3:
            last["gps_fix"] = t
        healthy["gps"] = t - last.get("gps_fix", -1e9) < 1.0
        if self.fdi is not None and ("tas", 0) in self.fdi.replaced:
            nav.healthy["airspeed"] = False          # the pitot (TAS1) is isolated by the FDI
        # -- attitude: complementary filter (Eq. 2.26b + attitude unit) --
        # the rates over the frame: the mean of this reading and the last (the trapezoid: the
        # rectangle of this one alone lags by half a frame's angular acceleration, which moderate
        # turbulence makes a milliradian a frame -- what the attitude check reads as a disagreement)
        p0, q0, r0 = nav.p, nav.q, nav.r
        if m.gyro_ok:
            nav.p, nav.q, nav.r = m.gyro
            self._euler_kf = None
        elif m.attitude_ok and self._att_init:
            nav.p, nav.q, nav.r = self._rates_from_attitude(m.attitude, dt)
        if not self._att_init and m.attitude_ok:
            nav.phi, nav.theta, nav.psi = m.attitude
            self._att_init = True
        else:
            sph, cph = math.sin(nav.phi), math.cos(nav.phi)
            cth = math.cos(nav.theta)
            cth = cth if abs(cth) > 1e-3 else 1e-3
            tth = math.sin(nav.theta) / cth
            p, q, r = 0.5 * (p0 + nav.p), 0.5 * (q0 + nav.q), 0.5 * (r0 + nav.r)
            dpsi = dt * (q * sph + r * cph) / cth
            nav.phi += dt * (p + (q * sph + r * cph) * tth)
            nav.theta += dt * (q * cph - r * sph)
            nav.psi += dpsi
            self._dpsi += dpsi
            k = min(1.0, dt / prm["EST_ATT_TAU"])
            psi_ref = self._heading_reference(m) if self.heading_check is not None else (
                m.attitude[2] if m.attitude_ok else None)
            rho_psi = None if psi_ref is None else _wrap(psi_ref - nav.psi)
            if m.attitude_ok:
                rho_phi, rho_theta = _wrap(m.attitude[0] - nav.phi), m.attitude[1] - nav.theta
                nav.phi += k * rho_phi
                nav.theta += k * rho_theta
                if (self.attitude_check is not None and m.t >= self._fdi_hold and raw.attitude_ok
                        and self._euler_kf is None):
                    # the attitude unit as it reads against the gyros' propagation -- on the axes
                    # the book filter does not hold faulty (where it does, it has the fault); not
                    # while the rates come from the unit itself. The heading's pull says which
                    # gyro a disagreement is (not while psi is held faulty by the book filter)
                    self.pending_checks.append((self._attitude_frame, (
                        self.attitude_check, ("phi" in self.held, "theta" in self.held), m.t, dt,
                        _wrap(raw.attitude[0] - nav.phi + k * rho_phi), raw.attitude[1] - nav.theta + k * rho_theta,
                        None if "psi" in self.held else rho_psi, (nav.phi, nav.theta))))
            if rho_psi is not None:
                nav.psi += k * rho_psi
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
            c0, c1, c2 = c
            a_ned = [c0[0] * f[0] + c0[1] * f[1] + c0[2] * f[2], c1[0] * f[0] + c1[1] * f[1] + c1[2] * f[2],
                     c2[0] * f[0] + c2[1] * f[1] + c2[2] * f[2]]
            a_ned[2] += G
            dv = self._dv_ins
            dv[0] += a_ned[0] * dt
            dv[1] += a_ned[1] * dt
            dv[2] += a_ned[2] * dt
            if self.accel_failed:
                a_ned = [0.0, 0.0, 0.0]      # done without: GPS velocity carries the prediction
        else:
            a_ned = [0.0, 0.0, 0.0]
        kn, ke, kd = self._kf
        for kf, a in zip(self._kf, a_ned):
            kf.predict(a, dt)
        kdi = self._kd_inertial
        kdi.predict(a_ned[2], dt)
        if m.gps is not None and m.gps.get("fix_type", 0) >= 3:
            g = m.gps
            self.fixes += 1
            if self.attitude_check is not None:
                self._inertial_residual(m, c)
            if nav.home is None:
                nav.home = (g["lat"], g["lon"], g["alt"])
            if not self._gps_init:
                self._gps_init = True
                kn.x, ke.x, _ = geodesy.geodetic_to_ned(g["lat"], g["lon"], g["alt"], nav.home)
                kn.v, ke.v, kd.v = g["vn"], g["ve"], g["vd"]
            n, e, d = geodesy.geodetic_to_ned(g["lat"], g["lon"], g["alt"], nav.home)
            rp = prm["EST_GPS_POS_SD"] ** 2
            rv = prm["EST_GPS_VEL_SD"] ** 2
            use = True
            if self.gps_check is not None:
                use, event = self.gps_check.step((n - kn.x, e - ke.x), (kn.p11 + rp, ke.p11 + rp), t, (n, e),
                                                 (g["vn"], g["ve"]))
                if event is not None:
                    self.events.append((SEV_CRITICAL if event[0] else SEV_NOTICE, event[1]))
            if use:
                kn.update_pos(n, rp)
                ke.update_pos(e, rp)
            kn.update_vel(g["vn"], rv)
            ke.update_vel(g["ve"], rv)
            kd.update_vel(g["vd"], rv)
            kdi.update_vel(g["vd"], rv)
            if self.gps_height_check is not None:
                event = self.gps_height_check.step(t, -d, -kdi.x)
                if event is not None:
                    self.events.append((SEV_CRITICAL if event[0] else SEV_NOTICE, event[1]))
                if self._alt_p is not None:
                    self.baro_witness.step(t, -d, self._alt_p - nav.home[2])
        if m.baro_ok and nav.home is not None:
            # height above home: pressure altitude (Eq. 3.15, standard sea-level setting) - home MSL
            alt_p = atmosphere.altitude_from_pressure(m.pressure)
            self._alt_of = (m.pressure, alt_p)
            self._alt_p = alt_p if math.isfinite(alt_p) else None
            if math.isfinite(alt_p):
                if not self._baro_init:
                    self._baro_init = True
                    kd.x, kd.p11 = -(alt_p - nav.home[2]), 1.0
                z, r = -(alt_p - nav.home[2]), 0.5 ** 2
                # the innovation gate (PX4's EKF2_BARO_GATE, here in metres: the filter's r is
                # below the barometer's noise, and a gate in its SDs tripped in fault-free
                # flight): a height jump beyond it -- a scale error of the pressure is hundreds of
                # metres at once -- is not fused before the book filter has looked at it (an
                # unchecked one made the climb rate, the wind and the synthetic airspeed
                # 145 m/s); rejected for EST_BARO_RESET s, the barometer is taken again (the
                # prediction, not the sensor, may be what is wrong)
                if abs(z - kd.x) <= prm["EST_BARO_GATE"]:
                    self._baro_rejected = None
                    kd.update_pos(z, r)
                else:
                    self._baro_h = -z
                    if self._baro_rejected is None:
                        self._baro_rejected = t
                    elif t - self._baro_rejected >= prm["EST_BARO_RESET"]:
                        self._baro_rejected = None
                        kd.update_pos(z, r)
        nav.pn, nav.pe, nav.h = kn.x, ke.x, -kd.x
        # the barometric height the book filter measures: the fused one -- or, while the gate
        # rejects the barometer, what it says (the book filter is the one to judge it)
        nav.h_baro = nav.h if self._baro_rejected is None else self._baro_h
        nav.vn, nav.ve, nav.vd = kn.v, ke.v, kd.v
        # without a GPS fix there is no climb rate independent of the barometer: then the fused one
        nav.vd_inertial = kdi.v if nav.healthy["gps"] else kd.v
        if nav.home is not None:
            nav.lat, nav.lon, nav.alt = geodesy.ned_to_geodetic(nav.pn, nav.pe, kd.x, nav.home)
        nav.groundspeed = math.hypot(nav.vn, nav.ve)
        nav.chi = math.atan2(nav.ve, nav.vn) if nav.groundspeed > 1.0 else nav.psi
        # -- air data (Eq. 3.7) and wind --
        valid = m.airdata_valid
        sel = _air_selected(valid)
        tas = [m.tas[i] for i in sel[0]]
        if int(prm["ASPD_CHECK"]) and self._airspeed_failed(m.t, tas):
            tas = []                    # all TAS isolated together: fly on the synthetic airspeed
            nav.healthy["airspeed"] = False
        aoa = [m.aoa[i] for i in sel[1]]
        aos = [m.aos[i] for i in sel[2]]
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
        if (self.heading_check is not None and m.gps is not None and m.gps.get("fix_type", 0) >= 3
                and m.t >= self._fdi_hold):
            self._heading_check_step(raw)
        if self.noise_check is not None and m.t >= self._fdi_hold:
            # (the set of held states: the estimator gives a new one each frame, changes none)
            self.pending_checks.append((self._noise_step, (raw, self.held)))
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

    def hold_checks(self) -> None:
        """No air-data FDI and no aid-source check until :meth:`restart_fdi` (a landing's touchdown)."""
        self._fdi_hold = math.inf
        self.fdi = None
        self._fdi_pending = self._fdi_half = None

    def restart_fdi(self, t: float, hold: float = 2.0) -> None:
        """Start the air-data FDI afresh ``hold`` s after ``t`` (arming). Its wind states are
        the difference of ground and air velocity: a release from the hand (or the SITL's frozen
        airborne start) changes that difference at once, which is no sensor's fault."""
        self.fdi = None
        self.fdi_result = None
        self._fdi_pending = self._fdi_half = None
        self._fdi_count = -1
        self._fdi_hold = t + hold
        if self.heading_check is not None:    # the aid-source checks too (their wind, their means)
            self.enable_checks(False)
            self.enable_checks(True)
            self._fix = None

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
