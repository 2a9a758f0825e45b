"""Parameters: the declarative table ``parameters.toml`` and a validated store.

A parameter has an id (upper case, <= 16 characters), a default, a type (float or int), a range,
a unit, a one-line description and optionally the list of allowed values. Setting an unknown id,
a non-finite value, a value out of range or not among the allowed values raises
:class:`ParamError` and changes nothing.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path

from contract.datafile import tomllib, write_atomic

TABLE = Path(__file__).with_name("parameters.toml")


class ParamError(ValueError):
    """A refused parameter operation; the message says why."""


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def _same_f32(a: float, b: float) -> bool:
    """Equal as the float32 a PARAM_SET carries them (0.2 arrives as 0.20000000298...)."""
    try:
        return _f32(a) == _f32(b)
    except OverflowError:
        return False


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    is_int: bool
    minimum: float
    maximum: float
    unit: str
    description: str
    values: tuple | None = None
    alias_of: str | None = None       #: the parameter whose value this id names too

    def check(self, value) -> float:
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ParamError(f"{self.name}: {value!r} is not a number") from None
        if not math.isfinite(v):
            raise ParamError(f"{self.name}: value must be finite")
        if self.is_int:
            if v != int(v):
                raise ParamError(f"{self.name}: must be an integer, got {v:g}")
            v = float(int(v))
        for limit in (self.minimum, self.maximum):
            if v != limit and _same_f32(v, limit):
                v = limit                         # an exact limit, as float32 rounded it
        if not self.minimum <= v <= self.maximum:
            raise ParamError(f"{self.name}: {v:g} out of range {self.minimum:g}..{self.maximum:g}")
        if self.values is not None and v not in self.values:
            near = [x for x in self.values if _same_f32(v, x)]
            if not near:
                raise ParamError(f"{self.name}: {v:g} not supported (choose {', '.join(f'{x:g}' for x in self.values)})")
            v = near[0]
        return v


def load_table(path: Path = TABLE) -> dict[str, ParamSpec]:
    data = tomllib.loads(Path(path).read_text())
    specs = {}
    for name, d in data.items():
        if len(name) > 16 or name.upper() != name:
            raise ValueError(f"{path}: parameter id {name!r} must be upper case, <= 16 characters")
        if "alias" in d:          # another id for a parameter above: one value, two names
            target = specs.get(d["alias"])
            if target is None or target.alias_of:
                raise ValueError(f"{path}: {name} is an alias of {d['alias']!r}, which must be a parameter above it")
            specs[name] = ParamSpec(name, target.default, target.is_int, target.minimum, target.maximum,
                                    target.unit, d["description"], target.values, alias_of=target.name)
            continue
        is_int = d.get("type", "float") == "int"
        values = tuple(float(v) for v in d["values"]) if "values" in d else None
        spec = ParamSpec(name, float(d["default"]), is_int, float(d["min"]), float(d["max"]),
                         d.get("unit", ""), d["description"], values)
        spec.check(spec.default)
        specs[name] = spec
    return specs


class ParamStore:
    """The current values; ordered as the table (the MAVLink param_index)."""

    def __init__(self, specs: dict[str, ParamSpec] | None = None):
        self.specs = specs if specs is not None else load_table()
        self.names = list(self.specs)
        self.values = {n: s.default for n, s in self.specs.items() if not s.alias_of}
        self.version = 0

    def canonical(self, name: str) -> str:
        """The id whose value ``name`` names (itself, or what it is an alias of)."""
        spec = self.specs.get(name)
        return spec.alias_of or name if spec is not None else name

    def names_of(self, name: str) -> list[str]:
        """Every id that names the value of ``name`` (the parameter and its aliases)."""
        c = self.canonical(name)
        return [n for n in self.names if self.canonical(n) == c]

    def __getitem__(self, name: str) -> float:
        try:                        # the flight code reads canonical names, every step
            return self.values[name]
        except KeyError:
            return self.values[self.canonical(name)]

    def get(self, name: str) -> float:
        if name not in self.specs:
            raise ParamError(f"unknown parameter {name!r}")
        return self.values[self.canonical(name)]

    def set(self, name: str, value) -> float:
        spec = self.specs.get(name)
        if spec is None:
            raise ParamError(f"unknown parameter {name!r}")
        v = spec.check(value)
        self.values[self.canonical(name)] = v
        self.version += 1
        return v

    def index(self, name: str) -> int:
        return self.names.index(name)

    def load_file(self, path) -> int:
        """Apply ``NAME VALUE`` lines (``#`` comments; also ``NAME,VALUE`` and QGC's
        tab-separated ``sys comp NAME VALUE type``). All or nothing: on any error nothing is set."""
        p = Path(path)
        try:
            lines = p.read_text().splitlines()
        except OSError as exc:
            raise ParamError(f"{p}: {exc.strerror}") from None
        pending = {}
        if not any(line.split("#", 1)[0].strip() for line in lines):
            raise ParamError(f"{p}: holds no parameters (empty or cut short?); fix it or delete it to start "
                             f"from the defaults")
        for n, line in enumerate(lines, 1):
            text = line.split("#", 1)[0].strip()
            if not text:
                continue
            parts = text.replace(",", " ").split()
            if len(parts) >= 4 and parts[0].isdigit() and parts[1].isdigit():   # QGC export
                parts = parts[2:4]
            if len(parts) != 2:
                raise ParamError(f"{p}:{n}: expected 'NAME VALUE', got {line.strip()!r}")
            name, value = parts
            spec = self.specs.get(name)
            if spec is None:
                raise ParamError(f"{p}:{n}: unknown parameter {name!r}")
            try:
                pending[name] = spec.check(value)
            except ParamError as exc:
                raise ParamError(f"{p}:{n}: {exc}") from None
        for name, v in pending.items():
            self.values[self.canonical(name)] = v
        self.version += 1
        return len(pending)

    def save_file(self, path) -> None:
        lines = ["# zagi-autopilot parameters: NAME VALUE  # unit: description"]
        for name in self.names:
            s = self.specs[name]
            if s.alias_of:
                continue
            v = self.values[name]
            lines.append(f"{name} {int(v) if s.is_int else repr(v)}  # {s.unit}: {s.description}")
        write_atomic(Path(path), "\n".join(lines) + "\n")
