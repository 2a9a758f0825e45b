"""Several flight estimators on one sensor stream, one navigation filter while they agree.

A replay (``zagi-gcs replay --est-type 0,3,4``) runs several :class:`FlightEstimator` on the
same recorded frames. Their navigation filters (:class:`NavFilter`) and sample holds are the
same computation on the same input for as long as no book filter feeds its navigation filter
anything of its own -- a substitute for an isolated attitude (:meth:`BookFilter.substitute`),
states held faulty, the aid-source checks of the RAKF-bank -- so an :class:`EstimatorGroup`
runs them once per frame for every member and gives each member a copy of the result, on
which the member's book filter corrects as it would alone. The frame a member would feed the
navigation filter something else, it goes on with a copy of the shared filter as it stood
before that frame, and from then on alone. Each member's estimates are bit for bit what it
gives alone (a test).
"""

from __future__ import annotations

import copy

from .estimator import FlightEstimator, estimator_kinds
from .state import Measurements, NavState

__all__ = ["EstimatorGroup"]


class EstimatorGroup:
    """Step ``estimators`` (built alike but for EST_TYPE, each with its own parameter store that
    is given the same changes) frame by frame: see the module docstring.

    The members that can share (no aid-source checks: every EST_TYPE but the RAKF-bank's) share
    the first one's navigation filter and sample hold; the others, and those ``alone`` says
    (indices: a member whose EST_TYPE may change), run alone from the start.
    """

    def __init__(self, estimators: list[FlightEstimator], alone=()):
        self.members = list(estimators)
        self._shared = [est for i, est in enumerate(self.members) if i not in alone and self.shares(est.est_type)]
        self.nav_filter = self.sample_hold = None
        if len(self._shared) < 2:
            self._shared = []
        self._ids = {id(est) for est in self._shared}
        if not self._shared:
            return
        first = self._shared[0]
        self.nav_filter, self.sample_hold = first.nav_filter, first.sample_hold
        for est in self._shared:
            est.nav_filter, est.sample_hold = self.nav_filter, self.sample_hold
            est.nav = NavState()                 # (its own, which its book filter corrects)

    @staticmethod
    def shares(est_type: int) -> bool:
        """Whether an estimator of ``est_type`` can share a navigation filter (its own runs no
        aid-source checks: every EST_TYPE but the RAKF-bank's)."""
        return estimator_kinds().get(est_type) != "rakf_bank"

    @property
    def nav(self) -> NavState | None:
        """The shared navigation filter's state (uncorrected); None once no member shares it."""
        return self.nav_filter.nav if self._shared else None

    def sharing(self, est: FlightEstimator) -> bool:
        """Whether ``est`` flies on the shared navigation filter now."""
        return id(est) in self._ids

    def _leave(self, est: FlightEstimator) -> None:
        """``est`` goes on alone, from the shared filter as it stands (before this frame's step)."""
        nf = copy.deepcopy(self.nav_filter, {id(self.nav_filter.params): est.params})
        # the copy flies on the member's own state, which equals the shared one but for its
        # book filter's corrections (just undone by prepare) and what only it sets
        healthy = nf.nav.healthy
        nf.nav = est.nav
        est.nav.healthy = healthy
        est.nav_filter = nf
        est.sample_hold = copy.deepcopy(self.sample_hold)   # (with this frame's events, its own now)
        self._shared = [e for e in self._shared if e is not est]
        self._ids.discard(id(est))

    def step(self, m: Measurements, inputs) -> list[NavState]:
        """One sensor frame for every member: their states, in order."""
        front = set()                            # the members that shared at this frame's start
        shared = self._shared
        if shared:
            for est in shared:
                est.begin(m, inputs)
            raw = self.sample_hold.frame(m)
            frames = {}
            for est in list(shared):
                mn = est.prepare(raw)
                if est.held or (mn is not raw and mn != raw):
                    self._leave(est)
                    est.nav_filter.held = est.held
                    est.nav_filter.step(mn, raw)
                    est.conclude(mn, raw, inputs)
                else:
                    frames[id(est)] = mn
            if self._shared:
                self.nav_filter.held = set()
                self.nav_filter.step(raw, raw)
                state = self.nav_filter.nav.__dict__
                for est in self._shared:
                    est.nav.__dict__.update(state)
                    est.conclude(frames[id(est)], raw, inputs)
            front.update(id(est) for est in shared)
        for est in self.members:
            if id(est) not in front:
                est.step(m, inputs)
        return [est.nav for est in self.members]

    def finish(self) -> None:
        """Every member's slow steps of the last frame (:meth:`FlightEstimator.finish`)."""
        slow = self.nav_filter.finish() if self._shared else False
        for est in self.members:
            if self.sharing(est):
                est.finish_book(slow)
            else:
                est.finish()

    def take_events(self) -> list[list[tuple[int, str]]]:
        """Every member's events since the last call (:meth:`FlightEstimator.take_events`)."""
        nav_events = []
        if self._shared:
            nav_events, self.nav_filter.events = self.nav_filter.events, []
        held = []
        if self.sample_hold is not None:
            held, self.sample_hold.events = self.sample_hold.events, []
        return [est.take_events((list(held), list(nav_events))) if self.sharing(est) else est.take_events()
                for est in self.members]

    def set_home(self, home) -> None:
        """A home given from outside, for every member (:meth:`FlightEstimator.set_home`)."""
        for est in self.members:
            est.set_home(home)
        if self._shared:
            self.nav_filter.nav.home = None if home is None else tuple(home)
