"""Robust Kalman filters with measurement-noise scale factors (Ch. 5): R-adaptation.

- single factor (SMNSF, Eqs. 5.1-5.5): ``S = max(1, (e^T e - tr(H P H^T)) / tr(R))``, one scalar
  multiplying all of R;
- multiple factors (MMNSF, Eqs. 5.9-5.13): ``S = ((1/mu) sum e e^T - H P H^T) R^-1`` over a moving
  window of mu innovations, ``S* = diag(max(1, S_ii))``, each measurement's R scaled by its own
  factor.

Both run the optimal filter while the statistic ``beta_k`` (Eq. 5.6) stays within
``chi^2_{alpha, M}`` (Eqs. 5.7-5.8) and adapt only when it exceeds it.
"""

from __future__ import annotations

import numpy as np

from zagi_airframe.jit import njit

from .kalman import KalmanFilter


def single_scale_factor(e, hph, R) -> float:
    """Eq. 5.5, floored at 1."""
    return max(1.0, float((e @ e - np.trace(hph)) / np.trace(R)))


@njit
def multiple_scale_factors(c_window, hph, R) -> np.ndarray:
    """Eqs. 5.10-5.12: S* = diag(max(1, S_ii)) with S = (C - H P H^T) R^-1 (a compiled kernel)."""
    s = (c_window - hph) @ np.linalg.inv(R)
    return np.diag(np.maximum(1.0, np.diag(s)))


class RobustKalmanFilter(KalmanFilter):
    """RKF with a single (``multiple=False``) or multiple (``multiple=True``) MNSF."""

    def __init__(self, *args, multiple: bool = True, **kw):
        super().__init__(*args, **kw)
        self.multiple = multiple
        self.kind = "rkf_multiple" if multiple else "rkf_single"

    def adapt(self, beta, e, H, hph, fpf, gqg, u):
        if beta <= self.threshold:                                  # Eq. 5.8: operating normally
            return "none", self.I_m, self.I_n
        if self.multiple:
            scale = multiple_scale_factors(self.window_covariance(), hph, self.R)
        else:
            scale = single_scale_factor(e, hph, self.R) * np.eye(self.m)
        return "sensor", scale, self.I_n
