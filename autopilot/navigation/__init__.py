"""Navigation: what the autopilot knows, from its sensors only.

:class:`Measurements` is one sensor frame as the HIL link delivers it; an estimator turns a
stream of them into :class:`NavState`. ``make_estimator(params)`` picks the estimator the
``EST_TYPE`` parameter names (see :mod:`autopilot.navigation.estimator`).
"""

from .estimator import NavEstimator, make_estimator
from .state import Measurements, NavState

__all__ = ["Measurements", "NavEstimator", "NavState", "make_estimator"]
