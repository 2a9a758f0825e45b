"""Chapter 7: air-data fault detection and isolation with federated fusion.

Three air-data sets (Sec. 7.5): set 1 = AoA1, AoS1, TAS1; set 2 = AoA2, AoS2, TAS2; set 3 = AoA3,
AoS2, TAS3. For each set a local indirect Kalman filter estimates the error of its air-data
velocity against the GPS/INS velocity -- which is the wind (Eqs. 7.1-7.7). We keep the state in
NED and define it as the wind itself, ``x = V_gps - V_ads`` (the book's ``V_ads - V_gps`` with
the opposite sign), so a constant wind is a constant state:

- model (Eq. 7.2/7.6): ``x_{k+1} = (1 - b T) x_k + (b T - b^2 T^2 / 2) w``, b = 1 / correlation time;
- measurement (Eq. 7.3/7.4): ``z = V_gps - C_b^n V_ads(TAS, AoA, AoS)`` with Eq. 3.7 in body axes;
- federated fusion of the local estimates (Eqs. 7.8/7.9): ``P_m = (sum P_i^-1)^-1``,
  ``x_m = P_m sum P_i^-1 x_i``;
- detection (Eqs. 7.10-7.13): ``beta_i(k) = sum over the last M steps of the normalised innovation
  norm^2`` against ``chi^2_{alpha, M s}`` (s = 3);
- isolation (Eqs. 7.14-7.15): the normalised innovation is taken into body axes, where a TAS error
  shows along x, an AoS error along y and an AoA error along z; ``v_i = sum of the squared
  normalised component over the window`` against ``chi^2_{alpha, M-1}``; the largest that exceeds it
  names the faulty sensor of the set;
- confirmation (ours, not the book's): an isolation is carried out only if the named sensor also
  disagrees with each of its redundant twins, ``sum over the window of ((m_i - m_twin) /
  (sqrt 2 sigma))^2`` against ``chi^2_{alpha_c, M}``; of the confirmed sensors the one with the
  largest v_i is isolated. A gust changes the air-relative velocity every sensor measures, so it
  moves all three local filters' innovations alike and fails this test; a sensor fault passes it.
  The book's simulation has no turbulence; without the check, light turbulence made the 10 Hz FDI
  isolate a healthy sensor every few seconds in flight. ``alpha_c`` (default 1e-6) is far below
  the book's alpha because the test is asked at every step a detection stands, which in
  turbulence is most steps;
- the 2-out-of-3 vote (ours): a TAS or AoA sensor that disagrees with both twins while they agree
  is isolated even when no local filter's beta crossed its threshold -- the filters absorb a slowly
  growing error (a TAS frozen during a speed change) into their wind estimate;
- replacement (Sec. 7.5): the faulty sensor is replaced by its redundant twin (TAS1 -> TAS2,
  AoA3 -> AoA1, AoS1 -> AoS2, ...) and taken back when it agrees with the twin again for a whole
  window.

The fused air data is the mean of the sets' (replaced) TAS, AoA and AoS; the fused wind the
federated estimate.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from contract.hil import AOA_BIT, AOS_BIT, TAS_BIT

from . import kernels
from .kalman import chi2_threshold

SETS = (("aoa", 0, "aos", 0, "tas", 0), ("aoa", 1, "aos", 1, "tas", 1), ("aoa", 2, "aos", 1, "tas", 2))
COUNTS = {"tas": 3, "aoa": 3, "aos": 2}
#: body axis that shows each sensor's error: x TAS, y AoS, z AoA
AXIS = {"tas": 0, "aos": 1, "aoa": 2}
TWINS = {("tas", 0): [1, 2], ("tas", 1): [0, 2], ("tas", 2): [1, 0],
         ("aoa", 0): [1, 2], ("aoa", 1): [0, 2], ("aoa", 2): [0, 1],
         ("aos", 0): [1], ("aos", 1): [0]}


@dataclass
class AirDataResult:
    wind: np.ndarray                 # fused wind, NED (m/s)
    wind_P: np.ndarray
    airspeed: float                  # fused air data
    alpha: float
    beta: float
    set_beta: list                   # detection statistic per set (Eq. 7.10)
    threshold: float
    detected: list                   # per set
    isolated: dict                   # ("tas", 0) -> twin index in use
    events: list = field(default_factory=list)   # ("isolated"|"restored", sensor name, twin name)


_TWIN_TUPLES = {key: tuple(t) for key, t in TWINS.items()}

NAMES = {"tas": "TAS", "aoa": "AoA", "aos": "AoS"}
_VALID: dict = {}


def sensor_name(kind, i):
    """The book's name of sensor ``i`` (0-based) of ``kind``: ("aoa", 2) -> "AoA3"."""
    return f"{NAMES[kind]}{i + 1}"


class _Window:
    """The last ``size`` rows of ``width`` numbers and their column sums, kept as they change
    (recomputed exactly once per window, so round-off does not build up). Plain Python: the rows
    are two or three numbers, where numpy's per-call cost is the whole cost."""

    __slots__ = ("rows", "size", "sums", "tag", "_since")

    def __init__(self, size: int, width: int):
        self.rows: deque = deque()
        self.size = size
        self.sums = [0.0] * width
        self.tag = None
        self._since = 0

    def append(self, row) -> None:
        rows, s = self.rows, self.sums
        if len(rows) == self.size:
            for k, v in enumerate(rows.popleft()):
                s[k] -= v
        rows.append(row)
        for k, v in enumerate(row):
            s[k] += v
        self._since += 1
        if self._since >= self.size:
            self._since = 0
            self.sums = [sum(col) for col in zip(*rows)] + [0.0] * (len(s) - len(row))

    def clear(self) -> None:
        self.rows.clear()
        self.sums = [0.0] * len(self.sums)
        self._since = 0

    @property
    def full(self) -> bool:
        return len(self.rows) == self.size

    def __len__(self) -> int:
        return len(self.rows)


class AirDataFDI:
    """The Ch. 7 air-data FDI. ``step(...)`` once per air-data sample with a GPS/INS velocity."""

    def __init__(self, sigma_tas: float, sigma_aoa: float, sigma_aos: float, sigma_gps_vel: float,
                 dt: float, airspeed: float = 10.0, alpha: float = 0.01, window: int = 20,
                 correlation_time: float = 100.0, wind_sigma: float = 1.0, isolate: bool = True,
                 sigma_attitude=(0.0, 0.0, 0.0), confirm_alpha: float = 1e-6, confirm: bool = True,
                 vote: bool = True):
        """``confirm`` and ``vote`` switch on our two additions to the book's FDI (module
        docstring); with both False this is Sec. 7.4 as the book writes it."""
        self.dt = dt
        self.confirm, self.vote = confirm, vote
        self.isolate = isolate
        self.window = int(window)
        self.b = 1.0 / correlation_time
        self.phi = (1.0 - self.b * dt) * np.eye(3)                          # Eq. 7.6
        g = self.b * dt - 0.5 * (self.b * dt) ** 2
        # Q: the stationary variance of the first-order model is wind_sigma^2
        q = wind_sigma ** 2 * (1 - (1 - self.b * dt) ** 2)
        self.Q = max(q, (g * wind_sigma) ** 2) * np.eye(3)
        va = airspeed
        self.R_body = np.diag([sigma_tas ** 2, (va * sigma_aos) ** 2, (va * sigma_aoa) ** 2])
        self.r_gps = sigma_gps_vel ** 2 * np.eye(3)
        self.att_cov = np.diag(np.asarray(sigma_attitude, float) ** 2)     # attitude used to rotate
        self.x = np.zeros((len(SETS), 3))                                   # one row per set
        self.P = np.array([np.eye(3) * wind_sigma ** 2 for _ in SETS])
        self._norm = [_Window(self.window, 3) for _ in SETS]             # squared normalised innovations (body)
        self.threshold = chi2_threshold(alpha, self.window * 3)            # chi^2_{alpha, M s}
        self.iso_threshold = chi2_threshold(alpha, self.window - 1)        # chi^2_{alpha, M-1}
        self.replaced: dict = {}                                           # (kind, i) -> twin index
        self._heal = {}                                                    # (kind, i) -> deque
        self._twin_d2 = {(k, i): _Window(self.window, len(TWINS[(k, i)])) for k, n in COUNTS.items()
                         for i in range(n)}
        self.twin_threshold = chi2_threshold(confirm_alpha, self.window)
        self.sigmas = {"tas": sigma_tas, "aoa": sigma_aoa, "aos": sigma_aos}
        self._half_inv_var = {kind: 0.5 / sig ** 2 for kind, sig in self.sigmas.items()}

    def _value(self, meas, kind, i, valid):
        j = self.replaced.get((kind, i), i) if self.isolate else i
        if not valid.get((kind, j), True):
            for t in TWINS[(kind, i)]:
                if valid.get((kind, t), True) and (kind, t) not in self.replaced:
                    j = t
                    break
        return meas[kind][j]

    @staticmethod
    def _valid(valid_mask: int) -> dict:
        """Sensor -> valid, from ZAGI_AIR_DATA.valid (one dict per mask value, built once: read-only)."""
        valid = _VALID.get(valid_mask)
        if valid is None:
            valid = {("aoa", i): bool(valid_mask & (1 << (AOA_BIT + i))) for i in range(3)}
            valid.update({("aos", i): bool(valid_mask & (1 << (AOS_BIT + i))) for i in range(2)})
            valid.update({("tas", i): bool(valid_mask & (1 << (TAS_BIT + i))) for i in range(3)})
            _VALID[int(valid_mask)] = valid
        return valid

    def fused(self, tas, aoa, aos, valid_mask: int = 0xFF) -> tuple[float, float, float]:
        """(airspeed, alpha, beta): the mean over the sets of the sensors in use now, between
        FDI updates (the FDI can run at a lower rate than the air data)."""
        if valid_mask == 0xFF and not self.replaced:     # the usual case: each set its own sensors
            return ((tas[0] + tas[1] + tas[2]) / 3, (aoa[0] + aoa[1] + aoa[2]) / 3, (aos[0] + aos[1] + aos[1]) / 3)
        meas = {"tas": tas, "aoa": aoa, "aos": aos}
        valid = self._valid(valid_mask)
        vals = [(self._value(meas, kt, it, valid), self._value(meas, ka, ia, valid), self._value(meas, kb, ib, valid))
                for ka, ia, kb, ib, kt, it in SETS]
        n = len(vals)
        return (sum(v[0] for v in vals) / n, sum(v[1] for v in vals) / n, sum(v[2] for v in vals) / n)

    def _twin_consistency(self, meas, valid) -> None:
        """Each sensor against each of its twins, normalised by the noise of the difference
        (sigma sqrt 2); per pair one squared value per step. A mean over the twins would let one
        faulty twin make its healthy sibling look faulty."""
        everything = not self.replaced and valid is _VALID.get(0xFF)    # the usual case: all twins
        for (kind, i), d2 in self._twin_d2.items():
            if everything:
                twins = _TWIN_TUPLES[(kind, i)]
            else:
                twins = tuple(t for t in TWINS[(kind, i)]
                              if valid.get((kind, t), True) and (kind, t) not in self.replaced)
                if not twins or not valid.get((kind, i), True):
                    d2.clear()
                    continue
            if twins != d2.tag:               # another set of twins: a new window
                d2.clear()
                d2.tag = twins
            values = meas[kind]
            m, k = values[i], self._half_inv_var[kind]
            d2.append([k * (m - values[t]) ** 2 for t in twins])

    def disagrees_with_twins(self, key) -> bool:
        """The confirmation test: over a whole window the sensor ``key`` differs from every one of
        its twins by more than their noise allows (chi^2_{alpha_c, M} per pair)."""
        d2 = self._twin_d2[key]
        if not d2.full:
            return False
        thr = self.twin_threshold
        return all(v > thr for v in d2.sums[:len(d2.tag)])

    def _odd_one_out(self):
        """The 2-out-of-3 vote for the kinds with three sensors (TAS, AoA): the one sensor that
        disagrees with both of its twins while they do not. It catches what the local filter
        absorbs before its window sees it -- a frozen TAS during a slow speed change. With two
        sensors (AoS) the vote cannot say which is wrong; that stays with Eq. 7.15."""
        for kind in ("tas", "aoa"):
            keys = [(kind, i) for i in range(COUNTS[kind]) if (kind, i) not in self.replaced]
            if len(keys) < 3:
                continue
            odd = [k for k in keys if self.disagrees_with_twins(k)]
            if len(odd) == 1:
                return odd[0]
        return None

    def _isolate(self, key, events) -> bool:
        """Replace ``key`` by its first unreplaced twin; restart the windows that saw it."""
        twin = next((t for t in TWINS[key] if (key[0], t) not in self.replaced), None)
        if twin is None:
            return False
        self.replaced[key] = twin
        self._heal[key] = deque(maxlen=self.window)
        events.append(("isolated", sensor_name(*key), sensor_name(key[0], twin)))
        for s, (ka, ia, kb, ib, kt, it) in enumerate(SETS):
            if key in ((ka, ia), (kb, ib), (kt, it)):
                self._norm[s].clear()
        for (kind, _), d2 in self._twin_d2.items():
            if kind == key[0]:
                d2.clear()
        return True

    def step(self, tas, aoa, aos, v_gps, c_bn, valid_mask: int = 0xFF) -> AirDataResult:
        """One sample. ``c_bn`` rotates body to NED (the attitude estimate); ``valid_mask`` bits as
        ZAGI_AIR_DATA.valid (0-2 AoA, 3-4 AoS, 5-7 TAS). The same as :meth:`decide` of
        :meth:`filter_step` (two halves, for a caller that runs them at two times)."""
        return self.decide(self.filter_step(tas, aoa, aos, v_gps, c_bn, valid_mask))

    def filter_step(self, tas, aoa, aos, v_gps, c_bn, valid_mask: int = 0xFF) -> tuple:
        """The first half of :meth:`step`: the three local filters (Eqs. 7.5-7.7) and their
        fusion (7.9) on the sample; returns what :meth:`decide` needs."""
        # plain floats: the per-sensor arithmetic below is scalar, where numpy's indexing costs most
        meas = {"tas": [float(v) for v in tas], "aoa": [float(v) for v in aoa], "aos": [float(v) for v in aos]}
        valid = self._valid(valid_mask)
        values = [(self._value(meas, kt, it, valid), self._value(meas, ka, ia, valid), self._value(meas, kb, ib, valid))
                  for ka, ia, kb, ib, kt, it in SETS]
        # the local filters and their fusion in one compiled call
        self.x, self.P, n_b, x_m, p_m = kernels.airdata_sets_step(
            self.x, self.P, self.phi, self.Q, self.R_body, self.att_cov, self.r_gps, np.asarray(c_bn, float),
            np.array(values, float), np.asarray(v_gps, float))
        return meas, valid, values, n_b, x_m, p_m

    def decide(self, half: tuple) -> AirDataResult:
        """The second half of :meth:`step`: detection (Eqs. 7.10-7.15), isolation, healing."""
        meas, valid, values, n_b, x_m, p_m = half
        events = []
        # the twins' agreement (it reads the sample, not the filters: after them is the same)
        self._twin_consistency(meas, valid)
        set_beta, detected, candidates = [], [], []
        for s, ((ka, ia, kb, ib, kt, it), n2) in enumerate(zip(SETS, (n_b * n_b).tolist())):
            win = self._norm[s]
            win.append(n2)
            stats = win.sums                                                 # v_i per body axis (7.15)
            beta = stats[0] + stats[1] + stats[2]                            # (7.10)
            set_beta.append(beta)
            det = win.full and beta > self.threshold
            detected.append(det)
            if det and self.isolate:
                sensors = {AXIS[kt]: (kt, it), AXIS[kb]: (kb, ib), AXIS[ka]: (ka, ia)}
                for axis in range(3):
                    key = sensors[axis]
                    if stats[axis] > self.iso_threshold and key not in self.replaced:
                        candidates.append((float(stats[axis]), s, key))
        # isolation: of the sensors named by Eq. 7.15 that their twins confirm, the one with the
        # largest v_i (a shared AoS2 fault shows in sets 2 and 3, a gust in all three)
        for _, s, key in sorted(candidates, reverse=True):
            if (not self.confirm or self.disagrees_with_twins(key)) and self._isolate(key, events):
                break
        if self.isolate and self.vote and not events:
            key = self._odd_one_out()
            if key is not None:
                self._isolate(key, events)
        # healing: an isolated sensor is taken back after a whole window of agreeing with its twin
        for key, twin in list(self.replaced.items()):
            kind, i = key
            d = (meas[kind][i] - meas[kind][twin]) / (math.sqrt(2.0) * self.sigmas[kind])
            self._heal[key].append(d * d)
            h = self._heal[key]
            if len(h) == self.window and sum(h) < self.iso_threshold:
                del self.replaced[key]
                del self._heal[key]
                events.append(("restored", sensor_name(*key), sensor_name(kind, twin)))
        k = 1.0 / len(values)
        return AirDataResult(x_m, p_m, k * sum(float(v[0]) for v in values), k * sum(float(v[1]) for v in values),
                             k * sum(float(v[2]) for v in values), set_beta, self.threshold, detected,
                             dict(self.replaced), events)
