"""zagi-sitl: the simulated Zagi world (Ch. 2 dynamics, Ch. 3 sensors, wind, faults).

Importable core (no I/O): :class:`World`, :func:`trim`, :func:`linearize`,
:func:`load_airframe`, :func:`load_sensor_config`. The MAVLink shell is :mod:`sitl.hil_link`
and the command line :mod:`sitl.cli`.
"""

from .airframe import Airframe, list_airframes, load_airframe
from .linearize import Linearization, linearize
from .sensors import list_presets, load_sensor_config
from .trim import Trim, TrimError, trim
from .world import World

__all__ = ["Airframe", "Linearization", "Trim", "TrimError", "World", "linearize",
           "list_airframes", "list_presets", "load_airframe", "load_sensor_config", "trim"]
