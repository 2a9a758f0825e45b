"""Missing samples: a reading lost for less than one book-filter step is held, and a sensor that
loses many of its samples is reported.

The book's filters step at 10 Hz on the latest 100 Hz reading (Eq. 4.31's discretisation): a
step on a frame without the rate gyros, the attitude unit or the barometer is skipped, and the
next one then predicts over twice its interval -- a residual the bank reads as a fault of some
other channel (a gyro losing half its samples was named "phi"). So a unit's reading missing for
less than :data:`HOLD` is its last valid one, and the frame says it is valid; a longer gap is a
gap (the navigation filter flies without the unit: :class:`~autopilot.navigation.nav_filter.NavFilter`).

The share of samples each unit loses is a running mean over :data:`WINDOW`; beyond
:data:`REPORT` it is reported once ("gyro: intermittent data (48 % of samples lost), sensor fault
detected"), and once when it is back below :data:`CLEAR`.

The air-data sensors (the vanes and TAS sensors of ZAGI_AIR_DATA, which the Ch. 7 FDI fuses
from whichever are valid) are not held; each one's loss is reported here as the other units'
is by the health watcher: "TAS1: no valid data, sensor fault detected" after
:data:`LOST` without a valid sample, and as intermittent as above.
"""

from __future__ import annotations

import math
from dataclasses import replace

from contract.hil import AOA_BIT, AOA_COUNT, AOS_BIT, AOS_COUNT, TAS_BIT, TAS_COUNT
from contract.severity import SEV_CRITICAL, SEV_NOTICE

from .state import Measurements

__all__ = ["AIR_ALL", "AIR_DATA", "CLEAR", "HOLD", "LOST", "REPORT", "UNITS", "WINDOW", "SampleHold"]

#: s: the longest gap a held reading fills (one book-filter step, less a frame's jitter)
HOLD = 0.105
#: s: the time constant of the running share of lost samples
WINDOW = 2.0
#: the share of lost samples reported as an intermittent sensor, and the share it clears at
REPORT, CLEAR = 0.2, 0.02
#: s without a valid sample: an air-data sensor's data is lost (the health watcher's 0.5 s)
LOST = 0.5
#: (health name, the frame's valid flag, its reading fields)
UNITS = (("gyro", "gyro_ok", ("gyro",)), ("accel", "acc_ok", ("acc",)), ("mag", "mag_ok", ("mag",)),
         ("attitude", "attitude_ok", ("attitude",)), ("baro", "baro_ok", ("pressure", "temperature")))
#: (name, ZAGI_AIR_DATA valid bit) of every air-data sensor
AIR_DATA = tuple((f"{kind}{i + 1}", bit + i)
                 for kind, bit, n in (("AoA", AOA_BIT, AOA_COUNT), ("AoS", AOS_BIT, AOS_COUNT), ("TAS", TAS_BIT, TAS_COUNT))
                 for i in range(n))
#: every air-data sensor valid
AIR_ALL = sum(1 << bit for _, bit in AIR_DATA)


class SampleHold:
    """See the module docstring. ``frame(m)`` returns ``m`` or a copy with held readings;
    ``events`` collects (severity, text) of the intermittent-sensor reports."""

    def __init__(self):
        self._last: dict[str, tuple] = {}       # unit -> (t, values) of its last valid reading
        self.lost = {name: 0.0 for name, _, _ in UNITS} | {name: 0.0 for name, _ in AIR_DATA}
        self._reported: set[str] = set()
        self._air_last: dict[str, float] = {}  # sensor -> t of its last valid sample
        self._air_lost: set[str] = set()
        self._air_seen = False                  # any air-data sensor valid yet
        self._whole = None                      # the last frame with every unit valid
        self._quiet = True                      # nothing lost lately: the whole frame is the last reading
        self._t = None
        self.events: list[tuple[int, str]] = []

    def frame(self, m: Measurements) -> Measurements:
        valid = m.airdata_valid
        if (self._quiet and m.gyro_ok and m.acc_ok and m.mag_ok and m.attitude_ok and m.baro_ok
                and (valid == AIR_ALL or not (valid or self._air_seen))):
            self._t, self._whole = m.t, m     # (the fault-free frame: nothing to hold, nothing lost)
            self._air_seen = self._air_seen or bool(valid)
            return m
        return self._gap(m)

    def _share(self, name: str, ok: bool, k: float) -> float:
        """The running share of ``name``'s samples lost over the last WINDOW s (an exponential
        average of the lost flag, weight ``k`` = dt / WINDOW), updated with this sample."""
        lost = self.lost
        lost[name] += k * ((0.0 if ok else 1.0) - lost[name])
        return lost[name]

    def _gap(self, m: Measurements) -> Measurements:
        dt = 0.01 if self._t is None else max(0.0, min(0.1, m.t - self._t))
        self._t = m.t
        k = min(1.0, dt / WINDOW)
        whole, held, lost = self._whole, None, self.lost
        for name, flag, fields in UNITS:
            ok = getattr(m, flag)
            share = self._share(name, ok, k)
            if ok:
                self._last[name] = (m.t, tuple(getattr(m, f) for f in fields))
            else:
                last = self._last.get(name)
                if whole is not None and (last is None or whole.t > last[0]):
                    last = (whole.t, tuple(getattr(whole, f) for f in fields))
                if last is not None and m.t - last[0] < HOLD:
                    held = {} if held is None else held
                    held.update(zip(fields, last[1]))
                    held[flag] = True
            self._intermittent(name, ok, share)
        valid = m.airdata_valid
        self._air_seen = self._air_seen or bool(valid)
        if self._air_seen:                      # (no air data at all: no air-data sensors)
            whole_t = whole.t if whole is not None and whole.airdata_valid else -math.inf
            for name, bit in AIR_DATA:
                ok = bool(valid & (1 << bit))
                share = self._share(name, ok, k)
                last_t = max(self._air_last.get(name, -math.inf), whole_t)
                if ok:
                    self._air_last[name] = m.t
                    if name in self._air_lost:
                        self._air_lost.discard(name)
                        self.events.append((SEV_NOTICE, f"{name}: valid data again"))
                elif name not in self._air_lost and math.isfinite(last_t) and m.t - last_t >= LOST:
                    self._air_lost.add(name)
                    self.events.append((SEV_CRITICAL, f"{name}: no valid data, sensor fault detected"))
                self._intermittent(name, ok, share)
        if max(lost.values()) < 1e-6 and not self._reported and not self._air_lost:
            for name in lost:
                lost[name] = 0.0
            self._quiet = True
        else:
            self._quiet = False
        return m if held is None else replace(m, **held)

    def _intermittent(self, name: str, ok: bool, share: float) -> None:
        """Report a unit losing more than REPORT of its samples -- at a valid one (a unit that
        stopped is the health watcher's "no valid data")."""
        if ok and share > REPORT and name not in self._reported:
            self._reported.add(name)
            self.events.append((SEV_CRITICAL, f"{name}: intermittent data ({100 * share:.0f} % of samples "
                                              "lost), sensor fault detected"))
        elif share < CLEAR and name in self._reported:
            self._reported.discard(name)
            self.events.append((SEV_NOTICE, f"{name}: samples no longer lost"))
