"""Data files by name or path: the TOML reader every package uses for its shipped data.

Airframes (:mod:`zagi_airframe`), sensor presets (:mod:`sitl.sensors`), scenarios and parameter
tables are TOML; :func:`load_named_toml` finds ``NAME`` in a package's data folder or takes a
path, and turns a missing or broken file into one ``ValueError`` naming the file.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

__all__ = ["load_named_toml", "tomllib", "write_atomic"]


def load_named_toml(name_or_path: str | Path, folder: Path, what: str) -> tuple[Path, dict]:
    """``(path, document)`` of ``folder/NAME.toml`` or of the path given.

    Raises ``ValueError`` listing the known names when there is no such file, or naming the file
    and the place of a TOML syntax error.
    """
    path = Path(name_or_path)
    if not path.suffix:
        path = folder / f"{name_or_path}.toml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in folder.glob("*.toml")))
        raise ValueError(f"no {what} {str(name_or_path)!r} (known: {known}; or give a .toml path)")
    try:
        return path, tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read: {exc}") from None


def write_atomic(path: Path, text: str, mode: int = 0o644) -> None:
    """Write ``text`` so that a reader (or a restart after a kill) finds the old file or the new
    one, never a part: a temporary file beside it, fsync, rename over, fsync the folder."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    try:
        os.fchmod(fd, mode)
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    try:
        dfd = os.open(path.parent or ".", os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass
