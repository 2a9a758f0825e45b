"""zagi-sitl: the simulated Zagi world (Ch. 2 dynamics, Ch. 3 sensors, wind, faults).

The world flies the airframe model of :mod:`zagi_airframe` as the truth. Importable core (no
I/O): :class:`World`, :func:`load_sensor_config`. The MAVLink shell is :mod:`sitl.server` (with
:mod:`sitl.hil_link` and :mod:`sitl.world_link`) and the command line :mod:`sitl.cli`.

For a process that steps the world itself (the batch engine of :mod:`groundstation.batch`), the
shell's own pieces without their sockets: :func:`sensor_fields` (the messages of one HIL frame),
:func:`apply_inject_failure` (MAV_CMD_INJECT_FAILURE's parameters applied) and
:func:`set_sim_param` (SIM_WIND_*). The fault vocabulary (:func:`make_fault`, :class:`FaultTable`)
also breaks a recorded sensor stream (``zagi-gcs replay --inject``).
"""

from .faults import FaultError, FaultTable, make_fault
from .sensors import list_presets, load_sensor_config
from .world import World

__all__ = ["FaultError", "FaultTable", "World", "apply_inject_failure", "list_presets", "load_sensor_config",
           "make_fault", "sensor_fields", "set_sim_param"]


def __getattr__(name):
    # the shell's modules load on first use: a tool that only needs the world does not import them
    if name == "sensor_fields":
        from .hil_link import sensor_fields
        return sensor_fields
    if name in ("apply_inject_failure", "set_sim_param"):
        from . import world_link
        return getattr(world_link, name)
    raise AttributeError(f"module 'sitl' has no attribute {name!r}")
