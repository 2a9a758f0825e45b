"""Checks of the aid sources the book's nine states leave out (ours, not the book's): GPS
position, heading, accelerometers, and every sensor channel's noise.

The book's filters watch the nine states of Eq. 4.30 (:mod:`.rakf_bank` names a faulty one).
What the aircraft also flies on -- the GPS position its guidance follows, the heading that turns
air velocity into ground velocity, the accelerometers that carry the inertial prediction between
GPS fixes -- and the noise of every channel, is checked here, each against what another source
says of the same quantity, as PX4's EKF2 tests each aid source's innovation against its gate
(``estimator_aid_source*`` status, ``EKF2_*_GATE``). Each check is a small object fed once per
update; :class:`AidStatus` is what it says about itself (one struct per source, as EKF2's), and
``step`` returns an *event* -- ``(failed, text)`` -- when its verdict changes. Pure functions of
their inputs: no clocks, no I/O.

- :class:`GpsPositionCheck`: the GPS fix against the inertial prediction (accelerometers and GPS
  velocity), per axis normalised by its innovation variance: a fix beyond the gate is not used;
  ``confirm`` in a row name the GPS position faulty (a step, a freeze, a drift once it is out of
  the gate, a zero or scaled output), and ``recover`` in a row inside the gate clear it -- while
  faulty the fixes go on being tested against the dead-reckoned position, which GPS velocity keeps
  within metres for minutes. A drift slow enough for the prediction to follow (it fuses the fixes
  inside the gate) is found against the position dead-reckoned from GPS velocity alone, per axis,
  as GPS height is.
- :class:`HeadingCheck`: a bank of four heading filters on ``[psi, wind_n, wind_e]``, the heading
  propagated by the rate gyros (Euler rates, Eq. 2.26b), measured by the attitude unit's psi, the
  magnetometer's (tilt-compensated, Eq. 3.19) and GPS velocity less the wind (the air velocity
  turned by psi): all three, and each with one left out. While the three agree nothing is said;
  when the full filter's windowed statistic exceeds its chi-square threshold, the source whose
  filter without it explains the window (the largest chi-square p-value) is named -- the
  generalised likelihood ratio of the RAKF-bank (:mod:`.rakf_bank`) on three sources.
- :class:`AttitudeCheck`: the attitude unit's roll and pitch against the rate gyros' integral, and
  the change of GPS velocity between fixes against the accelerometers' integral over the same
  interval (turned to body axes): which of the attitude unit, a rate gyro and an accelerometer
  disagrees with the others (a slow drift included).
- :class:`NoiseCheck`: per channel, the variance of the second difference of its 100 Hz readings
  over a window against the same channel's fault-free level (learnt, never below the floor the
  sensor's noise gives): white noise's second difference has 6 sigma^2, the motion's is small, so
  a noise increment (Eq. 3.22) shows as a ratio of its square. The same differences show an
  abnormal sample (Ch. 5's "instantaneous abnormal measurement", a spike): one reading that
  leaves the one before by more than ``spike`` sigmas of that level and is followed by one that
  comes back (24: in moderate turbulence the accelerometer x shows such reversals of up to 16
  sigmas without a fault, every other channel up to 7). It is reported, and cleared after
  ``spike_clear`` s without another; the channel is not held faulty for it (one sample is what
  the robust filters are for). A window whose second differences are all exactly zero is a
  frozen reading (Ch. 5's frozen sensor; PX4's data validator calls it stale: the same value
  many samples in a row, which noise never gives): ``confirm`` such windows name it frozen,
  ``recover`` windows that move again clear it.
- :class:`AlignmentCheck`: before arming, while the aircraft is held still, the attitude unit's
  roll and pitch against the tilt the accelerometers give (at rest they measure gravity alone):
  the pre-arm check that refuses arming on a disagreement, as PX4's preflight checks refuse an
  inconsistent sensor. Two sources cannot say which of them is wrong; the refusal says so.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.special import chdtrc

from . import kernels
from .kalman import chi2_isf

__all__ = ["AidStatus", "AlignmentCheck", "AttitudeCheck", "GpsHeightCheck", "GpsPositionCheck", "HeadingCheck",
           "NoiseCheck"]


@dataclass
class AidStatus:
    """What a check says about its source, refreshed at every update."""
    name: str
    test_ratio: float = 0.0       # innovation^2 / (gate^2 S): above 1 the update is rejected
    rejected: bool = False        # this update was not used
    failed: bool = False          # the source is held faulty (named), and done without
    culprit: str = ""             # what is faulty, named as the reports name it
    detail: str = ""


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class _AbnormalFix:
    """One GPS fix beyond twice its check's gate between two within it: Ch. 5's abnormal
    measurement (a spike). Reported when the fix after it is back, cleared after ``recover`` fixes
    without another; the GPS is not held faulty for it (the fix was not used). Twice the gate:
    a fix just beyond it now and then is the gate's own false-alarm rate, not a fault."""

    def __init__(self, what: str, recover: int):
        self.what, self.recover = what, int(recover)
        self._off = 0.0               # how far the last fix beyond the gate was
        self._big = False             # ... and whether beyond twice the gate
        self._quiet: int | None = None  # fixes since the last abnormal one (None: none reported)

    def step(self, rejected: bool, out_before: int, off: float, failed: bool, big: bool):
        """This fix: beyond the gate or not, the fixes in a row beyond it before, how far it is,
        whether beyond twice the gate."""
        if rejected:
            self._off, self._big = off, big
            return None
        if out_before == 1 and self._big and not failed:
            known = self._quiet is not None
            self._quiet = 0
            if not known:
                return True, f"GPS: sensor fault detected: {self.what} (an abnormal fix, {self._off:.0f} m off); not used"
            return None
        if self._quiet is not None:
            self._quiet += 1
            if self._quiet >= self.recover:
                self._quiet = None
                return False, f"GPS: {self.what} without abnormal fixes; fault cleared"
        return None


class GpsPositionCheck:
    """See the module docstring. ``gate`` in sigmas (PX4's EKF2_GPS_P_GATE is 5), ``confirm``
    and ``recover`` in fixes. A drift the inertial prediction follows (it fuses the fixes while
    they are inside the gate) is found against the position dead-reckoned from GPS velocity alone,
    per axis as :class:`GpsHeightCheck` finds one in height (``drift_gate`` m): it names the GPS
    position too, and holds it faulty while it lasts."""

    def __init__(self, gate: float = 5.0, confirm: int = 3, recover: int = 10, drift_gate: float = 8.0):
        self.gate, self.confirm, self.recover = float(gate), int(confirm), int(recover)
        self.status = AidStatus("GPS position")
        self._out = 0                 # fixes in a row beyond the gate
        self._in = 0                  # fixes in a row inside it (while faulty)
        self._abnormal = _AbnormalFix("GPS position", recover)
        self.drift_gate = float(drift_gate)
        self.drift = self._drift_checks()
        self._dr = None               # (t, n, e, vn, ve): the dead reckoning from GPS velocity

    def _drift_checks(self) -> tuple:
        return GpsHeightCheck(self.drift_gate, axis="north"), GpsHeightCheck(self.drift_gate, axis="east")

    #: a gap between fixes longer than this (s) starts the dead reckoning again: across a GPS
    #: outage the trapezoid of the two velocities is no dead reckoning (after 30 s, 174 m off)
    MAX_GAP = 1.0

    def _drift_step(self, t: float, position, velocity):
        """The fix against the position dead-reckoned from GPS velocity (trapezoidal, from the
        first fix after a gap): the axis whose check holds it faulty, or None."""
        if self._dr is not None and t - self._dr[0] > self.MAX_GAP:
            self._dr = None
            self.drift = self._drift_checks()    # their means learnt again, from this fix
        if self._dr is None:
            self._dr = (t, position[0], position[1], velocity[0], velocity[1])
        t0, n, e, vn, ve = self._dr
        dt = max(0.0, t - t0)
        n += 0.5 * (vn + velocity[0]) * dt
        e += 0.5 * (ve + velocity[1]) * dt
        self._dr = (t, n, e, velocity[0], velocity[1])
        for check, z, dr in zip(self.drift, position, (n, e)):
            check.step(t, z, dr)
        return next((c for c in self.drift if c.status.failed), None)

    def step(self, innovations, variances, t: float | None = None, position=None, velocity=None):
        """One fix: ``innovations`` (m) and their ``variances`` (m^2) per horizontal axis; at
        time ``t`` its ``position`` (n, e) and GPS ``velocity`` (vn, ve) for the drift test (None:
        none). Returns ``(use, event)``: whether to use the fix, and the event if the verdict
        changed."""
        st = self.status
        drifting = None if position is None else self._drift_step(t, position, velocity)
        ratio = max(e * e / (self.gate ** 2 * max(s, 1e-9)) for e, s in zip(innovations, variances))
        st.test_ratio = ratio
        st.rejected = ratio > 1.0
        off = math.hypot(*innovations)
        event = self._abnormal.step(st.rejected, self._out, off, st.failed, ratio > 4.0)
        if drifting is not None and not st.failed:
            st.failed, st.culprit, st.detail = True, "GPS position", drifting.status.detail
            event = (True, f"GPS: sensor fault detected: GPS position ({st.detail}); flying on the inertial position")
        if st.rejected:
            self._out += 1
            self._in = 0
            if not st.failed and self._out >= self.confirm:
                st.failed = True
                st.culprit = "GPS position"
                st.detail = f"{off:.0f} m from the inertial prediction"
                event = (True, f"GPS: sensor fault detected: GPS position ({st.detail}); flying on the "
                               "inertial position")
        else:
            self._out = 0
            self._in += 1
            if st.failed and self._in >= self.recover and drifting is None:
                st.failed = False
                st.culprit = st.detail = ""
                event = (False, "GPS: GPS position consistent again; fault cleared")
        return not (st.rejected or st.failed), event


class GpsHeightCheck:
    """GPS height against the height dead-reckoned from GPS velocity and the accelerometers (the
    navigation filter's down axis without the barometer), not against the barometer: a barometer
    fault is the book filter's to name, and must not make the GPS look wrong. Their difference
    moves only as slowly as the receiver's own error (a Gauss-Markov process of 1,100 s) and the
    dead reckoning's walk; its mean is learnt (time constant ``tau`` s) while it is within ``gate``
    m. ``confirm`` fixes in a row beyond it name the GPS; ``recover`` fixes within it clear it.
    ``frozen`` fixes in a row of the very same GPS height name it too (a receiver's error moves
    from fix to fix: a frozen output, which level flight would hide from the gate). Nothing flies
    on GPS height (the height is the barometer's), so nothing is done without."""

    def __init__(self, gate: float = 8.0, tau: float = 30.0, confirm: int = 3, recover: int = 25, warmup: int = 25,
                 axis: str = "height", frozen: int = 25):
        self.gate, self.tau, self.confirm, self.recover = float(gate), float(tau), int(confirm), int(recover)
        #: what is compared: "height" (GPS height, the default), or a horizontal axis of the GPS
        #: position ("north", "east": :class:`GpsPositionCheck`'s drift test)
        self.axis = axis
        self.warmup = int(warmup)     # fixes that only learn
        self.status = AidStatus("GPS height")
        self._mean: float | None = None
        self._t: float | None = None
        self._fixes = 0
        self._out = 0
        self._in = 0
        self._abnormal = _AbnormalFix("GPS position", recover)
        self.frozen = int(frozen)
        self._last: float | None = None
        self._same = 0                # fixes in a row alike

    @property
    def agrees(self) -> bool:
        """Past the warm-up, and the last fix within the gate."""
        return self._fixes > self.warmup and not self.status.rejected

    def step(self, t: float, h_gps: float, h_dr: float):
        """One fix at ``t``: the GPS height and the dead-reckoned one (m, any common origin).
        Returns the event if the verdict changed, else None."""
        st = self.status
        self._same = self._same + 1 if h_gps == self._last else 0
        self._last = h_gps
        diff = h_gps - h_dr
        dt = 0.2 if self._t is None else max(0.0, t - self._t)
        self._t = t
        if self._mean is None:
            self._mean = diff
        off = diff - self._mean
        st.test_ratio = abs(off) / self.gate
        st.rejected = abs(off) > self.gate
        self._fixes += 1
        if not st.rejected and not st.failed:
            self._mean += min(1.0, dt / self.tau) * off
        if self._fixes <= self.warmup:
            return None
        event = self._abnormal.step(st.rejected, self._out, abs(off), st.failed, abs(off) > 2.0 * self.gate)
        if self._same >= self.frozen and not st.failed:
            st.failed, st.culprit = True, "GPS position"
            st.detail = f"{self.axis} frozen: {self._same + 1} fixes alike"
            return True, f"GPS: sensor fault detected: GPS position ({st.detail}); GPS height not used"
        if st.rejected:
            self._out += 1
            self._in = 0
            if not st.failed and self._out >= self.confirm:
                st.failed, st.culprit = True, "GPS position"
                st.detail = (f"{self.axis} {off:+.0f} m off the {'height' if self.axis == 'height' else 'position'} "
                             "dead-reckoned from GPS velocity")
                return True, f"GPS: sensor fault detected: GPS position ({st.detail}); GPS height not used"
        else:
            self._out = 0
            self._in += 1
            if st.failed and self._in >= self.recover and self._same == 0:
                st.failed, st.culprit, st.detail = False, "", ""
                return False, "GPS: GPS height consistent again; fault cleared"
        return event


#: the heading sources, in the order of :class:`HeadingCheck`'s hypotheses ("without this one")
HEADING_SOURCES = ("attitude psi", "magnetometer", "GPS course")
#: the channel a report names for each source: the attitude unit's psi is the state psi (what the
#: RAKF-bank names it too); the magnetometer and GPS course are sensors of their own
HEADING_CHANNELS = {"attitude psi": "psi", "magnetometer": "magnetometer", "GPS course": "GPS course"}


class HeadingCheck:
    """See the module docstring. Noise figures (1 sigma): ``sigma_att`` and ``sigma_mag`` of the
    two heading readings (rad), ``sigma_vel`` of GPS velocity less the air velocity (m/s, the air
    data's error included), ``gyro_rate`` the heading rate's uncertainty (rad/s), ``wind_walk``
    the wind's (m/s per sqrt(s): gusts); ``window`` updates are judged together at ``alpha``;
    ``confirm`` updates in a row must name the same source, and no other source's removal may
    explain the window at ``rival``; ``recover`` s of agreement clear it."""

    def __init__(self, sigma_att: float = 0.0175, sigma_mag: float = 0.015, sigma_vel: float = 0.4,
                 gyro_rate: float = 0.01, wind_walk: float = 1.5, window: int = 10, alpha: float = 1e-5,
                 confirm: int = 3, recover: float = 20.0, confirm_gps: int = 15, rival: float = 0.01):
        self.r = {"attitude psi": sigma_att ** 2, "magnetometer": sigma_mag ** 2, "GPS course": sigma_vel ** 2}
        self.gyro_rate, self.wind_walk = gyro_rate, wind_walk
        self.window, self.alpha, self.confirm, self.recover = int(window), float(alpha), int(confirm), float(recover)
        #: a source is named only when the filter without any other source fails the window at
        #: this level (the generalised likelihood ratio's margin: one explanation, not two)
        self.rival = float(rival)
        # GPS course is the heading source turbulence moves most (the wind in it is gusty): it is
        # named only after ``confirm_gps`` updates in a row (3 s), the two headings after ``confirm``
        self.confirm_gps = int(confirm_gps)
        self.status = AidStatus("heading")
        #: the four filters on [psi, wind_n, wind_e]: all three sources, and each with one left out
        #: (:data:`HEADING_SOURCES` order; their estimates and covariances, None before the start)
        self.x: np.ndarray | None = None
        self.P: np.ndarray | None = None
        self._uses = np.array([[True] * 3] + [[k != out for k in range(3)] for out in range(3)])
        self._r = np.array([self.r[src] for src in HEADING_SOURCES])
        self._nis, self._dof = np.zeros(4), np.zeros(4, dtype=np.int64)
        self._ring = np.zeros((self.window, 4, 2))         # per update: (nis, dof) per filter, oldest first
        self._count = 0                                     # ... how many it holds
        self._totals = np.zeros((4, 2))
        self._named: deque = deque(maxlen=max(self.confirm, self.confirm_gps))
        self._agree_since: float | None = None
        self._t = None
        self._scale = np.ones(4)          # per filter: its fault-free NIS per dof (learnt)
        self._last_readings = (None, None)
        #: the heading's propagation is in doubt (a rate gyro or roll and pitch held faulty
        #: elsewhere): the filters run on, nothing is judged
        self.doubt = False

    @property
    def psi(self) -> float | None:
        """The heading of the filter that does without the source held faulty (else the full one)."""
        if self.x is None:
            return None
        st = self.status
        return self.heading_without(st.culprit if st.failed else None)

    def heading_without(self, source: str | None) -> float | None:
        """The heading of the filter that does without ``source`` (None: the one with all three)."""
        if self.x is None:
            return None
        return float(self.x[0 if source is None else 1 + HEADING_SOURCES.index(source), 0])

    def _start(self, psi: float, wind) -> None:
        self.x = np.array([[float(psi), float(wind[0]), float(wind[1])]] * 4)
        self.P = np.array([np.diag([0.05 ** 2, 2.0 ** 2, 2.0 ** 2])] * 4)
        self._count = 0

    def step(self, t: float, dpsi: float, psi_att, psi_mag, v_gps, air_level, wind0=(0.0, 0.0)):
        """One update at time ``t``: ``dpsi`` the gyros' heading change since the last (rad),
        ``psi_att`` / ``psi_mag`` the two headings (None when not valid), ``v_gps`` (vn, ve) of a
        new fix (None without one), ``air_level`` the air velocity in the level frame (x ahead,
        y right: the body air velocity turned by roll and pitch), ``wind0`` where the wind states
        start. Returns the event, or None."""
        st = self.status
        dt = 0.2 if self._t is None else max(1e-3, t - self._t)
        self._t = t
        if self.x is None:
            start = psi_att if psi_att is not None else psi_mag
            if start is None:
                return None
            self._start(start, wind0)
        q_psi, q_wind = (self.gyro_rate * dt) ** 2, self.wind_walk ** 2 * dt
        self._last_readings = (psi_att, psi_mag)
        # each filter predicted by the gyros, updated by the headings it uses and by GPS velocity
        # as v = wind + R(psi) a (linearised in psi at each component; Joseph-free scalar updates)
        kernels.heading_bank_step(self.x, self.P, self._uses, dpsi, q_psi, q_wind,
                                  0.0 if psi_att is None else psi_att, 0.0 if psi_mag is None else psi_mag,
                                  (psi_att is not None, psi_mag is not None, v_gps is not None),
                                  (0.0, 0.0) if v_gps is None else (float(v_gps[0]), float(v_gps[1])),
                                  (float(air_level[0]), float(air_level[1])), self._r, self._nis, self._dof)
        if v_gps is None:
            return None                   # judged at the fixes: every source has had its say
        if self.doubt:
            self._count = 0
            self._named.clear()
            return None
        self._count = kernels.heading_window(self._ring, self._count, self._nis, self._dof, self._scale,
                                             self._totals)
        if self._count < self.window:
            return None
        total = [(float(a), int(b)) for a, b in self._totals]
        nis0, dof0 = total[0]
        alarm = dof0 > 0 and nis0 > chi2_isf(self.alpha, dof0)
        st.test_ratio = nis0 / chi2_isf(self.alpha, dof0) if dof0 else 0.0
        if not alarm:
            self._learn()
        return self._decide(t, alarm, total)

    def _learn(self) -> None:
        """A healthy window moves each filter's fault-free NIS per dof towards its own (model
        errors in flight -- the air data's calibration, sideslip -- make GPS's larger than 1)."""
        for k, (nis, dof) in enumerate(self._ring[self._count - 1].tolist()):
            if dof:
                sc = float(self._scale[k])
                self._scale[k] = max(1.0, min(4.0, sc + 0.01 * (nis * sc / dof - sc)))

    def _decide(self, t: float, alarm: bool, total):
        st = self.status
        p = [float(chdtrc(dof, nis)) if dof else 0.0 for nis, dof in total[1:]]
        best = max(range(len(p)), key=p.__getitem__)       # (the first of equals, as argmax)
        if st.failed:
            # the source held faulty agrees again (the full filter passes its test) for ``recover`` s
            if alarm:
                self._agree_since = None
            elif self._agree_since is None:
                self._agree_since = t
            elif t - self._agree_since >= self.recover:
                gone = st.culprit
                st.failed, st.culprit, st.detail = False, "", ""
                self._named.clear()
                return False, f"heading: {gone} consistent again; fault cleared"
            return None
        rival = max((x for k, x in enumerate(p) if k != best), default=0.0)
        if not alarm or p[best] < self.alpha or rival >= self.rival:
            # (a rival that explains the window too: the evidence does not tell the two apart --
            # a magnetometer's z bias shows in its heading only banked, and GPS course in light
            # turbulence sided with neither: "psi" was named for it)
            self._named.clear()
            return None
        self._named.append(best)
        need = self.confirm_gps if HEADING_SOURCES[best] == "GPS course" else self.confirm
        recent = list(self._named)[-need:]
        if len(recent) < need or len(set(recent)) > 1:
            return None
        st.failed = True
        st.culprit = HEADING_SOURCES[best]
        self._agree_since = None
        off = {"attitude psi": 0, "magnetometer": 1}.get(st.culprit)
        st.detail = ""
        if off is not None:
            st.detail = f"{math.degrees(abs(self._reading_offset(best, off))):.0f} deg off"
        others = " and ".join(s for s in HEADING_SOURCES if s != st.culprit)
        what = "attitude unit" if st.culprit == "attitude psi" else ""
        said = ", ".join(x for x in (what, st.detail) if x)
        return True, (f"heading: sensor fault detected: {HEADING_CHANNELS[st.culprit]} "
                      f"({said + '; ' if said else ''}heading from the {others})")

    def _reading_offset(self, culprit: int, which: int) -> float:
        """How far the faulty reading was from the heading of the filter without the culprit
        (its index in :data:`HEADING_SOURCES`) at the last update."""
        z = self._last_readings[which]
        return 0.0 if z is None else _wrap(z - float(self.x[1 + culprit, 0]))


class NoiseCheck:
    """See the module docstring: ``channels`` maps a channel's name to its noise floor (the
    sensor's 1-sigma noise: its second difference's variance is at least 6 sigma^2); ``window``
    samples make one judgement, ``ratio`` (of variances) is the alarm, ``confirm`` windows in a row
    name the channel, ``recover`` windows below ``ratio / 2`` clear it."""

    def __init__(self, channels: dict, window: int = 100, ratio: float = 20.0, confirm: int = 2, recover: int = 5,
                 angles=(), warmup: int = 10, spike: float = 24.0, spike_clear: float = 2.0):
        self.names = list(channels)
        self.floor = np.array([6.0 * s * s for s in channels.values()])
        self.window, self.ratio, self.confirm, self.recover = int(window), float(ratio), int(confirm), int(recover)
        n = len(self.names)
        self.base = self.floor.copy()           # the learnt fault-free level of each channel
        #: the per-frame state, one array (:func:`.kernels.noise_accumulate`), and its rows by name
        self._state = np.zeros((7, n))
        self._prev = self._state[0:2]           # the last two readings
        self._prev[:] = np.nan
        #: the channels that are angles: their differences are wrapped (a heading crossing +-pi)
        self._state[2] = [name in angles for name in self.names]
        self._sum, self._count = self._state[3], self._state[4]
        self._over = np.zeros(n, dtype=int)
        self._under = np.zeros(n, dtype=int)
        self._windows = 0
        self.warmup = int(warmup)               # windows that only learn the fault-free level
        self.failed: dict[str, float] = {}      # channel -> the variance ratio it was named at
        self.frozen: set[str] = set()           # channels whose reading does not move (named)
        self._still = np.zeros(n, dtype=int)    # windows in a row without a change
        self._moving = np.zeros(n, dtype=int)   # ... and with one, while frozen
        self.status = AidStatus("noise")
        self.spike, self.spike_clear = float(spike), float(spike_clear)
        self._thresh = self._state[5]           # an abnormal sample's first differences (none while learning)
        self._thresh[:] = np.inf
        self._spike = self._state[6]
        self.spiked: dict[str, float] = {}      # channel -> when its last abnormal sample was seen

    def step(self, values, valid, t: float = 0.0) -> list:
        """One frame at time ``t``: ``values`` in channel order (NaN where not read; a tuple of
        floats as a frame's readings come, or an array), ``valid`` their flags (a bool array).
        Returns the events (channels named, or cleared)."""
        top, found = kernels.noise_accumulate(values if type(values) is tuple else np.asarray(values, float),
                                              valid if type(valid) is np.ndarray and valid.dtype == np.bool_
                                              else np.asarray(valid, dtype=np.bool_), self._state)
        events = self._spikes(t) if found or self.spiked else []
        if top < self.window:
            return events
        return events + self._judge()

    def _spikes(self, t: float) -> list:
        """The abnormal samples of this frame reported, and those of channels quiet again cleared."""
        events = []
        for i in np.flatnonzero(self._spike):
            name = self.names[i]
            if name not in self.spiked and name not in self.failed:
                events.append((True, name, f"noise: sensor fault detected: {name} (an abnormal sample, "
                                           f"{self._spike[i]:.2f} off)"))
            self.spiked[name] = t
        for name, since in list(self.spiked.items()):
            if t - since >= self.spike_clear:
                del self.spiked[name]
                events.append((False, name, f"noise: {name} without abnormal samples for {self.spike_clear:g} s; "
                                            "fault cleared"))
        return events

    def _judge(self) -> list:
        """A window full: each channel's variance against its level."""
        full = self._count >= self.window
        var = np.where(full, self._sum / np.maximum(self._count, 1), np.nan)
        self._sum[full] = 0.0
        self._count[full] = 0
        self._windows += 1
        if self._windows <= self.warmup:
            # the first windows after the start only learn: the level of each channel in this
            # flight (the motion adds to a sensor's own noise -- moderate turbulence up to 3x
            # the floor in the gyros, more in the accelerometers), their mean, never below the floor
            w = 1.0 / self._windows
            ok = full & np.isfinite(var)
            self.base[ok] = np.maximum(self.floor[ok], (self.base[ok] if self._windows > 1 else 0.0) * (1 - w)
                                       + w * var[ok])
            if self._windows == self.warmup:
                self._thresh[:] = self.spike * np.sqrt(self.base / 6.0)
            return []
        r = var / self.base
        events = []
        for i in np.flatnonzero(full):
            name = self.names[i]
            if var[i] == 0.0:                   # not one reading moved: frozen, not quiet
                self._still[i] += 1
                self._moving[i] = 0
                if name not in self.frozen and self._still[i] >= self.confirm:
                    self.frozen.add(name)
                    n_same = self.confirm * self.window
                    events.append((True, name, f"noise: sensor fault detected: {name} (frozen: {n_same} readings "
                                               "alike)"))
                continue
            self._still[i] = 0
            if name in self.frozen:
                self._moving[i] += 1
                if self._moving[i] >= self.recover:
                    self.frozen.discard(name)
                    events.append((False, name, f"noise: {name} moving again; fault cleared"))
            if r[i] > self.ratio:
                self._over[i] += 1
                self._under[i] = 0
                if name not in self.failed and self._over[i] >= self.confirm:
                    self.failed[name] = float(r[i])
                    events.append((True, name, f"noise: sensor fault detected: {name} (noise x{math.sqrt(r[i]):.0f})"))
            else:
                self._over[i] = 0
                if name not in self.failed:
                    # the fault-free level, learnt on (slowly: a gust's second does not move it far)
                    self.base[i] = max(self.floor[i], self.base[i] + 0.02 * (var[i] - self.base[i]))
                    self._thresh[i] = self.spike * math.sqrt(self.base[i] / 6.0)
                if r[i] < self.ratio / 2:
                    self._under[i] += 1
                    if name in self.failed and self._under[i] >= self.recover:
                        del self.failed[name]
                        events.append((False, name, f"noise: {name} as noisy as before; fault cleared"))
        self.status.failed = bool(self.failed or self.frozen)
        self.status.culprit = ", ".join([*self.failed, *sorted(self.frozen)])
        self.status.test_ratio = float(np.nanmax(r)) / self.ratio if np.isfinite(r).any() else 0.0
        return events

    def scale(self, name: str) -> float:
        """The noise variance of ``name`` against its fault-free level while named (else 1)."""
        return self.failed.get(name, 1.0)


class AttitudeCheck:
    """The attitude unit's roll and pitch against the rate gyros' integral, and the inertial
    prediction against GPS velocity (ours). ``rho`` is what the navigation filter's complementary
    step pulls by (the attitude unit less the gyro-propagated attitude): white noise, unless the
    two disagree -- an attitude reading that drifts (or jumps) or a gyro that is biased. The
    inertial residual -- GPS velocity's change between fixes less the accelerometers' integral,
    turned to body axes -- tells them apart: an attitude that is wrong turns gravity into the
    inertial prediction (``g`` times the error, across the roll axis for roll, along it for
    pitch), a biased gyro does not (the attitude unit holds the attitude right); and an
    accelerometer that is biased shows there with no disagreement of the attitude.

    A disagreement on an axis beyond ``gate`` sigmas of its mean (time constant ``tau_rho``)
    that holds for ``confirm`` s is judged within ``decide`` s: the attitude unit's axis if the
    inertial residual on the axis it drives goes beyond its gate, else a gyro's. Which gyro: the
    heading's pull (``rho_psi``, the heading reference less the gyro-propagated heading) is the
    third row of the same balance, ``rho = -att_tau E(phi, theta) b`` with E the Euler-rate matrix
    of Eq. 2.26b, and the gyro whose column explains the three (weighted by their noise) is named:
    a yaw-rate bias moves roll only through ``tan theta`` but the heading at its full size. An
    inertial residual beyond its gate with no disagreement in the last ``quiet`` s names that
    accelerometer axis -- unless it turns with the acceleration: a heading error ``dpsi`` turns
    the horizontal acceleration ``a`` the inertial prediction integrates, and leaves
    ``dpsi (a_e, -a_n)`` (``heading_regressor``, in body axes), nothing in straight flight and
    across the acceleration in a turn. Where that explains more of the residual than a constant
    on the axis would (for a bias it cannot: Cauchy-Schwarz), the heading the navigation filter
    flies on is named, psi."""

    AXES = ("phi", "theta")
    GYROS = ("p", "q")            # the gyro of each axis (without a heading reference)
    ACCEL = ("accelerometer x", "accelerometer y", "accelerometer z")

    def __init__(self, sigma_att: float = 0.0087, sigma_vel: float = 0.05, tau_rho: float = 1.0,
                 tau_ins: float = 3.0, gate: float = 6.0, confirm: float = 0.5, decide: float = 8.0,
                 quiet: float = 20.0, att_tau: float = 1.0, tau_bias: float = 20.0, sigma_psi: float = 0.0175):
        self.sigma_att, self.sigma_vel, self.sigma_psi = float(sigma_att), float(sigma_vel), float(sigma_psi)
        #: the heading's pull (mean, as rho's) and the attitude it was read at; None: no heading
        #: reference to judge by (then the gyro of the disagreeing axis is named)
        self.rho_psi: float | None = None
        self._euler = (0.0, 0.0)
        self.tau_rho, self.tau_ins, self.gate = float(tau_rho), float(tau_ins), float(gate)
        self.confirm, self.decide, self.quiet = float(confirm), float(decide), float(quiet)
        self.att_tau = float(att_tau)
        self.rho = [0.0, 0.0]
        self.ins = [0.0, 0.0, 0.0]                  # the inertial residual, body axes (m/s^2)
        #: ... and its slow mean (time constant ``tau_bias``): an accelerometer's bias is steady,
        #: and a mean over more fixes finds a smaller one than the ``tau_ins`` one does
        self.ins_slow = [0.0, 0.0, 0.0]
        self.tau_bias = float(tau_bias)
        #: the heading hypothesis's means (time constant ``tau_bias``, as ``ins_slow``): the
        #: regressor's square, and its product with the residual
        self._heading = [0.0, 0.0]
        self._turning: tuple | None = None          # (axis, since): a heading error being judged
        self._ins_n = 0
        #: the fix (``_ins_n``) whose inertial residual the accelerometer test last found nothing
        #: in: what it reads changes only at a fix, so the frames until the next need not look again
        self._ins_clear = -1
        # the residual's own variance per fix, per axis: from the GPS velocity noise given (an
        # upper bound), then learnt from the fault-free fixes (receivers are better than their
        # stated figures; the vertical axis is twice as noisy)
        self._var: list | None = None
        self._learnt = 0
        self._since = [None, None]                  # when each axis's disagreement began
        self._clear_since = [None, None]            # ... and when it went back inside the gate
        self._last_alarm = -math.inf                # the last time either axis disagreed
        self.suspect: tuple | None = None           # (axis, since): a disagreement being judged
        self.failed: str = ""                       # what is named: phi, theta, p, q, accelerometer ...
        self.status = AidStatus("attitude")
        self.held = (False, False)                  # roll, pitch held faulty elsewhere (not judged here)
        self._t = None
        self._dt = 0.01                             # the last attitude step (s)
        self._fix_dt = 0.2                          # ... and the last GPS fix interval (s)

    @property
    def doubtful(self) -> bool:
        """Whether roll or pitch is in doubt: a disagreement being judged, or named faulty."""
        return self.suspect is not None or self.failed in self.AXES

    def rho_sigma(self, dt: float) -> float:
        """The standard deviation of ``rho``'s mean: the attitude unit's noise through the
        complementary step (gain dt / att_tau) and the mean's time constant."""
        return self.sigma_att * math.sqrt(dt / (2.0 * self.tau_rho))

    def ins_sigma(self, fix_dt: float, axis: int = 0, tau: float | None = None) -> float:
        """... and of the inertial residual's mean on ``axis`` (its variance per fix, learnt), of
        time constant ``tau`` (default ``tau_ins``)."""
        per = math.sqrt(self._var[axis]) if self._var is not None else (
            math.sqrt(2.0) * self.sigma_vel / fix_dt * (2.0 if axis == 2 else 1.0))
        return per * math.sqrt(fix_dt / (2.0 * (tau or self.tau_ins)))

    def frame(self, t: float, dt: float, rho_phi: float, rho_theta: float, rho_psi: float | None = None,
              euler=(0.0, 0.0)):
        """Every frame: the complementary step's disagreement on roll and pitch, and on the
        heading (None: no heading reference this frame, or one in doubt) at roll and pitch
        ``euler``."""
        k = min(1.0, dt / self.tau_rho)
        self.rho[0] += k * (rho_phi - self.rho[0])
        self.rho[1] += k * (rho_theta - self.rho[1])
        if rho_psi is None:
            self.rho_psi = None
        else:
            self.rho_psi = rho_psi if self.rho_psi is None else self.rho_psi + k * (rho_psi - self.rho_psi)
        self._euler = euler
        self._dt = dt
        gate = self.gate * (self.sigma_att * math.sqrt(dt / (2.0 * self.tau_rho)))     # (rho_sigma)
        rho = self.rho
        if (self.suspect is None and not self.held[0] and not self.held[1] and abs(rho[0]) <= gate
                and abs(rho[1]) <= gate):
            self._since[0] = self._since[1] = None    # (the loop below on a quiet frame)
        else:
            self._judge_axes(t, gate)
        if (self._ins_clear == self._ins_n and self.suspect is None and not self.failed and self._turning is None
                and t - self._last_alarm >= self.quiet):
            return None                 # (what _judge finds of a quiet frame: nothing, at once)
        return self._judge(t)

    def _judge_axes(self, t: float, gate: float) -> None:
        """Each axis's disagreement against ``gate``: a suspicion opens after ``confirm`` s
        outside, and ends after twice that back inside."""
        for i in range(2):
            if self.held[i]:                         # another filter holds this axis faulty
                self._since[i] = None
                self._last_alarm = t
                if self.suspect is not None and self.suspect[0] == i:
                    self.suspect = None
                continue
            if abs(self.rho[i]) > gate:
                self._last_alarm = t
                self._clear_since[i] = None
                if self._since[i] is None:
                    self._since[i] = t
                if self.suspect is None and not self.failed and t - self._since[i] >= self.confirm:
                    self.suspect = (i, t)
            else:
                self._since[i] = None
                # a disagreement that has gone again (a gust's second) is no fault: the suspicion
                # ends after ``confirm`` s back inside the gate (a drift or a bias stays outside)
                if self.suspect is not None and self.suspect[0] == i:
                    if self._clear_since[i] is None:
                        self._clear_since[i] = t
                    elif t - self._clear_since[i] >= 2.0 * self.confirm:
                        self.suspect = None
                        self._clear_since[i] = None

    def fix(self, t: float, fix_dt: float, residual_body, heading_regressor=None):
        """At a GPS fix: the inertial residual (m/s^2, body axes) over the interval since the
        last, and what a heading error of one radian would leave in it (body axes; None: not
        known, the heading not judged)."""
        k = min(1.0, fix_dt / self.tau_ins)
        k_slow = min(1.0, fix_dt / self.tau_bias)
        h = self._heading
        if heading_regressor is None:
            h[0] = h[1] = 0.0
        else:
            h[0] += k_slow * (sum(v * v for v in heading_regressor) - h[0])
            h[1] += k_slow * (sum(u * v for u, v in zip(heading_regressor, residual_body)) - h[1])
        self._ins_n += 1
        if self._var is None:
            per = math.sqrt(2.0) * self.sigma_vel / fix_dt
            self._var = [per ** 2, per ** 2, (2.0 * per) ** 2]
            self._var0 = list(self._var)
        quiet = not self.failed and self.suspect is None and not any(self._ins_over(i) for i in range(3))
        for i in range(3):
            self.ins[i] += k * (residual_body[i] - self.ins[i])
            self.ins_slow[i] += k_slow * (residual_body[i] - self.ins_slow[i])
            if quiet:
                # the mean of the fault-free fixes, the stated value weighing as 10 of them, with a
                # memory of 300 (a minute), never below a tenth of the stated noise
                w = 1.0 / min(10 + self._learnt, 300)
                self._var[i] = max(self._var0[i] / 100.0, self._var[i] + w * (residual_body[i] ** 2 - self._var[i]))
        if quiet:
            self._learnt += 1
        self._fix_dt = fix_dt
        return self._judge(t)

    def _ins_over(self, axis: int, gate: float | None = None) -> bool:
        if self._ins_n < 3 * self.tau_ins * 5:
            return False                            # (the first seconds: the mean is settling)
        return abs(self.ins[axis]) > (gate or self.gate) * self.ins_sigma(self._fix_dt, axis)

    def _bias_ratio(self, axis: int) -> float:
        """The slow mean of the inertial residual on ``axis`` against its gate (above 1: over)."""
        if self._ins_n < 3 * self.tau_ins * 5:
            return 0.0                              # (the noise is being learnt; the mean starts at 0)
        sigma = self.ins_sigma(self._fix_dt, axis, self.tau_bias)
        return abs(self.ins_slow[axis]) / (self.gate * sigma)

    def _judge(self, t: float):
        if self.failed:
            return None
        if self.suspect is not None:
            axis, since = self.suspect
            # the navigation filter's attitude is wrong either way, and the inertial residual says
            # how: an attitude error e turns gravity into it, -g e across the wing for roll (body y),
            # +g e along it for pitch (x). A biased gyro b leaves the filter e = b tau = -rho (the
            # pull towards the attitude unit balances it); a drifting or jumping attitude reading
            # leaves e of rho's own sign, growing with a drift. So the residual's sign against
            # rho's names the culprit, once it is 3 sigmas out (the residual's mean is steadier
            # than white noise: GPS velocity's errors cancel from fix to fix)
            k = 1 if axis == 0 else 0
            towards_attitude = (-1.0 if axis == 0 else 1.0) * math.copysign(1.0, self.rho[axis]) * self.ins[k]
            if self._ins_over(k, gate=3.0):
                if towards_attitude > 0:
                    return self._name(self.AXES[axis], f"{math.degrees(abs(self.rho[axis])):.1f} deg from the rate "
                                                       "gyros' integral, and the inertial prediction against GPS")
                gyro, bias = self.gyro_culprit(axis)
                return self._name(gyro, f"biased by about {bias:+.3f} rad/s against the attitude unit and GPS")
            if t - since >= self.decide:
                gyro, bias = self.gyro_culprit(axis)
                return self._name(gyro, f"biased by about {bias:+.3f} rad/s against the attitude unit")
            return None
        if t - self._last_alarm >= self.quiet:
            if self._turning is not None:
                return self._judge_heading(t)
            if self._ins_clear == self._ins_n:
                return None
            over = [i for i in range(3) if self._ins_over(i)]
            if over:
                i = max(over, key=lambda j: abs(self.ins[j]) / (2.0 if j == 2 else 1.0))
                return self._heading_or(t, self.ACCEL[i], i, f"{self.ins[i]:+.2f} m/s^2 against GPS velocity")
            ratio = [self._bias_ratio(i) for i in range(3)]
            i = int(np.argmax(ratio))
            if ratio[i] > 1.0:
                return self._heading_or(t, self.ACCEL[i], i,
                                        f"{self.ins_slow[i]:+.2f} m/s^2 against GPS velocity over {self.tau_bias:.0f} s")
            self._ins_clear = self._ins_n
        return None

    #: how much more of the residual's slow mean a heading error must explain than a constant
    #: on the axis: in a steady turn the two leave the same (the acceleration, turned a quarter,
    #: lies along the body x axis), and only the turns' coming and going tells them apart -- over
    #: a window a fraction f of it turning, a heading error explains 1/f times what a constant
    #: does, a constant f times what a heading error does
    HEADING_MARGIN = 2.0

    def _heading_wins(self, axis: int) -> bool:
        """Whether a heading error explains more of the residual's slow mean than a constant on
        body ``axis`` does: its share ``gr^2 / gg`` against the constant's ``mean^2``, by
        :attr:`HEADING_MARGIN`."""
        gg, gr = self._heading
        mean = self.ins_slow[axis]
        return gg > 1e-6 and gr * gr / gg > self.HEADING_MARGIN * mean * mean

    def _heading_or(self, t: float, accel: str, axis: int, detail: str):
        """Name ``accel`` (body axis ``axis``) -- or, where a heading error explains the residual
        better, judge that for ``decide`` s: an accelerometer fault that begins in a turn looks
        like one until the turn ends (the means are of the whole window, the fault of its end)."""
        if self._heading_wins(axis):
            self._turning = (axis, t)
            return None
        return self._name(accel, detail)

    def _judge_heading(self, t: float):
        """A heading error being judged: named once it has explained the residual better for
        ``decide`` s; dropped the moment a constant does (the next judgement names that)."""
        axis, since = self._turning
        if not self._heading_wins(axis):
            self._turning = None
            return None
        if t - since < self.decide:
            return None
        gg, gr = self._heading
        self._turning = None
        return self._name("psi", f"the inertial residual turns with the acceleration: heading about "
                                 f"{math.degrees(gr / gg):+.0f} deg off against GPS velocity")

    def gyro_culprit(self, axis: int) -> tuple[str, float]:
        """The gyro that explains the disagreement, and its bias (rad/s): of ``rho = -att_tau E b``
        on roll, pitch and heading (Eq. 2.26b's columns at this roll and pitch, each row weighted
        by its mean's noise), the single gyro of least residual; without a heading reference, the
        gyro of the disagreeing ``axis``."""
        if self.rho_psi is None:
            return self.GYROS[axis], -self.rho[axis] / self.att_tau
        phi, theta = self._euler
        sph, cph = math.sin(phi), math.cos(phi)
        cth = max(1e-3, math.cos(theta))
        tth = math.sin(theta) / cth
        E = ((1.0, sph * tth, cph * tth), (0.0, cph, -sph), (0.0, sph / cth, cph / cth))
        dt = self._dt
        sig = (self.rho_sigma(dt), self.rho_sigma(dt), self.sigma_psi * math.sqrt(dt / (2.0 * self.tau_rho)))
        rho = (self.rho[0], self.rho[1], self.rho_psi)
        best = None
        for j, name in enumerate(("p", "q", "r")):
            a = [E[i][j] / sig[i] for i in range(3)]
            y = [rho[i] / sig[i] for i in range(3)]
            aa = sum(v * v for v in a)
            ay = sum(u * v for u, v in zip(a, y))
            resid = sum(v * v for v in y) - ay * ay / aa
            if best is None or resid < best[0]:
                best = (resid, name, -ay / aa / self.att_tau)
        return best[1], best[2]

    def _name(self, what: str, detail: str):
        self.failed = what
        self.suspect = None
        st = self.status
        st.failed, st.culprit, st.detail = True, what, detail
        return True, what, f"attitude check: sensor fault detected: {what} ({detail})"


class AlignmentCheck:
    """The attitude unit's roll and pitch against the accelerometers' tilt, low-passed with time
    constant ``tau`` (s) over the frames the aircraft is still: rates below ``still_rate`` rad/s
    and the specific force within ``still_g`` of gravity's 9.81 m/s^2. At rest the accelerometers
    read ``f = (g sin theta, -g sin phi cos theta, -g cos phi cos theta)`` (Eq. 3.2 with no
    inertial acceleration, gravity turned to body axes by Eq. 2.25), so ``theta = atan2(f_x, |f_yz|)``, ``phi = atan2(-f_y, -f_z)``. ``disagreement``
    is the larger of the two filtered differences (axis, rad), None before a still frame."""

    def __init__(self, tau: float = 1.0, still_rate: float = 0.1, still_g: float = 0.1):
        self.tau, self.still_rate, self.still_g = tau, still_rate, still_g
        self._d = None                  # filtered (roll, pitch) differences, rad

    def reset(self) -> None:
        self._d = None

    def step(self, dt: float, attitude, acc, gyro) -> None:
        """One frame of valid attitude, accelerometer and gyro readings."""
        fx, fy, fz = acc
        f = math.sqrt(fx * fx + fy * fy + fz * fz)
        if abs(f - 9.81) > self.still_g * 9.81 or max(abs(w) for w in gyro) > self.still_rate:
            return                      # moved: not a frame to compare on
        d_phi = _wrap(attitude[0] - math.atan2(-fy, -fz))
        d_theta = attitude[1] - math.atan2(fx, math.hypot(fy, fz))
        if self._d is None:
            self._d = [d_phi, d_theta]
        else:
            k = min(1.0, dt / self.tau)
            self._d[0] += k * (d_phi - self._d[0])
            self._d[1] += k * (d_theta - self._d[1])

    @property
    def disagreement(self) -> tuple[str, float] | None:
        if self._d is None:
            return None
        return ("roll", self._d[0]) if abs(self._d[0]) >= abs(self._d[1]) else ("pitch", self._d[1])
