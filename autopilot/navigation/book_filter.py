"""The book's filters flying: the nine states of Eq. 4.30 estimated in flight (EST_TYPE 0-4).

Beside the navigation filter (:mod:`autopilot.navigation.nav_filter`), which always runs, a
filter of the library :mod:`autopilot.estimation` (0 OKF, 1 RKF with a single MNSF, 2 RKF with
multiple MNSF, 3 RAKF, and 4 the innovation-gating baseline of PX4's EKF2) runs at 10 Hz (the book's dt) on ``x = [u, w, q, theta, h, beta, p, r, phi]``
(5 the RAKF with the hypothesis-bank isolation of :mod:`autopilot.estimation.rakf_bank`, which
names the sensor or the actuator -- left or right elevon, throttle) in the EKF form: the prediction is one step of the nonlinear equations of the autopilot's own
airframe model (:mod:`zagi_airframe`, ``zagi-autopilot --model``: by default the model the SITL
flies, but it need not be); the covariance uses Jacobians by finite differences, refreshed at
2 Hz (every 5th step), so turns and climbs are inside the model. The measurements are the sensors' own readings of the nine states:
u, w from the air data by Eq. 3.7, p, q, r from the gyros, theta, phi from the attitude unit, h
from the barometer, beta from the sideslip vanes. The RAKF-bank (EST_TYPE 5) predicts the height
with the climb rate of the accelerometers and the GPS alone (:attr:`NavState.vd_inertial`), not
the navigation filter's, which the barometer pulls (its hypothesis "barometer faulty" must be told
from "healthy"), with the height row of its Jacobian as that prediction has it; the book's
filters (EST_TYPE 0-4) keep the fused climb rate (docs/estimation.md: measured, the
book's RAKF lost a q-gyro-bias flight and sank in the compound fault without it).

Between filter steps the controllers get the 100 Hz navigation values plus the filter's last
correction (x_filter - x_nav at the filter step): a sensor the filter has isolated (a biased
theta, say) is then replaced by the model's estimate at the full rate.
"""

from __future__ import annotations

import dataclasses
from collections import deque
import math

import numpy as np

from contract.severity import SEV_CRITICAL, SEV_NOTICE
from zagi_airframe import Airframe
from zagi_airframe.aerodynamics import coefficients, forces_moments_c, thrust_c
from zagi_airframe.dynamics import euler_derivative_c, euler_rk4_c
from zagi_airframe.jit import njit

from ..estimation import chi2_isf, make_filter
from ..estimation.propulsion_check import PropulsionCheck

__all__ = ["ACTUATORS", "BookFilter", "KINDS", "LABELS", "NAMES", "SENSOR_OF", "rk4_jacobians", "rk4_step9"]

KINDS = {0: "okf", 1: "rkf_single", 2: "rkf_multiple", 3: "rakf", 4: "gating", 5: "rakf_bank"}
#: how the reports name each filter
LABELS = {"okf": "OKF", "rkf_single": "RKF_S", "rkf_multiple": "RKF_M", "rakf": "RAKF", "gating": "GATING",
          "rakf_bank": "RAKF-bank"}
NAMES = ("u", "w", "q", "theta", "h", "beta", "p", "r", "phi")
#: the actuators the RAKF's bank tells apart: the command of each from the filter's inputs
#: (delta_e, delta_t, delta_a, delta_r) -- left = delta_e + delta_a, right = delta_e - delta_a
#: (contract.channels.mix) -- and how a change of it moves them (half a left-elevon deflection is
#: elevator, half aileron). "both elevons" is a fault common to the two (their supply, or the
#: elevator authority of Ch. 6's case)
ACTUATORS = ("left elevon", "right elevon", "both elevons", "throttle", "rudder")
ACTUATOR_COMMAND = np.array([[1.0, 0.0, 1.0, 0.0], [1.0, 0.0, -1.0, 0.0], [1.0, 0.0, 0.0, 0.0],
                             [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
ACTUATOR_EFFECT = np.array([[0.5, 0.0, 0.5, 0.0], [0.5, 0.0, -0.5, 0.0], [1.0, 0.0, 0.0, 0.0],
                            [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]).T
#: the sensor family each measured state comes from (the SYS_STATUS health bit it clears)
SENSOR_OF = {"u": "airspeed", "w": "airspeed", "beta": "airspeed", "q": "gyro", "p": "gyro", "r": "gyro",
             "theta": "attitude", "phi": "attitude", "h": "baro"}
DIV = 10
JAC_EVERY = 5         # re-linearise every 5th filter step (2 Hz): the Jacobians change over seconds
FAILURE_QUIET = 3000    # frames (30 s) without a numerical failure end a burst of them
#: filter steps (1 s) without a fault before "fault cleared" is reported: under a lasting bias the
#: adapted beta hovers at the threshold and the verdict flips every few steps (a STATUSTEXT storm)
CLEAR_REPORT_STEPS = 10
#: the noise scale of a measured state the RAKF-bank does without (do_without): it weighs nothing
WITHOUT = 1e6


#: the input steps of the B Jacobian's finite differences (rad, throttle fraction)
_EPS_U = np.full(4, 1e-3)


@njit
def _twelve(x):
    """The 12-state Euler-angle form of the nine states (x, y and psi do not matter; v from beta)."""
    uu, w, q, th, h, beta, p, r, phi = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8]
    v = math.hypot(uu, w) * math.tan(max(-1.2, min(1.2, beta)))
    return (0.0, 0.0, -h, uu, v, w, phi, th, 0.0, p, q, r)


@njit
def _nine(s):
    """The nine states (Eq. 4.30) of a 12-state Euler-angle form."""
    out = np.empty(9)
    out[0], out[1], out[2], out[3], out[4] = s[3], s[5], s[10], s[7], -s[2]
    out[5], out[6], out[7], out[8] = math.atan2(s[4], math.hypot(s[3], s[5])), s[9], s[11], s[6]
    return out


@njit
def rk4_step9(c, x, u, dt, wind_up):
    """The book filters' model prediction: one RK4 step of length ``dt`` of the nonlinear
    equations on the nine states (Eq. 4.30), the height carried by the vertical wind
    ``wind_up`` (m/s). RK4, not Euler: an Euler step misplaces the short-period and roll modes
    (|lambda dt| ~ 0.75), which the chi-square test then reads as faults. The states are
    air-relative but the barometer measures the height over the ground: without the vertical
    wind, a 2-3 m/s gust of moderate turbulence drifted h by metres in seconds, and the RAKF
    read that as a barometer fault."""
    s2 = euler_rk4_c(c, _twelve(x), dt, u[0], u[1], u[2], u[3])
    return _nine((s2[0], s2[1], s2[2] - wind_up * dt, s2[3], s2[4], s2[5], s2[6], s2[7], s2[8], s2[9],
                  s2[10], s2[11]))


@njit
def euler_step9(c, x, u, dt):
    """One Euler step of length ``dt`` of the nonlinear equations on the nine states (Eq. 4.30;
    calm air, no vertical wind): the model the Jacobians are taken of."""
    s = _twelve(x)
    k = euler_derivative_c(c, s, u[0], u[1], u[2], u[3], 0.0, 0.0, 0.0)
    return _nine((s[0] + dt * k[0], s[1] + dt * k[1], s[2] + dt * k[2], s[3] + dt * k[3], s[4] + dt * k[4],
                  s[5] + dt * k[5], s[6] + dt * k[6], s[7] + dt * k[7], s[8] + dt * k[8], s[9] + dt * k[9],
                  s[10] + dt * k[10], s[11] + dt * k[11]))


@njit
def euler_differences(c, x, u, eps_x, eps_u, dt):
    """The forward differences of :func:`euler_step9` in the states and the inputs: the
    matrices whose column j is (f(x + eps_j e_j) - f(x)) / eps_j, 9x9 and 9x4 (one compiled
    call for the 14 model evaluations; in Python they were 110 us of a 10 Hz step)."""
    fx = euler_step9(c, x, u, dt)
    fa = np.empty((9, 9))
    for j in range(9):
        xp = x.copy()
        xp[j] += eps_x[j]
        fa[:, j] = (euler_step9(c, xp, u, dt) - fx) / eps_x[j]
    fb = np.empty((9, 4))
    for j in range(4):
        up = u.copy()
        up[j] += eps_u[j]
        fb[:, j] = (euler_step9(c, x, up, dt) - fx) / eps_u[j]
    return fa, fb


@njit
def rk4_jacobians(c, x, u, eps_x, eps_u, dt):
    """F and B of the model's RK4 step over ``dt``: the continuous A and B by finite differences
    of one Euler step (:func:`euler_differences`: 14 model evaluations instead of 56), then
    RK4's own polynomial of A dt -- for a linear model exactly the RK4 map."""
    fa, fb = euler_differences(c, x, u, eps_x, eps_u, dt)
    eye = np.eye(9)
    a = (fa - eye) / dt
    b = fb / dt
    ad = a * dt
    ad2 = ad @ ad
    ad3 = ad2 @ ad
    f = eye + ad + ad2 / 2 + ad3 / 6 + ad3 @ ad / 24
    g = (eye + ad / 2 + ad2 / 6 + ad3 / 24) @ b * dt
    return f, g


@njit
def propulsion_terms(c, va, alpha, beta, p, q, r, de, dth, da, dr):
    """The propulsion check's model terms of a frame (:class:`PropulsionCheck`): the force along
    body x from thrust and aerodynamics at the measured air data (Eq. 3.7's body velocity), rates
    and surfaces, and the thrust alone (N; the specific forces are these over the mass)."""
    ca, cb = math.cos(alpha), math.cos(beta)
    fx = forces_moments_c(c, va * ca * cb, va * math.sin(beta), va * math.sin(alpha) * cb, p, q, r, de, dth, da, dr,
                          1.0)[0]
    return fx, thrust_c(c, va, dth)


def warm_up(model: Airframe) -> None:
    """Load (or compile) the kernels of this module with the types the flight uses."""
    x = np.array([17.0, 1.0, 0.0, 0.05, 100.0, 0.0, 0.0, 0.0, 0.0])
    u = np.array([0.0, 0.5, 0.0, 0.0])
    rk4_jacobians(coefficients(model), x, u, np.full(9, 1e-4), _EPS_U, 0.1)
    rk4_step9(coefficients(model), x, u, 0.1, 0.0)
    propulsion_terms(coefficients(model), 17.0, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0)


def effective_throttle(c, va: float, throttle: float, effectiveness: float) -> float:
    """The throttle at which the model's propeller (:func:`thrust_c`: k (c40 dt)^2 - Va^2) gives
    ``effectiveness`` of the thrust it gives at ``throttle``."""
    kd2, va2 = (c[40] * throttle) ** 2, va * va
    if kd2 <= va2:                            # no thrust at this throttle: nothing to scale
        return float(throttle)
    eta = max(0.0, min(1.0, effectiveness))
    return math.sqrt(eta * (kd2 - va2) + va2) / c[40]


class BookFilter:
    """One of the book's filters on the nine states, composed with the navigation filter.

    :meth:`substitute` gives the navigation filter the measurement frame it should see (the
    attitude unit replaced by this filter's angles while it holds them faulty); :meth:`step`
    runs after the navigation filter and returns the correction ``x_filter - x_nav`` to add to
    the navigation values (zero until the filter has started). ``events`` collects (severity,
    text) of fault reports; ``result`` is the library's last :class:`StepResult`.
    """

    def __init__(self, params, kind: int, model: Airframe, hold_until: float = math.inf):
        self.params = params
        self.af = model
        self._coef = coefficients(model)      # the model's compiled form (zagi_airframe.aerodynamics)
        self.kind = KINDS[int(kind)]
        #: whether the filter is given the sensors' own frame rather than the substituted one
        self.measures_raw = self.kind == "rakf_bank"
        #: whether the height is predicted with the barometer-free climb rate (the module docstring)
        self.inertial_height = self.kind == "rakf_bank"
        self.events: list[tuple[int, str]] = []
        #: measured states a check outside this filter has named and reported (name_sensor)
        self.named_elsewhere: set[str] = set()
        #: GPS height bears the barometer out (the navigation filter's witness): h is not named
        self.baro_agrees = False
        #: the accelerometers are held faulty elsewhere (the attitude or noise check): the
        #: propulsion check, which reads the thrust from them, rests (its verdict stands)
        self.accel_held = False
        self.inputs = (params["CTRL_TRIM_DE"], params["CTRL_TRIM_DT"], 0.0, 0.0)
        self.filter = None
        self.correction = np.zeros(9)
        self.result = None
        self._count = -1
        self._last_fault = "none"
        self._reported, self._quiet_steps = ("none", None), 0   # what the events said (fault, channel), how long quiet
        self._exceeded = deque(maxlen=7)  # the last filter steps: over the threshold? (confirmation)
        self.without: set[str] = set()    # measured states the RAKF-bank does without (do_without)
        self._t_hi = None                 # the EST_ALPHA_HI threshold
        self._F = self._B = None
        self.vel_ratio = 0.0              # beta / threshold at the last filter step
        self._u_sum = [0.0] * 4           # the inputs of the last filter interval, averaged:
        self._u_n = 0                     # the surfaces move at 100 Hz, the filter steps at 10 Hz
        self._hold_until = hold_until     # the filter starts at arming (restart)
        self._failed = False              # a numerical failure was reported and not yet recovered
        self._failed_at = None            # the frame of the last failure (reports: once per burst)
        self._u_eff = [float(v) for v in self.inputs]    # (plain floats: four numbers at 100 Hz)
        self._wind_up = 0.0               # the vertical wind (m/s, up) the h prediction carries
        self._pending = None              # (z, u, nav_x, count) of a filter step for finish()
        #: the pending step waits for the next frame's finish (FlightEstimator.finish)
        self.deferred = False
        self._staged = False              # the pending step's first half is done (finish)
        taus = (self.af.tau_elevator, self.af.tau_throttle, self.af.tau_aileron, self.af.tau_rudder)
        self._lag = [min(1.0, 0.01 / t) if t > 0 else 1.0 for t in taus]
        #: the RAKF-bank's propulsion check (:mod:`autopilot.estimation.propulsion_check`): the
        #: throttle, whose lost thrust the nine states cannot see, named from the accelerometers
        self.propulsion = None
        self._follow_thr_loss()
        self._acc_sum = [0.0, 0.0, 0]     # the check's residual and model thrust over the filter interval

    # the model: one dt step of the nonlinear equations on the nine states (rk4_step9)
    def _f(self, x, u, dt=0.1):
        return rk4_step9(self._coef, np.asarray(x, dtype=float), np.asarray(u, dtype=float), float(dt),
                         self._wind_up)

    def restart(self, t: float, hold: float = 2.0) -> None:
        """At arming: the filter starts afresh ``hold`` s later. Before release the surfaces are
        idle and the aircraft is held (or in the hand), which no model of free flight predicts."""
        self.filter = None
        self.result = None
        self.correction = np.zeros(9)
        self._F = self._B = None
        self._last_fault = "none"
        self._pending, self._staged = None, False
        self._reported, self._quiet_steps = ("none", None), 0
        self._exceeded.clear()
        self._hold_until = t + hold
        if self.propulsion is not None:
            self.propulsion = PropulsionCheck(loss=self.propulsion.loss)

    def _report(self, r) -> None:
        """Events for the ground station: a fault when its kind first appears in a confirmed
        episode, "cleared" once the filter has been fault-free for CLEAR_REPORT_STEPS steps.

        Confirmation (ours, not the book's): the chi-square test at EST_ALPHA exceeds on about
        that fraction of fault-free steps when the model is right, and more in turbulence the
        model does not know (moderate Dryden gusts: 6.5 % of steps, mostly single steps just
        over the threshold). The filter adapts from the first exceedance as Fig. 6.1 says; the
        report waits for EST_CONFIRM exceedances within 2 EST_CONFIRM + 1 filter steps, or one
        beta above the EST_ALPHA_HI threshold (a spike or a large bias is reported in the step
        it starts). The span is fixed, not the episode's: the RAKF's episodes last as long as
        the fault it estimates looks present, and scattered gusty steps over a long episode are
        no confirmation. The RAKF's report also waits until the named fault's estimated
        parameters are clear of the healthy ones at EST_ALPHA_HI (chi^2, 2 dof): a gust moves
        them for a moment, a real bias or a lost surface for good; and for the RAKF-bank a step
        where they are clear counts as an exceedance (its estimated fault no longer exceeds). A
        sensor the RAKF-bank holds frozen is reported at once, and a step beyond EST_ALPHA_HI that
        the RAKF-bank's named hypothesis explains (a spike: its parameters never get clear)."""
        label = LABELS[self.kind]
        n_confirm = int(self.params["EST_CONFIRM"])
        if self._exceeded.maxlen != 2 * n_confirm + 1:
            self._exceeded = deque(self._exceeded, maxlen=2 * n_confirm + 1)
        if self._t_hi is None:
            self._t_hi = chi2_isf(self.params["EST_ALPHA_HI"], len(r.innovation))
            self._t_named = chi2_isf(self.params["EST_ALPHA_HI"], 2)
        # the RAKF-bank takes a fault into its model at the first alarm, and its innovations pass
        # the test again (that is what estimating the fault is for): what still shows the fault
        # is its estimated parameters, so a step where they are clear of the healthy ones counts
        # towards the confirmation as an exceedance does (else a bias it estimated well was never
        # reported: scenarios/rakf_gyro_q_bias)
        evidence = getattr(self.filter, "evidence_of_named", None)
        clear = evidence is not None and r.channel_index is not None and evidence() >= self._t_named
        self._exceeded.append(r.beta > r.threshold or clear)
        if r.fault == "none":
            self._quiet_steps += 1
            if (self._reported != ("none", None) and self._quiet_steps >= CLEAR_REPORT_STEPS
                    and not self.motor_failed):
                self.events.append((SEV_NOTICE, f"{label}: fault cleared"))
                self._reported = ("none", None)
            return
        self._quiet_steps = 0
        # a sensor the RAKF-bank holds frozen (its reading repeated bit for bit) needs neither: a
        # gust does not freeze a sensor
        frozen = getattr(self.filter, "frozen", None)
        decisive = frozen is not None and r.fault == "sensor" and r.channel_index in frozen()
        if not decisive and sum(self._exceeded) < n_confirm and r.beta < self._t_hi and self._reported[0] == "none":
            return                                   # not confirmed yet
        if not decisive and evidence is not None and r.channel_index is not None and not clear and r.beta < self._t_hi:
            return                                   # the named fault not (yet) clear enough (a spike is)
        named = self.channel()
        if named == "h" and r.fault == "sensor" and self.baro_agrees and not decisive:
            # GPS height bears the barometer out: what the bank's h hypothesis explains is the
            # height's prediction, the accelerometers' climb rate (an accelerometer z bias; the
            # attitude check names it against GPS velocity), not the barometer
            return
        if named in self.named_elsewhere and r.fault == "sensor":
            self._reported = (r.fault, named)         # another check has reported it: one report a fault
            return
        if (r.fault, named) != self._reported and (named is not None or r.fault != self._reported[0]):
            # a new fault, or the same kind named on another channel (the RAKF decided again)
            if r.channel_index is not None:
                text = f"{label}: {r.fault} fault detected: {named}"
            else:                                    # a filter that only points at the worst channel
                text = f"{label}: {r.fault} fault detected" + (f" (worst channel {named})" if named else "")
            self.events.append((SEV_CRITICAL, text))
            self._reported = (r.fault, named)

    def _jacobians(self, x0, u, dt=0.1):
        """F and B of the RK4 step (:func:`rk4_jacobians`) at the estimate ``x0`` and input ``u``."""
        F, B = rk4_jacobians(self._coef, np.asarray(x0, dtype=float), np.asarray(u, dtype=float),
                             self._eps_x, _EPS_U, dt)
        if self.inertial_height:
            # the height row as the prediction has it: h carried by the GPS/INS climb rate (the
            # vertical wind of each step is that rate less the estimate's own air-relative climb),
            # so no other state moves it. The calm-air Jacobian's dh/dtheta = u dt said otherwise,
            # and the bank explained a barometer drift as a pitch fault (scenarios/rakf_baro_drift)
            F[4, :] = 0.0
            F[4, 4] = 1.0
            B[4, :] = 0.0
        return F, B

    def _z(self, nav, m):
        va, a, b = nav.airspeed, nav.alpha, nav.beta          # fused air data (Ch. 7 FDI)
        return np.array([va * math.cos(a) * math.cos(b), va * math.sin(a) * math.cos(b), m.gyro[1],
                         m.attitude[1], nav.h_baro, b, m.gyro[0], m.gyro[2], m.attitude[0]])

    def _build(self, x0):
        p = self.params
        sig = np.array([p["FDI_TAS_SD"], p["NAV_CRUISE_SPD"] * p["FDI_AOA_SD"], p["EST_GYRO_SD"], p["EST_ATTU_SD"],
                        p["EST_BARO_SD"], p["FDI_AOS_SD"], p["EST_GYRO_SD"], p["EST_GYRO_SD"], p["EST_ATTU_SD"]])
        R = np.diag(sig ** 2)
        # model error per 0.1 s: gusts in u, w, beta and the rates; theta, phi and h are kinematic.
        # The side gust is the same 0.3 m/s as the others: 0.03 rad of beta at 10 m/s (it was
        # 0.01, a third of it, and moderate turbulence's side gusts read as sideslip-vane faults).
        # h: with the GPS/INS climb rate (inertial_height) the error of a step's prediction is
        # centimetres, 0.01 m; with the barometer-pulled climb rate 0.05 (with 0.05 and the
        # barometer-free rate a barometer drifting 0.8 m/s lagged its prediction by under a sigma)
        q_h = 0.01 if self.inertial_height else 0.05
        Q = np.diag(np.array([0.3, 0.3, 0.05, 3e-4, q_h, 0.03, 0.05, 0.05, 3e-4]) ** 2) * p["EST_Q_SCALE"]
        eps_x = np.array([1e-3, 1e-3, 1e-4, 1e-4, 1e-3, 1e-4, 1e-4, 1e-4, 1e-4])
        self._eps_x = eps_x
        # the Jacobians are taken once per step, at the filter's estimate, and shared by the
        # RAKF's isolation filter (the standard EKF linearisation point)
        F = lambda x, u: self._F
        B = lambda x, u: self._B
        f = lambda x, u: self._f(np.asarray(x, float), u)
        opts = {"alpha": p["EST_ALPHA"], "window": int(p["EST_WINDOW"])}
        if self.kind == "gating":
            opts["gate"] = p["EST_GATE"]
        if self.kind == "rakf_bank":
            opts["actuators"] = (ACTUATOR_EFFECT, ACTUATOR_COMMAND)
            # the mean test sees the seconds-long gusts of moderate turbulence as a shifted mean:
            # with it, 10 reports in five 10-minute flights, without it 3 (docs/estimation.md)
            opts["mean_test"] = False
            opts["freeze_steps"] = int(p["EST_FREEZE_N"])
        self.filter = make_filter(self.kind, F, B, np.eye(9), Q, R, x0, np.diag(sig ** 2), f=f, **opts)

    def name_sensor(self, name: str) -> bool:
        """A check outside the book filter names measured state ``name`` (:data:`NAMES`) faulty:
        the RAKF-bank estimates that sensor's fault from now on (its report is the check's, not
        made again). False where this filter cannot (another kind, not started)."""
        f = self.filter
        if self.kind != "rakf_bank" or f is None or name not in NAMES:
            return False
        f.name_sensor(NAMES.index(name))
        self.named_elsewhere.add(name)
        return True

    def set_noise_scale(self, name: str, factor: float) -> bool:
        """Measured state ``name``'s noise ``factor`` times its nominal variance (a noise check's
        figure), for the RAKF-bank; False where this filter cannot."""
        f = self.filter
        if self.kind != "rakf_bank" or f is None or name not in NAMES:
            return False
        f.set_noise_scale(NAMES.index(name), factor)
        return True

    def do_without(self, name: str, on: bool = True) -> bool:
        """The RAKF-bank does without measured state ``name`` (another check holds it faulty while
        the bank estimates some other fault; one fault at a time is all it estimates): its noise
        variance made huge in every filter of the bank, and :meth:`distrusted` holds it faulty --
        or, ``on`` False, uses it again. False where this filter cannot."""
        f = self.filter
        if self.kind != "rakf_bank" or f is None or name not in NAMES:
            return False
        f.set_noise_scale(NAMES.index(name), WITHOUT if on else 1.0)
        (self.without.add if on else self.without.discard)(name)
        return True

    def distrusted(self) -> np.ndarray | None:
        """Per measured state, whether the last sensor verdict holds it faulty: the one the RAKF
        names; else its MNSF S*_ii above 10 (the scaled R makes the filter ignore it), or for the
        gating filter, rejected by the gate; and every state done without (:meth:`do_without`).
        None without either."""
        bad = self._verdict_distrusts()
        if not self.without:
            return bad
        out = np.zeros(9, dtype=bool) if bad is None else bad.copy()
        for name in self.without:
            out[NAMES.index(name)] = True
        return out

    def _verdict_distrusts(self) -> np.ndarray | None:
        r = self.result
        if self._last_fault != "sensor" or r is None:
            return None
        if r.channel_index is not None:                # the RAKF's bank names one sensor
            return np.arange(9) == r.channel_index
        if r.test_ratio is not None:
            return np.array([bool(r.rejected >> i & 1) for i in range(9)])
        return np.diag(r.scale) > 10

    @staticmethod
    def unhealthy_sensors(bad) -> set[str]:
        """The sensor families (:data:`SENSOR_OF`) the sensor verdict ``bad`` (:meth:`distrusted`)
        holds faulty: their SYS_STATUS health bits are cleared while it does."""
        return set() if bad is None else {SENSOR_OF[NAMES[i]] for i in np.flatnonzero(bad)}

    def substitute(self, m):
        """The frame the navigation filter should see: while the attitude unit is isolated, the
        navigation filter (and the rotations of the air-data FDI and the wind) is pulled towards
        this filter's angles, not the faulty ones."""
        bad = self.distrusted()
        if bad is not None and m.attitude_ok:
            phi, theta, psi = m.attitude
            x = self.filter.x
            m = dataclasses.replace(m, attitude=(float(x[8]) if bad[8] else phi,
                                                 float(x[3]) if bad[3] else theta, psi))
        return m

    def channel(self) -> str | None:
        """What the last verdict names: the sensor (a state's name, :data:`NAMES`) or the actuator
        (:data:`ACTUATORS`) the RAKF's bank isolated; for the filters that do not isolate, the
        channel a sensor verdict points at -- the largest measurement-noise scale factor (S*,
        Eq. 5.11), or the largest test ratio of the gating filter. None without a verdict."""
        r = self.result
        if r is None or r.fault == "none":
            return "throttle" if self.motor_failed else None
        if r.channel_index is not None:
            return (NAMES if r.fault == "sensor" else ACTUATORS)[r.channel_index]
        if r.fault != "sensor":
            return None
        if r.test_ratio is not None:
            return NAMES[int(np.argmax(r.test_ratio))]
        return NAMES[int(np.argmax(np.diag(r.scale)))]

    def failed_actuators(self) -> dict:
        """``{name: (eta, offset)}`` of the actuators (:data:`ACTUATORS`) the RAKF-bank names and
        has reported (confirmed), as it estimates them -- effectiveness and offset (rad, or
        throttle fraction, on the command of :data:`ACTUATOR_COMMAND`) -- and the throttle while
        the propulsion check holds the motor short of the model's thrust (its effectiveness, no
        offset)."""
        out = {}
        r, est = self.result, getattr(self.filter, "estimator", None)
        if r is not None and est is not None and r.fault == "actuator" and r.channel_index is not None:
            name = ACTUATORS[r.channel_index]
            pos = next((i for i, f in enumerate(est.faults) if f == ("actuator", r.channel_index)), None)
            if self._reported == ("actuator", name) and pos is not None:
                eta, offset = est.params(pos)
                out[name] = (float(eta), float(offset))
        if self.motor_failed:
            out["throttle"] = (float(self.propulsion.status.effectiveness), 0.0)
        return out

    def failed_elevon(self) -> tuple | None:
        """``(name, eta, offset)`` of the left or right elevon among :meth:`failed_actuators`,
        else None."""
        for name, (eta, offset) in self.failed_actuators().items():
            if name in ("left elevon", "right elevon"):
                return name, eta, offset
        return None

    @property
    def motor_failed(self) -> bool:
        """Whether the propulsion check holds the motor's thrust short of the model's."""
        return self.propulsion is not None and self.propulsion.status.failed

    def verdict(self) -> str:
        """The last verdict: the filter's ("none", "sensor", "actuator"), or "actuator" while
        the propulsion check holds the motor failed and the filter sees no fault."""
        fault = self.result.fault if self.result is not None else "none"
        return "actuator" if fault == "none" and self.motor_failed else fault

    def _follow_thr_loss(self) -> None:
        """EST_THR_LOSS as it is now (a PARAM_SET in flight takes effect at the next filter step):
        the check's threshold changes in place, keeping what it has learnt; 0 turns it off, and
        from 0 a check starts afresh."""
        if self.kind != "rakf_bank":
            return
        loss = float(self.params["EST_THR_LOSS"])
        if loss <= 0.0:
            self.propulsion = None
        elif self.propulsion is None:
            self.propulsion = PropulsionCheck(loss=loss)
        else:
            self.propulsion.loss = loss

    def _propulsion_step(self, r, acc) -> None:
        """The propulsion check's step after the filter's: ``acc`` the interval's mean residual
        and model thrust (or None without accelerometers)."""
        self._follow_thr_loss()
        if self.propulsion is None or acc is None:
            return
        st, event = self.propulsion.step(acc[0], acc[1], float(r.innovation[0]))
        if event is None:
            return
        label = LABELS[self.kind]
        if event[0]:
            # (a motor that stopped reads a few per cent either side of 0: no "-1 %" thrust)
            self.events.append((SEV_CRITICAL, f"{label}: actuator fault detected: throttle "
                                              f"(thrust {max(0.0, event[1]):.0%} of the model's, from the accelerometers)"))
            self._reported = ("actuator", "throttle")
        else:
            self.events.append((SEV_NOTICE, f"{label}: throttle thrust as modelled again "
                                            f"({event[1]:.0%}); fault cleared"))
            if self._reported == ("actuator", "throttle"):
                self._reported = ("none", None)

    @staticmethod
    def attitude_isolated(bad) -> bool:
        """Whether the sensor verdict ``bad`` (:meth:`distrusted`) holds the attitude unit's theta
        or phi faulty."""
        return bad is not None and bool(bad[3] or bad[8])

    def _numerical_failure(self, exc, count) -> None:
        """A numerical failure restarts this filter (on the next good frame), it does not end the
        autopilot; the navigation filter's values fly meanwhile. Reported once per burst, not at
        10 Hz: a spell of failures with good steps between them (a state the model cannot hold,
        as a gyro bias of 35 rad/s) is one burst until FAILURE_QUIET frames pass without one."""
        if not self._failed and (self._failed_at is None or count - self._failed_at > FAILURE_QUIET):
            self.events.append((SEV_CRITICAL, f"{LABELS[self.kind]}: numerical failure ({exc}); "
                                              "filter restarted"))
        self._failed = True
        self._failed_at = count
        self.filter, self.result, self._F, self._B = None, None, None, None
        self.correction = np.zeros(9)
        self._last_fault = "none"
        self._pending, self._staged = None, False

    @property
    def pending(self) -> bool:
        """Whether a 10 Hz step waits for :meth:`finish`."""
        return self._pending is not None

    def finish(self, split: bool = True) -> bool:
        """The 10 Hz filter step of the last frame, which its reply need not wait for (lockstep is
        serial: after the reply it overlaps the SITL's step). True if there was one.

        With ``split``, a filter that can (the RAKF: :meth:`isolate`) takes two calls, in two
        frames' gaps: the robust filter's half (and the Jacobians), then the rest -- one such
        step outlasted the SITL's step; its correction applies 10 ms later."""
        self.deferred = False
        if self._pending is None:
            return False
        z, u, nav_x, count, acc = self._pending
        staged, self._staged = self._staged, False
        try:
            if not staged and (count % (DIV * JAC_EVERY) == 0 or self._F is None):
                self._F, self._B = self._jacobians(self.filter.x, u)
            if split and not staged and hasattr(self.filter, "isolate"):
                self.filter.isolate(z, u)
                self._staged = self.deferred = True        # the rest at the next frame's finish
                return True
            self._pending = None
            r = self.filter.step(z, u)
            if not np.isfinite(r.x).all():
                raise FloatingPointError("non-finite estimate")
        except (np.linalg.LinAlgError, FloatingPointError, ValueError, OverflowError) as exc:
            self._pending, self._staged = None, False
            self._numerical_failure(exc, count)
            return True
        self._failed = False
        self.result = r
        self.correction = r.x - nav_x
        self.vel_ratio = r.beta / r.threshold
        self._last_fault = r.fault
        self._report(r)
        self._propulsion_step(r, acc)
        return True

    def step(self, nav, m, inputs, nav_x):
        """One 100 Hz step after the navigation filter's: ``nav_x`` its nine states, ``inputs``
        the surfaces commanded (Eq. 4.31). Returns the correction, or None before the start."""
        if not self.deferred:
            self.finish(split=False)    # if the caller did not (a test stepping the filter alone)
        self.deferred = False           # (a deferred step: at this frame's finish)
        self.inputs = inputs
        ready = (m.attitude_ok and m.gyro_ok and m.baro_ok and nav.home is not None and nav.airspeed > 3.0
                 and m.t >= self._hold_until)
        # the surfaces as they move: the airframe's first-order actuator lags (Tables of the
        # airframe file), so a saturated aileron step is not read as a fault
        (e0, e1, e2, e3), (c0, c1, c2, c3), (k0, k1, k2, k3) = self._u_eff, inputs, self._lag
        self._u_eff = [e0 + (float(c0) - e0) * k0, e1 + (float(c1) - e1) * k1, e2 + (float(c2) - e2) * k2,
                       e3 + (float(c3) - e3) * k3]
        if not ready:
            # the average is of the interval before a filter step only: summed over a long hold
            # before arming, the idle surfaces of the hold made the first step's input wrong, and
            # its beta (14 after a 5 s hold, 33 after 55 s) an "actuator fault" 2 s after arming
            self._u_sum = [0.0] * 4
            self._u_n = 0
            self._acc_sum = [0.0, 0.0, 0]
        (a0, a1, a2, a3), u_eff = self._u_sum, self._u_eff
        self._u_sum = [a0 + u_eff[0], a1 + u_eff[1], a2 + u_eff[2], a3 + u_eff[3]]
        self._u_n += 1
        if self.propulsion is not None and ready and m.acc_ok and not self.accel_held:
            # the propulsion check's residual: the accelerometer's specific force along body x
            # less the model's (T + X_aero) / m at the measured air data, rates and surfaces
            g = m.gyro
            fx, thrust = propulsion_terms(self._coef, nav.airspeed, nav.alpha, nav.beta, g[0], g[1], g[2], *self._u_eff)
            a, mass = self._acc_sum, self.af.mass
            a[0] += m.acc[0] - fx / mass
            a[1] += thrust / mass
            a[2] += 1
        self._count += 1
        if ready and self._count % DIV == 0:
            z = self._z(nav, m)
            u = np.array([a / self._u_n for a in self._u_sum])
            a = self._acc_sum
            acc = (a[0] / a[2], a[1] / a[2]) if a[2] else None
            self._acc_sum = [0.0, 0.0, 0]
            if self.motor_failed:
                # the filter predicts with the thrust the motor gives (the check's effectiveness),
                # not the model's: the throttle that makes the model's propeller give it
                u[1] = effective_throttle(self._coef, nav.airspeed, u[1], self.propulsion.status.effectiveness)
            # vertical wind = the inertial climb rate (GPS/INS) minus the air-relative one of this
            # filter's own estimate -- not of the measured attitude, which would hide a pitch bias
            # (the height channel is what shows a biased theta)
            if self.filter is not None:
                uu, ww, th, ph, bb = (float(self.filter.x[i]) for i in (0, 1, 3, 8, 5))
                vv = math.hypot(uu, ww) * math.tan(max(-1.2, min(1.2, bb)))
                sth, cth, sph, cph = math.sin(th), math.cos(th), math.sin(ph), math.cos(ph)
                vd = nav.vd_inertial if self.inertial_height else nav.vd
                wind_up = -vd - (uu * sth - vv * sph * cth - ww * cph * cth)
            else:
                wind_up = 0.0
            self._wind_up = max(-10.0, min(10.0, wind_up)) if math.isfinite(wind_up) else 0.0
            self._u_sum = [0.0] * 4
            self._u_n = 0
            try:
                if not np.isfinite(z).all():
                    raise FloatingPointError("non-finite measurement vector")
                if self.filter is None:
                    # the filter starts at this frame's measurements; its first step is the next
                    # one (stepping now would predict 0.1 s ahead and compare it with the
                    # measurement it started from: in a roll that read as a fault)
                    self._build(z)
                    self._F, self._B = self._jacobians(self.filter.x, u)
                    return None
            except (np.linalg.LinAlgError, FloatingPointError, ValueError, OverflowError) as exc:
                self._numerical_failure(exc, self._count)
                return None
            # the filter's step runs after this frame's reply (finish): its correction applies
            # from the next frame, 10 ms later -- a tenth of its own period
            self._pending = (z, u, nav_x, self._count, acc)
        return None if self.filter is None else self.correction
