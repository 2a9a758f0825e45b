"""zagi-autopilot: estimation, guidance, control and mode logic for the Zagi, behind MAVLink.

The flight code (:mod:`autopilot.core` and the packages :mod:`~autopilot.navigation`,
:mod:`~autopilot.guidance`, :mod:`~autopilot.control`) is plain Python on floats with no
sockets, threads or clocks; :mod:`autopilot.server` and :mod:`autopilot.services` are the
MAVLink shell around it. It knows its airframe through :mod:`zagi_airframe` (``--model``), never
through the simulator.

Public entry points for other packages: the parameter table (:func:`load_param_table`,
:class:`ParamStore`, :class:`ParamError`), :func:`warm_up_kernels` (load or compile the compiled
kernels before a stack starts) and the ``zagi-autopilot`` command (:mod:`autopilot.cli`). For a
process that flies the core itself (the batch engine of :mod:`groundstation.batch`): the core
(:class:`FlightCore`), the shell's pieces without their sockets -- :func:`measurements_from_messages`
(a HIL frame read), :class:`RunLog` (events.csv and flight.ulg), the services that answer commands
and parameters (:class:`CommandService`, :class:`ParamService`) and :func:`item_from_message`
(a mission item as the mission protocol reads it). For a replay of a recorded flight
(:mod:`groundstation.replay`): :func:`make_estimator` (the flight estimator alone),
:class:`EstimatorGroup` (several on one stream), :class:`Measurements` (a sensor frame) and :class:`EstimateRecord` (the estimator's topics of the
flight record).
"""

from .params import ParamError, ParamStore
from .params import load_table as load_param_table

__all__ = ["CommandService", "EstimateRecord", "EstimatorGroup", "FlightCore", "Measurements", "ParamError", "ParamService",
           "ParamStore", "RunLog", "item_from_message", "make_estimator", "kernels_cached", "load_param_table", "measurements_from_messages",
           "warm_up_kernels"]

_LAZY = {"FlightCore": ".core", "RunLog": ".logs", "measurements_from_messages": ".hil_decode",
         "EstimateRecord": ".logs", "make_estimator": ".navigation.estimator",
         "EstimatorGroup": ".navigation.group", "Measurements": ".navigation.state",
         "CommandService": ".services.command", "ParamService": ".services.params",
         "item_from_message": ".services.mission"}


def __getattr__(name):
    # the flight code loads on first use: a ground station that reads the parameter table does not
    # import numpy's filters
    if name in _LAZY:
        import importlib
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module 'autopilot' has no attribute {name!r}")


def warm_up_kernels(model=None, part: int | None = None) -> None:
    """Load (or, the first time on a machine, compile) every compiled kernel of the flight code:
    the estimation library's (:func:`autopilot.estimation.warm_up`) and, with the
    airframe ``model``, the book filter's model Jacobians. ``part`` 0 or 1: only that half, for
    two processes compiling at once (the book filter's kernels are in half 1)."""
    from .estimation import warm_up
    warm_up(model, part)
    if model is not None and part != 0:
        from .navigation.book_filter import warm_up as warm_up_book_filter
        warm_up_book_filter(model)


def kernels_cached() -> bool:
    """Whether numba's cache holds the estimation kernels (the first run on a machine finds none)."""
    from zagi_airframe import jit
    from .estimation import kernels
    return jit.cached(kernels.innovate)
