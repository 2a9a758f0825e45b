"""The estimation library (Chs. 4-6) on the pure math and on the book's own cases."""

import json
from pathlib import Path

import numpy as np
import pytest

from autopilot.estimation import (KINDS, chi2_threshold, filter_poles, is_stable, make_filter,
                                  multiple_scale_factors, single_scale_factor)
from zagi_lab import book_model as bm
from zagi_lab import bookcases as bc

SEEDS = range(5)


def test_chi2_thresholds_are_the_books():
    assert chi2_threshold(0.05, 9) == pytest.approx(16.919, abs=1e-3)     # Sec. 5.4
    assert chi2_threshold(0.01, 9) == pytest.approx(21.666, abs=1e-3)     # Sec. 6.4 (21.7)
    with pytest.raises(ValueError):
        chi2_threshold(1.5, 9)


def test_okf_equals_the_textbook_equations():
    rng = np.random.default_rng(1)
    F, B = bm.discrete()
    H, Q, R = np.eye(9), 1e-3 * np.eye(9), np.diag(bm.SIGMA ** 2)
    f = make_filter("okf", F, B, H, Q, R, np.zeros(9), np.eye(9))
    x, P = np.zeros(9), np.eye(9)
    for _ in range(50):
        z, u = rng.standard_normal(9), rng.standard_normal(4) * 0.1
        xp, pp = F @ x + B @ u, F @ P @ F.T + Q                            # (4.3), (4.4)
        e = z - H @ xp                                                     # (4.7)
        K = pp @ H.T @ np.linalg.inv(H @ pp @ H.T + R)                     # (4.9)
        x, P = xp + K @ e, (np.eye(9) - K @ H) @ pp                        # (4.10), (4.11)
        r = f.step(z, u)
        assert r.beta == pytest.approx(float(e @ np.linalg.inv(H @ pp @ H.T + R) @ e))   # (5.6)
    assert np.allclose(r.x, x, atol=1e-9) and np.allclose(r.P, P, atol=1e-9)
    assert np.allclose(r.P, r.P.T) and np.all(np.linalg.eigvalsh(r.P) > 0)


def test_false_alarms_match_the_significance():
    case = bc.Case("clean", "no fault", "", [], filters=("okf",))
    rates = [np.mean(bc.simulate(case, seed=s)["filters"]["okf"]["beta"][50:] > chi2_threshold(0.01, 9)) for s in SEEDS]
    assert 0.003 < np.mean(rates) < 0.02               # alpha = 1 %


def test_scale_factors():
    R = np.diag(bm.SIGMA ** 2)
    hph = 0.01 * np.eye(9)
    e = np.zeros(9)
    e[3] = 5.0
    assert single_scale_factor(np.zeros(9), hph, R) == 1.0
    assert single_scale_factor(e, hph, R) == pytest.approx((25 - 0.09) / np.trace(R))
    s = multiple_scale_factors(np.outer(e, e), hph, R)
    assert s[3, 3] == pytest.approx((25 - 0.01) / 0.17 ** 2) and np.allclose(np.delete(np.diag(s), 3), 1.0)


def _ratios(name, kind, states=None):
    case = bc.BY_NAME[name]
    out = []
    for s in SEEDS:
        run = bc.simulate(case, seed=s)
        out.append(bc.mean_abs_errors(run, kind, case.fault_window) / bc.mean_abs_errors(run, kind, case.normal_window))
    r = np.mean(out, axis=0)
    return r if states is None else r[[bc.IDX[x] for x in states]]


@pytest.mark.parametrize("name,channel", [("ch5_bias", "theta"), ("ch5_noise", "u"), ("ch5_zero", "h")])
def test_okf_degrades_and_mmnsf_does_not(name, channel):
    assert _ratios(name, "okf", [channel])[0] >= 5.0
    mm = _ratios(name, "rkf_multiple")
    measured = [i for i, s in enumerate(bm.STATES) if not (name == "ch5_zero" and s == "h")]
    assert np.all(mm[measured] <= 2.0)


@pytest.mark.parametrize("name", ["ch5_bias", "ch5_zero"])
def test_multiple_factors_beat_the_single_factor(name):
    case = bc.BY_NAME[name]
    single, multiple = [], []
    for s in SEEDS:
        run = bc.simulate(case, seed=s)
        single.append(bc.mean_abs_errors(run, "rkf_single", case.fault_window).mean())
        multiple.append(bc.mean_abs_errors(run, "rkf_multiple", case.fault_window).mean())
    assert np.mean(multiple) < np.mean(single)


def test_abrupt_faults_are_detected_in_their_step():
    case = bc.BY_NAME["ch5_abnormal"]
    run = bc.simulate(case, seed=0)
    for kind in case.filters:
        beta = run["filters"][kind]["beta"]
        assert np.all(beta[run["sensor"]] > run["threshold"])
        assert np.all(run["filters"][kind]["fault"][run["sensor"]] == "sensor") or kind == "okf"


@pytest.mark.parametrize("name", ["ch6_bias_actuator", "ch6_noise_actuator"])
def test_rakf_isolates_sensor_and_actuator_faults(name):
    case = bc.BY_NAME[name]
    sensor_ok, actuator_ok, false_alarm, act_ratio, sens_ratio = [], [], [], [], []
    for s in SEEDS:
        run = bc.simulate(case, seed=s)
        f = run["filters"]["rakf"]["fault"]
        sm, am = run["sensor"], run["actuator"]
        sensor_ok.append(np.mean(f[sm] == "sensor"))
        actuator_ok.append(np.mean(f[am] == "actuator"))
        false_alarm.append(np.mean(f[~(sm | am)] != "none"))
        lon = slice(0, 5)
        act_ratio.append(bc.mean_abs_errors(run, "rakf", (80, 90))[lon].mean()
                         / bc.mean_abs_errors(run, "okf", (80, 90))[lon].mean())
        sens_ratio.append(bc.mean_abs_errors(run, "rakf", case.fault_window)
                          / bc.mean_abs_errors(run, "rakf", case.normal_window))
    assert np.mean(sensor_ok) >= 0.95 and np.mean(actuator_ok) >= 0.95
    assert np.mean(false_alarm) <= 0.02
    assert np.mean(act_ratio) <= 1 / 3
    assert np.all(np.mean(sens_ratio, axis=0) <= 2.0)


def test_stability_of_the_steady_filter():
    F, B = bm.discrete()
    f = make_filter("okf", F, B, np.eye(9), bc.Q_BOOK, np.diag(bm.SIGMA ** 2), np.zeros(9), np.eye(9))
    for z in np.zeros((300, 9)):
        r = f.step(z, bm.U_BOOK)
    assert is_stable(F, np.eye(9), r.K) and np.max(np.abs(filter_poles(F, np.eye(9), r.K))) < 1


def test_ekf_form_with_callables():
    dt = 0.01
    f = lambda x, u: np.array([x[0] + dt * x[1], x[1] - dt * 9.81 * np.sin(x[0])])
    F = lambda x, u: np.array([[1.0, dt], [-dt * 9.81 * np.cos(x[0]), 1.0]])
    h = lambda x: np.array([np.sin(x[0])])
    H = lambda x: np.array([[np.cos(x[0]), 0.0]])
    kf = make_filter("okf", F, None, H, 1e-6 * np.eye(2), [[1e-4]], [0.0, 0.0], np.eye(2), f=f, h=h)
    rng = np.random.default_rng(0)
    x = np.array([0.5, 0.0])
    for _ in range(2000):
        x = f(x, None)
        r = kf.step(h(x) + 0.01 * rng.standard_normal(1))
    assert np.abs(r.x - x).max() < 0.05


def test_bad_construction_is_refused():
    with pytest.raises(ValueError, match="unknown filter kind"):
        make_filter("magic", np.eye(2), None, np.eye(2), np.eye(2), np.eye(2), np.zeros(2), np.eye(2))
    with pytest.raises(ValueError, match="R must be 2x2"):
        make_filter("okf", np.eye(2), None, np.eye(2), np.eye(2), np.eye(3), np.zeros(2), np.eye(2))
    with pytest.raises(ValueError, match="control matrix"):
        make_filter("rakf", np.eye(2), None, np.eye(2), np.eye(2), np.eye(2), np.zeros(2), np.eye(2))
    assert set(KINDS) >= {"okf", "rkf_single", "rkf_multiple", "rakf"}


def test_gating_rejects_only_the_measurement_outside_its_gate():
    """EKF2-style gating: a 30-sigma theta reading is rejected (bit 3) and not fused, the rest is."""
    F, Bd = bm.discrete(bm.DT)
    R = np.diag(bm.SIGMA ** 2)
    f = make_filter("gating", F, Bd, np.eye(9), 1e-4 * np.eye(9), R, np.zeros(9), np.eye(9), gate=5.0)
    okf = make_filter("okf", F, Bd, np.eye(9), 1e-4 * np.eye(9), R, np.zeros(9), np.eye(9))
    rng = np.random.default_rng(0)
    for _ in range(50):
        z = rng.standard_normal(9) * bm.SIGMA
        r, _ = f.step(z, np.zeros(4)), okf.step(z, np.zeros(4))
    assert r.rejected == 0 and r.fault == "none"
    z = rng.standard_normal(9) * bm.SIGMA
    z[3] += 30 * bm.SIGMA[3]
    x_before = f.x.copy()
    r, ro = f.step(z, np.zeros(4)), okf.step(z, np.zeros(4))
    assert r.rejected == 1 << 3 and r.fault == "sensor" and r.test_ratio[3] > 1 and (r.test_ratio[:3] < 1).all()
    assert abs(r.x[3] - (F @ x_before)[3]) < abs(ro.x[3] - (F @ x_before)[3]) / 5     # theta not pulled
    assert r.K[:, 3].tolist() == [0.0] * 9


def test_fault_matrix_rows_cover_every_channel_kind_and_actuator():
    from zagi_lab import fault_matrix as fm
    rows = fm.rows()
    assert len(rows) == 9 * len(fm.SENSOR_KINDS) + 4 * len(fm.ACTUATOR_KINDS)
    assert {r.channel for r in rows if not r.actuator} == set(bm.STATES)
    assert not fm.observable_under_book_u(fm.Row("loe90", "aileron"))     # the book's u never moves it
    assert fm.observable_under_book_u(fm.Row("loe50", "elevator"))
    res = fm.summarise(fm.sweep([fm.Row("bias", "theta"), fm.Row("loe90", "elevator")], ("okf", "rkf_multiple"),
                                range(2), jobs=1))
    by = {(s["row"], s["filter"]): s for s in res}
    bias = by[("sensor:theta:bias", "rkf_multiple")]
    assert bias["detected"] == 2 and bias["channel_pct"] > 90 and bias["vs_okf"] < 0.2
    assert by[("sensor:theta:bias", "okf")]["detected"] == 0
    assert by[("actuator:elevator:loe90", "rkf_multiple")]["verdict_pct"] == 0     # the RKF knows no actuators
    assert "sensor:theta:bias" in fm.table(res, ("okf", "rkf_multiple"))


def test_fault_matrix_size_scales_every_fault_and_size_one_is_the_table():
    """``--size`` sweeps faults of other sizes (the acceptance uses cases the table does not
    print): sigmas scale, a scale factor's error scales, an effectiveness loss scales down to none.
    The OKF's error in a bias grows with the bias, row by row with the sizes asked for."""
    import subprocess
    import sys
    from zagi_lab import fault_matrix as fm
    assert [fm.magnitude(k, 0.5) for k in ("bias", "drift", "scale", "zero", "loe50", "loe90", "stuck")] == \
        [5.0, 0.5, 2.0, None, 0.75, 0.55, None]
    assert fm.magnitude("loe90", 1.5) == 0.0 and fm.magnitude("loe90", 1.0) == fm.ACTUATOR_KINDS["loe90"]
    row = fm.Row("bias", "theta")
    small, table, big = (fm.run(row, "okf", 0, size=k)["error_ratio"] for k in (0.5, 1.0, 1.5))
    assert small < table < big
    # (size 1.0 is what the table flies: the default's run is it)
    assert fm.run(row, "okf", 0)["error_ratio"] == table
    script = Path(__file__).resolve().parents[1] / "scripts" / "fault_matrix.py"
    bad = subprocess.run([sys.executable, str(script), "--size", "0"], capture_output=True, text=True)
    assert bad.returncode == 2 and "--size must be in (0, 10]" in bad.stderr
    out = subprocess.run([sys.executable, str(script), "--size", "0.5", "--seeds", "1", "--rows", "sensor:theta:bias",
                          "--filters", "okf", "--json"], capture_output=True, text=True, check=True)
    assert abs(json.loads(out.stdout)[0]["error_ratio"] - small) < 1e-9


def test_rakf_bank_names_the_sensor_or_actuator_the_book_filter_cannot():
    """The hypothesis bank (one filter per sensor left out, one per actuator ignored) names the
    failed actuator and the failed sensor, where the book's isolation (blind to the elevator only)
    names no column and takes a noisy rate gyro for an actuator."""
    from zagi_lab import fault_matrix as fm
    book = fm.run(fm.Row("loe50", "elevator"), "rakf", 0)
    bank = fm.run(fm.Row("loe50", "elevator"), "rakf_bank", 0)
    assert book["channel_pct"] == 0 and bank["channel_pct"] > 90 and bank["verdict_pct"] > 90
    assert bank["error_ratio"] < fm.run(fm.Row("loe50", "elevator"), "okf", 0)["error_ratio"] / 3
    aileron = fm.run(fm.Row("loe90", "aileron"), "rakf_bank", 0)
    assert aileron["channel_pct"] > 90
    assert aileron["error_ratio"] < fm.run(fm.Row("loe90", "aileron"), "okf", 0)["error_ratio"] / 3
    noisy_q = fm.run(fm.Row("noise", "q"), "rakf_bank", 0)           # the book's RAKF: 87x, 10 % right
    assert noisy_q["channel_pct"] > 90 and noisy_q["error_ratio"] < 5
    zero_book, zero_bank = fm.run(fm.Row("zero", "u"), "rakf", 0), fm.run(fm.Row("zero", "u"), "rakf_bank", 0)
    assert zero_bank["channel_pct"] > 90 and zero_bank["error_ratio"] < zero_book["error_ratio"] / 3


def test_the_banks_filters_side_by_side_are_each_the_filter_alone():
    """:func:`kernels.bank_step_direct` (every hypothesis in one vectorised loop, Cholesky) is
    the general :func:`kernels.bank_step` (LAPACK's solve, Joseph form) where H = I and R is
    diagonal: the same statistics, estimates and covariances to rounding, for every hypothesis
    -- sensors left out, actuators ignored -- and, where a hypothesis's S is not positive
    definite, statistic inf with its prediction kept."""
    from autopilot.estimation import kernels
    rng = np.random.default_rng(7)
    n, m, p = 9, 9, 5
    F = np.eye(n) + 0.05 * rng.standard_normal((n, n))
    b = 0.3 * rng.standard_normal((n, p))
    q = np.diag(rng.uniform(1e-4, 1e-2, n))
    x = rng.standard_normal(n)
    xn = F @ x + 0.1 * rng.standard_normal(n)
    k = m + p
    hx = x + 0.1 * rng.standard_normal((k, n))
    a = rng.standard_normal((k, n, n))
    hp = np.einsum("kij,klj->kil", a, a) * 0.01 + 1e-3 * np.eye(n)
    hr_diag = np.tile(rng.uniform(1e-3, 1e-1, n), (k, 1))
    for i in range(m):
        hr_diag[i, i] *= 1e8                                 # "sensor i faulty"
    hr_diag[3, 5] = -1e6                                     # S of hypothesis 3 not positive definite
    z = xn + 0.05 * rng.standard_normal(n)
    stats, x_out, p_out = kernels.bank_step_direct(x, F, b, xn, q, hx, hp, hr_diag, z, m, 4.0)
    ref_stats, ref_x, ref_p = kernels.bank_step(x, F, b, np.eye(n), xn, xn.copy(), q, hx, hp,
                                                np.array([np.diag(r) for r in hr_diag]), z, m, 4.0)
    good = [h for h in range(k) if h != 3]
    np.testing.assert_allclose(stats[good], ref_stats[good], rtol=1e-8)
    np.testing.assert_allclose(x_out[good], ref_x[good], rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(p_out[good], ref_p[good], rtol=1e-6, atol=1e-10)
    assert np.array_equal(p_out, np.swapaxes(p_out, 1, 2))      # each covariance symmetric
    x_pred = xn + F @ (hx[3] - x)
    assert stats[3] == np.inf and np.allclose(x_out[3], x_pred, atol=1e-12)


def test_sole_observation_finds_the_state_only_one_sensor_sees():
    """h is measured by the barometer alone and moves nothing else the filter measures: without
    it h is unobservable; without any other sensor every state is still seen (theta through the
    speeds, q through theta, ...). A state two sensors see is no sensor's sole observation."""
    from autopilot.estimation.rakf_bank import sole_observation
    F, _ = bm.discrete(0.1)
    assert [sole_observation(F, np.eye(9), i) for i in range(9)] == [i == 4 for i in range(9)]
    H2 = np.vstack([np.eye(9), np.eye(9)[4]])                  # a second height sensor
    assert not sole_observation(F, H2, 4)


def test_rakf_bank_on_the_barometer_dead_reckons_the_height_and_does_not_cry_wolf_after():
    """The barometer is the height's only sensor: a spike train or a scaled reading on it used to
    leave the fault estimator's bias and the height walking together (error 49x and 30x of the
    fault-free window, alarms on a third of the fault-free steps after it); now the height is
    dead-reckoned from the model while the fault lasts -- the oracle that is told the fault and
    does without the sensor gets 2.4x and 3.6x -- and the fault is let go when it ends."""
    from zagi_lab import fault_matrix as fm
    for kind in ("spike", "scale", "noise"):
        bank = fm.run(fm.Row(kind, "h"), "rakf_bank", 0)
        assert bank["error_ratio"] < 6 and bank["false_alarm_rate"] < 0.02, (kind, bank)
        assert bank["channel_pct"] > 90
    blown = fm.run(fm.Row("scale", "h"), "rakf_bank", 16)      # a new fault both models fail was "gone"
    assert blown["error_ratio"] < 6 and blown["false_alarm_rate"] < 0.02, blown


def _barometer_estimator(fault, steps=80, seed=0):
    """A FaultEstimator for the barometer (h, index 4: the only observation of its state) run on
    the book's linear model from the truth, the sensor's reading faulted by ``fault(k)``; returns
    the estimator and the last step's true state."""
    from autopilot.estimation.fault_estimation import FaultEstimator
    from zagi_lab import fault_matrix as fm
    rng = np.random.default_rng(seed)
    F, B = bm.discrete(fm.DT)
    R, Q = np.diag(bm.SIGMA ** 2), bc.Q_BOOK
    x = np.zeros(9)
    est = FaultEstimator("sensor", 4, x, 0.01 * np.eye(9), R, window=bc.WINDOW, free=True)
    for k in range(steps):
        u = fm.input_signal(k * fm.DT, "varying")
        x_nom = est.x[:9].copy()
        x = F @ x + B @ u
        z = x + rng.standard_normal(9) * bm.SIGMA
        z[4] += fault(k)
        xn_pred = F @ x_nom + B @ u
        est.step(z, u, x_nom, F, B, np.eye(9), xn_pred, xn_pred, Q)
    return est, x


def test_the_barometers_constant_bias_twin_measures_the_height_the_free_walk_dead_reckons():
    """The barometer is the height's only sensor, so its fault estimator lets the bias walk freely
    and dead-reckons the height (docs/estimation.md: 3x the fault-free error on h bias and spike
    rows, what the oracle that does without it gets). Its twin reads the same sensor with a
    constant bias and drops a reading beyond the gate: a bias or a spike train leaves it
    consistent, and its height -- which still follows the barometer's changes -- is the better
    estimate; a drift (followed step by step by a constant bias's height, but leaving the dead
    reckoning) and a tenfold noise make it inconsistent, and the free walk stays the estimate."""
    bias, x = _barometer_estimator(lambda k: 2.0)
    tw = bias.consistent_form()
    assert tw is not None and abs(tw.params()[0] - 2.0) < 0.3
    assert abs(tw.x[4] - x[4]) < 0.3
    spikes, _ = _barometer_estimator(lambda k: 6.0 if k % 20 == 10 else 0.0)   # (the first is the onset)
    assert spikes.consistent_form() is not None
    drift, _ = _barometer_estimator(lambda k: 0.02 * k, steps=150)
    assert drift.consistent_form() is None
    noisy, _ = _barometer_estimator(lambda k: 9 * 0.2 * np.random.default_rng(k).standard_normal())
    assert noisy.consistent_form() is None
    # on the fault matrix (4 seeds): the h bias and spike rows below 2x and below the oracle's
    from zagi_lab import fault_matrix as fm
    for kind in ("bias", "spike"):
        bank = np.mean([fm.run(fm.Row(kind, "h"), "rakf_bank", s)["error_ratio"] for s in range(4)])
        oracle = np.mean([fm.run(fm.Row(kind, "h"), fm.ORACLE, s)["error_ratio"] for s in range(4)])
        assert bank < 2.0 and bank < 0.8 * oracle, (kind, bank, oracle)


def test_rakf_bank_names_the_rival_whose_parametric_form_explains_the_episode_better():
    """To the bank's blind filters a throttle at half and a drifting barometer are both a slow
    climb the other sensors do not contradict: without rivals the bank named the barometer on
    seeds 0 and 3 of the fault matrix's throttle-at-half row (verdict 1 % and 56 %) and the
    estimate was no better than the OKF's. The named fault and the bank's runners-up, each
    estimated in its parametric form from the same start, are compared by likelihood: the
    throttle's effectiveness explains the climb and every throttle reversal, and is named."""
    from zagi_lab import fault_matrix as fm
    row = fm.Row("loe50", "throttle")
    okf = np.mean([fm.run(row, "okf", s)["error_ratio"] for s in range(6)])
    bank = [fm.run(row, "rakf_bank", s) for s in range(6)]
    assert np.mean([r["error_ratio"] for r in bank]) < 0.7 * okf, (bank, okf)
    assert min(r["verdict_pct"] for r in bank) > 90 and min(r["channel_pct"] for r in bank) > 90, bank
    assert max(r["false_alarm_rate"] for r in bank) <= 0.01, bank
    without = [fm.run(row, "rakf_bank", s, options={"rivals": 0}) for s in (0, 3)]
    assert min(r["verdict_pct"] for r in without) < 60, without


def test_rakf_bank_lets_a_weak_actuator_fault_go_when_a_healthy_filter_explains_the_data_better():
    """A weak actuator fault (a rudder or a throttle at half, moving +-0.05 or +-0.1) differs from
    a healthy one by little in one step: its effectiveness is learnt over several reversals (a
    slow parameter walk), and when the fault ends the one-step test cannot see it -- without the
    healthy-filter test (``shadow``) the estimated half-lost throttle is reported for a third of
    the fault-free steps after it (seed 12: 33 %; before the offset prior the rudder at
    half, seeds 2 and 7, was too). The healthy filters started from the estimate every 6 s
    explain those steps better, and the fault is let go; the fault itself is still held."""
    from zagi_lab import fault_matrix as fm
    row = fm.Row("loe50", "rudder")
    for seed in (2, 7):
        okf = fm.run(row, "okf", seed)["error_ratio"]
        bank = fm.run(row, "rakf_bank", seed)
        assert bank["false_alarm_rate"] <= 0.01, (seed, bank)
        assert bank["error_ratio"] < okf / 3 and bank["channel_pct"] > 90, (seed, bank, okf)
    throttle = fm.Row("loe50", "throttle")
    assert fm.run(throttle, "rakf_bank", 12)["false_alarm_rate"] <= 0.01
    without = fm.run(throttle, "rakf_bank", 12, options={"shadow": 0})
    assert without["false_alarm_rate"] > 0.1, without


def test_rakf_bank_lets_a_stuck_rudder_that_works_again_go_within_its_first_seconds():
    """A rudder stuck at +0.25 from 40 to 70 s is estimated as effectiveness 0 and offset 0.25;
    once it works again its offset must be unlearnt. With the offset's prior at 1 rad (an offset
    the cheap explanation of any constant-command episode) seed 10 was still reported 28 times
    after 80 s; with the prior of a surface stuck anywhere in its range (0.3 rad,
    ``fault_estimation.OFFSET_PRIOR``) it is let go before then."""
    from zagi_lab import fault_matrix as fm
    r = fm.run(fm.Row("stuck", "rudder"), "rakf_bank", 10, detail=True)
    t = np.arange(1, fm.STEPS + 1) * fm.DT
    late = [f for f, tt in zip(r["faults"], t) if tt >= 80.0 and f != "none"]
    assert len(late) <= 3, len(late)
    assert r["channel_pct"] > 90 and r["false_alarm_rate"] <= 0.01, r


def test_rakf_bank_judges_a_new_fault_on_its_own_evidence_not_a_stale_episodes():
    """Seed 9 of the q-bias row: a chance alarm at 37 s left an aileron estimator in place whose
    parameters had looked healthy for 28 steps when the q gyro's bias came at 40 s. Judged against
    that stale episode's evidence the bias was first "the elevator" (error 2.98x); an alarm in an
    episode quiet for ``evidence`` steps is a new fault, judged on its own steps: q at once."""
    from zagi_lab import fault_matrix as fm
    r = fm.run(fm.Row("bias", "q"), "rakf_bank", 9, detail=True)
    first = next(i for i in range(400, 700) if r["faults"][i] != "none")
    assert first <= 401                          # the step of the onset (40.0 s) or the next
    assert (r["faults"][first], r["channels"][first]) == ("sensor", "q")
    assert r["error_ratio"] < 1.5 and r["channel_pct"] > 95, r


def test_rakf_bank_reviews_a_young_verdict_and_does_without_a_sensor_that_is_no_bias():
    """An abrupt q bias explains its first step as well as an elevator deflection does (seed 3:
    the first verdict is the elevator); until the episode is ``evidence`` steps old the verdict
    follows the evidence, so q is named within a few steps and the error stays near the
    fault-free one (it was 6.5x). A frozen or zeroed q is no bias: the estimate is the hypothesis
    filter's that never used the gyro (Table 5.7's view, judged on the other states)."""
    from zagi_lab import fault_matrix as fm
    o = fm.run(fm.Row("bias", "q"), "rakf_bank", 3, detail=True)
    first = [(f, c) for f, c in zip(o["faults"][400:], o["channels"][400:]) if f != "none"]
    assert o["error_ratio"] < 3.5 and first[5:].count(("sensor", "q")) > 0.97 * len(first[5:])
    for kind, limit in (("zero", 2.5), ("freeze", 3.5)):             # they were 4.2x and 5.0x
        r = fm.run(fm.Row(kind, "q"), "rakf_bank", 0)
        assert r["error_ratio"] < limit and r["channel_pct"] > 90, (kind, r)


def test_rakf_bank_names_a_frozen_sensor_by_its_repeated_reading():
    """A frozen reading agrees with the state at first and departs as the state moves, so other
    channels explained it nearly as well (w frozen: the channel named on 60 % of the alarms, q
    frozen: 2.5x); but no sensor with noise repeats itself bit for bit: after ``freeze_steps``
    identical readings the sensor is named and done without."""
    from zagi_lab import fault_matrix as fm
    for ch, limit in (("w", 2.0), ("r", 2.0), ("q", 2.0), ("beta", 2.0)):
        r = fm.run(fm.Row("freeze", ch), "rakf_bank", 0, detail=True)
        assert r["channel_pct"] > 95 and r["error_ratio"] < limit, (ch, r["channel_pct"], r["error_ratio"])
        assert 0.0 < r["delay"] <= 1.0 and r["false_alarm_rate"] < 0.01
    # a reading that moves is never frozen, however little it moves
    from autopilot.estimation import make_filter
    from zagi_lab.bookcases import Q_BOOK, WINDOW
    F, Bd = bm.discrete(fm.DT)
    f = make_filter("rakf_bank", F, Bd, np.eye(9), Q_BOOK, np.diag(bm.SIGMA ** 2), np.zeros(9), np.eye(9),
                    alpha=0.01, window=WINDOW)
    z = np.zeros(9)
    for i in range(30):
        z[2] = 1e-12 * (i % 2)                    # q flickers by 1e-12; the others are frozen at 0
        f.step(z, fm.input_signal(i * fm.DT, "book"))
    assert 2 not in f.frozen() and set(f.frozen()) == set(range(9)) - {2}


def test_the_oracle_is_the_bound_the_fault_matrix_reads_rows_against():
    """The oracle is the optimal filter told the fault: without the barometer the height can only
    be dead-reckoned, so even it is above 2x on the h rows -- the fault matrix's target there is
    not reachable by any filter that has to do without the sensor; elsewhere it is near 1."""
    from zagi_lab import fault_matrix as fm
    h = np.mean([fm.run(fm.Row("bias", "h"), fm.ORACLE, s)["error_ratio"] for s in range(3)])
    u = np.mean([fm.run(fm.Row("bias", "u"), fm.ORACLE, s)["error_ratio"] for s in range(3)])
    throttle = np.mean([fm.run(fm.Row("loe50", "throttle"), fm.ORACLE, s)["error_ratio"] for s in range(3)])
    assert h > 2.0 and u < 1.5 and throttle < 1.5
    assert fm.run(fm.Row("bias", "u"), fm.ORACLE, 0)["false_alarm_rate"] == 0.0    # it raises no alarms
    # a noisier sensor is still used, with the variance the oracle is told: on the barometer it is
    # still above 2x (20 seeds: 2.64x; doing without it, 2.82x) -- the h noise row is out of reach
    told = [fm.run(fm.Row("noise", "h"), fm.ORACLE, s)["error_ratio"] for s in range(3)]
    assert np.mean(told) > 2.0, told


def _linear_run(kind, faults, steps=1000, seed=0, **options):
    """The fault matrix's linear model with the given faults: ``faults(t, z, b)`` edits the
    measurement z or the true input matrix b in place (one of them is None). Returns per step
    (t, result, true state)."""
    from zagi_lab import fault_matrix as fm
    from zagi_lab.bookcases import Q_BOOK, WINDOW
    F, Bd = bm.discrete(fm.DT)
    f = make_filter(kind, F, Bd, np.eye(9), Q_BOOK, np.diag(bm.SIGMA ** 2), np.zeros(9), np.eye(9), alpha=0.01,
                    window=WINDOW, **options)
    rng = np.random.default_rng(seed)
    x, out = np.zeros(9), []
    for i in range(1, steps + 1):
        t = i * fm.DT
        u = fm.input_signal(t - fm.DT, "varying")
        b = Bd.copy()
        faults(t, None, b)
        x = F @ x + b @ u
        z = x + rng.standard_normal(9) * bm.SIGMA
        faults(t, z, None)
        out.append((t, f.step(z, u), x.copy()))
    return out


def test_rakf_bank_keeps_a_lasting_bias_verdict_and_decides_again_when_the_fault_changes():
    """A pitch bias from 30 to 50 s, then the elevator at 10 % from 60 to 80 s: every alarm of the
    bias names theta (a lasting verdict does not flip), the bias is forgotten when it ends, the
    elevator is named when it fails, and theta is estimated through the bias."""
    def faults(t, z, b):
        if b is not None and 60 <= t < 80:
            b[:, 0] *= 0.1
        if z is not None and 30 <= t < 50:
            z[3] += 10 * bm.SIGMA[3]
    run = _linear_run("rakf_bank", faults)
    named = lambda lo, hi: [(r.fault, r.channel_index) for t, r, _ in run if lo <= t < hi and r.fault != "none"]
    bias = named(30, 50)
    assert len(bias) > 190 and set(bias) == {("sensor", 3)}
    assert len(named(55, 60)) <= 2                              # forgotten when it ends
    elevator = named(60, 80)
    assert elevator and elevator.count(("actuator", 0)) > 0.9 * len(elevator)
    err = lambda lo, hi: np.mean([abs(r.x[3] - x[3]) for t, r, x in run if lo <= t < hi])
    assert err(30, 50) < 3 * err(10, 30)


def test_rakf_bank_falls_back_on_the_book_when_no_single_fault_explains_a_step():
    """Every rate gyro wrong at once is no single sensor or actuator: the filter scales R on every
    channel (the book's MNSF), names none, and stays finite."""
    def faults(t, z, b):
        if z is not None and t >= 30:
            z[[2, 6, 7]] += 5.0
    run = _linear_run("rakf_bank", faults, steps=500)
    late = [r for t, r, _ in run if t >= 31]
    assert all(np.isfinite(r.x).all() for _, r, _ in run)
    assert all(r.fault == "sensor" for r in late) and any(r.channel_index is None for r in late)


def test_fault_estimator_learns_a_bias_and_an_effectiveness():
    """The augmented filter of a named fault, alone on the linear model: a 10-sigma theta bias is
    learnt to 10 %, an elevator at half effectiveness to 0.1 (its input moves: doublets)."""
    from autopilot.estimation import FaultEstimator
    from zagi_lab import fault_matrix as fm
    from zagi_lab.bookcases import Q_BOOK
    F, Bd = bm.discrete(fm.DT)
    R = np.diag(bm.SIGMA ** 2)
    rng = np.random.default_rng(1)
    est_a = FaultEstimator("actuator", 0, np.zeros(9), np.eye(9) * 1e-2, R, window=20)
    est_b = FaultEstimator("sensor", 3, np.zeros(9), np.eye(9) * 1e-2, R, window=20)
    half = Bd.copy()
    half[:, 0] *= 0.5
    xa, xb = np.zeros(9), np.zeros(9)
    for i in range(1, 601):
        u = fm.input_signal((i - 1) * fm.DT, "varying")
        xa, xb = F @ xa + half @ u, F @ xb + Bd @ u
        za = xa + rng.standard_normal(9) * bm.SIGMA
        zb = xb + rng.standard_normal(9) * bm.SIGMA
        zb[3] += 10 * bm.SIGMA[3]
        for est, z in ((est_a, za), (est_b, zb)):
            x_nom = est.x[:9].copy()
            pred = F @ x_nom + Bd @ u
            est.step(z, u, x_nom, F, Bd, np.eye(9), pred, pred, Q_BOOK)
    assert est_b.params()[0] == pytest.approx(10 * bm.SIGMA[3], rel=0.1)
    assert est_a.params()[0] == pytest.approx(0.5, abs=0.1)
    assert est_a.significant() == [True] and est_b.significant() == [True]


def test_rakf_bank_compares_its_hypotheses_less_their_fault_free_baselines():
    """Where the model is not the aircraft, doing without one sensor fits fault-free data better
    than doing without another: here theta reads with 1.3 times the noise its R says (in flight
    the theta hypothesis was that sensor: a q-gyro bias was first named theta on 9 of 10 seeds).
    Summed as they are, the bank's statistics then favour "theta faulty" on every fault-free
    step, by 10-20 (the one-step threshold is 6.6), and any alarm would name it; less each
    hypothesis's fault-free mean (its baseline, learnt on healthy steps) the bias is gone."""
    from zagi_lab import fault_matrix as fm
    from zagi_lab.bookcases import Q_BOOK, WINDOW
    from autopilot.estimation import make_filter
    F, Bd = bm.discrete(fm.DT)
    raw, centred = [], []
    for seed in range(4):
        f = make_filter("rakf_bank", F, Bd, np.eye(9), Q_BOOK, np.diag(bm.SIGMA ** 2), np.zeros(9), np.eye(9),
                        alpha=0.01, window=WINDOW)
        rng = np.random.default_rng(seed)
        sig = bm.SIGMA.copy()
        sig[3] *= 1.3
        x = np.zeros(9)
        r_gap, c_gap = [], []
        for k in range(800):
            u = fm.input_signal(k * fm.DT, "varying")
            x = F @ x + Bd @ u
            f.step(x + rng.standard_normal(9) * sig, u)
            if k >= 300 and f.estimator is None:
                ev = f._evidence()
                as_is = ev + f.evidence * f.baseline()
                c_gap.append(ev[3] - np.median(np.delete(ev[:9], 3)))
                r_gap.append(as_is[3] - np.median(np.delete(as_is[:9], 3)))
        assert len(c_gap) > 200 and f.baseline()[3] < np.median(np.delete(f.baseline()[:9], 3)) - 0.3
        raw.append(np.mean(r_gap))
        centred.append(np.mean(c_gap))
    assert np.mean(raw) < -10 and np.mean(centred) > -6, (raw, centred)


def test_the_fault_estimators_mean_is_numpys_to_the_bit():
    """The scale factor's mean of squared innovations (:func:`fault_estimation._mean`) sums as
    numpy does: the same float for every length a window can have, and beyond."""
    from autopilot.estimation.fault_estimation import _mean
    rng = np.random.default_rng(3)
    for n in [*range(1, 40), 127, 128, 129, 300]:
        for _ in range(50):
            values = (rng.standard_normal(n) * 10.0 ** rng.integers(-6, 4)).tolist()
            assert _mean(values) == float(np.mean(values)), n


def test_the_fault_estimators_walks_follow_its_faults_and_its_noise():
    """The random walks the compiled step takes are rebuilt when a fault is added or removed and
    when the estimator is given another R (a noise level measured outside it), on any channel."""
    from autopilot.estimation.fault_estimation import BIAS_WALK, ETA_WALK, FaultEstimator
    R = np.diag(bm.SIGMA ** 2)
    est = FaultEstimator("sensor", 3, np.zeros(9), np.eye(9), R)
    kinds, idxs, walks = est._structure()
    assert kinds.tolist() == [0] and idxs.tolist() == [3] and walks[0, 0] == BIAS_WALK * bm.SIGMA[3]
    louder = R.copy()
    louder[3, 3] *= 4.0
    est.R = louder
    assert est._structure()[2][0, 0] == BIAS_WALK * 2.0 * bm.SIGMA[3]
    est.add("actuator", 1)
    kinds, idxs, walks = est._structure()
    assert kinds.tolist() == [0, 1] and idxs.tolist() == [3, 1] and walks[1, 0] == ETA_WALK
    est.remove(0)
    assert est._structure()[0].tolist() == [1]


def test_the_banks_rivals_put_off_give_the_numbers_of_rivals_opened_at_once():
    """The rivals of a fault episode are opened once its named fault is significant and stepped
    over the steps since (a chance alarm's episode, whose fault never is, runs none): every
    step's estimate, covariance, verdict and channel are those of rivals opened at the episode's
    start, to the bit -- on the book's model with chance alarms, a lost elevator and a drifting
    barometer."""
    from zagi_lab import fault_matrix as fm
    F, B = bm.discrete()
    R = np.diag(bm.SIGMA ** 2)
    rng = np.random.default_rng(11)
    x = np.zeros(9)
    q = np.sqrt(np.diag(bc.Q_BOOK))
    steps = []
    for k in range(900):
        u = fm.input_signal(k * bm.DT, "varying")
        b = B.copy()
        if 300 <= k < 500:
            b[:, 0] *= 0.5                                   # the elevator at half
        x = F @ x + b @ u + q * rng.standard_normal(9)
        z = x + bm.SIGMA * rng.standard_normal(9)
        if k >= 600:
            z[4] += 0.01 * (k - 600)                         # the barometer drifting (named late)
        steps.append((u, z))
    banks = []
    for defer in (True, False):
        f = make_filter("rakf_bank", F, B, np.eye(9), bc.Q_BOOK, R, np.zeros(9), np.eye(9), window=bc.WINDOW)
        f.defer_rivals = defer
        banks.append(f)

    def rivals(f):
        return {h: (r[0].x.tobytes(), r[0].P.tobytes(), r[1], list(r[2])) for h, r in f._rivals.items()}
    named, compared, late = set(), 0, 0
    for u, z in steps:
        late += banks[0]._deferred is not None and len(banks[0]._deferred[3]) > 10
        put_off, at_once = (f.step(z, u) for f in banks)
        assert (put_off.x.tobytes(), put_off.P.tobytes(), put_off.fault, put_off.channel_index) == (
            at_once.x.tobytes(), at_once.P.tobytes(), at_once.fault, at_once.channel_index)
        named.add(put_off.fault)
        if banks[0]._deferred is None and banks[0]._rivals:
            assert rivals(banks[0]) == rivals(banks[1])      # once open, the same rivals, to the bit
            compared += 1
    assert named >= {"sensor", "actuator"} and compared > 100 and late > 0
