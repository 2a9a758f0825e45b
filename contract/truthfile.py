"""The ground truth of a run (``truth.csv``): what the simulated world did, written by the SITL.

One row every ``period`` of simulation time (25 Hz by default), written by the process that
owns the truth -- ``zagi-sitl run --truth FILE`` (:mod:`sitl.server`), or the batch engine that
steps the same world in one process -- at the same point of the frame, so the file is the same
whichever wrote it and loses nothing (a ground station's capture of the world endpoint's UDP
stream could). Columns (:data:`TRUTH_FIELDS`): time (s), NED position about home (m), NED
velocity (m/s), airspeed (m/s), angle of attack and sideslip (rad), the wind with its gusts
(NED, m/s), the surfaces and the throttle as they really are (rad, 0..1), the world's state
(:mod:`contract.states`), the number of faults in its table, and roll, pitch, yaw (rad).
"""

from __future__ import annotations

import csv
from pathlib import Path

__all__ = ["TRUTH_FIELDS", "TruthWriter", "read_truth"]

TRUTH_FIELDS = ["t", "pn", "pe", "pd", "vn", "ve", "vd", "airspeed", "alpha", "beta", "wind_n", "wind_e",
                "wind_d", "elevator", "throttle", "aileron", "rudder", "state", "faults", "roll", "pitch", "yaw"]


class TruthWriter:
    """``truth.csv`` row by row: :meth:`due` says whether a row is due at a time, :meth:`write`
    writes one (the values in :data:`TRUTH_FIELDS` order, the first the time in s)."""

    def __init__(self, path, period_usec: int = 40_000):
        self.path = Path(path)
        self.period_usec = int(period_usec)
        self._next = 0
        self.f = open(self.path, "w", newline="")
        self.w = csv.writer(self.f)
        self.w.writerow(TRUTH_FIELDS)

    def due(self, time_usec: int) -> bool:
        """True once per period: the first frame at or after the next row's time."""
        if time_usec < self._next:
            return False
        self._next = time_usec + self.period_usec
        return True

    def write(self, values) -> None:
        # the time to the microsecond, the rest to 7 significant digits (a centimetre at 10 km)
        t, *rest = values
        self.w.writerow([repr(round(float(t), 6))] + [v if isinstance(v, int) else f"{v:.7g}" for v in rest])

    def close(self) -> None:
        if not self.f.closed:
            self.f.close()


def read_truth(path) -> list[dict]:
    """The rows of a ``truth.csv`` as dicts of floats."""
    with open(path, newline="") as f:
        rows = csv.reader(f)
        head = next(rows, None)
        if head is None:
            return []
        # (15 000 rows a ten-minute flight: zip and map make a row's dict where DictReader goes key by key)
        return [dict(zip(head, map(float, row))) for row in rows if row]
