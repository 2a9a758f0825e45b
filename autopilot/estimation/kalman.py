"""The optimal Kalman filter of Table 4.1 (Eqs. 4.3-4.11) and the pieces the robust and adaptive
filters of Chs. 5-6 share.

Linear model ``x_k = F x_{k-1} + B u_{k-1} + w``, ``z_k = H x_k + v`` (Eqs. 4.32-4.35). The
model may also be given as callables (the EKF form): ``F(x, u)`` and ``H(x)`` return the Jacobians
at the current estimate, and then ``f(x, u)`` / ``h(x)`` give the nonlinear prediction and
measurement (when omitted, ``F x + B u`` and ``H x`` are used).

The covariance update is the Joseph form ``(I - K H) P (I - K H)^T + K R K^T`` (Eq. 4.11 in a form
that stays symmetric and positive definite); after every update P is symmetrised and, if an
eigenvalue went below ``1e-12`` by round-off, clipped there.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.special import chdtri, gammaincinv

from . import kernels

FAULTS = ("none", "sensor", "actuator")


def chi2_threshold(alpha: float, m: int) -> float:
    """chi^2_{alpha, M}: P{chi^2 > threshold} = alpha with M degrees of freedom (Eq. 5.7/6.8)."""
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"significance alpha must be in (0, 1), got {alpha}")
    return float(2.0 * gammaincinv(m / 2, 1.0 - alpha))     # scipy.stats.chi2.ppf(1 - alpha, m), exactly


@lru_cache(maxsize=256)
def chi2_isf(q: float, dof: int) -> float:
    """The chi^2 value exceeded with probability ``q`` at ``dof`` degrees of freedom
    (scipy.stats.chi2.isf, exactly: both are ``scipy.special``'s functions, and importing
    scipy.stats would add most of a second to every autopilot start). Kept for the
    arguments asked last: the checks ask for the same few at every update."""
    return float(chdtri(dof, q))


@dataclass
class StepResult:
    """What every filter step returns."""
    x: np.ndarray              # estimate x_{k/k}
    P: np.ndarray              # covariance P_{k/k}
    innovation: np.ndarray     # e_k = z_k - H x_{k/k-1} (Eq. 4.7)
    beta: float                # e^T (H P H^T + R)^-1 e (Eq. 5.6 / 6.7), nominal R and Q
    threshold: float           # chi^2_{alpha, M}
    fault: str                 # "none", "sensor" or "actuator"
    scale: np.ndarray          # S* (Eq. 5.11), identity when no R-adaptation
    fading: np.ndarray         # Lambda* (Eq. 6.4), identity when no Q-adaptation
    K: np.ndarray              # the gain used
    beta_robust: float = float("nan")   # beta of the actuator-insensitive filter (RAKF only)
    innovation_var: np.ndarray | None = None   # diag(H P_{k/k-1} H^T + R): the nominal innovation variances
    test_ratio: np.ndarray | None = None       # per-measurement innovation test ratio (gating filter only)
    rejected: int = 0                          # bit i: measurement i rejected by the gate (gating filter only)
    channel_index: int | None = None           # the sensor (sensor verdict) or input column (actuator) named

    @property
    def detected(self) -> bool:
        return self.beta > self.threshold


def guard_covariance(p: np.ndarray, floor: float = 1e-12) -> np.ndarray:
    """Symmetrise and keep positive definite (eigenvalues clipped at ``floor``)."""
    return kernels.guard(np.ascontiguousarray(p, dtype=float), float(floor))


def _identity(n: int) -> np.ndarray:
    i = np.eye(n)
    i.flags.writeable = False
    return i


class LinearModel:
    """F, B, H as matrices or callables (see the module docstring)."""

    def __init__(self, F, B, H, f=None, h=None):
        self._F, self._B, self._H, self._f, self._h = F, B, H, f, h

    def F(self, x, u):
        return self._F(x, u) if callable(self._F) else self._F

    def B(self, x, u):
        if self._B is None:
            return None
        return self._B(x, u) if callable(self._B) else self._B

    def H(self, x):
        return self._H(x) if callable(self._H) else self._H

    def predict(self, x, u):
        if self._f is not None:
            return np.asarray(self._f(x, u), dtype=float)
        out = self.F(x, u) @ x
        b = self.B(x, u)
        if b is not None and u is not None:
            out = out + b @ u
        return out

    def measure(self, x):
        if self._h is not None:
            return np.asarray(self._h(x), dtype=float)
        return self.H(x) @ x


class KalmanFilter:
    """The optimal Kalman filter (OKF), Table 4.1. ``step(z, u)`` is one predict + update."""

    kind = "okf"

    def __init__(self, F, B, H, Q, R, x0, P0, alpha: float = 0.01, window: int = 10, f=None, h=None, G=None):
        self.model = LinearModel(F, B, H, f, h)
        self.Q = np.atleast_2d(np.asarray(Q, dtype=float))
        self.R = np.atleast_2d(np.asarray(R, dtype=float))
        self.G = None if G is None else np.atleast_2d(np.asarray(G, dtype=float))
        self.x = np.asarray(x0, dtype=float).copy()
        self.P = guard_covariance(np.atleast_2d(np.asarray(P0, dtype=float)).copy())
        self.n = self.x.size
        self.m = self.R.shape[0]
        self.alpha = alpha
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self.window = int(window)
        self._innovations: deque = deque(maxlen=self.window)
        if not callable(H):
            self.m = np.atleast_2d(np.asarray(H, dtype=float)).shape[0]
            if np.atleast_2d(np.asarray(H)).shape[1] != self.n:
                raise ValueError(f"H must have {self.n} columns (the states), got {np.atleast_2d(np.asarray(H)).shape[1]}")
        for name, mat, shape in (("Q", self.Q, (self.n, self.n)), ("R", self.R, (self.m, self.m)),
                                 ("P0", self.P, (self.n, self.n))):
            if mat.shape != shape:
                raise ValueError(f"{name} must be {shape[0]}x{shape[1]}, got {mat.shape[0]}x{mat.shape[1]}")
        self.threshold = chi2_threshold(alpha, self.m)
        self.last: StepResult | None = None
        # the "no adaptation" S* and Lambda*, shared and read-only: a step without adaptation
        # skips their products
        self.I_m, self.I_n = _identity(self.m), _identity(self.n)
        self._r_diag = np.diag(self.R).copy()

    # -- pieces ----------------------------------------------------------------------------------
    def process_noise(self) -> np.ndarray:
        """G Q G^T (G = I unless given)."""
        return self.Q if self.G is None else self.G @ self.Q @ self.G.T

    def innovate(self, z, u, x=None, P=None, gqg=None):
        """The prediction and the innovation of a step from ``x``, ``P`` (the filter's own
        unless given; ``gqg`` its process noise): x_{k/k-1} (Eq. 4.3), F, F P F^T (the first
        term of Eq. 4.4), H, the innovation e, H P_pred H^T and beta (Eq. 5.6 / 6.7)."""
        x = self.x if x is None else x
        F = np.asarray(self.model.F(x, u), dtype=float)
        x_pred = self.model.predict(x, u)
        H = np.asarray(self.model.H(x_pred), dtype=float)
        fpf, hph, e, beta = kernels.innovate(F, self.P if P is None else P,
                                             self.process_noise() if gqg is None else gqg, H, self.R,
                                             np.asarray(z, dtype=float), self.model.measure(x_pred))
        return x_pred, F, fpf, H, e, hph, beta

    def update(self, x_pred, p_pred, H, e, r_eff):
        """Gain (Eq. 4.9 / 5.2 / 5.13 with the effective R) and Joseph update."""
        return kernels.joseph_update(x_pred, p_pred, np.asarray(H, dtype=float), e, r_eff, 1e-12)

    def window_covariance(self):
        """(1/mu) sum of e_j e_j^T over the moving window (Eqs. 5.9, 6.1)."""
        es = np.array(self._innovations)
        return es.T @ es / len(es)

    # -- the step --------------------------------------------------------------------------------
    def adapt(self, beta, e, H, hph, fpf, gqg, u):
        """The adaptation of a step: returns ``(fault, scale S*, fading Lambda*)``. The optimal
        filter never adapts; the robust and adaptive filters override this."""
        return "none", self.I_m, self.I_n

    def after_update(self, z, x_pred, fpf, H, K) -> None:
        """Hook after the measurement update (the adaptive baselines re-estimate R and Q here)."""

    def step(self, z, u=None) -> StepResult:
        """One prediction (Eqs. 4.3-4.4, with Lambda* G Q G^T, Eq. 6.6) and update (4.7-4.11 with
        S* R, Eq. 5.13), adapted as :meth:`adapt` decides."""
        gqg = self.process_noise()
        x_pred, F, fpf, H, e, hph, beta = self.innovate(z, u, gqg=gqg)
        self._innovations.append(e)
        fault, scale, fading = self.adapt(beta, e, H, hph, fpf, gqg, u)
        p_pred = fpf + (gqg if fading is self.I_n else fading @ gqg)
        self.x, self.P, K = self.update(x_pred, p_pred, H, e, self.R if scale is self.I_m else scale @ self.R)
        self.after_update(z, x_pred, fpf, H, K)
        # x and P are new arrays every step (the kernels return new ones): no copies needed
        self.last = StepResult(self.x, self.P, e, beta, self.threshold, fault, scale, fading, K,
                               innovation_var=hph.diagonal() + self._r_diag)
        return self.last
