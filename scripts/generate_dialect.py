#!/usr/bin/env python3
"""Generate contract/dialect/zagi.py from contract/dialect/zagi.xml with pymavlink's mavgen.

common.xml (and what it includes) comes from the installed pymavlink, so the dialect always
matches the MAVLink that pymavlink speaks. Usage: ``python scripts/generate_dialect.py [--out F]``.
"""

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
XML = ROOT / "contract" / "dialect" / "zagi.xml"
OUT = ROOT / "contract" / "dialect" / "zagi.py"


def generate(out: Path) -> None:
    import pymavlink
    from pymavlink.generator import mavgen
    common_dir = Path(pymavlink.__file__).parent / "dialects" / "v20"
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("common.xml", "standard.xml", "minimal.xml"):
            shutil.copy(common_dir / name, Path(tmp) / name)
        shutil.copy(XML, Path(tmp) / "zagi.xml")
        opts = mavgen.Opts(str(Path(tmp) / "zagi"), wire_protocol="2.0", language="Python3",
                           validate=True, strict_units=False)
        if not mavgen.mavgen(opts, [str(Path(tmp) / "zagi.xml")]):
            raise SystemExit("mavgen failed")
        shutil.copy(Path(tmp) / "zagi.py", out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT, help=f"output file (default {OUT})")
    args = ap.parse_args(argv)
    generate(args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
