"""Sensor and actuator faults of the simulated world (§3.12, Eqs. 3.20-3.22; Chs. 5-7).

Faults live only here, in the SITL: the autopilot sees their effect in the sensor stream and
the aircraft's motion, never the faults themselves. A :class:`Fault` names a unit (see
:class:`contract.faults.Unit`), an instance (1-based), an axis (0 = all), a :class:`Kind`, a
magnitude in SI units, and a window [start, start + duration) of simulation time.

Sensor faults act on a reading ``y = x + b + v`` (truth, slow bias, noise) per axis:

=================  =====================================================  ==============
kind               reading                                                book
=================  =====================================================  ==============
bias               ``y + m``                                              Eq. 3.20 bias, Chs. 5-7
drift              ``y + m (t - tF)``                                     Eq. 3.20 drift
loss_of_accuracy   ``y + b(t)``, ``b ~ U(-m, m)``                          Eq. 3.20
freeze             ``y(tF)``                                              Eq. 3.20 freezing
calibration        ``m y``                                                Eq. 3.20, 3.21
noise_increment    ``x + b + m v``                                        Eq. 3.22
zero               ``0``                                                  Ch. 5 zero output
spike              ``y + m`` for one sample (every ``period`` s if > 0)   Ch. 5 abnormal
dropout            no data                                                --
intermittent       no data with probability ``m`` per sample              --
=================  =====================================================  ==============

Actuator faults: ``loss_of_effectiveness`` scales a surface's deflection (or the thrust) by
``m`` (Ch. 6); ``stuck`` holds a surface where it was (or at ``m`` rad if given); ``motor_off``
removes thrust.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from contract.faults import (ACTUATOR_KINDS, ACTUATOR_UNITS, AXES, AXIS_NAMES, DEFAULT_MAGNITUDE, INSTANCES,
                             MAGNITUDE_UNITS, SENSOR_KINDS, SENSOR_RANGE, Kind, Unit, kind_from_name,
                             magnitude_text, unit_from_name)


class FaultError(ValueError):
    """A fault that cannot be applied; the message says why."""


@dataclass
class Fault:
    unit: Unit
    instance: int                 # 1-based
    kind: Kind
    magnitude: float
    axis: int = 0                 # 0 = all axes
    start: float = 0.0            # s, simulation time
    duration: float = math.inf    # s
    period: float = 0.0           # s, spikes only: repeat interval (0 = once)
    stuck_value: float = math.nan  # rad, stuck surface: NaN = where it is at start
    # runtime state
    frozen: dict = field(default_factory=dict, repr=False)
    last_spike: float = field(default=-math.inf, repr=False)

    @property
    def end(self) -> float:
        return self.start + self.duration

    def active(self, t: float) -> bool:
        return self.start <= t < self.end

    def describe(self) -> str:
        axis = "" if self.axis == 0 else f" axis {self.axis}"
        window = "" if math.isinf(self.duration) else f" for {self.duration:g} s"
        return (f"{self.unit.name.lower()}{self.instance}{axis} {self.kind.name.lower()}"
                f"{magnitude_text(self.unit, self.kind, self.magnitude)} from t={self.start:g} s{window}")


def default_magnitude(unit: Unit, kind: Kind) -> float:
    d = DEFAULT_MAGNITUDE.get(kind)
    if d is None:
        return math.nan if kind == Kind.STUCK else 0.0
    return float(d[unit]) if isinstance(d, dict) else float(d)


def make_fault(unit, instance: int, kind, magnitude: float | None = None, axis=0,
               start: float = 0.0, duration: float = math.inf, period: float = 0.0) -> list[Fault]:
    """Validate and build faults; ``instance`` 0 means every instance of the unit.

    Raises :class:`FaultError` with the reason when anything is out of range.
    """
    try:
        unit = unit if isinstance(unit, Unit) else unit_from_name(unit)
        kind = kind if isinstance(kind, Kind) else kind_from_name(kind)
    except ValueError as exc:
        raise FaultError(str(exc)) from None
    if isinstance(axis, str):
        if axis.lower() not in AXIS_NAMES:
            raise FaultError(f"unknown axis {axis!r}; choose from {', '.join(AXIS_NAMES)}")
        axis = AXIS_NAMES[axis.lower()]
    axis = int(axis)
    n_inst = INSTANCES[unit]
    if not 0 <= int(instance) <= n_inst:
        raise FaultError(f"{unit.name.lower()} has instances 1..{n_inst} (0 = all), not {instance}")
    if not 0 <= axis <= AXES[unit]:
        raise FaultError(f"{unit.name.lower()} has axes 1..{AXES[unit]} (0 = all), not {axis}")
    if unit in ACTUATOR_UNITS:
        if kind not in ACTUATOR_KINDS[unit]:
            raise FaultError(f"{unit.name.lower()} takes {', '.join(k.name.lower() for k in ACTUATOR_KINDS[unit])}, "
                             f"not {kind.name.lower()}")
    elif kind not in SENSOR_KINDS:
        raise FaultError(f"{kind.name.lower()} is an actuator fault; {unit.name.lower()} is a sensor")
    if magnitude is None or (isinstance(magnitude, float) and math.isnan(magnitude)) or (
            magnitude == 0 and kind not in (Kind.LOSS_OF_EFFECTIVENESS, Kind.STUCK)):
        magnitude = default_magnitude(unit, kind)
    magnitude = float(magnitude)
    if kind == Kind.STUCK and math.isnan(magnitude):
        stuck = math.nan
    elif not math.isfinite(magnitude):
        raise FaultError(f"magnitude must be finite, got {magnitude}")
    else:
        stuck = magnitude if kind == Kind.STUCK else math.nan
    limits = {Kind.CALIBRATION: (1e-3, 10.0), Kind.NOISE_INCREMENT: (1.0, 1e4),
              Kind.INTERMITTENT: (1e-3, 1.0), Kind.LOSS_OF_EFFECTIVENESS: (0.0, 1.0)}
    if kind in limits and not limits[kind][0] <= magnitude <= limits[kind][1]:
        lo, hi = limits[kind]
        raise FaultError(f"{kind.name.lower()} magnitude must be in {lo:g}..{hi:g}, got {magnitude:g}")
    if kind == Kind.STUCK and not math.isnan(stuck) and abs(stuck) > 1.0:
        raise FaultError(f"stuck position {stuck:g} rad is beyond +-1 rad")
    if kind in (Kind.BIAS, Kind.SPIKE, Kind.LOSS_OF_ACCURACY, Kind.DRIFT) and unit in SENSOR_RANGE:
        rng, what = SENSOR_RANGE[unit], MAGNITUDE_UNITS[unit] + ("/s" if kind == Kind.DRIFT else "")
        if abs(magnitude) > rng:
            raise FaultError(f"{kind.name.lower()} {magnitude:g} {what} is beyond what a {unit.name.lower()} "
                             f"can output (+-{rng:g} {what})")
    for name, v in (("start", start), ("duration", duration), ("period", period)):
        v = float(v)
        if math.isnan(v) or v < 0 or (name != "duration" and math.isinf(v)):
            raise FaultError(f"{name} must be >= 0 s and finite, got {v}")
    if float(duration) == 0.0:
        duration = math.inf
    instances = range(1, n_inst + 1) if int(instance) == 0 else (int(instance),)
    return [Fault(unit, i, kind, magnitude, axis, float(start), float(duration), float(period), stuck)
            for i in instances]


class FaultTable:
    """The active faults of the world; sensors and actuators ask it what to do."""

    def __init__(self, rng: np.random.Generator | None = None):
        self.faults: list[Fault] = []
        self._rng = rng if rng is not None else np.random.default_rng(12345)
        self.version = 0          # bumped on every change, so the fault list can be re-sent

    def add(self, faults: list[Fault]) -> None:
        """Add faults (already validated); a fault of the same unit/instance/axis/kind replaces the old."""
        for f in faults:
            self.faults = [g for g in self.faults
                           if not (g.unit == f.unit and g.instance == f.instance and g.axis == f.axis
                                   and g.kind == f.kind)]
            self.faults.append(f)
        self.version += 1

    def clear(self, unit: Unit | None = None, instances=None) -> int:
        """Remove faults of ``unit`` (all units if None) and ``instances`` (all if None)."""
        keep = [f for f in self.faults if not ((unit is None or f.unit == unit) and
                                               (instances is None or f.instance in instances))]
        removed = len(self.faults) - len(keep)
        self.faults = keep
        self.version += 1
        return removed

    def expire(self, t: float) -> list[Fault]:
        """Drop faults whose window has ended; returns them."""
        gone = [f for f in self.faults if t >= f.end]
        if gone:
            self.faults = [f for f in self.faults if t < f.end]
            self.version += 1
        return gone

    def active(self, t: float) -> list[Fault]:
        return [f for f in self.faults if f.active(t)]

    def for_unit(self, unit: Unit, instance: int, t: float) -> list[Fault]:
        return [f for f in self.faults if f.unit == unit and f.instance == instance and f.active(t)]

    # -- sensors -------------------------------------------------------------------------------
    def apply_sensor(self, unit: Unit, instance: int, t: float, clean: list[float],
                     noise: list[float]) -> tuple[list[float], bool]:
        """Compose a reading from its clean part (truth + slow bias) and noise, with faults.

        Returns ``(values, valid)``; ``valid`` False means no data this sample.
        """
        faults = self.for_unit(unit, instance, t) if self.faults else ()
        if not faults:
            return [c + n for c, n in zip(clean, noise)], True
        n_ax = len(clean)
        noise = list(noise)
        for f in faults:
            if f.kind == Kind.NOISE_INCREMENT:
                for i in _axes(f, n_ax):
                    noise[i] *= f.magnitude
        y = [c + n for c, n in zip(clean, noise)]
        valid = True
        for f in sorted(faults, key=lambda g: _ORDER[g.kind]):
            k = f.kind
            axes = _axes(f, n_ax)
            if k == Kind.CALIBRATION:
                for i in axes:
                    y[i] *= f.magnitude
            elif k == Kind.BIAS:
                for i in axes:
                    y[i] += f.magnitude
            elif k == Kind.DRIFT:
                for i in axes:
                    y[i] += f.magnitude * (t - f.start)
            elif k == Kind.LOSS_OF_ACCURACY:
                for i in axes:
                    y[i] += f.magnitude * (2.0 * self._rng.random() - 1.0)
            elif k == Kind.SPIKE:
                due = f.last_spike == -math.inf or (f.period > 0 and t - f.last_spike >= f.period - 1e-9)
                if due:
                    f.last_spike = t
                    for i in axes:
                        y[i] += f.magnitude
            elif k == Kind.ZERO:
                for i in axes:
                    y[i] = 0.0
            elif k == Kind.FREEZE:
                for i in axes:
                    y[i] = f.frozen.setdefault(i, y[i])
            elif k == Kind.DROPOUT:
                valid = False
            elif k == Kind.INTERMITTENT:
                if self._rng.random() < f.magnitude:
                    valid = False
        return y, valid

    # -- actuators -----------------------------------------------------------------------------
    def surface(self, instance: int, t: float, position: float) -> float:
        """Effective deflection (rad) of servo ``instance`` (1 left, 2 right elevon, 3 rudder)."""
        if not self.faults:
            return position
        for f in self.for_unit(Unit.SERVO, instance, t):
            if f.kind == Kind.STUCK:
                if math.isnan(f.stuck_value):
                    f.stuck_value = position
                position = f.stuck_value
            elif f.kind == Kind.LOSS_OF_EFFECTIVENESS:
                position *= f.magnitude
        return position

    def thrust_scale(self, t: float) -> float:
        """Thrust multiplier of the motor (0 with motor_off)."""
        scale = 1.0
        for f in self.for_unit(Unit.MOTOR, 1, t) if self.faults else ():
            scale *= 0.0 if f.kind == Kind.MOTOR_OFF else f.magnitude
        return scale


_ORDER = {Kind.CALIBRATION: 0, Kind.BIAS: 1, Kind.DRIFT: 1, Kind.LOSS_OF_ACCURACY: 1,
          Kind.SPIKE: 2, Kind.ZERO: 3, Kind.FREEZE: 4, Kind.DROPOUT: 5, Kind.INTERMITTENT: 5,
          Kind.NOISE_INCREMENT: -1}


def _axes(f: Fault, n_ax: int):
    return range(n_ax) if f.axis == 0 else (f.axis - 1,) if f.axis <= n_ax else ()


def load_fault_file(path) -> list[Fault]:
    """Read faults from a TOML file: ``[[fault]]`` tables with unit, instance, kind, magnitude,
    axis, start, duration, period. Raises :class:`FaultError` naming the file and entry."""
    from contract.datafile import tomllib
    from pathlib import Path
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise FaultError(f"{p}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise FaultError(f"{p}: {exc}") from None
    entries = data.get("fault", [])
    if not isinstance(entries, list):
        raise FaultError(f"{p}: 'fault' must be an array of tables ([[fault]])")
    out: list[Fault] = []
    allowed = {"unit", "instance", "kind", "magnitude", "axis", "start", "duration", "period"}
    for i, e in enumerate(entries, 1):
        extra = set(e) - allowed
        if extra:
            raise FaultError(f"{p}: fault #{i}: unknown key(s) {', '.join(sorted(extra))}")
        if "unit" not in e or "kind" not in e:
            raise FaultError(f"{p}: fault #{i}: needs 'unit' and 'kind'")
        try:
            out += make_fault(e["unit"], e.get("instance", 1), e["kind"], e.get("magnitude"),
                              e.get("axis", 0), e.get("start", 0.0), e.get("duration", math.inf),
                              e.get("period", 0.0))
        except (FaultError, TypeError, ValueError) as exc:
            raise FaultError(f"{p}: fault #{i}: {exc}") from None
    return out
