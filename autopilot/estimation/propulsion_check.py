"""Propulsion check: the motor's thrust seen by the accelerometers (analytic redundancy; ours,
not the book's).

The RAKF-bank's nine states see a lost half of the thrust as a slow airspeed change the speed
loop corrects: with the model error it must allow per step in gusts (Q for u, 0.6 m/s at
``EST_Q_SCALE`` 4) the deficit -- 0.1 m/s a step -- is under a fifth of a sigma, and airspeed
alone cannot tell it from a gust (over 5 s the model's airspeed error in moderate turbulence
spans -9 to +13 m/s, a half-thrust motor's -6). The accelerometers can: along the body x axis
they measure the specific force ``(T + X_aero) / m``, and the airframe model gives both terms
from the measured air data, rates and surfaces. A gust changes the air data and so the modelled
drag with it; only a thrust that is not the model's leaves a residual. So

    eta = 1 + mean(a_x - (T + X_aero) / m - b) / mean(T / m)

over a ``window`` of filter steps is the motor's effectiveness, the fraction of the model's
thrust it gives (b: a baseline learnt on the steps that look healthy, a model that is not quite the aircraft's).
Measured in flight at the SITL's model (docs/estimation.md): fault-free, |eta - 1| <= 0.03 in calm
air and <= 0.05 in moderate turbulence over 10-minute flights; at half thrust, eta = 0.50 within
a second of the fault.

While ``eta < 1 - loss`` the check sums, since that began, the speed the accelerometers say
the missing thrust has cost (the residual times the step) and the airspeed the model has lost
(the nominal filter's u innovations: measured less predicted airspeed). The motor is reported
lost when the first passes ``deficit`` m/s and the airspeed agrees -- it has lost at least
``agree`` of that. An accelerometer with a bias makes no airspeed go missing, so it is no motor
fault; and a gust's airspeed change is bounded (about 1 m/s over two seconds of moderate
turbulence) while a missing thrust's grows. Restored when ``eta > 1 - loss / 2`` for ``recover``
steps. No information while the model's thrust is under ``min_thrust`` (a glide: the
propeller's thrust is floored at zero). Half the thrust in cruise (a residual of about 1 m/s^2)
is reported 2.8 s after it goes (``scenarios/rakf_motor_loss``).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

__all__ = ["PropulsionCheck", "PropulsionStatus"]


@dataclass
class PropulsionStatus:
    failed: bool = False          # the motor gives less thrust than the model: reported
    effectiveness: float = 1.0    # eta over the last window (1 until it has one with thrust)
    residual: float = 0.0         # mean of a_x - (T + X_aero) / m less the baseline, m/s^2
    baseline: float = 0.0         # the residual's mean on healthy steps, m/s^2


class PropulsionCheck:
    """See the module docstring. :meth:`step` once per filter step returns ``(status, event)``;
    ``event`` is None or ``(failed, effectiveness)`` when the verdict changes."""

    def __init__(self, window: int = 10, loss: float = 0.2, deficit: float = 2.0, agree: float = 0.6,
                 recover: int = 50, min_thrust: float = 0.3, memory: int = 600, dt: float = 0.1):
        if window < 1 or recover < 1 or memory < 1:
            raise ValueError("window, recover and memory must be >= 1")
        if not 0.0 < loss < 1.0:
            raise ValueError(f"loss must be in (0, 1), got {loss}")
        self.window, self.loss, self.deficit, self.recover = int(window), float(loss), float(deficit), int(recover)
        self.min_thrust, self.agree, self.memory, self.dt = float(min_thrust), float(agree), int(memory), float(dt)
        self.status = PropulsionStatus()
        self._res: deque = deque(maxlen=self.window)
        self._thr: deque = deque(maxlen=self.window)
        self._learnt = 0              # healthy windows the baseline has learnt from
        self._run = 0                 # failed: steps in a row that say "restored"
        self._lost = self._missing = 0.0   # since eta fell: the speed the residual and the airspeed lost, m/s

    def step(self, residual: float, thrust: float, airspeed_error: float):
        """One filter step: ``residual`` = mean a_x - (T + X_aero) / m over the step (m/s^2),
        ``thrust`` = mean T / m of the model (m/s^2), ``airspeed_error`` = the nominal filter's
        u innovation (m/s: measured less predicted airspeed)."""
        st = self.status
        self._res.append(float(residual))
        self._thr.append(float(thrust))
        if len(self._res) < self.window:
            return st, None
        n = self.window
        thr = sum(self._thr) / n
        if not thr >= self.min_thrust:       # a glide: no thrust to see (the verdict stands)
            return st, None
        mean_res = sum(self._res) / n
        st.residual = mean_res - st.baseline
        st.effectiveness = 1.0 + st.residual / thr
        event = None
        if not st.failed:
            if st.effectiveness < 1.0 - self.loss:
                self._lost += (self._res[-1] - st.baseline) * self.dt
                self._missing += float(airspeed_error)
            else:
                self._lost = self._missing = 0.0
            if self._lost <= -self.deficit and self._missing <= self.agree * self._lost:
                st.failed, self._run = True, 0
                self._lost = self._missing = 0.0
                event = (True, st.effectiveness)
            elif st.effectiveness >= 1.0 - self.loss:
                # a healthy window: the baseline is its mean over the last ``memory`` of them (a
                # model whose drag is off by less than ``loss`` of the thrust, or a motor that wears
                # slowly, is learnt; an abrupt loss is not)
                self._learnt += 1
                st.baseline += (mean_res - st.baseline) / min(self._learnt, self.memory)
        else:
            self._run = self._run + 1 if st.effectiveness > 1.0 - self.loss / 2 else 0
            if self._run >= self.recover:
                st.failed, self._run = False, 0
                event = (False, st.effectiveness)
        return st, event
