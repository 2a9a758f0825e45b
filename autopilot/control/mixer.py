"""From the book's inputs to the HIL_ACTUATOR_CONTROLS channels (contract/channels.py), and the
allocation around the actuators the estimator holds failed."""

from __future__ import annotations

from contract.channels import mix

from .types import Surfaces
from .blocks import clamp

__all__ = ["ETA_AMPLIFY", "allocate", "allocate_elevon", "to_channels"]

#: below this estimated effectiveness a failed elevon's command is not amplified (1 / eta): it is
#: as good as stuck, and a gain past 1 / ETA_AMPLIFY amplifies the estimate's error more than it helps
ETA_AMPLIFY = 0.2


def allocate(s: Surfaces, actuators, limit: float) -> Surfaces:
    """The surfaces to command around the failed actuators (ours; the book's controllers assume
    every one works): ``actuators`` maps a name the RAKF-bank gives (:data:`autopilot.navigation.
    book_filter.ACTUATORS`) to its estimate ``(eta, offset)`` -- it moves ``eta * command +
    offset`` -- or is a single ``(name, eta, offset)`` elevon, or None.

    - "both elevons" (a fault common to the two: their supply, the elevator column of Ch. 6):
      elevator and aileron divided by the effectiveness while it is at least :data:`ETA_AMPLIFY`
      (the loops' gains as designed); a common offset is a trim, which the pitch loop's
      integrator takes (taking it off as well made it twice: the model-mismatch flight's 16 deg of
      "offset" -- the other model's trim -- put the aircraft into a dive);
    - "rudder": its command likewise;
    - "left elevon" / "right elevon": :func:`allocate_elevon`, roll first.
    """
    if actuators is None:
        return s
    if isinstance(actuators, tuple):
        return allocate_elevon(s, actuators, limit)
    both = actuators.get("both elevons")
    if both is not None:
        eta = min(1.0, both[0])
        gain = 1.0 / eta if eta >= ETA_AMPLIFY else 1.0
        s = Surfaces(clamp(s.elevator * gain, -limit, limit), s.throttle, clamp(s.aileron * gain, -limit, limit),
                     s.rudder)
    rudder = actuators.get("rudder")
    if rudder is not None:
        eta = min(1.0, rudder[0])
        gain = 1.0 / eta if eta >= ETA_AMPLIFY else 1.0
        s = Surfaces(s.elevator, s.throttle, s.aileron, clamp(s.rudder * gain, -limit, limit))
    for name in ("left elevon", "right elevon"):
        if name in actuators:
            s = allocate_elevon(s, (name, *actuators[name]), limit)
            break
    return s


def allocate_elevon(s: Surfaces, failed: tuple, limit: float) -> Surfaces:
    """The elevator and aileron to command when one elevon has failed: ``failed`` is ``(name,
    eta, offset)`` -- "left elevon" or "right elevon", the RAKF-bank's estimate that it moves
    ``eta * command + offset`` (rad).

    The failed elevon is asked for what the normal mix (left = delta_e + delta_a, right =
    delta_e - delta_a) wants of it, divided by its effectiveness while that is at least
    :data:`ETA_AMPLIFY`, within +-``limit`` (rad); the healthy one then gives the *roll* exactly
    from where the failed one will be, and the pitch gets what is left. Roll first: a flying wing
    is statically stable in pitch, and with the normal mix a stuck elevon let the pitch loop's
    demand roll the aircraft into a spiral it could not leave (``scenarios/
    rakf_right_elevon_stuck`` flown with the normal mix). A healthy estimate (eta 1, offset 0) gives the
    normal mix back."""
    name, eta, offset = failed
    sign = 1.0 if name == "left elevon" else -1.0          # left = de + da, right = de - da
    de, da = s.elevator, s.aileron
    wanted = de + sign * da
    cmd = clamp((wanted - offset) / eta if eta >= ETA_AMPLIFY else wanted, -limit, limit)
    other = clamp(eta * cmd + offset - 2.0 * sign * da, -limit, limit)
    left, right = (cmd, other) if sign > 0 else (other, cmd)
    return Surfaces(0.5 * (left + right), s.throttle, 0.5 * (left - right), s.rudder)


def to_channels(s: Surfaces, max_deflection: float) -> list[float]:
    """[left elevon, right elevon, rudder, throttle]; each elevon saturated at +-1."""
    left, right = mix(s.elevator / max_deflection, s.aileron / max_deflection)
    return [clamp(left, -1.0, 1.0), clamp(right, -1.0, 1.0),
            clamp(s.rudder / max_deflection, -1.0, 1.0), clamp(s.throttle, 0.0, 1.0)]
