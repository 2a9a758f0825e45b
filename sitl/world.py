"""The simulated world: Zagi 6-DOF + actuators + wind + sensors + faults, stepped in sim time.

A plain object with no sockets, threads or clocks: :mod:`sitl.hil_link` drives it. One call of
:meth:`World.step` advances one sensor period (``1 / sensor_rate``) in RK4 sub-steps of at most
``1 / physics_rate``; :meth:`World.sample` returns every sensor reading at the current time.

Start modes (shared/DESIGN.md, "Time"):

- ``air``: at trim (default 10 m/s, 100 m above home, heading north), frozen until the first
  armed control command, so the autopilot can arm and take over without a fall. While frozen
  the aircraft is held still in the trim airflow, as in a wind tunnel: the sensors see no
  ground velocity and no rotation, the trim air data, and the specific force of being held;
- ``ground``: held in the hand 1.8 m above home at the trim pitch attitude until armed with
  throttle > 0.5, then launched at the trim airspeed.

Ground contact at h <= 0 records the touchdown (speeds and attitude) and holds the airframe.
"""

from __future__ import annotations

import math

import numpy as np

from contract.faults import Unit
from contract.geodesy import DEFAULT_HOME
from contract.states import WORLD_FLYING, WORLD_FROZEN, WORLD_LANDED
from zagi_airframe.aerodynamics import air_data, coefficients
from zagi_airframe.airframe import DEFAULT_AIRFRAME, Airframe, load_airframe
from zagi_airframe.dynamics import (euler_to_quaternion, flight_outputs_c, quaternion_to_euler, rk4_step_c,
                                    rotation_body_to_ned)
from zagi_airframe.jit import njit
from zagi_airframe.trim import trim as solve_trim

from .actuators import Actuators, lag_step
from .faults import Fault, FaultTable
from .sensors import SensorFrame, SensorSuite, Truth, load_sensor_config
from .wind import Wind, dryden_step

HAND_LAUNCH_HEIGHT = 1.8
LAUNCH_THROTTLE = 0.5
_NO_NORMALS = np.zeros(3)          # (the compiled sub-steps' normals in calm air: none read)


@njit
def fly_substeps(coef, x, h, n_sub, lags, command, gains, rate, lim, gusty, wind_x, gust, normals, k, sigmas,
                 scales, steady):
    """:meth:`World.step`'s sub-steps in one compiled call, where no fault acts and the aircraft
    flies: each the actuators' lags (:func:`.actuators.lag_step`), the gust filters (``gusty``:
    :func:`.wind.dryden_step` on the unit normals ``normals[k:]``), one RK4 step. Returns ``(x,
    lags, surfaces, wind_x, gust, k, i)``, ``i`` the sub-step that touched the ground (-1: none),
    after which none is taken (as :meth:`World.step` stops there)."""
    x0, x1, x2, x3 = lags
    left = right = rud = 0.0
    for i in range(n_sub):
        x0, x1, x2, x3, left, right, rud = lag_step(x0, x1, x2, x3, command[0], command[1], command[2],
                                                    command[3], gains[0], gains[1], gains[2], gains[3], rate, lim)
        if gusty:
            va = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5])
            wind_x, gust = dryden_step(wind_x, (normals[k], normals[k + 1], normals[k + 2]), h, max(va, 1.0),
                                       sigmas, scales)
            k += 3
        x = rk4_step_c(coef, x, h, 0.5 * (left + right), x1, 0.5 * (left - right), rud, steady[0], steady[1],
                       steady[2], gust[0], gust[1], gust[2], 1.0)
        if x[2] >= 0.0:
            return x, (x0, x1, x2, x3), (left, right, rud), wind_x, gust, k, i
    return x, (x0, x1, x2, x3), (left, right, rud), wind_x, gust, k, -1


def _state(*x) -> tuple:
    """The 13-state as the RK4 kernel takes it: a tuple of floats."""
    return tuple(float(v) for v in x)


class World:
    """One simulated Zagi and its surroundings. All times are simulation time."""

    def __init__(self, airframe: Airframe | str = DEFAULT_AIRFRAME, sensors: dict | str = "default",
                 seed: int = 0, wind_ned=(0.0, 0.0, 0.0), turbulence: str = "none",
                 start: str = "air", home=DEFAULT_HOME, airspeed: float | None = None,
                 altitude: float = 100.0, heading: float = 0.0, sensor_rate: float = 100.0,
                 physics_rate: float = 200.0, faults: list[Fault] | None = None):
        self.af = load_airframe(airframe) if isinstance(airframe, str) else airframe
        self.sensor_cfg = load_sensor_config(sensors) if isinstance(sensors, str) else sensors
        if start not in ("air", "ground"):
            raise ValueError(f"start must be 'air' or 'ground', got {start!r}")
        if not 50 <= sensor_rate <= 250:
            raise ValueError(f"sensor rate must be 50..250 Hz, got {sensor_rate}")
        if physics_rate < 200:
            raise ValueError(f"physics rate must be >= 200 Hz, got {physics_rate}")
        self.seed = int(seed)
        self.home = tuple(float(v) for v in home)
        self.period_usec = int(round(1e6 / sensor_rate))
        self.n_sub = max(1, math.ceil(physics_rate * self.period_usec / 1e6 - 1e-9))
        self.h = self.period_usec * 1e-6 / self.n_sub
        self._coef = coefficients(self.af)            # the airframe as the RK4 kernel takes it
        if airspeed is None:
            airspeed = self.af.cruise_airspeed       # the airframe file says where it flies
        self.trim = solve_trim(airspeed, 0.0, math.inf, self.af)
        self.start = start
        self.heading = heading
        self.altitude = altitude
        self.faults = FaultTable(np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(100,))))
        if faults:
            self.faults.add(faults)
        self.wind = Wind(wind_ned, turbulence,
                         np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(101,))))
        self.sensors = SensorSuite(self.sensor_cfg, self.seed, self.faults, self.home, self.af.rho)
        tr = self.trim
        self.actuators = Actuators(self.af, tr.elevator, tr.throttle if start == "air" else 0.0,
                                   tr.aileron, tr.rudder)
        self.time_usec = 0
        self.frozen = True               # until the first armed command (air) / launch (ground)
        self.armed = False
        self.landed: dict | None = None
        self.events: list[str] = []      # things worth telling a user (launch, touchdown, ...)
        self.rejected_commands = 0
        self._truth = None               # the truth of the last sample (truth_row)
        e = euler_to_quaternion(0.0, tr.theta, heading)
        if start == "air":
            self.x = _state(0.0, 0.0, -altitude, *self._trim_velocity(e), *e, tr.p, tr.q, tr.r)
        else:
            self.x = _state(0.0, 0.0, -HAND_LAUNCH_HEIGHT, 0.0, 0.0, 0.0, *e, 0.0, 0.0, 0.0)

    @property
    def t(self) -> float:
        return self.time_usec * 1e-6

    # -- inputs --------------------------------------------------------------------------------
    def set_controls(self, channels, armed: bool) -> bool:
        """Apply HIL_ACTUATOR_CONTROLS channels 0..3. NaN/inf are rejected (returns False) and
        the last valid command holds."""
        try:
            vals = (float(channels[0]), float(channels[1]), float(channels[2]), float(channels[3]))
        except (TypeError, ValueError, IndexError):
            self.rejected_commands += 1
            return False
        isfinite = math.isfinite            # (written out: every frame)
        if not (isfinite(vals[0]) and isfinite(vals[1]) and isfinite(vals[2]) and isfinite(vals[3])):
            self.rejected_commands += 1
            return False
        self.armed = bool(armed)
        self.actuators.set_channels(*vals, armed=self.armed)
        if self.frozen and self.armed and self.landed is None:
            if self.start == "air":
                self.frozen = False
                self.events.append(f"t={self.t:.2f} s: armed, world released from trim")
            elif vals[3] > LAUNCH_THROTTLE:
                self._launch()
        return True

    def _trim_velocity(self, e):
        """Body ground velocity at trim: the trim air-relative velocity plus the steady wind."""
        c = rotation_body_to_ned(*e)
        wn, we, wd = self.wind.steady_ned
        tr = self.trim
        return [tr.u + c[0][0] * wn + c[1][0] * we + c[2][0] * wd,
                tr.v + c[0][1] * wn + c[1][1] * we + c[2][1] * wd,
                tr.w + c[0][2] * wn + c[1][2] * we + c[2][2] * wd]

    def _launch(self):
        tr = self.trim
        e = euler_to_quaternion(0.0, tr.theta, self.heading)
        self.x = _state(self.x[0], self.x[1], self.x[2], *self._trim_velocity(e), *e, 0.0, 0.0, 0.0)
        self.frozen = False
        self.events.append(f"t={self.t:.2f} s: hand launch at {tr.Va:.1f} m/s")

    # -- stepping ------------------------------------------------------------------------------
    def step(self) -> None:
        """Advance one sensor period."""
        t = self.t
        if self.frozen or self.faults.faults or not self._fly_compiled(t):
            for i in range(self.n_sub):
                ts = t + i * self.h
                eff = self.actuators.step(self.h, ts, self.faults)
                if self.frozen:
                    continue
                x = self.x
                gu, gv, gw = self.wind.step(self.h, math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5]))
                wn, we, wd = self.wind.steady_ned
                self.x = rk4_step_c(self._coef, x, self.h, eff[0], eff[1], eff[2], eff[3],
                                    wn, we, wd, gu, gv, gw, float(self.actuators.thrust_scale))
                if self.x[2] >= 0.0:
                    self._touchdown(ts + self.h)
                    break
        self.time_usec += self.period_usec
        for f in self.faults.expire(self.t):
            self.events.append(f"t={self.t:.2f} s: fault ended: {f.describe()}")

    def _fly_compiled(self, t: float) -> bool:
        """The period's sub-steps of a flight without faults in one compiled call
        (:func:`fly_substeps`), the same numbers as the loop of :meth:`step`; False (nothing
        done) when the gusts' normals for them would start a new block (the loop draws it)."""
        wind, act = self.wind, self.actuators
        gusty = wind.active
        ahead = wind.normals_ahead(self.n_sub) if gusty else (_NO_NORMALS, 0)
        if ahead is None:
            return False
        command, gains, rate, lim = act.lag_inputs(self.h)
        self.x, lags, surfaces, wind_x, gust, k, touched = fly_substeps(
            self._coef, self.x, self.h, self.n_sub, tuple(act.state), command, gains, rate, lim, gusty, wind._x,
            wind.gust_body, ahead[0], ahead[1], (wind.su, wind.sv, wind.sw), (wind.lu, wind.lv, wind.lw),
            wind.steady_ned)
        act.settle(*lags, *surfaces)
        if gusty:
            wind.took(wind_x, gust, k)
        if touched >= 0:
            self._touchdown(t + touched * self.h + self.h)
        return True

    def _touchdown(self, t: float):
        pn, pe, pd, u, v, w, e0, e1, e2, e3, p, q, r = self.x
        c = rotation_body_to_ned(e0, e1, e2, e3)
        vn = c[0][0] * u + c[0][1] * v + c[0][2] * w
        ve = c[1][0] * u + c[1][1] * v + c[1][2] * w
        vd = c[2][0] * u + c[2][1] * v + c[2][2] * w
        phi, theta, psi = quaternion_to_euler(e0, e1, e2, e3)
        self.landed = {"t": t, "speed": math.sqrt(u * u + v * v + w * w),
                       "ground_speed": math.hypot(vn, ve), "vertical_speed": vd,
                       "roll": phi, "pitch": theta, "yaw": psi, "north": pn, "east": pe}
        self.x = _state(pn, pe, 0.0, 0.0, 0.0, 0.0, e0, e1, e2, e3, 0.0, 0.0, 0.0)
        self.frozen = True
        self.events.append(f"t={t:.2f} s: touchdown at {self.landed['speed']:.1f} m/s, "
                           f"sink {vd:.1f} m/s, roll {math.degrees(phi):.0f} deg, "
                           f"pitch {math.degrees(theta):.0f} deg")

    # -- outputs -------------------------------------------------------------------------------
    def truth(self) -> Truth:
        """The true state at the current time, as the sensors see it."""
        if not self.frozen:                  # in flight: one compiled kernel
            eff = self.actuators.effective
            gu, gv, gw = self.wind.gust_body
            wn, we, wd = self.wind.steady_ned
            x = self.x
            phi, theta, psi, vn, ve, vd, fx, fy, fz, va, alpha, beta, c = flight_outputs_c(
                self._coef, x, eff[0], eff[1], eff[2], eff[3], wn, we, wd, gu, gv, gw,
                float(self.actuators.thrust_scale))
            return Truth(self.t, x[0], x[1], x[2], vn, ve, vd, phi, theta, psi, x[10], x[11], x[12], fx, fy, fz,
                         va, alpha, beta, c)
        # frozen: held in the hand, resting on the ground, or (airborne start, before release)
        # held still in the trim airflow, a wind tunnel, so every sensor agrees; the reaction
        # cancels gravity and nothing moves
        pn, pe, pd, u, v, w, e0, e1, e2, e3, p, q, r = self.x
        c = rotation_body_to_ned(e0, e1, e2, e3)
        phi, theta, psi = quaternion_to_euler(e0, e1, e2, e3)
        wn, we, wd = self.wind.steady_ned
        gu, gv, gw = self.wind.gust_body
        wu = c[0][0] * wn + c[1][0] * we + c[2][0] * wd + gu
        wv = c[0][1] * wn + c[1][1] * we + c[2][1] * wd + gv
        ww = c[0][2] * wn + c[1][2] * we + c[2][2] * wd + gw
        g = self.af.g
        fx, fy, fz = -g * c[2][0], -g * c[2][1], -g * c[2][2]
        if self.start == "ground" or self.landed is not None:
            va, alpha, beta = air_data(-wu, -wv, -ww)
        else:
            va, alpha, beta = air_data(u - wu, v - wv, w - ww)
        return Truth(self.t, pn, pe, pd, 0.0, 0.0, 0.0, phi, theta, psi, 0.0, 0.0, 0.0, fx, fy, fz, va, alpha,
                     beta, c)

    def sample(self) -> SensorFrame:
        """Every sensor reading at the current time."""
        self._truth = tr = self.truth()
        return self.sensors.sample(self.time_usec, tr)

    def wind_ned(self, tr: Truth) -> list:
        """The wind the aircraft is in, NED (m/s): the steady wind and the gusts (body axes) rotated."""
        wind_n, wind_e, wind_d = self.wind.steady_ned
        gu, gv, gw = self.wind.gust_body
        c = tr.c_bn
        return [wind_n + c[0][0] * gu + c[0][1] * gv + c[0][2] * gw,
                wind_e + c[1][0] * gu + c[1][1] * gv + c[1][2] * gw,
                wind_d + c[2][0] * gu + c[2][1] * gv + c[2][2] * gw]

    @property
    def state(self) -> int:
        """ZAGI_WORLD_STATE.state: frozen, flying or landed (:mod:`contract.states`)."""
        return WORLD_LANDED if self.landed else (WORLD_FROZEN if self.frozen else WORLD_FLYING)

    def truth_row(self) -> list:
        """The ground truth now, a row of ``truth.csv`` (:data:`contract.truthfile.TRUTH_FIELDS`),
        of the truth the last :meth:`sample` saw (the frame's)."""
        tr = self._truth if self._truth is not None and self._truth.t == self.t else self.truth()
        return [self.t, tr.pn, tr.pe, tr.pd, tr.vn, tr.ve, tr.vd, tr.va, tr.alpha, tr.beta, *self.wind_ned(tr),
                *(float(v) for v in self.actuators.effective), self.state, len(self.faults.faults),
                tr.phi, tr.theta, tr.psi]

    def fault_units(self) -> list[Unit]:
        return sorted({f.unit for f in self.faults.faults})
