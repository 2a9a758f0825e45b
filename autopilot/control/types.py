"""What a controller family takes and gives: :class:`Command`, :class:`Surfaces`, and the
:class:`ControllerFamily` protocol every family implements."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Protocol

__all__ = ["Command", "ControllerFamily", "Surfaces"]

_F4 = struct.Struct("<4f")


@dataclass
class Command:
    """What guidance asks of the controllers."""
    h: float = 100.0          # height above home, m
    airspeed: float = 10.0    # m/s
    chi: float = 0.0          # course, rad
    phi: float | None = None  # direct roll command (rad), overrides the course loop when set
    theta: float | None = None  # direct pitch command (rad), overrides the altitude loop
    throttle: float | None = None  # direct throttle (0..1), overrides the speed loop
    #: no elevator authority of its own (an elevon failed and the other flies the roll:
    #: control.mixer.allocate): the PID family's throttle then flies the total energy -- the
    #: height as well as the speed -- since with the elevator fixed the pitch trims itself
    elevator_lost: bool = False
    #: limits scaled to the authority a named fault has left (autopilot.guidance.reactions); None:
    #: the parameters' (NAV_BANK_LIM, PID_THETA_LIM)
    bank_limit: float | None = None
    pitch_limit: float | None = None
    #: an actuator is named failed (autopilot.guidance.reactions): the aircraft may fly straight
    #: only banked -- a surface stuck hard over is flown in a steady slip (control.mixer.
    #: allocate_elevon) -- so the PID family's course loop integrates its error (PID_PSI_I)
    course_trim: bool = False
    #: the bank straight flight needs in that slip, where the model gives it (a rudder stuck
    #: away: control.mixer.slip_bank), rad; the course loop's turns are about it
    bank_trim: float = 0.0


@dataclass
class Surfaces:
    """The book's inputs (Eq. 4.31): elevator, throttle, aileron, rudder (rad, 0..1, rad, rad)."""
    elevator: float = 0.0
    throttle: float = 0.0
    aileron: float = 0.0
    rudder: float = 0.0

    def as_tuple(self):
        return self.elevator, self.throttle, self.aileron, self.rudder

    def as_float32(self) -> tuple:
        """:meth:`as_tuple` rounded to float32."""
        return _F4.unpack(_F4.pack(self.elevator, self.throttle, self.aileron, self.rudder))


class ControllerFamily(Protocol):
    """Interface of a controller family (see :mod:`autopilot.control.pid`).

    Built as ``Family(params, model)``: ``model`` is the autopilot's airframe model
    (:class:`zagi_airframe.Airframe`), which model-based families (LQR, LQG) design on.
    ``phi_ref`` and ``theta_ref`` are the attitude the family asked for at its last step
    (NaN where it has no such loop), for NAV_CONTROLLER_OUTPUT and the flight record.
    """

    name: str
    phi_ref: float
    theta_ref: float

    def engage(self, nav, last: Surfaces | None) -> None:
        """Take over from outputs ``last`` without a jump (None: start fresh at trim)."""

    def step(self, nav, cmd: Command, dt: float, m=None) -> Surfaces:
        """One control step of ``dt`` seconds on the estimate ``nav``; ``m`` is the sensor
        frame of this step (:class:`autopilot.navigation.Measurements`), which families that
        feed back the raw measurements (LQR, Ch. 10) read."""
