"""From the book's inputs to the HIL_ACTUATOR_CONTROLS channels (contract/channels.py), and the
allocation around the actuators the estimator holds failed."""

from __future__ import annotations

import math
from typing import NamedTuple

from contract.channels import mix

from .types import Surfaces
from .blocks import clamp

__all__ = ["ETA_AMPLIFY", "LateralTrim", "allocate", "allocate_elevon", "lateral_trim", "slip_bank", "to_channels"]

#: below this estimated effectiveness a failed elevon's command is not amplified (1 / eta): it is
#: as good as stuck, and a gain past 1 / ETA_AMPLIFY amplifies the estimate's error more than it helps
ETA_AMPLIFY = 0.2


class LateralTrim(NamedTuple):
    """How aileron and rudder trim each other in steady straight flight (:func:`lateral_trim`)."""
    dr_per_da: float        # the rudder that balances a change of aileron
    da_per_dr: float        # the aileron that balances a change of rudder


def lateral_trim(af) -> LateralTrim | None:
    """How aileron and rudder trim each other on airframe model ``af`` (ours): in steady
    straight flight (p = q = r = 0) the rolling and yawing moments of Eq. 2.24 vanish, and with
    the coefficients of Table 2.2 their aerodynamic parts balance,

        Cl_beta beta + Cl_da da + Cl_dr dr = 0,   Cn_beta beta + Cn_da da + Cn_dr dr = 0,

    and eliminating the sideslip, A da + R dr = 0 with A = Cl_da Cn_beta - Cn_da Cl_beta and
    R = Cl_dr Cn_beta - Cn_dr Cl_beta. An aileron the aircraft cannot take back (a stuck elevon's
    share) is balanced by dr = -(A / R) da, and a rudder stuck away from its command by
    da = -(R / A) dr -- each partly by the moment itself and partly by the sideslip it flies at.
    On the book's Zagi -A / R = -1.21: a stuck elevon's 0.3 rad of aileron takes 0.36 rad of
    rudder, which the nonlinear model's trim confirms. None without a rudder or without its
    authority (the zagi-e1 model: ``has_rudder`` false)."""
    if not af.has_rudder:
        return None
    a = af.Cl_da * af.Cn_beta - af.Cn_da * af.Cl_beta
    r = af.Cl_dr * af.Cn_beta - af.Cn_dr * af.Cl_beta
    if abs(r) < 1e-3 * max(abs(a), 1e-9) or abs(a) < 1e-3 * abs(r):
        return None
    return LateralTrim(-a / r, -r / a)


def slip_bank(af, rudder: float, airspeed: float) -> float:
    """The bank (rad) straight level flight needs with the rudder held ``rudder`` rad away from
    its trim and the aileron balancing it (ours, as :func:`lateral_trim`): the sideslip and
    aileron from the steady rolling and yawing moments of Eq. 2.24,

        Cl_beta beta + Cl_da da = -Cl_dr dr,   Cn_beta beta + Cn_da da = -Cn_dr dr,

    and the side force they leave (Table 2.2's CY_beta, CY_da, CY_dr) held by the weight's
    component, m g sin(phi) = -q S CY. On the book's Zagi a rudder hard over at 0.45 rad flies
    straight at 20 deg of bank at 12 m/s (the nonlinear model's trim: 20.1 deg). 0 without a
    rudder on the model."""
    if not af.has_rudder or airspeed <= 0.0:
        return 0.0
    det = af.Cl_beta * af.Cn_da - af.Cl_da * af.Cn_beta
    if abs(det) < 1e-9:
        return 0.0
    beta = (-af.Cl_dr * af.Cn_da + af.Cn_dr * af.Cl_da) * rudder / det
    da = (-af.Cn_dr * af.Cl_beta + af.Cl_dr * af.Cn_beta) * rudder / det
    cy = af.CY_beta * beta + af.CY_da * da + af.CY_dr * rudder
    side = -0.5 * af.rho * airspeed ** 2 * af.S * cy / (af.mass * af.g)
    return math.asin(max(-1.0, min(1.0, side)))


def allocate(s: Surfaces, actuators, limit: float, lateral: LateralTrim | None = None) -> Surfaces:
    """The surfaces to command around the failed actuators (ours; the book's controllers assume
    every one works): ``actuators`` maps a name the RAKF-bank gives (:data:`autopilot.navigation.
    book_filter.ACTUATORS`) to its estimate ``(eta, offset)`` -- it moves ``eta * command +
    offset`` -- or is a single ``(name, eta, offset)`` elevon, or None. ``lateral`` is the
    airframe's :func:`lateral_trim` (None: the rudder is not used to balance the roll).

    - "both elevons" (a fault common to the two: their supply, the elevator column of Ch. 6):
      elevator and aileron divided by the effectiveness while it is at least :data:`ETA_AMPLIFY`
      (the loops' gains as designed); a common offset is a trim, which the pitch loop's
      integrator takes (taking it off as well made it twice: the model-mismatch flight's 16 deg of
      "offset" -- the other model's trim -- put the aircraft into a dive);
    - "rudder": its command likewise, and the roll the rudder puts in where it is not where it
      was asked to be (stuck, hard over) balanced by the aileron (``lateral.da_per_dr``), roll
      first where the elevons cannot give both elevator and aileron;
    - "left elevon" / "right elevon": :func:`allocate_elevon`, with the rudder when it works.
    """
    if actuators is None:
        return s
    if isinstance(actuators, tuple):
        return allocate_elevon(s, actuators, limit, lateral)
    both = actuators.get("both elevons")
    if both is not None:
        eta = min(1.0, both[0])
        gain = 1.0 / eta if eta >= ETA_AMPLIFY else 1.0
        s = Surfaces(clamp(s.elevator * gain, -limit, limit), s.throttle, clamp(s.aileron * gain, -limit, limit),
                     s.rudder)
    rudder = actuators.get("rudder")
    if rudder is not None:
        eta, offset = min(1.0, rudder[0]), rudder[1]
        gain = 1.0 / eta if eta >= ETA_AMPLIFY else 1.0
        dr = clamp(s.rudder * gain, -limit, limit)
        da = s.aileron
        if lateral is not None:
            # where the rudder will be, against where it was asked to be: its roll is the aileron's
            da = clamp(da + lateral.da_per_dr * (eta * dr + offset - s.rudder), -limit, limit)
        # roll first where the elevons cannot give both: the aileron holds the balance, and the
        # pitch loop's elevator gets the travel left (a nose that drops gains speed, whose trim
        # needs less elevator; a roll lost to the elevons' clamp rolled the aircraft over)
        room = max(0.0, limit - abs(da))
        s = Surfaces(clamp(s.elevator, -room, room), s.throttle, da, dr)
    for name in ("left elevon", "right elevon"):
        if name in actuators:
            s = allocate_elevon(s, (name, *actuators[name]), limit, None if rudder is not None else lateral)
            break
    return s


def allocate_elevon(s: Surfaces, failed: tuple, limit: float, lateral: LateralTrim | None = None) -> Surfaces:
    """The elevator, aileron and rudder to command when one elevon has failed: ``failed`` is
    ``(name, eta, offset)`` -- "left elevon" or "right elevon", the RAKF-bank's estimate that it
    moves ``eta * command + offset`` (rad).

    The failed elevon is asked for what the normal mix (left = delta_e + delta_a, right =
    delta_e - delta_a) wants of it, divided by its effectiveness while that is at least
    :data:`ETA_AMPLIFY`, within +-``limit`` (rad).

    - With a working rudder (``lateral``, :func:`lateral_trim`): pitch first. The healthy elevon
      gives the elevator exactly from where the failed one will be; the roll that leaves over is
      the rudder's (``lateral.dr_per_da``), and what the rudder cannot reach within ``limit`` goes
      back to the healthy elevon. A surface stuck hard over is flown this way in a steady slip --
      the nonlinear model's trim with the stuck surface fixed has one (it needs all three).
    - Without: roll first. The healthy elevon gives the *roll* exactly, and the pitch gets what is
      left: a flying wing is statically stable in pitch, and with the normal mix a stuck elevon
      let the pitch loop's demand roll the aircraft into a spiral it could not leave
      (``scenarios/rakf_right_elevon_stuck`` flown with the normal mix).

    A healthy estimate (eta 1, offset 0) gives the normal mix back."""
    name, eta, offset = failed
    sign = 1.0 if name == "left elevon" else -1.0          # left = de + da, right = de - da
    de, da, dr = s.elevator, s.aileron, s.rudder
    wanted = de + sign * da
    cmd = clamp((wanted - offset) / eta if eta >= ETA_AMPLIFY else wanted, -limit, limit)
    moved = eta * cmd + offset                              # where the failed elevon will be
    if lateral is None:
        other = clamp(moved - 2.0 * sign * da, -limit, limit)
    else:
        other = clamp(2.0 * de - moved, -limit, limit)
        excess = 0.5 * sign * (moved - other) - da          # the aileron the pair makes beyond the wanted
        need = dr + lateral.dr_per_da * excess
        dr = clamp(need, -limit, limit)
        if dr != need:                                      # the rest of the roll: the healthy elevon's
            other = clamp(other + 2.0 * sign * (need - dr) / lateral.dr_per_da, -limit, limit)
    left, right = (cmd, other) if sign > 0 else (other, cmd)
    return Surfaces(0.5 * (left + right), s.throttle, 0.5 * (left - right), dr)


def to_channels(s: Surfaces, max_deflection: float) -> list[float]:
    """[left elevon, right elevon, rudder, throttle]; each elevon saturated at +-1."""
    left, right = mix(s.elevator / max_deflection, s.aileron / max_deflection)
    return [clamp(left, -1.0, 1.0), clamp(right, -1.0, 1.0),
            clamp(s.rudder / max_deflection, -1.0, 1.0), clamp(s.throttle, 0.0, 1.0)]
