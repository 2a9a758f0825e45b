"""Navigation: the estimators that fly -- what the autopilot knows, from its sensors only.

(The filters themselves, as a library without flight concerns, are :mod:`autopilot.estimation`.)

:class:`Measurements` is one sensor frame as the HIL link delivers it; the
:class:`FlightEstimator` turns a stream of them into :class:`NavState` and reports on itself in
:class:`EstimatorStatus`. It is the navigation filter (:mod:`.nav_filter`, always running)
composed with the book filter ``EST_TYPE`` selects (:mod:`.book_filter`). An
:class:`EstimatorGroup` runs several on one recorded stream (a replay), sharing what they share.
"""

from .estimator import EST_NAV_ONLY, EstimatorStatus, FlightEstimator, estimator_kinds, make_estimator
from .group import EstimatorGroup
from .state import Measurements, NavState

__all__ = ["EST_NAV_ONLY", "EstimatorGroup", "EstimatorStatus", "FlightEstimator", "Measurements", "NavState",
           "estimator_kinds", "make_estimator"]
