"""Common-mode airspeed failure: all true-airspeed sensors wrong together, and a synthetic airspeed.

The Ch. 7 air-data FDI (:mod:`.airdata`) isolates *one* faulty sensor by comparing it with its
twins; when all three TAS sensors fail the same way (a blocked pitot line, iced probes, frozen
readings) the twins agree with each other and the FDI sees nothing, while the speed loop flies on
a wrong airspeed. The check here compares the airspeed with what GPS says instead, as PX4's
airspeed selector does (``ASPD_DO_CHECKS``):

- **data stuck**: every valid TAS reading unchanged for ``stuck_time`` s (a real sensor's noise
  always moves it; PX4: IAS unchanged for 2 s);
- **innovation**: ``e = Va - |v_ground - wind|`` (GPS velocity minus the wind estimate); while
  ``|e|`` exceeds ``innov_limit`` its excess is integrated, leaking back when below, and the check
  fails when the integral exceeds ``integ_limit`` metres (PX4: ``ASPD_FS_INNOV``, ``ASPD_FS_INTEG``).

When either fails the airspeed sensors are declared failed together: the autopilot flies on the
**synthetic airspeed** ``|v_ground - wind|`` with the wind estimate frozen at its last value, and
says so. They are trusted again after both checks have passed for ``recover_time`` s
(PX4: ``ASPD_FS_T_START``). The checks run only while GPS is healthy and the aircraft moves
(ground speed above ``min_groundspeed``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["AirspeedCheck", "AirspeedStatus"]


@dataclass
class AirspeedStatus:
    failed: bool = False          # the TAS sensors are not used; the synthetic airspeed is
    stuck: bool = False           # every valid reading unchanged for stuck_time
    innovation: float = 0.0       # Va - |v_ground - wind|, m/s
    integral: float = 0.0         # integrated excess over innov_limit, m
    why: str = ""


class AirspeedCheck:
    """See the module docstring. ``step`` returns ``(status, event)``; ``event`` is None or a
    (failed: bool, text) pair when the verdict changes."""

    def __init__(self, innov_limit: float = 5.0, integ_limit: float = 10.0, stuck_time: float = 2.0,
                 recover_time: float = 20.0, min_groundspeed: float = 5.0):
        self.innov_limit = innov_limit
        self.integ_limit = integ_limit
        self.stuck_time = stuck_time
        self.recover_time = recover_time
        self.min_groundspeed = min_groundspeed
        self.status = AirspeedStatus()
        self._last = None             # last readings of the valid sensors
        self._unchanged_since = None
        self._passing_since = None
        self._t = None

    @staticmethod
    def synthetic(v_ground, wind) -> float:
        """|v_ground - wind|: the airspeed GPS and the wind estimate imply (m/s)."""
        return math.sqrt((v_ground[0] - wind[0]) ** 2 + (v_ground[1] - wind[1]) ** 2 + (v_ground[2] - wind[2]) ** 2)

    def step(self, t: float, tas: list[float], v_ground, wind, gps_ok: bool):
        """One frame at time ``t``: ``tas`` the valid TAS readings (their mean is tested: a
        common-mode fault moves them all), ``v_ground`` and ``wind`` NED m/s."""
        st = self.status
        moving = gps_ok and math.hypot(v_ground[0], v_ground[1]) > self.min_groundspeed
        readings = tuple(tas)
        if not readings or readings != self._last:
            self._unchanged_since = t
        self._last = readings
        st.stuck = bool(readings) and t - self._unchanged_since >= self.stuck_time
        if not moving:
            self._passing_since = None if st.failed else t
            st.integral = 0.0
            return st, None
        predicted = self.synthetic(v_ground, wind)
        st.innovation = (sum(readings) / len(readings) - predicted) if readings else 0.0
        excess = abs(st.innovation) - self.innov_limit
        if excess > 0.0 or st.integral > 0.0:     # (else it stays 0: the common case, no work)
            st.integral = max(0.0, st.integral + excess * self._dt(t))
        else:
            self._t = t
        innov_failed = st.integral > self.integ_limit
        event = None
        if not st.failed and (st.stuck or innov_failed):
            st.failed = True
            st.why = ("every reading unchanged for {:.0f} s".format(t - self._unchanged_since) if st.stuck else
                      f"{st.innovation:+.1f} m/s from GPS minus wind")
            self._passing_since = None
            event = (True, f"air data: all TAS faulty, isolated (common mode: {st.why}): flying on "
                           f"synthetic airspeed {predicted:.1f} m/s, wind estimate frozen")
        elif st.failed:
            passing = readings and not st.stuck and abs(st.innovation) < self.innov_limit
            if not passing:
                self._passing_since = None
            elif self._passing_since is None:
                self._passing_since = t
            elif t - self._passing_since >= self.recover_time:
                st.failed = False
                st.integral = 0.0
                st.why = ""
                event = (False, f"air data: TAS agree with GPS again for {self.recover_time:.0f} s; restored")
        return st, event

    def _dt(self, t: float) -> float:
        last, self._t = self._t, t
        return 0.0 if last is None else max(0.0, min(0.1, t - last))
