"""Stability of a (constant-gain) Kalman filter: the roots of det(zI - (F - K H F)) (Eq. 4.29,
and Eq. 5.15 for the robust filters) must lie inside the unit circle."""

from __future__ import annotations

import numpy as np


def filter_poles(F, H, K) -> np.ndarray:
    """Eigenvalues of F - K H F."""
    F, H, K = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (F, H, K))
    return np.linalg.eigvals(F - K @ H @ F)


def is_stable(F, H, K) -> bool:
    return bool(np.all(np.abs(filter_poles(F, H, K)) < 1.0))
