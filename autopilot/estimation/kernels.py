"""The filters' small matrix algebra as compiled kernels (:mod:`zagi_airframe.jit`).

Every filter of this package spends its step in the same few products of 3x3 to 9x9 matrices;
as numpy calls each costs a microsecond or two of call overhead, more than the arithmetic. Here
they are written once, compiled by numba where it is installed (plain numpy otherwise):

- :func:`joseph_update` -- the gain (Eq. 4.9 with the effective R), the update of the estimate
  (Eq. 4.10) and of the covariance in Joseph form (Eq. 4.11), then the covariance guard;
- :func:`innovate` -- a step's F P F^T, H P_pred H^T, innovation and its NIS, in one call;
- :func:`nis` -- the normalised innovation square e^T S^-1 e (Eqs. 5.6, 6.7);
- :func:`guard` -- symmetrise and clip eigenvalues below the floor;
- :func:`airdata_local_step` -- one local filter of the Ch. 7 air-data FDI (Eqs. 7.2-7.7 and the
  body-axis normalised innovation of Eq. 7.11);
- :func:`federated` -- the federated fusion of Eqs. 7.8/7.9.

Arguments are float64 numpy arrays (C-contiguous); results are new arrays.
"""

from __future__ import annotations

import math

import numpy as np

from zagi_airframe.jit import njit

__all__ = ["airdata_local_step", "federated", "guard", "innovate", "joseph_update", "nis", "warm_up"]


@njit
def _above(p, floor):
    """True if every eigenvalue of the symmetric ``p`` exceeds ``floor``: the Cholesky factor of
    ``p - floor I`` exists (a fraction of the cost of the eigenvalues)."""
    try:
        np.linalg.cholesky(p - floor * np.eye(p.shape[0]))
        return True
    except Exception:           # numpy's and numba's LinAlgError: not positive definite
        return False


@njit
def guard(p, floor):
    """Symmetrise ``p`` and keep it positive definite: eigenvalues below ``floor`` are clipped."""
    p = 0.5 * (p + p.T)
    if _above(p, floor):
        return p
    w, v = np.linalg.eigh(p)
    p = (v * np.maximum(w, floor)) @ v.T
    return 0.5 * (p + p.T)


@njit
def nis(e, s):
    """e^T S^-1 e."""
    return float(e @ np.linalg.solve(s, e))


@njit
def innovate(F, P, gqg, H, R, z, z_pred):
    """The prediction's covariance and the innovation of one step, in one call: F P F^T (the
    first term of Eq. 4.4), H P_pred H^T, e = z - z_pred and its NIS against H P_pred H^T + R
    (Eqs. 5.6 / 6.7), where P_pred = F P F^T + G Q G^T."""
    fpf = F @ P @ F.T
    p_pred = fpf + gqg
    hph = H @ p_pred @ H.T
    e = z - z_pred
    return fpf, hph, e, nis(e, hph + R)


@njit
def joseph_update(x_pred, p_pred, H, e, r_eff, floor):
    """``(x, P, K)``: K = P H^T (H P H^T + R)^-1 (Eq. 4.9), x = x + K e (4.10) and
    P = (I - K H) P (I - K H)^T + K R K^T (4.11, Joseph form), guarded."""
    ph = p_pred @ H.T
    s = H @ ph + r_eff
    K = np.linalg.solve(s, ph.T).T                 # S symmetric: (S^-1 (P H^T)^T)^T = P H^T S^-1
    x = x_pred + K @ e
    ikh = np.eye(x_pred.shape[0]) - K @ H
    P = guard(ikh @ p_pred @ ikh.T + K @ r_eff @ K.T, floor)
    return x, P, K


@njit
def airdata_local_step(x, P, phi, Q, r_body, att_cov, r_gps, c_bn, v_b, v_gps):
    """One local filter of the air-data FDI (its state: the wind, NED).

    R is the air-data noise in body axes plus the attitude error (d v = d att x v_b) rotated to
    NED, plus the GPS velocity noise. Returns ``(x, P, e, n_b)``: the new estimate and covariance,
    the innovation (Eq. 7.5) and the normalised innovation in body axes, ``S_b^-1/2 C^T e`` with
    ``S_b = C^T S C`` (Eq. 7.11).
    """
    vx = np.zeros((3, 3))
    vx[0, 1], vx[0, 2] = -v_b[2], v_b[1]
    vx[1, 0], vx[1, 2] = v_b[2], -v_b[0]
    vx[2, 0], vx[2, 1] = -v_b[1], v_b[0]
    r = c_bn @ (r_body + vx @ att_cov @ vx.T) @ c_bn.T + r_gps
    z = v_gps - c_bn @ v_b                          # the wind measurement
    xp = phi @ x
    pp = phi @ P @ phi.T + Q
    e = z - xp
    S = pp + r
    K = pp @ np.linalg.inv(S)
    ikh = np.eye(3) - K
    x_new = xp + K @ e
    P_new = ikh @ pp @ ikh.T + K @ r @ K.T
    s_b = c_bn.T @ S @ c_bn
    w, vecs = np.linalg.eigh(s_b)
    n_b = (vecs / np.sqrt(w)) @ vecs.T @ (c_bn.T @ e)
    return x_new, P_new, e, n_b


@njit
def airdata_sets_step(X, P, phi, Q, r_body, att_cov, r_gps, c_bn, vab, v_gps):
    """Every local filter of the air-data FDI in one call, and their federated fusion: ``X``
    (k x 3) and ``P`` (k x 3 x 3) the local estimates, ``vab`` (k x 3) each set's (TAS, AoA, AoS).
    Returns ``(X, P, N, x_m, P_m)``: the new estimates, each set's normalised body-axis
    innovation (rows of ``N``, :func:`airdata_local_step`) and the fused wind (Eqs. 7.8/7.9)."""
    k = X.shape[0]
    X2, P2, N = np.empty_like(X), np.empty_like(P), np.empty_like(X)
    v_b = np.empty(3)
    for s in range(k):
        va, a, b = vab[s, 0], vab[s, 1], vab[s, 2]
        ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
        v_b[0], v_b[1], v_b[2] = va * ca * cb, va * sb, va * sa * cb      # Eq. 3.7, body axes
        x, p, _, n_b = airdata_local_step(X[s], P[s], phi, Q, r_body, att_cov, r_gps, c_bn, v_b, v_gps)
        X2[s], P2[s], N[s] = x, p, n_b
    x_m, p_m = federated(X2, P2)
    return X2, P2, N, x_m, p_m


@njit
def federated(xs, Ps):
    """Federated fusion (Eqs. 7.8/7.9) of the local estimates ``xs`` (k x n) with covariances
    ``Ps`` (k x n x n): ``P_m = (sum P_i^-1)^-1``, ``x_m = P_m sum P_i^-1 x_i``."""
    n = xs.shape[1]
    info = np.zeros((n, n))
    vec = np.zeros(n)
    for i in range(xs.shape[0]):
        pi = np.linalg.inv(Ps[i])
        info += pi
        vec += pi @ xs[i]
    p_m = np.linalg.inv(info)
    return p_m @ vec, p_m


def warm_up(model=None, part: int | None = None) -> None:
    """Call every kernel once with the argument types the flight uses, so numba loads (or, the
    first time on a machine, compiles) them now -- at start-up, not in the middle of the first
    flight, where a second's stall would hold a ground station's command past its timeout.
    ``model``: the airframe model, whose derivative the book filter's model uses. ``part`` 0 or 1:
    only that half (the model's kernels are in half 0), so that two processes compile them at
    once on a fresh machine -- each kernel takes numba 2-11 s (``groundstation.stack.compile_kernels``)."""
    if model is not None and part != 1:
        from zagi_airframe.aerodynamics import coefficients
        from zagi_airframe.dynamics import derivative, euler_derivative_c, euler_rk4_c
        derivative(model, (0.0, 0.0, -100.0, 10.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0.0, 0.5, 0.0, 0.0)
        s = (0.0, 0.0, -100.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        euler_rk4_c(coefficients(model), s, 0.1, 0.0, 0.5, 0.0, 0.0)
        euler_derivative_c(coefficients(model), s, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0)
    from .adaptive import fading_factors
    from .robust import multiple_scale_factors
    n = 9
    eye = np.eye(n)
    x = np.zeros(n)
    i3, z3 = np.eye(3), np.array([10.0, 0.0, 0.5])
    if part != 1:
        guard(eye, 1e-12)
        nis(x, eye)
        innovate(eye, eye, eye, eye, eye, x, x)
        fading_factors(eye, eye, eye, eye, eye)
        airdata_local_step(np.zeros(3), i3, i3, i3, i3, i3, i3, i3, z3, z3)
    if part != 0:
        joseph_update(x, eye, eye, x, eye, 1e-12)
        multiple_scale_factors(eye, eye, eye)
        airdata_sets_step(np.zeros((3, 3)), np.array([i3, i3, i3]), i3, i3, i3, i3, i3, i3, np.array([z3, z3, z3]),
                          z3)
        federated(np.zeros((3, 3)), np.array([i3, i3, i3]))
