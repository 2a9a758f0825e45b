"""The LQR and LQG controller families of Chapter 10 (CTRL_TYPE 1 and 2).

Gains come from python-control's ``lqr`` on the airframe's own linearisation at the trim of the
cruise airspeed (:func:`zagi_airframe.linearize` of the airframe model the autopilot was given,
``zagi-autopilot --model``), and are computed again whenever NAV_CRUISE_SPD or a weight (LQR_*) changes.

- **Longitudinal: speed and altitude** (Sec. 10.3, Eqs. 10.20-10.31). The state is the book's
  ``[z, u, w, q, theta, h]`` in deviations from trim, with ``z`` the integral of the speed error
  (Eq. 10.28's first row: z' = u_ref - u) and ``h`` taken as h - h_ref (the reference of
  Eq. 10.20-10.24, x_d = [0, 0, 0, 0, h_d]: h's column of A is zero, so A x_d = 0 = x_d').
  One design flies both: the speed weights of Eq. 10.30 (z 1000, u 10, w 1, q 1), theta's
  100000 and R = diag(100, 1) of the altitude design (Eqs. 10.25-10.26), and h at 300 -- the
  book's 10 takes 29 s to settle a 20 m step on the nonlinear SITL, its 30000 (Eq. 10.30)
  saturates the elevator at 2 cm of error; the book's designs are linear simulations.
- **Lateral: heading** (Sec. 10.4, Eqs. 10.32-10.34) on ``[v, p, r, phi, psi - psi_ref]`` with
  Q = diag(1, 10, 100, 10000, 1000), R = diag(100, 100). The heading reference is the guidance
  course; the error is the course error (they coincide in calm air), limited so the bank it
  asks for stays inside NAV_BANK_LIM.
- **LQG** (Sec. 10.5, Eqs. 10.37-10.42): the regulator is fed by a steady-state Kalman
  estimator of the same linear models, discretised at the control rate, instead of the
  navigation values directly. Its measurement noise is the sensors' (EST_* parameters), its
  process noise LQR_KF_QSCALE times the gust-driven model error.

All weights are parameters (LQR_*). Outputs are saturated at CTRL_*_LIM; the speed integrator
stops while the throttle is saturated. Taking over (``engage``) adds the difference to the
outputs in use and fades it out over LQR_BLEND_S seconds (bumpless transfer).
"""

from __future__ import annotations

import math

import numpy as np

from zagi_airframe import Airframe, linearize

from .types import Command, Surfaces
from .blocks import clamp

LON_WEIGHTS = ("LQR_Q_Z", "LQR_Q_U", "LQR_Q_W", "LQR_Q_Q", "LQR_Q_THETA", "LQR_Q_H", "LQR_R_E", "LQR_R_T")
LAT_WEIGHTS = ("LQR_Q_V", "LQR_Q_P", "LQR_Q_R", "LQR_Q_PHI", "LQR_Q_PSI", "LQR_R_A", "LQR_R_R")
H_ERR_MAX = 15.0         # m: larger altitude errors are flown as this (a climb, not a leap)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def design(params, af: Airframe) -> dict:
    """The gains and the linear models of airframe model ``af`` at the cruise trim, from the
    current weights."""
    import control
    lin = linearize(float(params["NAV_CRUISE_SPD"]), airframe=af)
    a, b = lin.A_lon, lin.B_lon                       # [u, w, q, theta, h], [elevator, throttle]
    a6 = np.zeros((6, 6))
    a6[0, 1] = -1.0                                   # Eq. 10.28: z' = -(u - u_ref)
    a6[1:, 1:] = a
    b6 = np.vstack([np.zeros((1, 2)), b])
    q_lon = np.diag([params[k] for k in LON_WEIGHTS[:6]])
    r_lon = np.diag([params[k] for k in LON_WEIGHTS[6:]])
    # the actuators' first-order lags (the airframe file) are states of the design model: the
    # book's weights on a lag-free model give gains that ring against the 0.5 s throttle lag
    tau_lon = (af.tau_elevator, af.tau_throttle)
    k_lon = _lqr_with_lags(control, a6, b6, q_lon, r_lon, tau_lon)
    q_lat = np.diag([params[k] for k in LAT_WEIGHTS[:5]])
    r_lat = np.diag([params[k] for k in LAT_WEIGHTS[5:]])
    tau_lat = (af.tau_aileron, af.tau_rudder)
    k_lat = _lqr_with_lags(control, lin.A_lat, lin.B_lat, q_lat, r_lat, tau_lat)
    return {"trim": lin.trim, "K_lon": k_lon, "K_lat": k_lat, "tau_lon": tau_lon, "tau_lat": tau_lat,
            "A_lon": a, "B_lon": b, "A_lat": lin.A_lat, "B_lat": lin.B_lat}


def _lqr_with_lags(control, a, b, q, r, taus):
    """LQR gain on [x, actuator positions] with x' = A x + B d, d' = (d_cmd - d) / tau."""
    n, m = b.shape
    lag = np.diag([1.0 / t for t in taus])
    aa = np.zeros((n + m, n + m))
    aa[:n, :n], aa[:n, n:], aa[n:, n:] = a, b, -lag
    bb = np.vstack([np.zeros((n, m)), lag])
    qq = np.zeros((n + m, n + m))
    qq[:n, :n] = q
    k, _, _ = control.lqr(aa, bb, qq, r)
    return np.asarray(k)


def kalman_gain(a, b, dt: float, q_diag, r_diag):
    """Steady-state discrete Kalman estimator (Eqs. 10.37-10.42) of x' = A x + B u + w, y = x + v:
    returns (A_d, B_d, L) with the zero-order-hold discretisation at ``dt``."""
    from scipy.linalg import expm, solve_discrete_are
    n, m = b.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = a * dt, b * dt
    e = expm(big)
    ad, bd = e[:n, :n], e[:n, n:]
    qd, rd = np.diag(q_diag) * dt, np.diag(r_diag)
    p = solve_discrete_are(ad.T, np.eye(n), qd, rd)          # a priori covariance
    gain = p @ np.linalg.inv(p + rd)
    return ad, bd, gain


class LqrFamily:
    name = "lqr"

    def __init__(self, params, model: Airframe):
        self.params = params
        self.model = model
        self._key = None
        self.z = 0.0
        self.last = Surfaces()
        self.theta_ref = math.nan
        self.phi_ref = math.nan
        self._offset = np.zeros(4)
        self._blend_t = 0.0
        self.act = np.zeros(4)          # the surfaces' positions (deviations), by the airframe's lags
        self._pending = None
        self._redesign()

    def _weights_key(self):
        p = self.params
        return (p["NAV_CRUISE_SPD"],) + tuple(p[k] for k in LON_WEIGHTS + LAT_WEIGHTS) + (p["LQR_KF_QSCALE"],)

    def _redesign(self):
        self.gains = design(self.params, self.model)
        self._key = self._weights_key()
        self.tr = self.gains["trim"]
        self._x_lon = self._x_lat = None

    def engage(self, nav, last: Surfaces | None) -> None:
        self.z = 0.0
        if last is not None:
            self.act = np.array([last.elevator - self.tr.elevator, last.throttle - self.tr.throttle,
                                 last.aileron, last.rudder])
        self._x_lon = self._x_lat = None
        self._pending = last

    def measured(self, nav, m):
        """The states as the sensors give them, unfiltered (the book's LQR assumes it knows
        them; in flight that is the measurements): rates from the gyros, angles from the
        attitude unit, height from the barometer, u, v, w from the air data of the Ch. 7
        selection. Without a sensor frame, or with a sensor invalid, the navigation value."""
        if m is None:
            return nav.u, nav.v, nav.w, nav.p, nav.q, nav.r, nav.phi, nav.theta, nav.h
        from contract import atmosphere
        h = nav.h
        if m.baro_ok and nav.home is not None:
            alt = atmosphere.altitude_from_pressure(m.pressure)
            h = alt - nav.home[2] if math.isfinite(alt) else nav.h
        p, q, r = m.gyro if m.gyro_ok else (nav.p, nav.q, nav.r)
        phi, theta = (m.attitude[0], m.attitude[1]) if m.attitude_ok else (nav.phi, nav.theta)
        return nav.u, nav.v, nav.w, p, q, r, phi, theta, h

    # the state vectors, in deviations from trim (overridden by LQG with its estimates)
    def states(self, nav, cmd: Command, dt: float, u_prev, m):
        tr = self.tr
        u, v, w, p, q, r, phi, theta, h = self.measured(nav, m)
        e_h = clamp(h - cmd.h, -H_ERR_MAX, H_ERR_MAX)
        x_lon = np.array([u - tr.u, w - tr.w, q, theta - tr.theta, e_h])
        x_lat = np.array([v, p, r, phi, self._heading_error(nav, cmd)])
        return x_lon, x_lat

    def _heading_error(self, nav, cmd):
        # the bank asked for must stay inside the limit: phi ~ K_psi/K_phi * error
        k = self.gains["K_lat"]
        lim = self.params["NAV_BANK_LIM"] * abs(k[0, 3] / k[0, 4]) if abs(k[0, 4]) > 1e-9 else 1.0
        lim = min(lim, 1.0)
        return clamp(_wrap(nav.chi - cmd.chi), -lim, lim)

    def step(self, nav, cmd: Command, dt: float, m=None) -> Surfaces:
        p = self.params
        if self._weights_key() != self._key:
            self._redesign()
        tr, g = self.tr, self.gains
        lim_e, lim_a, lim_r = p["CTRL_ELEV_LIM"], p["CTRL_AIL_LIM"], p["CTRL_RUD_LIM"]
        u_prev = np.array([self.last.elevator - tr.elevator, self.last.throttle - tr.throttle,
                           self.last.aileron, self.last.rudder])
        x_lon, x_lat = self.states(nav, cmd, dt, u_prev, m)
        # the speed reference enters through the integrator and the u deviation (Eq. 10.28)
        du_ref = cmd.airspeed - tr.Va
        x6 = np.concatenate([[self.z], x_lon])
        x6[1] -= du_ref * (tr.u / tr.Va)
        x6[2] -= du_ref * (tr.w / tr.Va)
        lon = -g["K_lon"] @ np.concatenate([x6, self.act[:2]])
        lat = -g["K_lat"] @ np.concatenate([x_lat, self.act[2:]])
        raw = np.array([tr.elevator + lon[0], tr.throttle + lon[1], lat[0], lat[1]])
        if self._pending is not None:          # bumpless: start where the old one was
            self._offset = np.array(self._pending.as_tuple()) - raw
            self._blend_t = p["LQR_BLEND_S"]
            self._pending = None
        if self._blend_t > 0:
            raw = raw + self._offset * (self._blend_t / p["LQR_BLEND_S"])
            self._blend_t = max(0.0, self._blend_t - dt)
        if cmd.throttle is not None:
            raw[1] = cmd.throttle
        de, thr = clamp(raw[0], -lim_e, lim_e), clamp(raw[1], 0.0, 1.0)
        da, dr = clamp(raw[2], -lim_a, lim_a), clamp(raw[3], -lim_r, lim_r)
        e_v = cmd.airspeed - nav.airspeed
        if not ((thr >= 1.0 and e_v > 0) or (thr <= 0.0 and e_v < 0)):
            self.z = clamp(self.z + e_v * dt, -50.0, 50.0)         # z' = u_ref - u
        self.last = Surfaces(de, thr, da, dr)
        cmd_dev = np.array([de - tr.elevator, thr - tr.throttle, da, dr])
        taus = np.array(g["tau_lon"] + g["tau_lat"])
        self.act += (cmd_dev - self.act) * np.minimum(1.0, dt / taus)
        return self.last


#: the measurement noises the LQG's Kalman estimator is designed for (:meth:`LqgFamily._redesign`)
KF_NOISES = ("FDI_TAS_SD", "FDI_AOA_SD", "FDI_AOS_SD", "EST_GYRO_SD", "EST_ATTU_SD", "EST_BARO_SD")


class LqgFamily(LqrFamily):
    """LQR on the states of a steady-state Kalman estimator (Sec. 10.5)."""
    name = "lqg"

    def _weights_key(self):
        # the estimator is designed again when a noise it assumes changes, as the gains are
        return super()._weights_key() + tuple(self.params[k] for k in KF_NOISES)

    def _redesign(self):
        super()._redesign()
        p, g, dt = self.params, self.gains, 0.01
        va = p["NAV_CRUISE_SPD"]
        sd_air = p["FDI_TAS_SD"]
        r_lon = [sd_air ** 2, (va * p["FDI_AOA_SD"]) ** 2, p["EST_GYRO_SD"] ** 2, p["EST_ATTU_SD"] ** 2,
                 p["EST_BARO_SD"] ** 2]
        r_lat = [(va * p["FDI_AOS_SD"]) ** 2, p["EST_GYRO_SD"] ** 2, p["EST_GYRO_SD"] ** 2,
                 p["EST_ATTU_SD"] ** 2, p["EST_ATTU_SD"] ** 2]
        s = p["LQR_KF_QSCALE"]
        q_lon = [s * 0.5, s * 0.5, s * 0.2, s * 1e-3, s * 0.05]         # gusts move u, w, q; theta, h follow
        q_lat = [s * 0.5, s * 0.2, s * 0.2, s * 1e-3, s * 1e-3]
        self.kf_lon = kalman_gain(g["A_lon"], g["B_lon"], dt, q_lon, r_lon)
        self.kf_lat = kalman_gain(g["A_lat"], g["B_lat"], dt, q_lat, r_lat)

    def states(self, nav, cmd, dt, u_prev, m):
        y_lon, y_lat = super().states(nav, cmd, dt, u_prev, m)
        if self._x_lon is None:
            self._x_lon, self._x_lat = y_lon.copy(), y_lat.copy()
            self._h_ref = cmd.h
        else:
            # the reference moved: the estimate is of h - h_ref, shift it with the reference
            self._x_lon[4] -= cmd.h - self._h_ref
            self._h_ref = cmd.h
            self._x_lon = self._correct(self.kf_lon, self._x_lon, u_prev[:2], y_lon)
            self._x_lat = self._correct(self.kf_lat, self._x_lat, u_prev[2:], y_lat, wrap_last=True)
        self._x_lon[4] = clamp(self._x_lon[4], -H_ERR_MAX, H_ERR_MAX)
        return self._x_lon.copy(), self._x_lat.copy()

    @staticmethod
    def _correct(kf, x, u, y, wrap_last=False):
        ad, bd, gain = kf
        pred = ad @ x + bd @ u
        innov = y - pred
        if wrap_last:                                  # the heading error wraps at +-pi
            innov[-1] = _wrap(innov[-1])
        return pred + gain @ innov
