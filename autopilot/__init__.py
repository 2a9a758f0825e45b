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

from .estimation.kernels import warm_up as warm_up_kernels
from .params import ParamError, ParamStore
from .params import load_table as load_param_table

__all__ = ["ParamError", "ParamStore", "load_param_table", "warm_up_kernels"]
