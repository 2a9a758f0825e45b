"""zagi-autopilot: estimation, guidance, control and mode logic for the Zagi, behind MAVLink.

The flight code (:mod:`autopilot.core` and the packages :mod:`~autopilot.navigation`,
:mod:`~autopilot.guidance`, :mod:`~autopilot.control`) is plain Python on floats with no
sockets, threads or clocks; :mod:`autopilot.server` and :mod:`autopilot.services` are the
MAVLink shell around it. It knows its airframe through :mod:`zagi_airframe` (``--model``), never
through the simulator.

Public entry points for other packages: the parameter table (:func:`load_param_table`,
:class:`ParamStore`, :class:`ParamError`), :func:`warm_up_kernels` (load or compile the compiled
kernels before a stack starts) and the ``zagi-autopilot`` command (:mod:`autopilot.cli`).
"""

from .params import ParamError, ParamStore
from .params import load_table as load_param_table

__all__ = ["ParamError", "ParamStore", "kernels_cached", "load_param_table", "warm_up_kernels"]


def warm_up_kernels(model=None, part: int | None = None) -> None:
    """Load (or, the first time on a machine, compile) every compiled kernel of the flight code:
    the estimation library's (:func:`autopilot.estimation.kernels.warm_up`) and, with the
    airframe ``model``, the book filter's model Jacobians. ``part`` 0 or 1: only that half, for
    two processes compiling at once (the book filter's kernels are in half 1)."""
    from .estimation.kernels import warm_up
    warm_up(model, part)
    if model is not None and part != 0:
        from .navigation.book_filter import warm_up as warm_up_book_filter
        warm_up_book_filter(model)


def kernels_cached() -> bool:
    """Whether numba's cache holds the estimation kernels (the first run on a machine finds none)."""
    from zagi_airframe import jit
    from .estimation import kernels
    return jit.cached(kernels.warm_up)
