"""The lab bench: the SITL world and the autopilot's flight core in one process, without sockets.

For analysis scripts (step responses, controller comparisons, parameter sweeps) and tests of the
flight code: the sensor frames go through the same MAVLink messages the HIL link carries
(:func:`sitl.hil_link.sensor_messages` -> :func:`autopilot.hil_decode.measurements_from_messages`),
only not through a socket. Everything is seeded and runs on simulation time.
"""

from __future__ import annotations

from autopilot.core import FlightCore
from autopilot.hil_decode import measurements_from_messages
from autopilot.params import ParamStore
from contract.dialect import new_mavlink
from sitl.hil_link import sensor_messages
from sitl.world import World


class Bench:
    """A World and a FlightCore wired back to back. ``step()`` is one 100 Hz frame.

    ``model`` is the autopilot's airframe model (default: the one the world flies, as a stack
    started without ``--model``); ``world_options`` go to :class:`sitl.World`.
    """

    def __init__(self, params: dict | None = None, model=None, **world_options):
        self.world = World(**world_options)
        self.params = ParamStore()
        for k, v in (params or {}).items():
            self.params.set(k, v)
        self.core = FlightCore(self.params, home=self.world.home, model=model or self.world.af)
        self._mav = new_mavlink(1, 200)
        self.slow = False                # whether the last frame had a slow step (FlightCore.finish)

    def step(self, controls=None):
        """One frame: sensors -> core (or the given HIL channels) -> world."""
        frame = self.world.sample()
        meas, _, _, _ = measurements_from_messages(sensor_messages(self._mav, frame))
        channels = self.core.step(meas)
        self.slow = self.core.finish()   # as the autopilot's server does, after its reply
        if controls is not None:
            channels = controls
        self.world.set_controls(channels, self.core.armed)
        self.world.step()
        return channels

    def run(self, seconds: float, every=None):
        """Run ``seconds`` of simulation time; ``every(bench)`` after each frame."""
        end = self.world.t + seconds
        while self.world.t < end - 1e-9:
            self.step()
            if every is not None:
                every(self)
