"""State estimation of Chs. 4-7: the book's filters as a library (pure numpy, no I/O).

``make_filter(kind, F, B, H, Q, R, x0, P0, **options)`` builds one; ``step(z, u)`` returns a
:class:`StepResult` with ``x``, ``P``, ``innovation``, ``beta``, ``threshold``, ``fault``
(``"none"``, ``"sensor"``, ``"actuator"``), ``scale`` (S*) and ``fading`` (Lambda*).

=============  ===============================================  ===================
kind           filter                                           book
=============  ===============================================  ===================
okf            optimal Kalman filter                            Table 4.1
rkf_single     robust KF, single measurement-noise scale factor Eqs. 5.1-5.8
rkf_multiple   robust KF, multiple MNSF                         Eqs. 5.9-5.13
q_adaptive     Q-adaptation with multiple fading factors       Eqs. 6.1-6.6
rakf           robust adaptive KF: detection, isolation, R/Q   Fig. 6.1, Eqs. 6.7-6.11
rakf_bank      RAKF: hypothesis-bank isolation, fault estimation Fig. 6.1 generalised (ours)
gating         per-measurement innovation gate (PX4 EKF2)       not in the book: the baseline
iae, rae       innovation / residual based adaptive baselines  Sec. 4.6.2-4.6.3
=============  ===============================================  ===================

Chapter 7's air-data FDI with federated fusion is :class:`AirDataFDI` (:mod:`.airdata`).

Options: ``alpha`` (significance of the chi-square test, default 0.01), ``window`` (mu, default
10), ``q_r`` and ``V`` (RAKF isolation filter, Eq. 6.11), ``evidence``, ``linger``, ``max_faults``, ``freeze_steps``, ``shadow`` and ``rivals`` (rakf_bank), ``gate`` (sigmas of the gating
filter, default 5), ``G`` (process-noise input matrix), and ``f``/``h`` for the EKF form (F, B, H
may also be callables returning Jacobians).
"""

import numpy as np

from . import kernels
from .airdata import AirDataFDI, AirDataResult
from .gating import GatingKalmanFilter
from .adaptive import FadingKalmanFilter, InnovationAdaptiveFilter, ResidualAdaptiveFilter, fading_factors
from .kalman import KalmanFilter, StepResult, chi2_isf, chi2_threshold, guard_covariance
from .fault_estimation import FaultEstimator
from .rakf import RobustAdaptiveKalmanFilter
from .rakf_bank import BankRobustAdaptiveKalmanFilter
from .robust import RobustKalmanFilter, multiple_scale_factors, single_scale_factor
from .stability import filter_poles, is_stable

KINDS = ("okf", "rkf_single", "rkf_multiple", "q_adaptive", "rakf", "rakf_bank", "iae", "rae", "gating")


def make_filter(kind: str, F, B, H, Q, R, x0, P0, **options):
    """Build a filter of ``kind`` (see the module docstring)."""
    if kind == "okf":
        return KalmanFilter(F, B, H, Q, R, x0, P0, **options)
    if kind == "rkf_single":
        return RobustKalmanFilter(F, B, H, Q, R, x0, P0, multiple=False, **options)
    if kind == "rkf_multiple":
        return RobustKalmanFilter(F, B, H, Q, R, x0, P0, multiple=True, **options)
    if kind == "q_adaptive":
        return FadingKalmanFilter(F, B, H, Q, R, x0, P0, **options)
    if kind == "rakf":
        return RobustAdaptiveKalmanFilter(F, B, H, Q, R, x0, P0, **options)
    if kind == "rakf_bank":
        return BankRobustAdaptiveKalmanFilter(F, B, H, Q, R, x0, P0, **options)
    if kind == "iae":
        return InnovationAdaptiveFilter(F, B, H, Q, R, x0, P0, **options)
    if kind == "rae":
        return ResidualAdaptiveFilter(F, B, H, Q, R, x0, P0, **options)
    if kind == "gating":
        return GatingKalmanFilter(F, B, H, Q, R, x0, P0, **options)
    raise ValueError(f"unknown filter kind {kind!r}; choose from {', '.join(KINDS)}")


__all__ = ["AirDataFDI", "AirDataResult", "KINDS", "make_filter", "StepResult", "KalmanFilter", "RobustKalmanFilter",
           "FadingKalmanFilter", "GatingKalmanFilter", "RobustAdaptiveKalmanFilter", "BankRobustAdaptiveKalmanFilter",
           "FaultEstimator", "InnovationAdaptiveFilter",
           "ResidualAdaptiveFilter", "chi2_isf", "chi2_threshold", "guard_covariance", "single_scale_factor",
           "multiple_scale_factors", "fading_factors", "filter_poles", "is_stable", "warm_up"]


#: the channels of the navigation filter's noise check (its frame is a tuple of this many floats,
#: a type of its own to the compiled kernel)
NOISE_CHANNELS = 21


def warm_up(model=None, part: int | None = None) -> None:
    """Call every kernel once with the argument types the flight uses, so numba loads (or, the
    first time on a machine, compiles) them now -- at start-up, not in the middle of the first
    flight, where a second's stall would hold a ground station's command past its timeout.
    ``model``: the airframe model, whose derivative the book filter's model uses. ``part`` 0 or 1:
    only that half (the model's kernels are in half 0), so that two processes compile them at
    once on a fresh machine -- each kernel takes numba 2-11 s (``groundstation.stack.compile_kernels``)."""
    if model is not None and part != 1:
        from zagi_airframe.aerodynamics import coefficients
        from zagi_airframe.dynamics import derivative, euler_derivative_c, euler_rk4_c
        derivative(model, (0.0, 0.0, -100.0, 10.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0.0, 0.5, 0.0, 0.0)
        s = (0.0, 0.0, -100.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        euler_rk4_c(coefficients(model), s, 0.1, 0.0, 0.5, 0.0, 0.0)
        euler_derivative_c(coefficients(model), s, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0)
    n = 9
    eye = np.eye(n)
    x = np.zeros(n)
    i3, z3 = np.eye(3), np.array([10.0, 0.0, 0.5])
    if part != 1:
        kernels.guard(eye, 1e-12)
        kernels.nis(x, eye)
        kernels.innovate(eye, eye, eye, eye, eye, x, x)
        fading_factors(eye, eye, eye, eye, eye)
        kernels.airdata_local_step(np.zeros(3), i3, i3, i3, i3, i3, i3, i3, z3, z3)
    if part != 0:
        kernels.joseph_update(x, eye, eye, x, eye, 1e-12)
        kernels.bank_step(x, eye, np.zeros((n, 5)), eye, x, x, eye, np.zeros((14, n)), np.array([eye] * 14),
                          np.array([eye] * 14), x, 9, 1.0)
        kernels.bank_step_direct(x, eye, np.zeros((n, 5)), x, eye, np.zeros((14, n)), np.array([eye] * 14),
                                 np.ones((14, n)), x, 9, 1.0)
        xa, pa, ha, _, _ = kernels.augmented_predict(np.zeros(n + 2), np.eye(n + 2), eye, np.zeros((n, 5)), eye, x, x, x,
                                                     eye, eye, np.zeros(5), np.array([0]), np.array([0]),
                                                     np.zeros((1, 2)))
        kernels.augmented_update(xa, pa, ha, x, eye, eye)
        multiple_scale_factors(eye, eye, eye)
        kernels.airdata_sets_step(np.zeros((3, 3)), np.array([i3, i3, i3]), i3, i3, i3, i3, i3, i3,
                                  np.array([z3, z3, z3]), z3)
        kernels.federated(np.zeros((3, 3)), np.array([i3, i3, i3]))
        # the noise check's frame: the navigation filter's channels as a tuple of floats
        kernels.noise_accumulate((0.0,) * NOISE_CHANNELS, np.ones(NOISE_CHANNELS, dtype=np.bool_),
                                 np.zeros((7, NOISE_CHANNELS)))
        x3, p3 = np.zeros((4, 3)), np.array([np.eye(3)] * 4)
        kernels.heading_bank_step(x3, p3, np.ones((4, 3), dtype=np.bool_), 0.0, 0.0, 0.0, 0.0, 0.0,
                                  (True, True, True), (0.0, 0.0), (0.0, 0.0), np.ones(3), np.zeros(4),
                                  np.zeros(4, dtype=np.int64))
        kernels.heading_window(np.zeros((10, 4, 2)), 0, np.zeros(4), np.zeros(4, dtype=np.int64), np.ones(4),
                               np.zeros((4, 2)))
