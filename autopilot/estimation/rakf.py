"""The robust adaptive Kalman filter (RAKF) of Ch. 6, Fig. 6.1: detection, isolation, adaptation.

1. **Detection** (Eqs. 6.7-6.9): the statistic ``beta_k`` of the nominal filter against
   ``chi^2_{alpha, M}``. Below it, the step is the optimal Kalman filter's.
2. **Isolation** (Eqs. 6.10-6.11): a second filter, robust to actuator faults, runs alongside
   with ``Q(q_r) = Q + q_r^2 B V B^T``: as q_r grows it approaches the Doyle-Stein condition
   ``K (I + H phi K)^-1 = B (H phi B)^-1`` and stops seeing the control inputs' errors. If its own
   ``beta`` also exceeds the threshold the fault is in a **sensor**; if not, in an **actuator**.
3. **Adaptation**: a sensor fault scales R with the multiple MNSF (Eqs. 5.9-5.13); an actuator
   fault fades Q with the multiple fading factors (Eqs. 6.1-6.6). When beta falls back below the
   threshold the filter is optimal again.

Three decisions the book leaves open. Isolation is decided at the onset of a fault episode, by
the majority of the robust filter's verdicts on its first ``decide`` detections (default 3), and
then held: later in a sensor-bias episode the robust filter has absorbed the bias through the
states its enlarged Q frees (theta through q), and its verdict would turn. An episode ends when
beta has stayed below the threshold for ``release`` steps (default 2). The isolation filter is
made robust to the elevator column by default (V = diag(1, 1e-4, 1e-4, 1e-4)): the actuator
whose failure Ch. 6 studies; with V = I it would also be blind to sensor faults on every state an
input drives directly (u through the throttle, p and r through the aileron and rudder).

The generalised isolation -- every sensor, every actuator, named -- is :mod:`.rakf_bank`.
"""

from __future__ import annotations

import numpy as np

from .adaptive import fading_factors
from . import kernels
from .kalman import KalmanFilter, StepResult
from .robust import multiple_scale_factors


class RobustAdaptiveKalmanFilter(KalmanFilter):
    kind = "rakf"

    def __init__(self, F, B, H, Q, R, x0, P0, alpha: float = 0.01, window: int = 10, q_r: float = 10.0,
                 V=None, f=None, h=None, G=None, release: int = 2, decide: int = 3):
        super().__init__(F, B, H, Q, R, x0, P0, alpha=alpha, window=window, f=f, h=h, G=G)
        if B is None:
            raise ValueError("the RAKF needs the control matrix B (its isolation filter is built on it)")
        self.q_r = float(q_r)
        self.V = None if V is None else np.atleast_2d(np.asarray(V, dtype=float))
        self.x_r = self.x.copy()                      # the actuator-insensitive filter (Eq. 6.11)
        self.P_r = self.P.copy()
        self.release = int(release)
        self.decide = int(decide)
        self._votes = [0, 0]                          # sensor, actuator verdicts in this episode
        self._quiet = 0                               # steps below the threshold in an episode
        self._beta_r = 0.0
        self._q_robust = None
        self._q_kept = None
        self._isolated = None                         # (z, u) the robust filter has already stepped on

    def robust_process_noise(self, u) -> np.ndarray:
        """Q(q_r) = Q + q_r^2 B V B^T (Eq. 6.11); computed once when B and Q are constant, and
        kept while the B a callable model returns is the same matrix (a book filter's Jacobian,
        taken every few steps) and Q, q_r are."""
        if self._q_robust is not None:
            return self._q_robust
        b = self.model.B(self.x_r, u)
        kept = self._q_kept
        if kept is not None and kept[0] is b and kept[1] is self.Q and kept[2] == self.q_r:
            return kept[3]
        if self.V is None:
            v = np.eye(b.shape[1]) * 1e-4
            v[0, 0] = 1.0
        else:
            v = self.V
        q = self.process_noise() + self.q_r ** 2 * b @ v @ b.T
        if type(self).process_noise is KalmanFilter.process_noise:
            if not callable(self.model._B):
                self._q_robust = q
            elif isinstance(b, np.ndarray):
                self._q_kept = (b, self.Q, self.q_r, q)     # references: the identity test stays sound
        return q

    def _isolation_step(self, z, u) -> float:
        """Advance the robust filter; returns its beta."""
        gqg = self.robust_process_noise(u)
        x_pred, _, fpf, H, e, _, beta = self.innovate(z, u, self.x_r, self.P_r, gqg)
        self.x_r, self.P_r, _ = kernels.joseph_update(x_pred, fpf + gqg, H, e, self.R, 1e-12)
        return beta

    def isolate(self, z, u=None) -> None:
        """The robust filter's half of the next :meth:`step` on ``(z, u)``, ahead of it: a caller
        short of time in one place (the autopilot, between two lockstep frames) splits the
        step in two; the result is the same."""
        self._beta_r = self._isolation_step(z, u)
        self._isolated = (z, u)

    def step(self, z, u=None) -> StepResult:
        done, self._isolated = self._isolated, None
        if done is None or done[0] is not z or done[1] is not u:
            self._beta_r = self._isolation_step(z, u)          # the robust filter runs alongside
        result = super().step(z, u)
        result.beta_robust = self._beta_r
        return result

    def adapt(self, beta, e, H, hph, fpf, gqg, u):
        beta_r = self._beta_r
        in_episode = sum(self._votes) > 0
        if beta > self.threshold:                                  # detection (6.7-6.9)
            self._quiet = 0
            if sum(self._votes) < self.decide:                     # isolation (6.10-6.11)
                self._votes[0 if beta_r > self.threshold else 1] += 1
        elif in_episode:
            self._quiet += 1
            if self._quiet >= self.release:
                self._votes = [0, 0]
        if sum(self._votes) == 0:
            return "none", self.I_m, self.I_n
        if self._votes[0] >= self._votes[1]:                       # R-adaptation (5.9-5.13)
            return "sensor", multiple_scale_factors(self.window_covariance(), hph, self.R), self.I_n
        return "actuator", self.I_m, fading_factors(self.window_covariance(), H, fpf, self.R, gqg)
