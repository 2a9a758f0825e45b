"""A text progress bar for long runs: redrawn in place on a terminal, a line per 10 % otherwise;
and how a command ends when the reader of its output has gone (:func:`reader_gone`)."""

from __future__ import annotations

import os
import sys
import time


def reader_gone() -> int:
    """The exit status of a command whose stdout was closed under it (``zagi-gcs log export F |
    head``, ``zagi-run ... | head -2``): 141 (128 + SIGPIPE), quietly, as a Unix tool ends; stdout
    goes to /dev/null so the interpreter's last flush cannot fail again. Call it from
    ``except BrokenPipeError``."""
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 141


class ProgressBar:
    def __init__(self, total: float, label: str = "", unit: str = "s", stream=None, enabled: bool = True):
        self.total = max(float(total), 1e-9)
        self.label = label
        self.unit = unit
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self._last_draw = 0.0
        self._last_decile = -1
        self.wall0 = time.monotonic()

    def update(self, done: float, note: str = "") -> None:
        if not self.enabled:
            return
        frac = max(0.0, min(1.0, done / self.total))
        now = time.monotonic()
        if self.tty:
            if now - self._last_draw < 0.1 and frac < 1.0:
                return
            self._last_draw = now
            n = int(30 * frac)
            rate = done / (now - self.wall0) if now > self.wall0 else 0.0
            self.stream.write(f"\r{self.label} [{'#' * n}{'.' * (30 - n)}] {100 * frac:3.0f}% "
                              f"{done:.0f}/{self.total:.0f} {self.unit} ({rate:.0f}x) {note[:30]:30s}")
            self.stream.flush()
        elif int(10 * frac) != self._last_decile:
            self._last_decile = int(10 * frac)
            self.stream.write(f"{self.label} {100 * frac:.0f}% ({done:.0f}/{self.total:.0f} {self.unit}) {note}\n")
            self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()
