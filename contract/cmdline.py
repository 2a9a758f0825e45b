"""Command-line conventions every program of the project shares: vectors and coordinates.

A vector is given as numbers separated by commas (``--wind -3,0,0``, ``--home -33.9,151.2,20``);
negative numbers are ordinary values. :mod:`argparse` reads a value that begins with ``-`` as an
option unless it is a plain negative number, so ``--wind -3,0,0`` was "expected one argument":
:func:`parse_args` joins such a value to its option (``--wind=-3,0,0``) before parsing, for every
option of the parser (and its subcommands) that takes a value. A program that passes a vector to
another writes ``--opt=VALUE`` itself (:func:`option`).
"""

from __future__ import annotations

import argparse
import math
import re

from .geodesy import validate_home

__all__ = ["home_arg", "option", "parse_args", "triple_arg", "value_options"]

#: a value that argparse would take for an option: '-' then a digit or '.digit' (a negative
#: number, or a comma list starting with one)
_NEGATIVE = re.compile(r"^-\.?\d")


def triple_arg(what: str):
    """An argparse ``type`` for three finite numbers separated by commas (``what`` names the
    option and its fields in the error, e.g. ``"--wind N,E,D"``)."""
    def parse(text: str) -> tuple:
        try:
            vals = [float(v) for v in text.split(",")]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be three numbers separated by commas, got {text!r}")
        if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
            raise argparse.ArgumentTypeError(f"{what} must be three finite numbers separated by commas, "
                                             f"got {text!r}")
        return tuple(vals)
    return parse


def home_arg(text: str) -> tuple:
    """An argparse ``type`` for ``--home LAT,LON,ALT`` (degrees, degrees, m above sea level)."""
    try:
        return validate_home(triple_arg("--home LAT,LON,ALT")(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def value_options(parser: argparse.ArgumentParser) -> set[str]:
    """Every option string of ``parser`` and its subcommands' parsers that takes a value."""
    out, todo, seen = set(), [parser], set()
    while todo:
        p = todo.pop()
        if id(p) in seen:
            continue
        seen.add(id(p))
        for action in p._actions:                  # (argparse keeps them there; no public view)
            if isinstance(action, argparse._SubParsersAction):
                todo.extend(action.choices.values())
            elif action.option_strings and action.nargs != 0:
                out.update(s for s in action.option_strings if s.startswith("--"))
    return out


def parse_args(parser: argparse.ArgumentParser, argv=None) -> argparse.Namespace:
    """``parser.parse_args(argv)``, with a value that starts with ``-`` and a digit given to the
    option before it (``--wind -3,0,0`` as ``--wind=-3,0,0``)."""
    import sys
    argv = list(sys.argv[1:] if argv is None else argv)
    takes = value_options(parser)
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a == "--":                              # what follows is positional, as it is
            out += argv[i:]
            break
        if a in takes and i + 1 < len(argv) and _NEGATIVE.match(argv[i + 1]):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return parser.parse_args(out)


def option(name: str, values) -> str:
    """``--name=v1,v2,...`` (repr of each float): how one program passes a vector to another,
    which no reader can take for an option whatever its sign."""
    return f"{name}=" + ",".join(repr(float(v)) for v in values)
