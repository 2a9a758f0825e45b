"""Estimating the faults the isolation named, so the filter keeps using what still works (ours,
not the book's: the book's RAKF discounts a faulty sensor by scaling R and a faulty actuator by
fading Q, and both throw information away).

Once the RAKF's isolation names sensor ``i`` or actuator ``j`` (:mod:`.rakf_bank`), a filter on
the states augmented with the fault's parameters takes over:

- **sensor i**: ``z_i = (H x)_i + b + v_i`` with a bias ``b`` that drifts at a rate ``b_dot``
  (both slow random walks): a bias, a drift, and, through the channel's own measurement-noise
  scale factor (Eqs. 5.10-5.12 on that channel, from this filter's innovations, so a bias it has
  estimated does not inflate it), a noise increment; a zeroed, frozen or scaled reading shows as
  a large factor, and the filter then does without the channel;
  When sensor i is the only observation of a state (the barometer of h: nothing else the filter
  measures depends on h), a change of its bias and a change of that state are one unknown; the
  bias then walks freely (``free=True``) and the state is dead-reckoned from the model -- what
  the hypothesis "sensor i faulty" does -- rather than following a faulty sensor. Beside it runs
  a twin with the bias constant and a reading beyond a gate dropped (``form``): while the twin
  explains the sensor (:meth:`FaultEstimator.consistent_form`: a bias, a spike train) its
  estimate, which still measures the state's changes, is the better one;
- **actuator j**: the actuator moves ``eta a_j + d`` instead of its command ``a_j``: ``eta`` the
  effectiveness (1 healthy, 0.5 half lost, 0 stuck) and ``d`` an offset (where it is stuck),
  random walks. They separate only while ``a_j`` moves: with a constant command one equation
  holds two unknowns -- the observability condition of an actuator fault.

Several faults at once (a biased pitch and, while it lasts, a lost elevon) are several
parameter blocks of the same filter: :meth:`FaultEstimator.add` adds one, keeping what has been
learnt of the others; :meth:`FaultEstimator.remove` drops one. The filter shares the nominal
filter's linearisation (``F``, ``B``, ``H`` at the nominal estimate), as the hypothesis filters
do. :meth:`FaultEstimator.significant` tests per fault whether its parameters still differ from
the healthy ones.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from . import kernels
from .kalman import chi2_isf

__all__ = ["FaultEstimator"]

#: sensor fault: prior and random walk (per step) of the bias and of its rate, in the channel's sigmas
BIAS_PRIOR, BIAS_WALK = 1e3, 0.02
#: the bias's walk when the sensor is the only observation of a state (h by the barometer): the
#: filter cannot tell a change of that bias from a change of the state, so it believes the model,
#: which predicts the state from the others, and gives the sensor's changes to the sensor
FREE_BIAS_WALK = 1e3
RATE_PRIOR, RATE_WALK = 1.0, 0.005
#: the freely walking bias's twin (:attr:`FaultEstimator.form`): the same sensor with a constant
#: bias, so it keeps measuring the state's changes. A reading beyond chi^2 (1 dof, at alpha^2, on
#: its scaled innovation) is dropped for that step (a spike); this many in a row mean the bias has
#: moved, and it is learnt again (and the twin is no longer trusted: :meth:`consistent_form`).
#: Tried and not kept: a twin with a scale error too (z = (1 + s) h + b): on the fault matrix's h
#: scale row 3.24 -> 3.07x only (s and b nearly collinear at a height far from zero, the twin's
#: height wandered along them), and it would be that collinear in level flight
FORM_REOPEN = 3
#: actuator fault: prior and random walk (per step) of the effectiveness and the offset. The walk
#: is slow: a weak actuator's parameters (a rudder at half, moving +-0.05) are learnt over several
#: reversals of its input, and a walk of 0.02 a step (0.2 in 10 s) let them wander with the noise
#: -- the states' error twice the oracle's on every actuator row. A fault that changes is met by
#: :meth:`FaultEstimator.reopen` on an alarm, one that ends by the bank's healthy-filter test
#: (``rakf_bank``'s ``shadow``), not by the walk (fault matrix, docs/estimation.md)
#: The priors are the RMS of where a fault puts each parameter, from its healthy value: an
#: effectiveness anywhere from none to full is 1/sqrt(3) = 0.58 from the healthy 1; a surface stuck
#: anywhere in its +-30 deg range (the airframes' ``max_deflection``, 0.5236 rad) is an offset of
#: 0.5236/sqrt(3) = 0.30 rad (a throttle stuck anywhere in 0..1: 0.29). While the command is
#: constant the two are one unknown, (eta - 1) a + d, which the filter splits as the priors weigh
#: them: with both at 1 an offset was the cheap explanation of any deficit (a
#: throttle at half, commanded +0.1, learnt as d = -0.05: at the next reversal that mispredicts by
#: the whole deficit), and a surface stuck and freed again kept an offset the data had to unlearn
#: (the fault matrix's stuck rudder: 1.08 % false alarms -> 0.77 %); with the offset's prior alone
#: made 0.3, a command far from zero (the book's rudder at 0.2) put a chance alarm's fit into the
#: effectiveness, which ran to its range's end (h spike, seed 8: 11 -> 55 reported fault-free
#: steps; with both, 2). docs/estimation.md
ETA_PRIOR, ETA_WALK = 1.0 / np.sqrt(3.0), 0.001
OFFSET_PRIOR, OFFSET_WALK = 0.5236 / np.sqrt(3.0), 0.001
#: what an actuator fault can be: effectiveness between these, offset within +- this (input units)
ETA_RANGE, OFFSET_RANGE = (-0.2, 1.5), 1.0


def _mean(values: list) -> float:
    """``float(np.mean(values))`` of a short list, to the bit, for under half of numpy's cost on
    ten numbers: numpy sums a list pairwise -- in eight partial sums from eight elements up,
    combined as ((s0 + s1) + (s2 + s3)) + ((s4 + s5) + (s6 + s7)), the rest added after -- and
    divides by the count; this is that order (up to 128 numbers, beyond which numpy halves the
    list first: numpy's own mean then)."""
    n = len(values)
    if n > 128:
        return float(np.mean(values))
    if n < 8:
        total = 0.0
        for v in values:
            total += v
        return float(total / n)
    s0, s1, s2, s3, s4, s5, s6, s7 = values[:8]
    i = 8
    while i + 8 <= n:
        s0 += values[i]
        s1 += values[i + 1]
        s2 += values[i + 2]
        s3 += values[i + 3]
        s4 += values[i + 4]
        s5 += values[i + 5]
        s6 += values[i + 6]
        s7 += values[i + 7]
        i += 8
    total = ((s0 + s1) + (s2 + s3)) + ((s4 + s5) + (s6 + s7))
    for v in values[i:]:
        total += v
    return float(total / n)


class FaultEstimator:
    """Augmented-state filter for the named faults, each ``(kind, index)``: "sensor" (measurement
    ``index``) or "actuator" (actuator ``index``); started with the first at ``x``, ``P``; ``R``
    the nominal measurement noise; ``window`` the innovations kept for the scale factor and the
    detection tests."""

    def __init__(self, kind: str, index: int, x, P, R, *, window: int = 10, alpha: float = 0.01,
                 free: bool = False, constant: bool = False):
        self.n = len(x)
        self.R = np.asarray(R, float)
        self.x = np.asarray(x, float).copy()
        self.P = np.asarray(P, float).copy()
        self.faults: list[tuple[str, int]] = []
        self.priors: list[np.ndarray] = []       # per fault: its parameters' prior sigmas
        self.free: set[int] = set()            # sensors whose bias walks freely (see FREE_BIAS_WALK)
        self.constant: set[int] = set()        # sensors whose bias is constant and readings gated (``form``)
        self._gate = chi2_isf(alpha ** 2, 1)
        self._gated_run: dict[int, int] = {}   # per constant sensor: readings in a row beyond the gate
        self._checks: deque = deque(maxlen=int(window))   # per step: (gated, e^2 / S unscaled) of it
        self.reopened = 0                      # times the constant bias was learnt again
        self._hrow = None                      # the constant sensor's row of H (last step)
        #: a sensor with a freely walking bias (the only observation of its state) is estimated a
        #: second way, with a constant bias (:meth:`consistent_form`): a bias, or a spike the gate
        #: drops, leaves the sensor's changes to measure the state, where the free walk
        #: dead-reckons it
        self.form: FaultEstimator | None = None
        if kind == "sensor" and free:
            self.form = FaultEstimator(kind, index, x, P, R, window=window, alpha=alpha, constant=True)
        self.threshold = chi2_isf(alpha, 2)
        self._alpha = float(alpha)
        self._t_one = chi2_isf(alpha, 1)
        self.age = 0                           # steps taken
        self.quiet: list[int] = []             # per fault: steps in a row its parameters were healthy
        self.scale = np.ones(len(self.R))      # per measurement: the MNSF of a faulty sensor
        self.beta = 0.0                        # e^T S^-1 e of the last step (its own innovation)
        self.S = None                          # and that innovation's covariance
        self.innovations: deque = deque(maxlen=int(window))
        self.betas_unscaled: deque = deque(maxlen=int(window))
        self._struct = None                    # the faults as the compiled step takes them, for
        self._changes = 0                      # ... this count of changes to them and this R
        self.add(kind, index, free=free, constant=constant)

    # -- the faults ---------------------------------------------------------------------------
    def add(self, kind: str, index: int, free: bool = False, constant: bool = False) -> None:
        """One more fault (its parameters at the healthy values, with a broad prior); ``free``: a
        sensor that is the only observation of a state (its bias walks freely); ``constant``: a
        sensor whose bias is constant and whose readings are gated (the twin of a free one)."""
        if kind not in ("sensor", "actuator"):
            raise ValueError(f"kind must be 'sensor' or 'actuator', got {kind!r}")
        if kind == "sensor":
            sd = float(np.sqrt(self.R[index, index]))
            # (a constant bias has no rate: its prior is kept above zero so the block inverts)
            prior = np.array([BIAS_PRIOR * sd, (1e-6 if constant else RATE_PRIOR) * sd])
            healthy = np.zeros(2)
        else:
            prior, healthy = np.array([ETA_PRIOR, OFFSET_PRIOR]), np.array([1.0, 0.0])
        k = len(self.x)
        self.x = np.concatenate([self.x, healthy])
        P = np.zeros((k + 2, k + 2))
        P[:k, :k] = self.P
        P[k:, k:] = np.diag(prior ** 2)
        self.P = P
        self.faults.append((kind, int(index)))
        self._changes += 1
        self.quiet.append(0)
        self.priors.append(prior)
        if kind == "sensor" and free:
            self.free.add(int(index))
        if kind == "sensor" and constant:
            self.constant.add(int(index))
        if len(self.faults) > 1:
            self.form = None                   # the twin is of one fault alone

    def remove(self, pos: int) -> None:
        """Drop fault number ``pos`` (its parameters and their covariance)."""
        keep = np.r_[np.arange(self.n), [i for f in range(len(self.faults)) if f != pos
                                         for i in (self.n + 2 * f, self.n + 2 * f + 1)]].astype(int)
        self.x, self.P = self.x[keep], self.P[np.ix_(keep, keep)]
        kind, idx = self.faults[pos]
        del self.faults[pos], self.quiet[pos], self.priors[pos]
        self._changes += 1
        if kind == "sensor" and ("sensor", idx) not in self.faults:
            self.free.discard(idx)
            self.constant.discard(idx)
        self.form = None

    @property
    def kind(self) -> str:
        """The most recent fault's kind (what a report names)."""
        return self.faults[-1][0]

    @property
    def index(self) -> int:
        return self.faults[-1][1]

    def params(self, pos: int = -1) -> np.ndarray:
        """(b, b_dot) of a sensor fault, (eta, d) of an actuator fault (default: the latest)."""
        pos = pos % len(self.faults)
        return self.x[self.n + 2 * pos:self.n + 2 * pos + 2]

    # -- the filter ---------------------------------------------------------------------------
    def _structure(self):
        """The faults as the compiled step takes them: kinds (0 sensor, 1 actuator), indices, the
        random walks of their two parameters per step (cached until the faults or R change)."""
        st = self._struct
        if st is None or st[0] != self._changes or st[1] is not self.R:
            kinds = np.array([1 if k == "actuator" else 0 for k, _ in self.faults], dtype=np.int64)
            idxs = np.array([i for _, i in self.faults], dtype=np.int64)
            walks = np.empty((len(self.faults), 2))
            for f, (kind, idx) in enumerate(self.faults):
                if kind == "actuator":
                    walks[f] = ETA_WALK, OFFSET_WALK
                else:
                    sd = float(np.sqrt(self.R[idx, idx]))
                    walk = FREE_BIAS_WALK if idx in self.free else BIAS_WALK
                    rate_walk = RATE_WALK
                    if idx in self.constant:
                        walk = rate_walk = 0.0
                    walks[f] = walk * sd, rate_walk * sd
            self._struct = st = (self._changes, self.R, kinds, idxs, walks)
        return st[2:]

    def step(self, z, a, x_nom, F, B, H, xn_pred, zn, Q):
        """One step; ``a`` the actuators' commands, ``B`` their columns, ``x_nom`` the nominal
        estimate the linearisation was taken at, ``xn_pred`` and ``zn`` its prediction and
        predicted measurement, ``Q`` the process noise. The matrix algebra is compiled
        (:func:`.kernels.augmented_predict`, :func:`.kernels.augmented_update`); between the two,
        the twin's gate and the faulty channels' scale factors."""
        n = self.n
        self.age += 1
        kinds, idxs, walks = self._structure()
        a = np.zeros(B.shape[1]) if a is None else np.asarray(a, float)
        xa, Pa, Ha, hph, zp = kernels.augmented_predict(self.x, self.P, F, B, H, x_nom, xn_pred, zn, Q, self.R,
                                                        a, kinds, idxs, walks)
        e = np.asarray(z, float) - zp
        gated = self._gate_constant(e, hph, Pa)
        if self.constant:
            hph = Ha @ Pa @ Ha.T                # (the bias may have been learnt again: Pa changed)
        kept = e.copy()
        if gated:
            # a dropped reading counts for the scale factor at the gate, not at its size: a
            # spike is no noise increment, a noisier sensor is gated often and its factor grows
            idx, cap = gated
            kept[idx] = cap
        self.innovations.append(kept)
        R = self.R.copy()
        for kind, idx in self.faults:
            if kind == "sensor":
                c_ii = _mean([v[idx] ** 2 for v in self.innovations])
                self.scale[idx] = max(1.0, (c_ii - hph[idx, idx]) / self.R[idx, idx])
                R[idx, idx] *= self.scale[idx]
        if gated:
            idx = gated[0]
            e[idx] = 0.0
            Ha = Ha.copy()
            Ha[idx, :] = 0.0
        x, P, beta, beta0, loglik, S = kernels.augmented_update(xa, Pa, Ha, e, self.R, R)
        self.beta = float(beta)
        self.S = S
        # the same statistic without the faulty channels' scale factors: what the fault model's
        # prediction is worth beside the healthy model's (a noise factor grown to cover a bias
        # that has gone would otherwise make any prediction look right)
        self.betas_unscaled.append(float(beta0))
        #: -2 log-likelihood of this step's innovation (constant dropped), what the bank's test
        #: that the faults have gone compares with a healthy filter's
        self.loglik = float(loglik)
        for f, (kind, _) in enumerate(self.faults):
            if kind == "actuator":
                # an actuator cannot do more than its range: a lost surface's effectiveness is
                # between none and a little over full, its offset within the deflection limits (a
                # measurement far outside the model -- a gyro at full range -- cannot be read as
                # a surface deflected 30 rad and blow the estimate up)
                c = n + 2 * f
                x[c] = min(ETA_RANGE[1], max(ETA_RANGE[0], x[c]))
                x[c + 1] = min(OFFSET_RANGE, max(-OFFSET_RANGE, x[c + 1]))
        self.x, self.P = x, P
        if self.form is not None:
            self.form._hrow = np.asarray(H, float)[self.faults[0][1]].copy()
            self.form.step(z, a, x_nom, F, B, H, xn_pred, zn, Q)
            if not (np.isfinite(self.form.x).all() and np.isfinite(self.form.P).all()):
                self.form = None
        return self.x[:n].copy(), self.P[:n, :n].copy()

    def _gate_constant(self, e, hph, Pa):
        """For the twin's sensor (``constant``, one fault alone): ``(index, the innovation at the
        gate)`` if its reading is beyond the gate -- the reading is dropped this step -- else
        ``None``; the ``FORM_REOPEN``-th reading in a row beyond it is kept and the bias learnt
        again from its prior (it has moved: ``Pa`` is changed in place)."""
        for f, (kind, idx) in enumerate(self.faults):
            if kind != "sensor" or idx not in self.constant:
                continue
            s_ii = hph[idx, idx] + self.R[idx, idx] * self.scale[idx]
            unscaled = float(e[idx] ** 2 / (hph[idx, idx] + self.R[idx, idx]))
            if e[idx] ** 2 / s_ii <= self._gate:
                self._gated_run[idx] = 0
                self._checks.append((False, unscaled))
                return None
            self._gated_run[idx] = self._gated_run.get(idx, 0) + 1
            self._checks.append((True, unscaled))
            if self._gated_run[idx] >= FORM_REOPEN:
                self._gated_run[idx] = 0
                self.reopened += 1
                c = self.n + 2 * f
                Pa[c:c + 2, :] = 0.0
                Pa[:, c:c + 2] = 0.0
                Pa[c:c + 2, c:c + 2] = np.diag(self.priors[f] ** 2)
                return None
            return idx, float(np.sign(e[idx]) * np.sqrt(self._gate * s_ii))
        return None

    def consistent_form(self) -> "FaultEstimator | None":
        """The constant-bias twin (``form``) if it explains its sensor, else ``None`` (the free
        walk's dead reckoning is then the estimate). It explains it when, over the last
        ``window`` steps, at most one reading was dropped (a spike) and the others' innovations,
        against the sensor's own noise (no scale factor), are within chi^2 at alpha (a noisier
        or a scaled sensor is not); its bias has never had to be learnt again; and its state
        agrees with the dead reckoning: a drift is followed step by step by a constant bias's
        state (its innovations stay small) but leaves the dead reckoning at the drift's rate.
        The dead reckoning knows less than the twin (it has not used the sensor), so their
        difference has the covariance P_free - P_twin (nested estimates), tested at alpha."""
        tw = self.form
        if tw is None or tw._hrow is None or len(tw._checks) < tw._checks.maxlen or tw.reopened:
            return None
        dropped = sum(g for g, _ in tw._checks)
        kept = [v for g, v in tw._checks if not g]
        if dropped > 1 or sum(kept) > chi2_isf(self._alpha, len(kept)):
            return None
        hrow, n = tw._hrow, self.n
        d = float(hrow @ (tw.x[:n] - self.x[:n]))
        var = float(hrow @ (self.P[:n, :n] - tw.P[:n, :n]) @ hrow)
        return tw if d * d <= self._t_one * max(var, 1e-12) else None

    def reopen(self, pos: int = -1) -> None:
        """Fault ``pos``'s parameters learnt again from their prior (the estimate kept, its
        covariance with the states dropped): the fault has changed -- an actuator that works
        again, a surface stuck elsewhere."""
        pos = pos % len(self.faults)
        c = self.n + 2 * pos
        self.P[c:c + 2, :] = 0.0
        self.P[:, c:c + 2] = 0.0
        self.P[c:c + 2, c:c + 2] = np.diag(self.priors[pos] ** 2)

    def deviation(self, pos: int = -1) -> float:
        """The chi^2 statistic (2 dof) of fault ``pos``'s parameters against the healthy ones."""
        pos = pos % len(self.faults)
        c = self.n + 2 * pos
        dev = self.x[c:c + 2] - (np.zeros(2) if self.faults[pos][0] == "sensor" else np.array([1.0, 0.0]))
        return float(dev @ np.linalg.solve(self.P[c:c + 2, c:c + 2], dev))

    def is_significant(self, pos: int = -1) -> bool:
        """Whether fault ``pos``'s parameters differ from the healthy ones (b 0, b_dot 0; eta 1,
        d 0) at the significance alpha: their deviation against their covariance, chi^2 with
        2 dof. No side effect (:meth:`significant` also counts the quiet steps)."""
        return self.deviation(pos) > self.threshold

    def significant(self) -> list[bool]:
        """Per fault, :meth:`is_significant`; updates the per-fault ``quiet`` counts."""
        out = []
        for f in range(len(self.faults)):
            ok = self.is_significant(f)
            self.quiet[f] = 0 if ok else self.quiet[f] + 1
            out.append(ok)
        return out
