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
- :func:`federated` -- the federated fusion of Eqs. 7.8/7.9;
- :func:`bank_step` -- every hypothesis filter of the RAKF-bank in one call (and
  :func:`bank_step_direct`, the same where H = I and R is diagonal, in loops);
- :func:`augmented_predict`, :func:`augmented_update` -- the fault estimator's step (the states
  augmented with each named fault's two parameters);
- :func:`noise_accumulate` -- a frame of the noise check's second differences;
- :func:`heading_bank_step` -- an update of the heading check's four filters, and
  :func:`heading_window` -- their windowed statistics.

Arguments are float64 numpy arrays (C-contiguous); results are new arrays.
"""

from __future__ import annotations

import math

import numpy as np

from zagi_airframe.jit import njit

__all__ = ["airdata_local_step", "augmented_predict", "augmented_update", "bank_step", "bank_step_direct", "federated", "guard",
           "heading_bank_step", "heading_window", "innovate", "joseph_update", "nis", "noise_accumulate"]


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


@njit
def bank_step(x, F, b, H, xn, zn, q, hx, hp, hr, z, m, q_r2):
    """Every hypothesis filter of the RAKF-bank one step (:meth:`.rakf_bank.BankRobustAdaptiveKalmanFilter._bank_step`):
    ``hx`` (k x n) and ``hp`` (k x n x n) their estimates, ``hr`` (k x m x m) their R; the first
    ``m`` do without one measurement each, the rest are blind to one actuator column of ``b``
    (Eq. 6.11, V = e_j e_j^T, weight ``q_r2``). They share the nominal filter's linearisation at
    ``x``: x_pred = xn + F (x_h - x). Returns their statistics e^T S^-1 e and the new estimates."""
    k, n = hx.shape[0], x.shape[0]
    stats = np.empty(k)
    x_out = np.empty_like(hx)
    p_out = np.empty_like(hp)
    eye = np.eye(n)
    ht = np.ascontiguousarray(H.T)
    ft = np.ascontiguousarray(F.T)
    for h in range(k):
        xp = xn + F @ (hx[h] - x)
        pp = F @ hp[h] @ ft + q
        if h >= m:
            bj = b[:, h - m]
            pp += q_r2 * np.outer(bj, bj)
        e = z - (zn + H @ (xp - xn))
        ph = pp @ ht
        s = H @ ph + hr[h]
        stats[h] = e @ np.linalg.solve(s, e)
        K = np.linalg.solve(s, ph.T).T
        x_out[h] = xp + K @ e
        ikh = eye - K @ H
        pn = ikh @ pp @ ikh.T + K @ hr[h] @ K.T
        p_out[h] = 0.5 * (pn + pn.T)
    return stats, x_out, p_out


@njit
def bank_step_direct(x, F, b, xn, q, hx, hp, hr_diag, z, m, q_r2):
    """:func:`bank_step` where every sensor measures its state (H = I) and R is diagonal (the
    bank's hypotheses in flight and on the book's model), in loops: e = z - x_pred, S = P_pred +
    R by Cholesky, K = P_pred S^-1, P = P_pred - K P_pred (the optimal gain's update: the Joseph
    form's value for a quarter of the work), symmetric. ``hr_diag`` (k x n): each hypothesis's R
    diagonal. A hypothesis whose S is not positive definite gets statistic inf, x_pred and P_pred.

    The filters run side by side: every element of all k of them in one innermost loop over the
    hypotheses (padded to a multiple of 8), which the compiler vectorises -- each filter's
    arithmetic, in its own order, is that of one filter alone, while a loop per filter would wait
    on each sum's last addition."""
    k0, n = hx.shape[0], x.shape[0]
    k = ((k0 + 7) // 8) * 8
    P = np.empty((n, n, k))          # (i, j, hypothesis); the padding lanes copy the first
    dx = np.empty((n, k))
    hrd = np.empty((n, k))
    for h in range(k):
        src = h if h < k0 else 0
        for i in range(n):
            dx[i, h] = hx[src, i] - x[i]
            hrd[i, h] = hr_diag[src, i]
            for j in range(n):
                P[i, j, h] = hp[src, i, j]
    # x_pred = x_nom + F (x_h - x) (the shared linearisation), e = z - x_pred
    xp = np.empty((n, k))
    e = np.empty((n, k))
    for i in range(n):
        for h in range(k):
            xp[i, h] = xn[i]
        for j in range(n):
            f = F[i, j]
            for h in range(k):
                xp[i, h] += f * dx[j, h]
        for h in range(k):
            e[i, h] = z[i] - xp[i, h]
    # P_pred = F P F^T + Q (its upper triangle, mirrored), + q_r^2 b_j b_j^T for actuator j
    fp = np.zeros((n, n, k))
    for i in range(n):
        for l in range(n):
            f = F[i, l]
            for j in range(n):
                for h in range(k):
                    fp[i, j, h] += f * P[l, j, h]
    pp = np.empty((n, n, k))
    for i in range(n):
        for j in range(i, n):
            for h in range(k):
                pp[i, j, h] = q[i, j]
            for l in range(n):
                f = F[j, l]
                for h in range(k):
                    pp[i, j, h] += fp[i, l, h] * f
            for h in range(k):
                pp[j, i, h] = pp[i, j, h]
    for h in range(m, k0):
        jj = h - m
        for i in range(n):
            for j in range(n):
                pp[i, j, h] += q_r2 * b[i, jj] * b[j, jj]
    # S = L L^T (its lower triangle), then S^-1 [P_pred^T | e] by forward and back substitution
    L = np.zeros((n, n, k))
    ok = np.ones(k, dtype=np.bool_)
    acc = np.empty(k)
    for i in range(n):
        for j in range(i + 1):
            if i == j:
                for h in range(k):
                    acc[h] = pp[i, j, h] + hrd[i, h]
            else:
                for h in range(k):
                    acc[h] = pp[i, j, h]
            for c in range(j):
                for h in range(k):
                    acc[h] -= L[i, c, h] * L[j, c, h]
            if i == j:
                for h in range(k):
                    a = acc[h]
                    if a <= 0.0:             # not positive definite: this hypothesis fails
                        ok[h] = False
                        a = 1.0
                    L[i, i, h] = math.sqrt(a)
            else:
                for h in range(k):
                    L[i, j, h] = acc[h] / L[j, j, h]
    rhs = np.empty((n, n + 1, k))
    for i in range(n):
        for j in range(n):
            for h in range(k):
                rhs[i, j, h] = pp[j, i, h]  # (P_pred S^-1)^T = S^-1 P_pred^T
        for h in range(k):
            rhs[i, n, h] = e[i, h]
    for c in range(n + 1):
        for i in range(n):
            for r in range(i):
                for h in range(k):
                    rhs[i, c, h] -= L[i, r, h] * rhs[r, c, h]
            for h in range(k):
                rhs[i, c, h] = rhs[i, c, h] / L[i, i, h]
        for i in range(n - 1, -1, -1):
            for r in range(i + 1, n):
                for h in range(k):
                    rhs[i, c, h] -= L[r, i, h] * rhs[r, c, h]
            for h in range(k):
                rhs[i, c, h] = rhs[i, c, h] / L[i, i, h]
    # e^T S^-1 e; x = x_pred + K e; P = P_pred - K P_pred (rhs holds K^T), upper triangle mirrored
    stats = np.zeros(k)
    for i in range(n):
        for h in range(k):
            stats[h] += e[i, h] * rhs[i, n, h]
    xo = np.empty((n, k))
    for i in range(n):
        for h in range(k):
            xo[i, h] = xp[i, h]
        for j in range(n):
            for h in range(k):
                xo[i, h] += rhs[j, i, h] * e[j, h]
    po = np.empty((n, n, k))
    for i in range(n):
        for j in range(i, n):
            for h in range(k):
                po[i, j, h] = pp[i, j, h]
            for l in range(n):
                for h in range(k):
                    po[i, j, h] -= rhs[l, i, h] * pp[l, j, h]
    x_out = np.empty((k0, n))
    p_out = np.empty((k0, n, n))
    for h in range(k0):
        if ok[h]:
            for i in range(n):
                x_out[h, i] = xo[i, h]
                for j in range(i, n):
                    p_out[h, i, j] = po[i, j, h]
                    p_out[h, j, i] = po[i, j, h]
        else:
            stats[h] = np.inf
            for i in range(n):
                x_out[h, i] = xp[i, h]
                for j in range(n):
                    p_out[h, i, j] = pp[i, j, h]
    return stats[:k0].copy(), x_out, p_out


@njit
def augmented_predict(x, P, F, B, H, x_nom, xn_pred, zn, Q, R, a, kinds, idxs, walks):
    """The fault estimator's prediction (:meth:`.fault_estimation.FaultEstimator.step`): the
    states and, per fault f (``kinds[f]`` 0 sensor, 1 actuator; ``idxs[f]`` its measurement or
    input column; ``walks[f]`` its parameters' random walks, per step), its two parameters --
    a sensor's bias and rate (b_k = b_{k-1} + b_dot), an actuator's effectiveness and offset
    (the input moves (eta - 1) a_j + d more than commanded). Returns the augmented prediction,
    its covariance, H_a, H_a P H_a^T and the predicted measurement (the nominal one moved by the
    states' prediction, plus each sensor fault's bias)."""
    n, k, m = x_nom.shape[0], x.shape[0], R.shape[0]
    nf = kinds.shape[0]
    fa = np.eye(k)
    fa[:n, :n] = F
    xp = xn_pred + F @ (x[:n] - x_nom)
    ha = np.zeros((m, k))
    ha[:, :n] = H
    qa = np.zeros((k, k))
    qa[:n, :n] = Q
    par = x[n:].copy()
    for f in range(nf):
        c = n + 2 * f
        j = idxs[f]
        if kinds[f] == 1:
            bj = B[:, j]
            aj = a[j]
            xp = xp + bj * ((x[c] - 1.0) * aj + x[c + 1])
            fa[:n, c] = bj * aj
            fa[:n, c + 1] = bj
        else:
            fa[c, c + 1] = 1.0
            par[2 * f] += par[2 * f + 1]
            ha[j, c] = 1.0
        qa[c, c] = walks[f, 0] ** 2
        qa[c + 1, c + 1] = walks[f, 1] ** 2
    xa = np.empty(k)
    xa[:n] = xp
    xa[n:] = par
    pa = fa @ P @ fa.T + qa
    zp = zn + H @ (xp - xn_pred)
    for f in range(nf):
        if kinds[f] == 0:
            zp[idxs[f]] += par[2 * f]
    return xa, pa, ha, ha @ pa @ ha.T, zp


@njit
def augmented_update(xa, pa, ha, e, R, r_eff):
    """... and its update with the effective R (the faulty channels' scale factors): returns
    (x, P, beta with r_eff, beta with the nominal R, -2 log-likelihood with r_eff, S)."""
    hph = ha @ pa @ ha.T
    s = hph + r_eff
    si_e = np.linalg.solve(s, e)
    beta = e @ si_e
    beta0 = e @ np.linalg.solve(hph + R, e)
    sign, logdet = np.linalg.slogdet(s)
    K = np.linalg.solve(s, ha @ pa).T
    x = xa + K @ e
    ikh = np.eye(xa.shape[0]) - K @ ha
    P = ikh @ pa @ ikh.T + K @ r_eff @ K.T
    return x, 0.5 * (P + P.T), beta, beta0, beta + logdet, s


@njit
def _wrap(a):
    """``a`` wrapped to [-pi, pi) (an angle's difference across +-pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit
def noise_accumulate(y, valid, st):
    """One frame of the noise check (:class:`.aid_checks.NoiseCheck`), in place on its state
    ``st`` (7 x n, per channel: rows 0-1 the last two readings, NaN where not read; 2 whether it
    is an angle, 1 or 0; 3 the sum of squares; 4 their count; 5 the abnormal sample's threshold;
    6 the abnormal sample's offset): each channel's second difference (wrapped to +-pi for an
    angle; none where a reading of ``y`` is not ``valid`` or one of the last two was not)
    squared into the sum and counted. Row 6 gets, per channel, how far the last reading was off
    if it was an abnormal sample -- it left the one before by more than the threshold and this
    one came back (two first differences beyond it, of opposite sign, whose sum is within half
    the smaller: a step or a fast motion does not come back) -- else 0. ``y`` an array or a
    tuple of floats (a frame's readings as they come). Returns the largest count and the number
    of abnormal samples."""
    n = st.shape[1]
    top = 0.0
    found = 0
    for i in range(n):
        v = y[i] if valid[i] else np.nan
        d1 = v - st[1, i]
        d0 = st[1, i] - st[0, i]
        if st[2, i] != 0.0:
            d1 = _wrap(d1)
            d0 = _wrap(d0)
        d2 = d1 - d0
        st[0, i] = st[1, i]
        st[1, i] = v
        st[6, i] = 0.0
        if math.isfinite(d2):
            st[3, i] += d2 * d2
            st[4, i] += 1.0
            a0, a1 = abs(d0), abs(d1)
            if a0 > st[5, i] and a1 > st[5, i] and d0 * d1 < 0.0 and abs(d0 + d1) < 0.5 * min(a0, a1):
                st[6, i] = 0.5 * (a0 + a1)
                found += 1
        if st[4, i] > top:
            top = st[4, i]
    return top, found


@njit
def _scalar_update(x, P, e, h0, h1, h2, r):
    """A scalar measurement on one heading filter, in place: innovation ``e``, row ``h``,
    variance ``r`` (the scalar update keeps P symmetric to rounding; P is re-symmetrised).
    Returns e^2 / s."""
    ph0 = P[0, 0] * h0 + P[0, 1] * h1 + P[0, 2] * h2
    ph1 = P[1, 0] * h0 + P[1, 1] * h1 + P[1, 2] * h2
    ph2 = P[2, 0] * h0 + P[2, 1] * h1 + P[2, 2] * h2
    s = h0 * ph0 + h1 * ph1 + h2 * ph2 + r
    k0, k1, k2 = ph0 / s, ph1 / s, ph2 / s
    x[0] = _wrap(x[0] + k0 * e)
    x[1] += k1 * e
    x[2] += k2 * e
    ph = (ph0, ph1, ph2)
    k = (k0, k1, k2)
    for i in range(3):
        for j in range(i, 3):
            v = P[i, j] - k[i] * ph[j]
            P[i, j] = v
            P[j, i] = v
    return e * e / s


@njit
def heading_bank_step(x, P, uses, dpsi, q_psi, q_wind, psi_att, psi_mag, readings, v_gps, air, r, nis, dof):
    """One update of the heading check's filters (:class:`.aid_checks.HeadingCheck`), in place:
    ``x`` (k x 3: psi, wind north, wind east) and ``P`` (k x 3 x 3) predicted by the gyros'
    heading change ``dpsi`` (process noise ``q_psi``, ``q_wind``), then updated by each source a
    filter ``uses`` (k x 3 flags: attitude psi, magnetometer, GPS course) that has a reading
    (``readings`` flags of the same three): the two headings directly, GPS velocity ``v_gps``
    (north, east) as wind + R(psi) ``air`` (the air velocity in the level frame), linearised
    at each component. ``r`` the three sources' variances; ``nis``, ``dof`` get each filter's
    normalised innovation squares and their count."""
    for f in range(x.shape[0]):
        xf, pf = x[f], P[f]
        xf[0] = _wrap(xf[0] + dpsi)
        pf[0, 0] += q_psi
        pf[1, 1] += q_wind
        pf[2, 2] += q_wind
        nf, df = 0.0, 0
        if readings[0] and uses[f, 0]:
            nf += _scalar_update(xf, pf, _wrap(psi_att - xf[0]), 1.0, 0.0, 0.0, r[0])
            df += 1
        if readings[1] and uses[f, 1]:
            nf += _scalar_update(xf, pf, _wrap(psi_mag - xf[0]), 1.0, 0.0, 0.0, r[1])
            df += 1
        if readings[2] and uses[f, 2]:
            ax, ay = air[0], air[1]
            c, s = math.cos(xf[0]), math.sin(xf[0])
            pred_n = xf[1] + c * ax - s * ay
            nf += _scalar_update(xf, pf, v_gps[0] - pred_n, -s * ax - c * ay, 1.0, 0.0, r[2])
            c, s = math.cos(xf[0]), math.sin(xf[0])
            pred_e = xf[2] + s * ax + c * ay
            nf += _scalar_update(xf, pf, v_gps[1] - pred_e, c * ax - s * ay, 0.0, 1.0, r[2])
            df += 2
        nis[f] = nf
        dof[f] = df


@njit
def heading_window(ring, count, nis, dof, scale, totals):
    """The heading check's window (:class:`.aid_checks.HeadingCheck`): this update's statistics
    (``nis`` over each filter's learnt ``scale``, ``dof``) appended to ``ring`` (window x k x 2,
    the oldest first once full: rolled), and, once it is full, the sums over it, oldest first,
    into ``totals`` (k x 2). Returns the number of updates it holds."""
    n = ring.shape[0]
    if count == n:
        for i in range(n - 1):
            ring[i, :, :] = ring[i + 1, :, :]
        count -= 1
    for f in range(nis.shape[0]):
        ring[count, f, 0] = nis[f] / scale[f]
        ring[count, f, 1] = dof[f]
    count += 1
    if count == n:
        for f in range(nis.shape[0]):
            a, b = 0.0, 0.0
            for i in range(n):
                a += ring[i, f, 0]
                b += ring[i, f, 1]
            totals[f, 0] = a
            totals[f, 1] = b
    return count
