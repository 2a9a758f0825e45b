"""The classical controllers of Chapter 9 (the ``pid`` family, CTRL_TYPE 0).

Longitudinal (Sec. 9.2)::

    theta_ref = theta_trim + sat(K_hp e_h - K_hd hdot + K_hi int e_h)          (9.24, PD outer loop)
    delta_e   = delta_e_trim + K_theta (theta_ref - theta) - K_q q + K_thi int(...)   (inner loop)
    delta_t   = delta_t_trim + K_vt (V_ref - V) + K_vi int(...)                  (speed P loop)

Lateral (Sec. 9.3)::

    phi_ref = sat(K_psi (chi_ref - chi))                                         (heading loop)
    delta_a = K_phi (phi_ref - phi) - K_p p + K_phii int(...)                    (roll angle, roll rate)
    delta_r = K_r washout(r),  washout = s / (s + 5)                              (yaw damper)

With the elevator lost (``Command.elevator_lost``: an elevon failed and the other flies the roll,
:func:`autopilot.control.mixer.allocate`; ours, not the book's) the pitch trims itself and so
does the speed, and the speed loop's error takes the total energy's height part,
``e_V + ENERGY_H g e_h / V``: the throttle flies the height.

Gains are the PID_* parameters (docs/control.md has the book's values, the checks on the SITL's
linearisation and what was retuned). Every output is saturated and every integrator stops
integrating while its output is saturated.
"""

from __future__ import annotations

import math

from .types import Command, Surfaces
from .blocks import Integrator, Washout, clamp


G = 9.81
#: the weight of the height error in the throttle's total-energy error while the elevator is lost
#: (Command.elevator_lost): 10 m low asks for the throttle of 2.4 m/s too slow at 12 m/s
ENERGY_H = 0.3


def energy_speed_error(cmd: Command, nav) -> float:
    """The speed error the throttle answers while the elevator is lost (Command.elevator_lost):
    the fixed elevator fixes the angle of attack and with it the speed, so the throttle climbs or
    sinks -- the total energy's error per unit of speed, e_V + ENERGY_H g e_h / V (ours)."""
    return cmd.airspeed - nav.airspeed + ENERGY_H * G * (cmd.h - nav.h) / max(nav.airspeed, 5.0)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class PidFamily:
    name = "pid"

    def __init__(self, params, model=None):
        self.params = params          # gains and trim are parameters (Ch. 9); the model is not used
        self.i_h = Integrator(0.3)      # limits: the largest correction each may make
        self.i_theta = Integrator(0.2)
        self.i_v = Integrator(0.3)
        self.i_phi = Integrator(0.2)
        self.i_chi = Integrator(0.4)    # rad of bank: a slip's straight flight (Command.course_trim)
        self.washout = Washout()
        self.last = Surfaces()
        self.theta_ref = 0.0
        self.phi_ref = 0.0
        self._takeover: Surfaces | None = None

    def engage(self, nav, last: Surfaces | None) -> None:
        """Take over from the outputs in use (``last``): at the next step the integrators are
        set so the outputs equal ``last`` (bumpless transfer). ``None`` starts fresh at trim."""
        self.i_h.value = self.i_phi.value = self.i_theta.value = self.i_v.value = self.i_chi.value = 0.0
        self.washout.z = 0.0
        self._takeover = last

    def step(self, nav, cmd: Command, dt: float, m=None) -> Surfaces:
        p = self.params
        lim_e, lim_a, lim_r = p["CTRL_ELEV_LIM"], p["CTRL_AIL_LIM"], p["CTRL_RUD_LIM"]
        # -- altitude -> pitch -> elevator --
        if cmd.theta is None:
            e_h = cmd.h - nav.h
            hdot = -nav.vd
            th_lim = p["PID_THETA_LIM"] if cmd.pitch_limit is None else min(p["PID_THETA_LIM"], cmd.pitch_limit)
            raw = p["PID_H_P"] * e_h - p["PID_H_D"] * hdot + self.i_h.value
            sat_hi, sat_lo = raw > th_lim, raw < -th_lim
            self.i_h.step(p["PID_H_I"] * e_h * dt, sat_hi, sat_lo)
            theta_ref = p["CTRL_TRIM_THETA"] + clamp(raw, -th_lim, th_lim)
        else:
            theta_ref = cmd.theta
        self.theta_ref = theta_ref
        e_th = theta_ref - nav.theta
        de_raw = p["CTRL_TRIM_DE"] + p["PID_THETA_P"] * e_th - p["PID_Q_P"] * nav.q + self.i_theta.value
        take = self._takeover
        if take is not None:
            self.i_theta.value = clamp(self.i_theta.value + take.elevator - de_raw, -0.2, 0.2)
            de_raw = p["CTRL_TRIM_DE"] + p["PID_THETA_P"] * e_th - p["PID_Q_P"] * nav.q + self.i_theta.value
        self.i_theta.step(p["PID_THETA_I"] * e_th * dt, de_raw > lim_e, de_raw < -lim_e)
        de = clamp(de_raw, -lim_e, lim_e)
        # -- airspeed -> throttle --
        if cmd.throttle is None:
            e_v = energy_speed_error(cmd, nav) if cmd.elevator_lost else cmd.airspeed - nav.airspeed
            dt_raw = p["CTRL_TRIM_DT"] + p["PID_V_P"] * e_v + self.i_v.value
            if take is not None:
                self.i_v.value = clamp(self.i_v.value + take.throttle - dt_raw, -0.3, 0.3)
                dt_raw = p["CTRL_TRIM_DT"] + p["PID_V_P"] * e_v + self.i_v.value
            self.i_v.step(p["PID_V_I"] * e_v * dt, dt_raw > 1.0, dt_raw < 0.0)
            thr = clamp(dt_raw, 0.0, 1.0)
        else:
            thr = clamp(cmd.throttle, 0.0, 1.0)
        # -- course -> roll -> aileron --
        bank = p["NAV_BANK_LIM"] if cmd.bank_limit is None else min(p["NAV_BANK_LIM"], cmd.bank_limit)
        if cmd.phi is None:
            e_chi = _wrap(cmd.chi - nav.chi)
            raw = p["PID_PSI_P"] * e_chi
            phi_ref = clamp(raw, -bank, bank)
            if cmd.course_trim:
                # the bank straight flight needs: the model's (Command.bank_trim), the rest found
                # by the course error's integral (ours); the limit is the turn's about it -- a
                # rudder hard over flies straight at 20 deg of bank, and a limit about level held
                # it there, away from home, unable to turn
                self.i_chi.step(p["PID_PSI_I"] * e_chi * dt, raw > bank, raw < -bank)
                most = p["NAV_BANK_LIM"] + abs(cmd.bank_trim)
                phi_ref = clamp(cmd.bank_trim + phi_ref + self.i_chi.value, -most, most)
            else:
                self.i_chi.value = 0.0
        else:
            phi_ref = clamp(cmd.phi, -bank, bank)
        self.phi_ref = phi_ref
        e_phi = phi_ref - nav.phi
        da_raw = p["PID_PHI_P"] * e_phi - p["PID_P_P"] * nav.p + self.i_phi.value
        if take is not None:
            self.i_phi.value = clamp(self.i_phi.value + take.aileron - da_raw, -0.2, 0.2)
            da_raw = p["PID_PHI_P"] * e_phi - p["PID_P_P"] * nav.p + self.i_phi.value
            self._takeover = None
        self.i_phi.step(p["PID_PHI_I"] * e_phi * dt, da_raw > lim_a, da_raw < -lim_a)
        da = clamp(da_raw, -lim_a, lim_a)
        # -- yaw damper --
        dr = clamp(p["PID_R_P"] * self.washout.step(nav.r, p["PID_R_WASHOUT"], dt), -lim_r, lim_r)
        self.last = Surfaces(de, thr, da, dr)
        return self.last
