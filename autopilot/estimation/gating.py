"""Innovation gating, the way PX4's EKF2 and ArduPilot's EKF3 protect themselves: the baseline the
book's robust filters are compared with (not in the book).

Each measurement is tested on its own before it is fused: its *test ratio*

    r_i = e_i^2 / (g^2 S_ii),   S = H P_{k/k-1} H^T + R

(EKF2's ``innov^2 / (gate^2 innov_var)``, gate ``g`` in standard deviations, 5 by default as
``EKF2_*_GATE``) above 1 rejects it for this step; the accepted ones are fused as in the optimal
filter (Table 4.1). The rejected channels are reported as a bit mask like EKF2's
``innovation_check_flags`` (bit i: measurement i rejected).

There is no isolation between sensor and actuator faults: a rejected measurement is read as a
sensor fault (``fault = "sensor"``); an actuator fault only shows through the innovations it
causes.
"""

from __future__ import annotations

import numpy as np

from .kalman import KalmanFilter, StepResult, guard_covariance

__all__ = ["GatingKalmanFilter"]


class GatingKalmanFilter(KalmanFilter):
    """Optimal filter with a per-measurement innovation gate of ``gate`` sigmas."""

    kind = "gating"

    def __init__(self, *args, gate: float = 5.0, **kw):
        super().__init__(*args, **kw)
        if not gate > 0:
            raise ValueError(f"gate must be > 0 sigmas, got {gate}")
        self.gate = float(gate)

    def step(self, z, u=None) -> StepResult:
        gqg = self.process_noise()
        x_pred, F, fpf, H, e, hph, beta = self.innovate(z, u, gqg=gqg)
        p_pred = fpf + gqg
        self._innovations.append(e)
        var = np.diag(hph) + np.diag(self.R)
        ratio = e * e / (self.gate * self.gate * var)
        keep = ratio <= 1.0
        rejected = int(sum(1 << i for i in np.flatnonzero(~keep)))
        if keep.all():
            self.x, self.P, K = self.update(x_pred, p_pred, H, e, self.R)
        elif keep.any():
            Hk, ek, Rk = H[keep], e[keep], self.R[np.ix_(keep, keep)]
            self.x, self.P, Kk = self.update(x_pred, p_pred, Hk, ek, Rk)
            K = np.zeros((self.n, self.m))
            K[:, keep] = Kk
        else:                                            # nothing passes: prediction only
            self.x, self.P, K = x_pred, guard_covariance(p_pred), np.zeros((self.n, self.m))
        fault = "sensor" if rejected else "none"
        self.last = StepResult(self.x.copy(), self.P.copy(), e, beta, self.threshold, fault, np.eye(self.m),
                               np.eye(self.n), K, innovation_var=var, test_ratio=ratio, rejected=rejected)
        return self.last
