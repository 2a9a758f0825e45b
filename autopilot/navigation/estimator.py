"""The flight estimator: the navigation filter, and the book filter ``EST_TYPE`` composes with it.

The navigation filter (:class:`~autopilot.navigation.nav_filter.NavFilter`) always runs. With
``EST_TYPE`` 0-3 a :class:`~autopilot.navigation.book_filter.BookFilter` runs beside it and
returns its correction of the nine states of Eq. 4.30, which is added to the navigation values
the controllers fly on; with 9 there is none. Everything the rest of the autopilot reads about
the estimate is :attr:`FlightEstimator.nav` (the state) and :attr:`FlightEstimator.status`
(:class:`EstimatorStatus`: test statistics, verdict, accuracies), and :meth:`take_events`.

Switching ``EST_TYPE`` in flight replaces only the book filter: the navigation filter carries
on, and the new book filter starts on the current estimate (at once when armed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from contract.dialect import zagi as _mav

from .book_filter import KINDS, NAMES, BookFilter
from .nav_filter import NavFilter
from .sample_hold import SampleHold
from .state import Measurements, NavState

__all__ = ["EST_NAV_ONLY", "EstimatorStatus", "FlightEstimator", "estimator_kinds", "make_estimator",
           "solution_status"]

#: EST_TYPE of the navigation filter alone
EST_NAV_ONLY = 9


def estimator_kinds() -> dict[int, str]:
    """EST_TYPE -> name: the book filters of :data:`book_filter.KINDS` and 9 ``nav``."""
    return {**KINDS, EST_NAV_ONLY: "nav"}


@dataclass
class EstimatorStatus:
    """What the estimator says about itself, refreshed every step; telemetry (ESTIMATOR_STATUS,
    SYS_STATUS), the flight record and the core read this and nothing else.

    ``beta``, ``threshold``, ``verdict``, ``channel``, ``innovation``, ``innovation_var``,
    ``variance``, ``scale`` are the book filter's last 10 Hz step (NaN, None before its first step
    and with EST_TYPE 9): the statistic of Eq. 5.6/6.7 against chi^2_{alpha,M}, the fault
    verdict ("none", "sensor", "actuator"), the channel a sensor verdict names, the innovation
    (Eq. 4.7, order of :data:`book_filter.NAMES`) and its nominal variances, the state
    variances diag(P), and the MNSF's S* diagonal. ``events`` counts the fault reports so far.
    ``vel_ratio`` is beta/threshold, ``tas_ratio`` the air-data FDI's largest set statistic over
    its threshold (ESTIMATOR_STATUS's vel_ratio and tas_ratio).
    """
    kind: str = "nav"
    beta: float = math.nan
    threshold: float = math.nan
    verdict: str | None = None
    channel: str | None = None
    innovation: np.ndarray | None = None
    innovation_var: np.ndarray | None = None
    variance: np.ndarray | None = None
    scale: np.ndarray | None = None
    rejected: int = 0                 # EST_TYPE 4: bit i, measurement i rejected (EKF2's innovation_check_flags)
    #: (name, eta, offset rad) of an elevon the RAKF-bank has reported failed, as it estimates it
    #: (control.mixer.allocate flies around it); None otherwise
    elevon: tuple | None = None
    #: every actuator held failed, as estimated: name -> (effectiveness, offset) (the reactions
    #: of :mod:`autopilot.guidance.reactions` scale the limits and choose what to do by these)
    actuators: dict = field(default_factory=dict)
    vel_ratio: float = 0.0
    tas_ratio: float = 0.0
    #: the aid-source checks (EST_TYPE 5): the GPS position's and the heading sources' test ratios
    #: (ESTIMATOR_STATUS pos_horiz_ratio, mag_ratio), a GPS fix rejected or the GPS position held
    #: faulty (ESTIMATOR_GPS_GLITCH), the accelerometers held faulty (ESTIMATOR_ACCEL_ERROR)
    gps_ratio: float = 0.0
    heading_ratio: float = 0.0
    gps_glitch: bool = False
    accel_error: bool = False
    pos_horiz_accuracy: float = 0.0
    pos_vert_accuracy: float = 0.0
    attitude_isolated: bool = False
    airdata_isolated: tuple = field(default_factory=tuple)
    events: int = 0
    channels: tuple = NAMES


class FlightEstimator:
    """The estimator that flies: see the module docstring.

    ``model`` is the autopilot's airframe model (:class:`zagi_airframe.Airframe`), which the
    book filter predicts with.
    """

    def __init__(self, params, model):
        self.params = params
        self.model = model
        self.nav_filter = NavFilter(params)
        self.sample_hold = SampleHold()
        self.nav: NavState = self.nav_filter.nav
        self.est_type = int(params["EST_TYPE"])
        self.book = self._make_book(self.est_type, math.inf)
        # the estimator that names faults watches the aid sources the nine states leave out too
        self.nav_filter.enable_checks(self.name == "rakf_bank")
        self.status = EstimatorStatus(kind=self.name)
        self._raw = None                  # the navigation filter's own nine states, before correction
        self._seen = None                 # the book filter result the status shows
        self._forwarded: set[str] = set()          # states the attitude check named to the book filter
        self._held: set[str] = set()               # measured states the book filter holds faulty
        self._noise_scales: dict[str, float] = {}  # noise scales given to it
        self._book_unhealthy: frozenset = frozenset()  # the sensors the book filter holds faulty now
        self._checked_for = None                   # what _checked last ran on (_run_checks)
        #: what was done to the estimator besides its frames, in order, for the flight record's
        #: replay profile (:mod:`autopilot.logs`, ``zagi-gcs replay``): ("param0", name, value) for
        #: each parameter off its default at the start, ("param", name, value) for a change,
        #: ("restart", t, hold), ("kind", EST_TYPE, armed), ("home", lat, lon, alt), ("hold",). The record
        #: takes them after each frame (the frame itself: :attr:`last_frame`, :attr:`last_inputs`)
        self.journal: list[tuple] = []
        self.last_frame: Measurements | None = None
        self.last_inputs: tuple | None = None
        self._param_values = dict(params.values)
        self._param_version = params.version
        specs = getattr(params, "specs", {})
        self.journal += [("param0", name, v) for name, v in self._param_values.items()
                         if name in specs and v != specs[name].default]

    @property
    def held(self) -> set[str]:
        """The measured states the book filter holds faulty (the navigation filter's checks leave
        those to it)."""
        return self._held

    @property
    def name(self) -> str:
        return self.book.kind if self.book is not None else "nav"

    def _make_book(self, kind: int, hold_until: float) -> BookFilter | None:
        if kind == EST_NAV_ONLY:
            return None
        if kind not in KINDS:
            raise ValueError(f"EST_TYPE {kind} is not available ({', '.join(map(str, sorted(estimator_kinds())))})")
        return BookFilter(self.params, kind, self.model, hold_until)

    def _note_params(self) -> None:
        """Parameters changed since the last look go into the journal (before whatever reads them)."""
        p = self.params
        if p.version == self._param_version:
            return
        self._param_version = p.version
        for name, v in p.values.items():
            if self._param_values.get(name) != v:
                self.journal.append(("param", name, v))
        self._param_values = dict(p.values)

    def set_home(self, home) -> None:
        """A home given from outside (a fixed home, MAV_CMD_DO_SET_HOME); the first GPS fix's
        is the navigation filter's own."""
        self.nav.home = None if home is None else tuple(home)
        if home is not None:
            self.journal.append(("home", *map(float, home)))

    def set_kind(self, kind: int, armed: bool) -> None:
        """EST_TYPE changed: the navigation filter carries on with its own values, a new book
        filter (or none) starts -- at once when ``armed``, else at the next arming."""
        kind = int(kind)
        self._note_params()
        self.journal.append(("kind", kind, bool(armed)))
        old_hold = self.book._hold_until if self.book is not None else math.inf
        book = self._make_book(kind, min(old_hold, self.nav.t if armed else math.inf))
        self._restore_raw()
        self._raw = None
        self.book = book
        self.est_type = kind
        self.nav_filter.enable_checks(self.name == "rakf_bank")
        self.status = EstimatorStatus(kind=self.name, tas_ratio=self.status.tas_ratio)

    def restart(self, t: float, hold: float = 2.0) -> None:
        """At arming: the air-data FDI and the book filter start afresh ``hold`` s after ``t``."""
        self._note_params()
        self.journal.append(("restart", float(t), float(hold)))
        self.nav_filter.restart_fdi(t, hold)
        self._forwarded, self._noise_scales = set(), {}
        if self.book is not None:
            self.book.restart(t, hold)
            self.book.named_elsewhere = set()
            st = self.status
            st.beta = st.threshold = math.nan
            st.verdict = st.channel = st.innovation = st.innovation_var = st.variance = st.scale = None
            st.attitude_isolated = False
            st.elevon = None
            st.actuators = {}

    def hold(self) -> None:
        """The landing's last metres (the flare, the touchdown, the slide): no fault is judged until
        the next arming (:meth:`restart`) -- the ground's blow is no sensor's fault, and the estimate
        no longer flies the aircraft. The filters keep estimating."""
        self._note_params()
        self.journal.append(("hold",))
        self.nav_filter.hold_checks()
        if self.book is not None:
            self.book._hold_until = math.inf

    def _restore_raw(self) -> None:
        if self._raw is not None:
            n = self.nav
            n.u, n.w, n.q, n.theta, n.h, n.beta, n.p, n.r, n.phi = self._raw.tolist()

    def step(self, m: Measurements, inputs) -> NavState:
        """One sensor frame; ``inputs`` are the surfaces commanded last (Eq. 4.31 order)."""
        self.begin(m, inputs)
        raw = self.sample_hold.frame(m)
        m = self.prepare(raw)
        self.nav_filter.held = self._held
        self.nav_filter.step(m, raw)
        return self.conclude(m, raw, inputs)

    def begin(self, m: Measurements, inputs) -> None:
        """A frame arrives: what was changed before it goes into the journal."""
        self._note_params()
        self.last_frame, self.last_inputs = m, inputs

    def prepare(self, raw: Measurements) -> Measurements:
        """Before the navigation filter's step: the book filter's slow step of the last frame, if
        the caller did not run it (a deferred one runs at this frame's finish), before its verdict
        substitutes the frame; the navigation filter's own values back. Returns the frame the
        navigation filter flies on (``raw`` itself unless the book filter substitutes one)."""
        book = self.book
        if self.nav_filter.pending_checks:
            self._run_checks()              # the last frame's, if the caller did not finish it
        if book is not None and not book.deferred:
            book.finish(split=False)
        if book is None:
            return raw
        self._restore_raw()                 # the navigation filter integrates its own values
        return book.substitute(raw)

    def conclude(self, m: Measurements, raw: Measurements, inputs) -> NavState:
        """After the navigation filter's step on ``m``: the book filter's correction, the status."""
        book, nav = self.book, self.nav
        if book is not None and book.measures_raw:
            # the RAKF-bank measures the sensors themselves: fed its own substitute for an
            # isolated sensor, it would see the fault vanish, drop its estimate, see it again --
            # a verdict that flips every step. (The book's filters keep the substituted frame
            # they were measured with: with the raw one the book's RAKF holds a pitch bias
            # worse, altitude RMS 0.59 m instead of below half the OKF's 0.63 m.)
            m = raw
        st = self.status
        self._book_unhealthy = frozenset()
        nav.distrusted = self.nav_filter.distrusted()
        if book is not None:
            nav_x = np.array([nav.u, nav.w, nav.q, nav.theta, nav.h, nav.beta, nav.p, nav.r, nav.phi])
            self._raw = nav_x
            corr = book.step(nav, m, inputs, nav_x)
            if corr is not None:
                nav.u, nav.w, nav.q, nav.theta, nav.h, nav.beta, nav.p, nav.r, nav.phi = (nav_x + corr).tolist()
                bad = book.distrusted()
                st.attitude_isolated = book.attitude_isolated(bad)
                # held faulty, not lost: the book filter's own (confirmed) report names it; the
                # health watcher's "no valid data" is for data that stopped (it said so of every
                # unconfirmed verdict on a gyro: 3 of 8 reports in five fault-free gusty flights)
                if bad is not None:
                    self._book_unhealthy = frozenset(book.unhealthy_sensors(bad))
                    nav.distrusted = nav.distrusted | self._book_unhealthy
                self._held = set() if bad is None else {NAMES[i] for i in np.flatnonzero(bad)}
            r = book.result
            if r is not None and r is not self._seen:     # a new 10 Hz filter step
                self._seen = r
                st.beta, st.threshold, st.verdict, st.channel = r.beta, r.threshold, book.verdict(), book.channel()
                st.innovation, st.innovation_var, st.scale = r.innovation, r.innovation_var, np.diag(r.scale)
                st.variance, st.rejected = np.diag(r.P), r.rejected
                st.actuators = book.failed_actuators()
                st.elevon = book.failed_elevon()
                st.vel_ratio = book.vel_ratio
        nf = self.nav_filter
        if not nf.pending_checks:
            self._checked()
        st.tas_ratio = nf.tas_ratio
        st.pos_horiz_accuracy, st.pos_vert_accuracy = nf.position_accuracy()
        fdi = nf.fdi
        st.airdata_isolated = tuple(fdi.replaced) if fdi is not None else ()
        return nav

    def _run_checks(self) -> None:
        """The aid-source checks' steps of the last frame (:meth:`NavFilter.run_checks`), and
        what they found passed on."""
        nf = self.nav_filter
        n = len(nf.events)
        nf.run_checks()
        self.nav.distrusted = nf.distrusted() | self._book_unhealthy
        last = self._checked_for
        if (last is not None and len(nf.events) == n and last[0] == nf.fixes and last[1] is nf.attitude_check
                and last[2] is self.status and last[3] is self.book and not self._holding()):
            return          # (a quiet frame: nothing _checked reads has changed since it last ran)
        self._checked()

    def _holding(self) -> bool:
        """Whether a check holds a sensor faulty, or the book filter does without one or weighs
        one's noise: then :meth:`_checked` has work in every frame."""
        nf, book = self.nav_filter, self.book
        ac, nc = nf.attitude_check, nf.noise_check
        return bool((ac is not None and ac.failed) or (nc is not None and (nc.failed or nc.frozen))
                    or (book is not None and book.without) or self._noise_scales)

    def _checked(self) -> None:
        """What the aid-source checks found: to the book filter (:meth:`_forward_checks`), to the status."""
        nf, book, st = self.nav_filter, self.book, self.status
        # checks' states change with their events and at GPS fixes only (_run_checks)
        self._checked_for = (nf.fixes, nf.attitude_check, st, book)
        accel_error = nf.accel_error
        if book is not None:
            self._forward_checks(book, nf, accel_error)
        if nf.gps_check is not None:
            g, h = nf.gps_check.status, nf.heading_check.status
            st.gps_ratio, st.heading_ratio = g.test_ratio, h.test_ratio
            st.gps_glitch = g.rejected or g.failed
            st.accel_error = accel_error

    def _forward_checks(self, book, nf, accel_error: bool) -> None:
        """What the aid-source checks name among the nine states goes to the book filter: a
        sensor to estimate the fault of (a drifting attitude), a noise level to weigh it by;
        ``accel_error`` whether an accelerometer is held faulty (:attr:`NavFilter.accel_error`)."""
        ac = nf.attitude_check
        book.accel_held = accel_error
        book.baro_agrees = nf.baro_agrees()
        if ac is not None and ac.failed in NAMES and ac.failed not in self._forwarded:
            if book.name_sensor(ac.failed):
                self._forwarded.add(ac.failed)
        if ac is not None:
            # the bank estimates one fault at a time: once it names another while the attitude
            # check still holds this state faulty, it does without it (a drift left to run would
            # pull the attitude as it grows: scenarios/drift_then_elevon)
            failed = ac.failed if ac.failed in NAMES else None
            r = book.result
            elsewhere = failed is not None and r is not None and r.fault != "none" and book.channel() != failed
            if elsewhere and failed not in book.without:
                book.do_without(failed)
            for name in list(book.without):
                if name != failed:
                    book.do_without(name, False)
        nc = nf.noise_check
        if nc is not None:
            for name in nc.frozen:               # a frozen sensor: the bank estimates its fault
                if name in NAMES and name not in self._forwarded and book.name_sensor(name):
                    self._forwarded.add(name)
            if not nc.failed and (not self._noise_scales or all(v == 1.0 for v in self._noise_scales.values())):
                return                           # (every scale 1, as given: nothing to change)
            scales = {name: nc.scale(name) for name in NAMES if name in nc.names}
            for name, scale in scales.items():
                if scale != self._noise_scales.get(name, 1.0) and book.set_noise_scale(name, scale):
                    self._noise_scales[name] = scale
                    if scale != 1.0:
                        book.named_elsewhere.add(name)

    def finish(self) -> bool:
        """The filters' slow steps of the last frame (the aid-source checks', the air-data FDI's,
        the book filter's at 10 Hz), run after its reply; they apply from the next frame
        (:meth:`FlightCore.finish`). True if one of the two last ran."""
        if self.nav_filter.pending_checks:
            self._run_checks()
        return self.finish_book(self.nav_filter.finish())

    def finish_book(self, slow: bool) -> bool:
        """The book filter's part of :meth:`finish`, ``slow`` whether the navigation filter's ran."""
        book = self.book
        if book is not None:
            if slow and book.pending:
                # both fell in one frame (their 10 Hz phases drift with the FDI's start): together
                # they outlasted the SITL's step, so the book filter's goes in the next frame's
                # gap -- the same step, its correction 10 ms later
                book.deferred = True
            else:
                slow = book.finish() or slow
        return slow

    def take_events(self, shared: tuple | None = None) -> list[tuple[int, str]]:
        """(severity, text) of what both filters reported since the last call, in order;
        ``shared`` the sample hold's and the navigation filter's events where those are another's
        (:class:`~autopilot.navigation.group.EstimatorGroup`)."""
        if shared is None:
            held, out = self.sample_hold.events, self.nav_filter.events
            if out:
                self.nav_filter.events = []
            if held:
                self.sample_hold.events = []
        else:
            held, out = shared
        if held:
            out = held + out
        if self.book is not None and self.book.events:
            out = out + self.book.events
            self.book.events = []
        self.status.events += len(out)
        return out


def solution_status(nav: NavState, st: EstimatorStatus) -> int:
    """ESTIMATOR_STATUS ``flags`` (ESTIMATOR_STATUS_FLAGS; PX4's ``solution_status_flags``): what
    the estimate is good for now."""
    flags = 0
    if nav.healthy.get("attitude") or nav.healthy.get("gyro"):
        flags |= _mav.ESTIMATOR_ATTITUDE
    if nav.home is not None and nav.healthy.get("gps"):
        flags |= (_mav.ESTIMATOR_VELOCITY_HORIZ | _mav.ESTIMATOR_VELOCITY_VERT | _mav.ESTIMATOR_POS_HORIZ_REL
                  | _mav.ESTIMATOR_POS_HORIZ_ABS | _mav.ESTIMATOR_POS_VERT_ABS)
    if st.gps_glitch:
        flags |= _mav.ESTIMATOR_GPS_GLITCH
    if st.accel_error:
        flags |= _mav.ESTIMATOR_ACCEL_ERROR
    if not nav.sensor_ok("attitude") and not nav.sensor_ok("gyro"):
        flags &= ~_mav.ESTIMATOR_ATTITUDE
    return flags


def make_estimator(params, model) -> FlightEstimator:
    """The flight estimator for ``EST_TYPE`` on airframe model ``model``."""
    return FlightEstimator(params, model)
