"""The RAKF with an isolation that does not assume the failed sensor or actuator (ours, not the
book's; kind ``rakf_bank``, EST_TYPE 5 in flight).

The book's RAKF (:mod:`.rakf`, Fig. 6.1) tells a sensor fault from an actuator fault with one
filter made blind to the elevator column (Eq. 6.11): it can only be right about that actuator,
and it cannot say which sensor. This filter keeps the book's structure -- detect (Eqs. 6.7-6.9),
isolate, adapt -- and generalises the two later steps:

1. **Detection** on the nominal filter's innovation: the book's chi-square test of beta, and the
   same test on the mean of the last ``window`` innovations (a fault too small for one step -- a
   partly lost aileron -- shifts the mean of many), each at alpha / 2, so together they alarm on
   at most alpha of fault-free steps.
2. **Isolation by a bank of hypothesis filters**, one per measurement i ("sensor i faulty": its
   R_ii made huge, so the filter does without z_i) and one per input column j ("actuator j
   faulty": Eq. 6.11 with V = e_j e_j^T, blind to that input only). Each leaves one direction of
   the innovation unexplained, so under its own hypothesis each statistic e^T S^-1 e is chi^2
   with m - 1 dof and they compare directly: over the last ``evidence`` steps the smallest sum
   names the fault and its channel (``StepResult.channel_index``) -- the generalised likelihood
   ratio between equal-sized hypotheses. Blind filters can explain two faults equally well (a
   throttle at half and a drifting barometer are both a slow climb), so the named fault and the
   bank's ``rivals`` runners-up are also estimated in their parametric forms from one start, and
   a rival whose likelihood is clearly better over the episode takes the named one's place
   (:meth:`BankRobustAdaptiveKalmanFilter._rival_step`).
3. **Adaptation by estimating the named fault** (:class:`.FaultEstimator`): a sensor's bias and
   drift (and its noise, by its own MNSF, Eqs. 5.10-5.12 on that channel); an actuator's
   effectiveness and offset. The estimate is the estimator's while the fault is known, started
   from the hypothesis filter that never used the failed sensor or input. While a fault is known,
   detection runs on the estimator's own innovation: an alarm then means the explanation no
   longer holds -- a second fault, or the evidence now points elsewhere -- and the bank decides
   again; the named channel changes only when another hypothesis explains the last ``evidence``
   steps clearly better (by the one-step chi-square threshold), so a lasting sensor-bias verdict
   does not flip. The fault is reported while the alarm sounds or its estimated parameters differ
   from the healthy ones; the estimator is dropped when the healthy model, predicting from the
   same estimate, explains a step the fault model cannot (the fault has gone), or after
   ``linger`` steps with healthy parameters, or when a healthy filter started from the
   estimate explains the steps since its start better by the likelihood (``shadow``: a weak
   fault's end, or a fault a chance alarm made up, is not seen in one step).

What the fault matrix taught it (``docs/estimation.md``): a sensor that is the only observation of
its state (:func:`sole_observation`: h and the barometer) gets a freely walking bias, the state
dead-reckoned, and its hypothesis filter takes the nominal estimate on healthy steps -- unless its
fault estimator's constant-bias twin explains it (a bias, spikes dropped), whose state is then the
estimate (:meth:`.FaultEstimator.consistent_form`); a young
verdict (the first ``evidence`` steps of an episode) is reviewed every step; an episode's evidence
is summed from before it began, forgetting over ``EVIDENCE_MEMORY`` steps; a sensor whose
readings are no bias (its scale factor above the mean of ``window`` chi^2(1) terms at alpha) is
done without; a sensor whose reading has not changed by a bit for ``freeze_steps`` steps is
frozen (no sensor with noise repeats itself): it is named at once, reported while it stays frozen,
and done without; and an alarm in an episode whose faults have looked healthy for ``evidence``
steps (a chance alarm's estimator, lingering) is a new fault, judged on its own evidence.

``StepResult.scale`` and ``fading`` still carry the book's MNSF S* (sensor faults) and fading
factors Lambda* (actuator faults) of the nominal innovation, for display.
"""

from __future__ import annotations

import copy
from collections import deque

import numpy as np

from . import kernels
from .adaptive import fading_factors
from .fault_estimation import FaultEstimator
from .kalman import KalmanFilter, StepResult, chi2_isf, guard_covariance
from .robust import multiple_scale_factors

__all__ = ["BankRobustAdaptiveKalmanFilter", "SENSOR_OUT", "sole_observation"]

#: the factor on R_ii of the hypothesis "sensor i faulty" (the filter then does without z_i)
SENSOR_OUT = 1e8
#: steps over which a fault episode's evidence is remembered, and the forgetting factor that
#: gives (the episode's evidence and the rivals' likelihood sums forget alike)
EVIDENCE_MEMORY = 400
FORGET = 1.0 - 1.0 / EVIDENCE_MEMORY
#: how many of its periods a healthy filter of the fault-gone test is kept (``shadow``)
SHADOW_SPAN = 2
#: the largest statistic the bank keeps (see :meth:`BankRobustAdaptiveKalmanFilter.step`)
STAT_CAP = 1e12
#: each hypothesis's fault-free mean statistic (:meth:`BankRobustAdaptiveKalmanFilter.baseline`):
#: the theoretical m - 1 counts for this many healthy steps, and the mean forgets over this many
BASELINE_PRIOR, BASELINE_MEMORY = 100, 2000
#: how many runners-up of the bank's verdict are estimated beside it (:meth:`BankRobustAdaptiveKalmanFilter._rival_step`)
RIVALS = 2
#: and how many rivals at most an episode estimates (a hypothesis that becomes a runner-up later joins)
RIVAL_CAP = 5


def sole_observation(F, H, i: int) -> bool:
    """Whether measurement ``i`` is the only observation of some state: without it, (F, H minus
    row i) leaves that state unobservable -- the observability matrix [H'; H'F; ...; H'F^(n-1)]
    has a null space with a component along it (h without the barometer: nothing else the
    filter measures depends on h)."""
    F, H = np.asarray(F, float), np.asarray(H, float)
    h = np.delete(H, i, axis=0)
    blocks, m = [], h
    for _ in range(F.shape[0]):
        norm = np.linalg.norm(m)
        blocks.append(m / norm if norm > 0 else m)
        m = m @ F
    s, vt = np.linalg.svd(np.vstack(blocks))[1:]
    null = vt[np.sum(s > 1e-9 * s[0]):]
    return bool(null.size and np.linalg.norm(null, axis=0).max() > 0.5)


_NONE_FROZEN = np.zeros(0, dtype=np.intp)     # no sensor frozen (shared, never written)


class BankRobustAdaptiveKalmanFilter(KalmanFilter):
    """RAKF with the hypothesis-bank isolation and fault estimation (see the module docstring).

    Parameters beyond the optimal filter's: ``q_r`` (the actuator hypotheses' input uncertainty,
    Eq. 6.11, large enough to be blind to that input), ``evidence`` (steps the bank's statistics
    are summed over, default 20), ``linger`` (steps with healthy fault parameters before the
    estimator is dropped, default 200), ``actuators`` (``(T, C)``: actuator j is commanded
    ``a_j = C[j] @ u`` and a change of it moves the filter's inputs by ``T[:, j]``, so the bank's
    hypotheses are the real actuators -- the Zagi's left and right elevons, not the virtual
    elevator and aileron; default one per input column, T = C = I), ``max_faults`` (how many
    faults are estimated at once: with 2, a second fault while the first lasts is added -- the
    bank then tests "the known faults and one more" -- rather than replacing the first; default 1,
    which the fault matrix measures better on single faults), ``freeze_steps`` (readings in a row,
    bit for bit the same, that make a sensor frozen; default 5, 0.5 s at the book's 10 Hz -- no
    sensor with noise repeats itself, but a noise-free one in steady flight does; 0: no such test),
    ``shadow`` (the period, in steps, of the healthy filters that test whether the known faults
    have gone, :meth:`_shadow_step`; default 60, 6 s at 10 Hz; 0: no such test), ``rivals`` (how
    many of the bank's runners-up are estimated beside the named fault and may take its place,
    :meth:`_rival_step`; default 2; 0: none -- with ``max_faults`` above 1 there are none)."""

    kind = "rakf_bank"
    #: the rivals of a fault episode opened once its named fault is significant, as if opened at
    #: its start (:meth:`_open_deferred`); False: at its start (the same numbers, more work)
    defer_rivals = True

    def __init__(self, F, B, H, Q, R, x0, P0, alpha: float = 0.01, window: int = 10, q_r: float = 10.0,
                 f=None, h=None, G=None, evidence: int = 20, linger: int = 200, actuators=None,
                 max_faults: int = 1, mean_test: bool = True, freeze_steps: int = 5,
                 shadow: int = 60, rivals: int = RIVALS):
        super().__init__(F, B, H, Q, R, x0, P0, alpha=alpha, window=window, f=f, h=h, G=G)
        if B is None:
            raise ValueError("the RAKF needs the control matrix B (its actuator hypotheses are built on it)")
        if evidence < 1 or linger < 1:
            raise ValueError(f"evidence and linger must be >= 1, got {evidence}, {linger}")
        self.q_r = float(q_r)
        self.T = self.C = None
        if actuators is not None:
            self.T, self.C = (np.atleast_2d(np.asarray(a, dtype=float)) for a in actuators)
            if self.T.shape[1] != self.C.shape[0]:
                raise ValueError(f"actuators: T has {self.T.shape[1]} columns but C {self.C.shape[0]} rows")
        self.evidence = int(evidence)
        if max_faults < 1:
            raise ValueError(f"max_faults must be >= 1, got {max_faults}")
        self.max_faults = int(max_faults)
        self.mean_test = bool(mean_test)
        self.freeze_steps = int(freeze_steps)
        self._last_z = None                           # the previous reading, and per channel how many
        self._same = None                             # readings in a row have repeated it exactly
        self._frozen = _NONE_FROZEN                   # this step's frozen sensors (:meth:`frozen`)
        self.linger = int(linger)
        self.shadow = int(shadow)
        self._shadows: list = []                      # healthy filters started from the estimate (_shadow_step)
        self.rivals = int(rivals)
        self._rivals: dict = {}                       # (kind, idx) -> [fault estimator, -2 log-lik. sum, recent ones]
        self._rivals_due = False                      # rivals closed while the named fault looks healthy
        self._deferred = None                         # rivals put off: (k, evidence, recent steps, steps since)
        self._direct: bool | None = None              # H = I, R diagonal: the bank's loops kernel
        self._hr_diag = None                          # ... and the hypotheses' R diagonals it takes
        self._idle = None                             # (b, the actuator columns that move nothing measured)
        self._bt = None                               # (B, B T): the actuators' columns of the last B
        self._recent: deque = deque(maxlen=self.evidence)  # per step: estimate before it, z, a, linearisation
        self._gone = False
        self.channel: int | None = None               # the sensor or input column named
        self.estimator: FaultEstimator | None = None  # the named fault's estimator
        self._hx = self._hp = self._hr = None         # the hypothesis filters: states, P, R
        self._stats: deque = deque(maxlen=self.evidence)   # per step: statistics less their baseline
        self._raw = None                              # this step's statistics as they are
        self._mu = None                               # per hypothesis: its fault-free mean (baseline)
        self._mu_n = 0                                # healthy steps the baseline has learnt from
        self._lin = None                              # this step's linearisation (shared)
        self._lin_fresh = False                       # ... made from the estimate this step starts at
        self._t_half = chi2_isf(self.alpha / 2, self.m)
        self._healthy_betas: deque = deque(maxlen=self.window)   # the healthy model's betas while faults are known
        self._steps = 0                               # steps taken
        self._episode_start = 0                       # the step the present fault episode began
        self._episode_evidence = None                 # the episode's summed statistics (_evidence)
        self._healthy_alarm = False                   # the nominal innovation's test, this step
        # the test a single-fault hypothesis fails in one step (chi^2 with m - 1 dof, at alpha^2:
        # it is the last resort, not a detection)
        self._t_single = chi2_isf(self.alpha ** 2, self.m - 1)
        self._t_one = chi2_isf(self.alpha, 1)     # a difference one degree of freedom explains
        # a faulty sensor's scale factor (Eq. 5.11 on its channel) beyond which its readings are
        # not a bias and a drift: the mean of ``window`` chi^2(1) terms at alpha
        self._scale_out = float(chi2_isf(self.alpha, self.window) / self.window)
        self._external: int | None = None             # a sensor named by a check outside the bank
        self._r0 = None                               # the nominal R (set_noise_scale)

    # -- the bank -------------------------------------------------------------------------------
    def _bank_init(self, p: int, F, H) -> None:
        k = self.m + p
        # which sensors are the only observation of a state (structure, not operating point)
        self._sole = [sole_observation(F, H, i) for i in range(self.m)]
        self._sole_idx = [i for i, sole in enumerate(self._sole) if sole]
        self._hx = np.repeat(self.x[None, :], k, axis=0)
        self._hp = np.repeat(self.P[None, :, :], k, axis=0)
        r = np.repeat(self.R[None, :, :], k, axis=0)
        for i in range(self.m):
            r[i, i, i] *= SENSOR_OUT
        self._hr = r
        self._hr_diag = None

    def _bank_step(self, z, u) -> np.ndarray:
        """Advance every hypothesis filter one step (all at once, stacked); returns their
        statistics. They share the nominal filter's linearisation: x_pred = f(x_nom, u) +
        F (x_h - x_nom), exact for a linear model."""
        b = self.model.B(self.x, u)
        if self.T is not None:                            # one column per physical actuator
            if self._bt is None or self._bt[0] is not b:
                self._bt = (b, np.ascontiguousarray(b @ self.T, dtype=float))
            b = self._bt[1]
        F = self.model.F(self.x, u)
        if self._hx is None:
            self._bank_init(b.shape[1], F, self.model.H(self.x))
        xn = self.model.predict(self.x, u)
        q = self.process_noise()
        # while faults are known every hypothesis is "the known faults and one more": the bank
        # also does without the known faulty sensors and inputs
        known = self.estimator.faults if self.estimator is not None and self.max_faults > 1 else []
        if not known:
            # (the one-fault bank, every step: the hypotheses in one compiled call)
            H = self.model.H(xn)
            zn = self.model.measure(xn)
            self._lin = (self.x.copy(), F, b, H, xn, zn, q)
            F, b, H = np.ascontiguousarray(F, dtype=float), np.ascontiguousarray(b, dtype=float), np.ascontiguousarray(H, dtype=float)
            if self._direct is None:
                # every sensor measures its state (H = I, no nonlinear h) and R is diagonal: the
                # loops' kernel
                self._direct = (self.model._h is None and not callable(self.model._H)
                                and H.shape[0] == H.shape[1] and np.array_equal(H, np.eye(H.shape[0]))
                                and np.count_nonzero(self._hr - np.array([np.diag(np.diag(r)) for r in self._hr])) == 0)
            if self._direct:
                if self._hr_diag is None:
                    self._hr_diag = np.ascontiguousarray(np.diagonal(self._hr, axis1=1, axis2=2))
                stats, self._hx, self._hp = kernels.bank_step_direct(
                    self.x, F, b, xn, q, self._hx, self._hp, self._hr_diag, np.asarray(z, dtype=float), self.m,
                    self.q_r ** 2)
            else:
                stats, self._hx, self._hp = kernels.bank_step(self.x, F, b, H, xn, np.asarray(zn, float), q, self._hx,
                                                             self._hp, self._hr, np.asarray(z, dtype=float), self.m,
                                                             self.q_r ** 2)
            if self._idle is None or self._idle[0] is not b:
                self._idle = (b, np.abs(H @ b).sum(axis=0) < 1e-12)
            stats[self.m:][self._idle[1]] = np.inf
            return stats
        x_pred = xn + (self._hx - self.x) @ F.T
        p_pred = F @ self._hp @ F.T + q
        for j in range(b.shape[1]):                       # actuator j: Eq. 6.11 with V = e_j e_j^T
            p_pred[self.m + j] += self.q_r ** 2 * np.outer(b[:, j], b[:, j])
        r = self._hr
        if known:
            r = r.copy()
            for kind, idx in known:
                if kind == "sensor":
                    r[:, idx, idx] *= SENSOR_OUT
                else:
                    p_pred += self.q_r ** 2 * np.outer(b[:, idx], b[:, idx])
        H = self.model.H(xn)
        zn = self.model.measure(xn)
        self._lin = (self.x.copy(), F, b, H, xn, zn, q)
        e = np.asarray(z, dtype=float) - (zn + (x_pred - xn) @ H.T)
        ph = p_pred @ H.T
        s = H @ ph + r
        stats = np.einsum("ki,ki->k", e, np.linalg.solve(s, e[:, :, None])[:, :, 0])
        # an actuator that moves nothing the sensors see (a rudder the airframe does not have)
        # is no hypothesis: its filter is the nominal one, and its statistic not chi^2(m - 1)
        idle = np.abs(H @ b).sum(axis=0) < 1e-12
        stats[self.m:][idle] = np.inf
        for kind, idx in known:                           # not a candidate: known already
            stats[self._hypothesis(kind, idx)] = np.inf
        K = np.swapaxes(np.linalg.solve(s, np.swapaxes(ph, 1, 2)), 1, 2)   # P H^T S^-1 (S symmetric)
        ikh = np.eye(self.n) - K @ H
        self._hx = x_pred + np.einsum("kij,kj->ki", K, e)
        p_new = ikh @ p_pred @ np.swapaxes(ikh, 1, 2) + K @ r @ np.swapaxes(K, 1, 2)
        self._hp = 0.5 * (p_new + np.swapaxes(p_new, 1, 2))
        return stats

    def innovate(self, z, u, x=None, P=None, gqg=None):
        """:meth:`KalmanFilter.innovate`; the step's own (from the filter's estimate) takes the
        prediction, Jacobians and predicted measurement the bank has just made from the same
        estimate and input (:meth:`_bank_step`) -- the same values, not computed twice."""
        lin, self._lin_fresh = self._lin if self._lin_fresh else None, False
        if lin is None or x is not None or P is not None:
            return super().innovate(z, u, x, P, gqg)
        _, F, _, H, x_pred, zn, q = lin
        F, H = np.asarray(F, dtype=float), np.asarray(H, dtype=float)
        fpf, hph, e, beta = kernels.innovate(F, self.P, q if gqg is None else gqg, H, self.R,
                                             np.asarray(z, dtype=float), zn)
        return x_pred, F, fpf, H, e, hph, beta

    def _shadow_step(self, z) -> None:
        """The test that the known faults have gone, or never were: healthy filters started from
        the fault estimator's estimate (a new one every ``shadow`` steps, each kept for two
        periods) against the estimator, by the sum of -2 log-likelihoods of their innovations
        since the start. A weak fault (a rudder at half, moving +-0.05) differs from the healthy
        model by little in one step -- the one-step test cannot see it end -- but by much over
        tens of steps; and a fault estimator started by a chance alarm explains the data no better
        than the healthy model while its parameters' uncertainty widens its innovation covariance:
        the log-determinant term is the penalty for the parameters it does not need."""
        est = self.estimator
        x0, F, b, H, xn, zn, q = self._lin
        keep = []
        z = np.asarray(z, dtype=float)
        for sh in self._shadows:
            # the optimal filter's step (the library's kernels), linearised as the bank's filters are
            x_pred = xn + F @ (sh["x"] - x0)
            fpf, hph, e, nis = kernels.innovate(F, sh["P"], q, H, self.R, z, zn + H @ (x_pred - xn))
            sh["h"] += nis + float(np.linalg.slogdet(hph + self.R)[1])
            sh["f"] += est.loglik
            sh["x"], sh["P"], _ = kernels.joseph_update(x_pred, fpf + q, H, e, self.R, 1e-12)
            sh["n"] += 1
            if sh["n"] >= self.shadow // 2 and sh["f"] - sh["h"] > self._t_one:
                self._gone = True
            if sh["n"] < SHADOW_SPAN * self.shadow:
                keep.append(sh)
        self._shadows = keep
        if (est.age - 1) % self.shadow == 0:
            self._start_shadow()

    def _start_shadow(self) -> None:
        """A healthy filter of the fault-gone test, started from the fault estimator's estimate."""
        est, n = self.estimator, self.n
        self._shadows.append({"x": est.x[:n].copy(), "P": est.P[:n, :n].copy(), "h": 0.0, "f": 0.0, "n": 0})

    def _learn_baseline(self) -> None:
        """A healthy step (no fault known, the nominal innovation passing its test) moves each
        hypothesis's baseline towards its statistic: the mean of the last ``BASELINE_MEMORY``
        healthy steps, starting at chi^2(m - 1)'s mean m - 1 weighted as ``BASELINE_PRIOR``
        steps (the linear model's hypotheses, right in the mean, keep it)."""
        ok = self._raw < STAT_CAP                 # (finite: step caps them)
        w = 1.0 / min(BASELINE_PRIOR + self._mu_n + 1, BASELINE_MEMORY)
        np.add(self._mu, w * (self._raw - self._mu), out=self._mu, where=ok)
        self._mu_n += 1

    def baseline(self) -> np.ndarray:
        """Per hypothesis (sensors, then actuators), its mean statistic on fault-free steps."""
        return np.array(self._mu if self._mu is not None else [], dtype=float)

    def frozen(self) -> np.ndarray:
        """Indices of the sensors whose last ``freeze_steps`` readings are bit for bit the same."""
        return self._frozen

    def _hypothesis(self, kind: str, idx: int) -> int:
        return idx if kind == "sensor" else self.m + idx

    def _evidence(self) -> np.ndarray:
        """Per hypothesis, the statistics summed: over the last ``evidence`` steps, or, during a
        fault episode, from ``evidence`` steps before it began, forgetting at ``EVIDENCE_MEMORY``
        steps (a slow fault -- a barometer drifting 0.2 m/s -- separates from the others over tens
        of seconds, not over the ``evidence`` steps of an abrupt one)."""
        if self.estimator is not None and self._episode_evidence is not None:
            return self._episode_evidence
        return np.sum(self._stats, axis=0)

    def _margin(self, est: FaultEstimator) -> float:
        """How much better the bank's best hypothesis explains the evidence than the named one."""
        tot = self._evidence()
        return float(tot[self._hypothesis(est.kind, est.index)] - tot.min())

    def bank_verdict(self) -> tuple[str, int]:
        """("sensor", i) or ("actuator", j): the hypothesis with the smallest summed statistic
        (:meth:`_evidence`)."""
        k = int(np.argmin(self._evidence()))
        return ("sensor", k) if k < self.m else ("actuator", k - self.m)

    def evidence_of_named(self) -> float:
        """How far the named fault's estimated parameters are from the healthy ones (chi^2, 2 dof;
        0 without a named fault): what a report can ask for beyond the alarm."""
        est = self.estimator
        if est is None or self.channel is None:
            return 0.0
        pos = next((i for i, f in enumerate(est.faults) if f[1] == self.channel), -1)
        return est.deviation(pos)

    # -- what another check says ------------------------------------------------------------------
    def name_sensor(self, i: int) -> None:
        """Sensor ``i`` is named faulty by a check outside the bank (a slow drift seen against
        the rate gyros' integral and GPS, a noise increment: :mod:`.aid_checks`): its fault is
        estimated from now on (bias, drift, noise: :class:`.FaultEstimator`), and while that
        estimator lasts the bank's evidence does not name another sensor in its place (it is
        the weaker witness of what the other check saw)."""
        est = self.estimator
        if est is not None and (est.kind, est.index) == ("sensor", int(i)):
            self._external = int(i)
            return
        if est is None:
            self._begin_episode()
        self._start_estimator("sensor", int(i))
        self._external = int(i)

    def _external_holds(self, est) -> bool:
        return self._external is not None and (est.kind, est.index) == ("sensor", self._external)

    def set_noise_scale(self, i: int, factor: float) -> None:
        """Measurement ``i``'s noise variance ``factor`` times its nominal (a noise level measured
        outside the bank, :class:`.aid_checks.NoiseCheck`; 1 restores it): the nominal filter,
        the hypothesis filters and the fault estimator use it from the next step."""
        if self._r0 is None:
            self._r0 = self.R.copy()
        R = self.R.copy()
        R[i, i] = self._r0[i, i] * float(factor)
        self.R = R
        self._r_diag = np.diag(R).copy()
        if self._hr is not None:
            self._hr[:, i, i] = R[i, i]
            self._hr[i, i, i] = R[i, i] * SENSOR_OUT
            self._hr_diag = None
        if self.estimator is not None:
            self.estimator.R = R

    # -- detection ------------------------------------------------------------------------------
    def _alarm(self, beta, innovations, s) -> bool:
        """beta against chi^2_{alpha/2, m} (Eqs. 6.7-6.9), or the mean of the last ``window``
        innovations, ``mu e_bar^T S^-1 e_bar`` (chi^2 with m dof while they are white), against it."""
        if beta > self._t_half:
            return True
        if not self.mean_test or len(innovations) < self.window:
            return False
        e_bar = sum(innovations) / len(innovations)
        return self.window * kernels.nis(e_bar, np.ascontiguousarray(s)) > self._t_half

    # -- adaptation -----------------------------------------------------------------------------
    def _begin_episode(self) -> None:
        self._episode_start = self._steps
        self._episode_evidence = np.sum(self._stats, axis=0)

    def _start_estimator(self, kind: str, idx: int, rival: FaultEstimator | None = None) -> None:
        """The estimator starts at the hypothesis filter's estimate, untouched by the fault, and
        its rivals with it (:meth:`_rival_step`); or it is a ``rival`` that has explained the
        episode better: a copy of it, with what it has learnt of the fault (a sensor that is the
        only observation of its state, whose bias walks freely, from its state alone)."""
        k = self._hypothesis(kind, idx)
        sole = kind == "sensor" and self._sole[idx]
        if rival is not None and not sole:
            self.estimator = copy.deepcopy(rival)
        else:
            n = self.n
            x, P = (self._hx[k], self._hp[k]) if rival is None else (rival.x[:n], rival.P[:n, :n])
            self.estimator = FaultEstimator(kind, idx, x.copy(), P.copy(), self.R,
                                            window=self.window, alpha=self.alpha, free=sole)
        self.channel = idx
        self._healthy_betas.clear()
        self._shadows = []
        self._rivals_due = False
        self._deferred = None
        if rival is None and self.max_faults == 1 and self.rivals >= 1:
            if not self.defer_rivals:
                self._open_rivals(k)
                return
            # the rivals are put off until the named fault is significant -- no rival can take
            # over before (:meth:`_rival_step`), and a chance alarm's fault mostly never is --
            # and then opened and stepped over the steps since, their numbers those of rivals
            # opened now (:meth:`_open_deferred`)
            self._rivals = {}
            self._deferred = (k, self._evidence().copy(), list(self._recent), [])

    def _open_rivals(self, k: int, ev=None, recent=None) -> None:
        """The named fault and the bank's runners-up, each estimated in its own parametric form
        (a sensor's bias and drift, an actuator's effectiveness and offset), all from the same
        estimate before the last ``evidence`` steps and on the same readings since: their
        likelihoods compare directly (:meth:`_rival_step`). ``ev``, ``recent``: the bank's
        evidence and last steps (default: now's)."""
        ev = self._evidence() if ev is None else ev
        order = [int(j) for j in np.argsort(ev) if int(j) != k and ev[j] < STAT_CAP / 2]
        self._rivals = {}
        for j in [k] + order[:self.rivals]:
            h = ("sensor", j) if j < self.m else ("actuator", j - self.m)
            r, lls = self._replay(h, recent)
            self._rivals[h] = [r, self._weighted(lls), lls]

    def _open_deferred(self) -> None:
        """The rivals put off at the named fault's start (:meth:`_start_estimator`), opened as
        they would have been then and stepped over each step since with that step's readings,
        linearisation, evidence and last steps -- without the test that a rival takes over, which
        asks for the named fault significant, as it was at none of those steps but this one (the
        last, stepped as it comes: :meth:`_rival_step`)."""
        k, ev, recent, steps = self._deferred
        self._deferred = None
        self._open_rivals(k, ev, recent)
        for z, a, lin, ev_s, recent_s in steps[:-1]:
            self._rival_step(z, a, lin, ev_s, recent_s, takeover=False)
        z, a, lin, ev_s, recent_s = steps[-1]
        self._rival_step(z, a, lin, ev_s, recent_s)

    def _replay(self, h: tuple[str, int], recent=None):
        """A rival for hypothesis ``h``: its fault estimator started at the estimate before the
        last ``evidence`` steps and run over them; returns it and its -2 log-likelihoods. (Not
        from its hypothesis filter: a blind filter has already explained the fault's onset away
        -- the filter blind to the throttle moved the height with a throttle impulse at a
        barometer's jump -- and a likelihood counted from there would not pay for it.) ``recent``:
        the last steps (default: now's)."""
        recent = self._recent if recent is None else recent
        x, P = recent[0][:2]
        est = FaultEstimator(*h, x, P, self.R, window=self.window, alpha=self.alpha)
        lls: deque = deque(maxlen=self.evidence)
        for _, _, z, a, (x0, F, b, H, xn, zn, q) in recent:
            est.step(z, a, x0, F, b, H, xn, zn, q)
            lls.append(est.loglik)
        return est, lls

    @staticmethod
    def _weighted(lls) -> float:
        """Recent -2 log-likelihoods summed as the rivals' sums forget (over ``EVIDENCE_MEMORY``)."""
        return float(sum(v * FORGET ** (len(lls) - 1 - i) for i, v in enumerate(lls)))

    def _rival_step(self, z, a, lin=None, ev=None, recent=None, takeover: bool = True) -> None:
        """The named fault against its rivals, by likelihood. The bank's hypothesis filters are
        blind -- a sensor done without, an input of any size -- and two of them can explain a
        fault about equally well: to the filter blind to the throttle a barometer drifting is a
        slow climb, and to the filter without the barometer a throttle at half is one too, which
        the other sensors, within their noise, do not contradict. Their parametric forms tell
        them apart better: a drift is a ramp in the one reading, a thrust change a climb through
        the phugoid's transient, with the speed and pitch it moves, and at every throttle
        reversal a response of its own size. Each rival's -2 log-likelihood is summed
        (forgetting over ``EVIDENCE_MEMORY`` steps, as the episode's evidence); once the named
        estimator is ``evidence`` steps old, a rival is named instead, its estimator with what it
        has learnt taking over, when it explains the steps better than the named fault by the
        one-dof chi^2 at alpha (equal-sized models: the likelihood ratio), both faults'
        parameters are significant, and the bank's evidence does not prefer the named fault by
        more than its one-step threshold. A hypothesis the bank's evidence later ranks among its
        runners-up joins, replayed over the last ``evidence`` steps and credited with the named
        fault's sum before them. Not with ``max_faults`` above 1 (the bank then adds faults).
        ``lin``, ``ev``, ``recent``: the step's linearisation, the bank's evidence and last steps
        (default: now's); ``takeover`` False: no rival takes over (:meth:`_open_deferred`)."""
        x0, F, b, H, xn, zn, q = self._lin if lin is None else lin
        for h, r in list(self._rivals.items()):
            r[0].step(z, a, x0, F, b, H, xn, zn, q)
            if not (np.isfinite(r[0].x).all() and np.isfinite(r[0].P).all()):
                del self._rivals[h]
                continue
            r[1] = FORGET * r[1] + r[0].loglik
            r[2].append(r[0].loglik)
        est = self.estimator
        named = self._rivals.get((est.kind, est.index))
        if named is None:
            return
        ev = self._evidence() if ev is None else ev
        for j in np.argsort(ev)[:self.rivals + 1]:
            j = int(j)
            h = ("sensor", j) if j < self.m else ("actuator", j - self.m)
            if h not in self._rivals and len(self._rivals) < RIVAL_CAP and ev[j] < STAT_CAP / 2:
                rest, lls = self._replay(h, recent)
                self._rivals[h] = [rest, named[1] - self._weighted(named[2]) + self._weighted(lls), lls]
        if (not takeover or est.age < self.evidence or len(est.faults) > 1
                or (est.kind == "sensor" and est.index in self.frozen())):
            return
        h, best = min(self._rivals.items(), key=lambda kv: kv[1][1])
        if (best is not named and named[1] - best[1] > self._t_one and best[0].is_significant()
                and est.is_significant()
                and ev[self._hypothesis(*h)] - ev[self._hypothesis(est.kind, est.index)] < self._t_half):
            # (both faults significant: in a chance alarm's episode, or once a fault has gone,
            # the rivals explain the noise, one of them better by chance than the named one; and
            # the bank's evidence does not tell them apart: a fault's parameters are learnt over
            # its first seconds, and where the model is not the aircraft (in flight) a sensor's
            # bias can explain those seconds better than the fault being learnt)
            self._start_estimator(*h, rival=best[0])

    def adapt(self, beta, e, H, hph, fpf, gqg, u):
        est = self.estimator
        healthy_alarm = self._healthy_alarm = self._alarm(beta, self._innovations, hph + self.R)
        frozen = self.frozen()
        if frozen.size and (est is None or est.kind != "sensor" or est.index not in frozen):
            # a frozen sensor is a fault whatever the innovations say, and no hypothesis need
            # explain it: it is named (the frozen one the bank's evidence points to most)
            i = int(frozen[np.argmin(self._evidence()[frozen])])
            if est is None:
                self._begin_episode()
            self._start_estimator("sensor", i)
            est = self.estimator
        if est is not None and est.kind == "sensor" and est.index in frozen:
            self._healthy_betas.append(beta)
            self.channel = est.index
            return "sensor", multiple_scale_factors(self.window_covariance(), hph, self.R), self.I_n
        if est is None:
            alarm = healthy_alarm
        else:
            alarm = self._alarm(est.beta, est.innovations, est.S)
            self._healthy_betas.append(beta)
            full = len(est.betas_unscaled) == self.window and len(self._healthy_betas) == self.window
            if (full and sum(self._healthy_betas) + self._t_half < sum(est.betas_unscaled)) or self._gone:
                # the healthy model, predicting from the fault estimator's own estimate, has
                # explained the last window better than the fault model: the faults have gone
                # (or a new one has come that the healthy model explains no worse: the bank
                # decides afresh).
                # The healthy window starts afresh (it still holds the faults' innovations,
                # which its mean test would read as a new fault)
                self.estimator = self.channel = est = None
                self._innovations.clear()
                self._innovations.append(e)
                alarm = False
        if alarm and self._raw.min() > self._t_single:
            # no sensor or actuator (beyond those known) explains this step -- every gyro at once,
            # say: the bank has no hypothesis for it, and the filter falls back on the book's
            # answer to a sensor fault, the multiple MNSF on every channel (Eqs. 5.9-5.13)
            self.estimator = self.channel = None
            return "sensor", multiple_scale_factors(self.window_covariance(), hph, self.R), self.I_n
        if alarm and est is not None and self.max_faults == 1 and min(est.quiet) >= self.evidence:
            # an alarm in an episode whose faults have looked healthy for ``evidence`` steps (a
            # chance alarm's estimator, lingering) is a new fault: judged on its own evidence,
            # not on the stale episode's
            self.estimator = self.channel = est = None
        age = self._steps - self._episode_start
        if alarm or (est is not None and age < self.evidence and self.max_faults == 1):
            # a new fault, or the known ones no longer explain the data: the bank, conditioned on
            # what is known, names one more (a second fault while the first lasts, or -- if the
            # first verdict was wrong -- the right one, while the wrong one's parameters stay
            # healthy and it is dropped after ``linger`` steps). A young verdict is reviewed every
            # step, alarm or not: a wrong first guess can explain the data well enough to be quiet
            kind, idx = self.bank_verdict()
            if est is None:
                self._begin_episode()
                self._start_estimator(kind, idx)
            elif (kind, idx) not in est.faults:
                if self.max_faults == 1:
                    # one fault at a time: the named one changes when another explains the last
                    # ``evidence`` steps better by more than the one-step threshold (a first verdict
                    # that was wrong), not whenever two are close (a lasting bias is not re-named
                    # while the evidence wavers). A young verdict rests on a few steps (an abrupt
                    # fault is named at its first): until the episode is ``evidence`` steps old the
                    # margin asked for grows from a one-dof chi^2 at alpha (a tie is no reason to
                    # change), so the verdict follows the evidence
                    if (self._margin(est) > max(self._t_one, self._t_half * min(1.0, age / self.evidence))
                            and not self._external_holds(est)):
                        self._start_estimator(kind, idx)
                else:
                    if len(est.faults) >= self.max_faults:
                        est.remove(int(np.argmax(est.quiet)))
                    est.add(kind, idx, free=kind == "sensor" and self._sole[idx])
            if alarm and self.max_faults == 1 and self.estimator is est and est.kind == "actuator":
                # the named actuator is kept, but its estimated effectiveness and offset no
                # longer explain the data (the alarm is on the estimator's own innovation):
                # they are learnt again
                est.reopen()
        est = self.estimator
        named = None
        if est is not None:
            sig = est.significant()
            if not alarm:
                for pos in reversed(range(len(est.faults))):
                    if est.quiet[pos] >= self.linger and len(est.faults) > 1:
                        est.remove(pos)
                        del sig[pos]
                if est.quiet[-1] >= self.linger:
                    self.estimator = self.channel = est = None
            if est is not None and (alarm or any(sig)):
                # a report names the latest fault whose parameters are not healthy (else the latest)
                named = next((f for f, s in zip(reversed(est.faults), reversed(sig)) if s), est.faults[-1])
        self.channel = None if named is None else named[1]
        if named is None:
            return "none", self.I_m, self.I_n
        if named[0] == "sensor":
            return "sensor", multiple_scale_factors(self.window_covariance(), hph, self.R), self.I_n
        return "actuator", self.I_m, fading_factors(self.window_covariance(), H, fpf, self.R, gqg)

    def step(self, z, u=None) -> StepResult:
        self._steps += 1
        zf = np.array(z, dtype=float)
        # (nine readings: Python's floats compare as numpy's, for a tenth of the calls' cost)
        zl = zf.tolist()
        if self._last_z is None:
            self._same = [0] * len(zl)
        else:
            self._same = [n + 1 if a == b else 0 for a, b, n in zip(zl, self._last_z, self._same)]
        self._last_z = zl
        if self.freeze_steps >= 1:
            k = self.freeze_steps - 1
            frozen = [i for i, n in enumerate(self._same) if n >= k]
            self._frozen = np.array(frozen, dtype=np.intp) if frozen else _NONE_FROZEN
        stats = self._bank_step(z, u)
        self._lin_fresh = True
        if not (np.isfinite(self._hx).all() and np.isfinite(self._hp).all()):
            # a measurement far outside anything modelled (a gyro at its full range) blew a
            # hypothesis filter up: the bank starts again from the nominal estimate
            self._hx = None
            self._stats.clear()
            stats = np.zeros_like(stats)
        # capped (a statistic of a blown-up step reaches 1e300, and twenty of them overflow the
        # evidence sum); 1e12 is still no candidate beside any statistic of a real step
        stats[np.isnan(stats)] = np.inf
        self._raw = np.minimum(stats, STAT_CAP)
        if self._mu is None or self._mu.shape != self._raw.shape:
            self._mu, self._mu_n = np.full(self._raw.shape, float(self.m - 1)), 0
        # the bank compares its hypotheses by their statistics less each one's fault-free mean:
        # where the model is not the aircraft (in flight), doing without some sensor fits the
        # fault-free data better than doing without another, and a sum of raw statistics then
        # names that sensor at any alarm (the first report of a q-gyro bias in flight was theta
        # on 9 of 10 seeds, as were three of five false reports in moderate turbulence)
        self._stats.append(self._raw - self._mu)
        if self.estimator is not None and self._episode_evidence is not None:
            self._episode_evidence = FORGET * self._episode_evidence + self._stats[-1]
        a = None if u is None else np.array(u, dtype=float) if self.C is None else self.C @ np.asarray(u, dtype=float)
        if self.max_faults == 1 and self.rivals > 0:     # what a rival is replayed over (_replay)
            self._recent.append((self.x.copy(), self.P.copy(), zf, a, self._lin))
        if self.estimator is not None:
            x0, F, b, H, xn, zn, q = self._lin
            self.estimator.step(z, a, x0, F, b, H, xn, zn, q)
            self._gone = False
            if self._deferred is not None:
                self._deferred[3].append((z, a, self._lin, self._evidence().copy(), list(self._recent)))
                if self.estimator.is_significant():
                    self._open_deferred()
                    if self._rivals and self.estimator is not None and min(self.estimator.quiet) >= 2 * self.evidence:
                        self._rivals, self._rivals_due = {}, True      # (as below)
                elif min(self.estimator.quiet) >= 2 * self.evidence:
                    self._deferred, self._rivals_due = None, True      # (the rivals would close now: below)
            elif self._rivals:
                self._rival_step(z, a)
                if self._rivals and self.estimator is not None and min(self.estimator.quiet) >= 2 * self.evidence:
                    # the named fault's parameters healthy for 2 ``evidence`` steps (a chance
                    # alarm's episode, lingering): no rival can take over (_rival_step asks for
                    # both significant), and the rivals close -- they are three more fault
                    # estimators a step -- until the named fault is significant again
                    self._rivals, self._rivals_due = {}, True
            elif self._rivals_due and self.estimator.is_significant():
                est = self.estimator
                self._open_rivals(self._hypothesis(est.kind, est.index))
                self._rivals_due = False
            if self.shadow and not self.estimator.free:
                # (not a sensor that is the only observation of its state: a healthy filter
                # explains the barometer's bias as well as the fault model -- the height takes it)
                self._shadow_step(z)
            if not (np.isfinite(self.estimator.x).all() and np.isfinite(self.estimator.P).all()):
                self.estimator = self.channel = None
        result = super().step(z, u)
        if self.estimator is None:
            self._rivals = {}
            self._deferred = None
            self._external = None
        result.beta_robust = min(stats[self.m:].tolist())     # (no NaN: replaced above)
        result.channel_index = self.channel if result.fault != "none" else None
        if (self.estimator is None and result.fault == "none" and not self._healthy_alarm
                and self._hx is not None):            # (not a step the bank started again at)
            self._learn_baseline()
            # a hypothesis "sensor i faulty" whose sensor is the only observation of a state
            # (h) would dead-reckon that state from the start: on every healthy step (no fault
            # known, the nominal innovation passing its test -- not the step a new fault ended
            # an old one) it takes the nominal estimate, so at a fault it has done without the
            # sensor since the last healthy step
            for i in self._sole_idx:
                self._hx[i], self._hp[i] = self.x, self.P
        if self.estimator is not None and self.estimator.faults:
            # while a fault is known the estimate is the fault estimator's: estimated with the
            # fault's own parameters, not by discounting what the fault has corrupted
            n, est = self.n, self.estimator
            x, P = est.x[:n], est.P[:n, :n]
            twin = est.consistent_form() if est.kind == "sensor" and est.index in est.free else None
            if twin is not None:
                # the only observation of its state (the barometer of h), and its readings are a
                # constant bias from the onset, spikes dropped: the constant-bias twin still
                # measures the state's changes, where the free walk dead-reckons it
                x, P = twin.x[:n], twin.P[:n, :n]
            elif est.kind == "sensor" and est.index not in est.free and (est.scale[est.index] > self._scale_out
                                                                       or est.index in self.frozen()):
                # the sensor's readings are not what a bias and a drift leave (zero, frozen,
                # scaled, a noise increment): the hypothesis filter that never used it is the
                # better estimate (Table 5.7's "do without the sensor")
                k = est.index
                x, P = self._hx[k], self._hp[k]
            self.x = x.copy()
            self.P = guard_covariance(P.copy())
            result.x, result.P = self.x.copy(), self.P.copy()
        return result
