"""Q-adaptation with multiple fading factors (Eqs. 6.1-6.6), and the innovation- and
residual-based adaptive estimators of Sec. 4.6.2-4.6.3 as baselines.

Fading matrix (Eq. 6.2; Eq. 6.3 when H = I)::

    Lambda = H^-1 ((1/mu) sum e e^T - H F P F^T H^T - R) (G Q G^T H^T)^-1
    Lambda* = diag(max(1, Lambda_ii)),   P_{k/k-1} = F P F^T + Lambda* G Q G^T   (6.4-6.6)

H^-1 is the pseudo-inverse when H is not square.
"""

from __future__ import annotations

import numpy as np

from zagi_airframe.jit import njit

from .kalman import KalmanFilter


@njit
def fading_factors(c_window, H, fpf, R, gqg) -> np.ndarray:
    """Lambda* of Eqs. 6.2-6.5 (a compiled kernel: :mod:`zagi_airframe.jit`)."""
    h_inv = np.linalg.pinv(H)
    lam = h_inv @ (c_window - H @ fpf @ H.T - R) @ np.linalg.pinv(gqg @ H.T)
    return np.diag(np.maximum(1.0, np.diag(lam)))


class FadingKalmanFilter(KalmanFilter):
    """The Kalman filter with Q-adaptation by multiple fading factors when beta_k > chi^2."""

    kind = "q_adaptive"

    def adapt(self, beta, e, H, hph, fpf, gqg, u):
        if beta <= self.threshold:
            return "none", self.I_m, self.I_n
        return "actuator", self.I_m, fading_factors(self.window_covariance(), H, fpf, self.R, gqg)


class InnovationAdaptiveFilter(KalmanFilter):
    """Innovation-based adaptive estimation (IAE, Eqs. 4.41-4.43): R and Q re-estimated every
    step from the covariance of the last N innovations."""

    kind = "iae"

    def after_update(self, z, x_pred, fpf, H, K) -> None:
        if len(self._innovations) < self.window:
            return
        c = self.window_covariance()                                      # Eq. 4.41
        hph = H @ (fpf + self.process_noise()) @ H.T
        self.R = np.diag(np.maximum(np.diag(c - hph), 1e-9))             # Eq. 4.42
        self.Q = np.diag(np.maximum(np.diag(K @ c @ K.T), 1e-12))        # Eq. 4.43


class ResidualAdaptiveFilter(KalmanFilter):
    """Residual-based adaptive estimation (RAE, Eqs. 4.44-4.48): R from the covariance of the
    last N residuals v = z - H x_{k/k} plus H P_{k/k} H^T (Eq. 4.46); Q from the state
    corrections dx = x_{k/k} - x_{k/k-1}: (1/N) sum dx dx^T + P_{k/k} - F P_{k-1/k-1} F^T (4.47)."""

    kind = "rae"

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        from collections import deque
        self._residuals = deque(maxlen=self.window)
        self._corrections = deque(maxlen=self.window)

    def after_update(self, z, x_pred, fpf, H, K) -> None:
        self._residuals.append(np.asarray(z, dtype=float) - self.model.measure(self.x))   # Eq. 4.44
        self._corrections.append(self.x - x_pred)                                         # Eq. 4.48
        if len(self._residuals) < self.window:
            return
        vs = np.array(self._residuals)
        c = vs.T @ vs / len(vs)                                                            # Eq. 4.45
        self.R = np.diag(np.maximum(np.diag(c + H @ self.P @ H.T), 1e-9))                 # Eq. 4.46
        dx = np.array(self._corrections)
        self.Q = np.diag(np.maximum(np.diag(dx.T @ dx / len(dx) + self.P - fpf), 1e-12))  # Eq. 4.47
