"""The fuzzy controller family of Chapter 11 (CTRL_TYPE 3).

Three Mamdani PD-type controllers (Sec. 11.2, Fig. 11.4) on the error e(t) and its change
e(t) - e(t - 1) over the book's 0.1 s step:

- altitude: h_ref - h -> theta_ref (ranges +-400 m, +-100, +-0.1745 rad; K3 = 46.46, Table 11.2);
- airspeed: V_ref - V -> throttle change (+-20 m/s, +-20, +-1); "zero is the actual dt input"
  (Sec. 11.2.1), so the output moves the throttle from where it is;
- heading: chi_ref - chi -> phi_ref (+-5 rad, +-1, +-0.349 rad; Sec. 11.2.2).

Inputs have five triangular membership functions (NB NK S PK PB), outputs seven (NB NO NK S PK
PO PB), evenly spread over the normalised ranges; the 25 rules are Table 11.1; inference is
min-max (Eqs. 11.8-11.10) with centroid defuzzification. The control surface (Fig. 11.8) is
computed once on a grid and interpolated bilinearly in flight (:func:`surface`,
:func:`infer` is the direct inference the tests compare it with). K1, K2, K3 scale error,
change and output (FZ_* parameters). The inner loops are Chapter 9's (the book: "the one that
was previously used in the classical method is used"): pitch and roll attitude loops of
:class:`~autopilot.control.pid.PidFamily`.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from .types import Command, Surfaces
from .blocks import clamp
from .pid import PidFamily, energy_speed_error

IN_LABELS = ("NB", "NK", "S", "PK", "PB")
OUT_LABELS = ("NB", "NO", "NK", "S", "PK", "PO", "PB")
#: Table 11.1: row e(t), column e(t) - e(t-1)
RULES = (("NB", "NB", "NO", "NK", "S"),
         ("NB", "NO", "NK", "S", "PK"),
         ("NO", "NK", "S", "PK", "PO"),
         ("NK", "S", "PK", "PO", "PB"),
         ("S", "PK", "PO", "PB", "PB"))
IN_CENTRES = np.linspace(-1.0, 1.0, 5)
OUT_CENTRES = np.linspace(-1.0, 1.0, 7)
Y = np.linspace(-1.0, 1.0, 401)                   # the output universe for the centroid
GRID = np.linspace(-1.0, 1.0, 81)                 # the precomputed surface's nodes
STEP = 0.1                                        # s: the book's sampling step
#: (error range, change range, output range) of Secs. 11.2.1-11.2.2
RANGES = {"h": (400.0, 100.0, 0.1745), "v": (20.0, 20.0, 1.0), "psi": (5.0, 1.0, 0.349)}


def triangle(x, centre: float, half_width: float):
    return np.maximum(0.0, 1.0 - np.abs(np.asarray(x, float) - centre) / half_width)


def memberships(x: float) -> np.ndarray:
    """Degrees of the five input sets at the normalised input ``x`` (clipped to [-1, 1])."""
    return triangle(clamp(x, -1.0, 1.0), IN_CENTRES, 0.5)


def infer(e: float, de: float) -> float:
    """Direct Mamdani inference: min for AND (Eq. 11.8), max over the rules (Eq. 11.10),
    centroid of the clipped output sets. Inputs and output normalised to [-1, 1]."""
    me, mde = memberships(e), memberships(de)
    agg = np.zeros_like(Y)
    for i, row in enumerate(RULES):
        for j, label in enumerate(row):
            w = min(me[i], mde[j])
            if w > 0.0:
                k = OUT_LABELS.index(label)
                agg = np.maximum(agg, np.minimum(w, triangle(Y, OUT_CENTRES[k], 1.0 / 3.0)))
    total = agg.sum()
    return float((agg * Y).sum() / total) if total > 0 else 0.0


@lru_cache(maxsize=1)
def surface() -> np.ndarray:
    """The control surface on GRID x GRID (rows: e, columns: change of e), Fig. 11.8."""
    return np.array([[infer(e, de) for de in GRID] for e in GRID])


def lookup(e: float, de: float) -> float:
    """Bilinear interpolation of :func:`surface` (the 100 Hz loop's inference)."""
    s = surface()
    n = len(GRID) - 1
    x = (clamp(e, -1.0, 1.0) + 1.0) * 0.5 * n
    y = (clamp(de, -1.0, 1.0) + 1.0) * 0.5 * n
    i, j = min(int(x), n - 1), min(int(y), n - 1)
    fx, fy = x - i, y - j
    return float((1 - fx) * (1 - fy) * s[i, j] + fx * (1 - fy) * s[i + 1, j]
                 + (1 - fx) * fy * s[i, j + 1] + fx * fy * s[i + 1, j + 1])


class FuzzyPD:
    """One PD-type fuzzy controller: scaled inputs, the surface, scaled output."""

    def __init__(self, ranges, k1: float, k2: float, k3: float):
        self.e_range, self.de_range, self.out_range = ranges
        self.k1, self.k2, self.k3 = k1, k2, k3
        self.prev = None

    def __call__(self, e: float) -> float:
        de = 0.0 if self.prev is None else e - self.prev
        self.prev = e
        y = lookup(self.k1 * e / self.e_range, self.k2 * de / self.de_range)
        return self.k3 * self.out_range * y


class FuzzyFamily:
    name = "fuzzy"

    def __init__(self, params, model=None):
        self.params = params          # the rule base is Table 11.1; the model is not used
        self.inner = PidFamily(params)
        self.theta_ref = self.phi_ref = 0.0
        self.last = Surfaces()
        self._build()
        self.throttle = params["CTRL_TRIM_DT"]
        self._t = 0.0
        self._next = 0.0

    def _build(self):
        p = self.params
        self.h = FuzzyPD(RANGES["h"], p["FZ_K1_H"], p["FZ_K2_H"], p["FZ_K3_H"])
        self.v = FuzzyPD(RANGES["v"], p["FZ_K1_V"], p["FZ_K2_V"], p["FZ_K3_V"])
        self.psi = FuzzyPD(RANGES["psi"], p["FZ_K1_PSI"], p["FZ_K2_PSI"], p["FZ_K3_PSI"])
        self._key = tuple(p[k] for k in ("FZ_K1_H", "FZ_K2_H", "FZ_K3_H", "FZ_K1_V", "FZ_K2_V", "FZ_K3_V",
                                         "FZ_K1_PSI", "FZ_K2_PSI", "FZ_K3_PSI"))

    def engage(self, nav, last: Surfaces | None) -> None:
        self.inner.engage(nav, last)
        self.throttle = last.throttle if last is not None else self.params["CTRL_TRIM_DT"]
        self.theta_ref = nav.theta if last is not None else self.params["CTRL_TRIM_THETA"]
        self.phi_ref = nav.phi if last is not None else 0.0
        self.h.prev = self.v.prev = self.psi.prev = None
        self._next = self._t

    def step(self, nav, cmd: Command, dt: float, m=None) -> Surfaces:
        p = self.params
        key = tuple(p[k] for k in ("FZ_K1_H", "FZ_K2_H", "FZ_K3_H", "FZ_K1_V", "FZ_K2_V", "FZ_K3_V",
                                   "FZ_K1_PSI", "FZ_K2_PSI", "FZ_K3_PSI"))
        if key != self._key:
            self._build()
        self._t += dt
        if self._t >= self._next - 1e-9:                   # the outer loops at the book's 0.1 s
            self._next = self._t + STEP
            th_lim, bank = p["PID_THETA_LIM"], p["NAV_BANK_LIM"]
            if cmd.pitch_limit is not None:          # scaled to a named fault's authority left
                th_lim = min(th_lim, cmd.pitch_limit)
            if cmd.bank_limit is not None:
                bank = min(bank, cmd.bank_limit)
            self.theta_ref = p["CTRL_TRIM_THETA"] + clamp(self.h(cmd.h - nav.h), -th_lim, th_lim)
            # with the elevator lost the throttle flies the total energy, as the PID family's does
            e_v = energy_speed_error(cmd, nav) if cmd.elevator_lost else cmd.airspeed - nav.airspeed
            self.throttle = clamp(self.throttle + self.v(e_v), 0.0, 1.0)
            err = (cmd.chi - nav.chi + math.pi) % (2 * math.pi) - math.pi
            self.phi_ref = clamp(self.psi(err), -bank, bank)
        inner = Command(h=cmd.h, airspeed=cmd.airspeed, chi=cmd.chi,
                        phi=self.phi_ref if cmd.phi is None else cmd.phi,
                        theta=self.theta_ref if cmd.theta is None else cmd.theta,
                        throttle=self.throttle if cmd.throttle is None else cmd.throttle,
                        bank_limit=cmd.bank_limit, pitch_limit=cmd.pitch_limit)
        self.last = self.inner.step(nav, inner, dt, m)
        return self.last
