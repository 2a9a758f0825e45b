#!/usr/bin/env python3
"""The autopilot's parameters (``autopilot/parameters.toml``) whose ids start with any of PREFIX,
as a Markdown table: id, default, unit, meaning. The parameter tables of ``docs/`` are this
script's output (``scripts/update_docs.py`` rewrites them).

Usage: ``python scripts/param_table.py PREFIX [PREFIX ...] [--json]``, e.g. ``EST_ FDI_``.
"""

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autopilot import load_param_table  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("prefix", nargs="+", help="id prefixes (EST_, FDI_, ...) or whole ids")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    specs = [s for name, s in load_param_table().items()
             if not s.alias_of and any(name.startswith(p) for p in args.prefix)]
    if not specs:
        print(f"param_table: no parameter starts with {' or '.join(args.prefix)}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps([{"id": s.name, "default": s.default, "unit": s.unit, "description": s.description}
                          for s in specs], indent=1))
        return 0
    print("| parameter | default | unit | meaning |")
    print("|---|---|---|---|")
    for s in specs:
        default = f"{int(s.default)}" if s.is_int else f"{s.default:g}"
        text = s.description.replace("|", "/")
        print(f"| `{s.name}` | {default} | {s.unit or '--'} | {text} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
