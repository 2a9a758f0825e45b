"""Every sensor: sample mean and sigma against its configuration (10 000 samples each), ISA
barometry, specific force, Eq. 3.19 magnetometer, GPS rate and errors, Eq. 3.7 air data."""

import math

import numpy as np
import pytest

from contract import atmosphere, geodesy
from sitl import World, load_sensor_config
from contract.hil import ABS_PRESSURE, ACC_BITS, DIFF_PRESSURE, GYRO_BITS, MAG_BITS
from sitl.sensors import PRESET_DIR

N = 10_000


def frozen_samples(preset="default", n=N, **kw):
    """n sensor frames of the airborne start, frozen at trim: the truth is constant."""
    w = World(sensors=preset, **kw)
    tr = w.truth()
    frames = []
    for _ in range(n):
        frames.append(w.sample())
        w.step()
    return w, tr, frames


@pytest.fixture(scope="module")
def default_run():
    return frozen_samples("default")


def check(values, truth, sigma):
    values = np.asarray(values, dtype=float)
    assert abs(values.mean() - truth) < 0.05 * sigma + 1e-12, (values.mean(), truth, sigma)
    assert values.std(ddof=1) == pytest.approx(sigma, rel=0.05)


def test_gyro_mean_and_sigma(default_run):
    w, tr, frames = default_run
    cfg = w.sensor_cfg["gyro"]
    g = np.array([f.gyro for f in frames])
    # bias random walk adds sqrt(t) drift: 1e-5 * sqrt(100 s) = 1e-4 << sigma 2.3e-3
    for i, truth in enumerate((tr.p, tr.q, tr.r)):
        check(g[:, i], truth, cfg["sigma"][i] * math.sqrt(1 + 0.0))


def test_accelerometer_reads_specific_force(default_run):
    w, tr, frames = default_run
    a = np.array([f.acc for f in frames])
    # level trim: specific force = -g in body axes = (g sin(theta), 0, -g cos(theta))
    g, th = 9.81, w.trim.theta
    for i, truth in enumerate((g * math.sin(th), 0.0, -g * math.cos(th))):
        check(a[:, i], truth, w.sensor_cfg["accel"]["sigma"][i])
    assert tr.fx == pytest.approx(g * math.sin(th), abs=1e-9)


def test_magnetometer_follows_eq_3_19(default_run):
    w, tr, frames = default_run
    cfg = w.sensor_cfg["mag"]
    dip, dec, h0 = math.radians(cfg["dip"]), math.radians(cfg["declination"]), cfg["field"]
    ned = np.array([h0 * math.cos(dip) * math.cos(dec), h0 * math.cos(dip) * math.sin(dec), h0 * math.sin(dip)])
    c_bn = np.array(tr.c_bn)
    body = c_bn.T @ ned
    m = np.array([f.mag for f in frames])
    for i in range(3):
        check(m[:, i], body[i], cfg["sigma"][i])
    assert np.linalg.norm(m.mean(axis=0)) == pytest.approx(h0, rel=1e-3)


def test_barometer_is_isa(default_run):
    w, tr, frames = default_run
    alt_msl = w.home[2] - tr.pd
    p_true = atmosphere.pressure_at(alt_msl)
    check([f.abs_pressure_hpa * 100 for f in frames], p_true, w.sensor_cfg["baro"]["sigma"])
    # pressure altitude from Eq. 3.15 recovers the MSL altitude (within sigma_p / (rho g))
    alts = np.array([f.pressure_alt for f in frames])
    assert alts.mean() == pytest.approx(alt_msl, abs=0.05)
    temps = np.array([f.temperature_c for f in frames])
    assert temps.mean() == pytest.approx(15.0 - 0.0065 * alt_msl, abs=0.01)
    assert all(f.fields_updated & ABS_PRESSURE for f in frames)


def test_isa_reference_values():
    # standard atmosphere tables: 0 m 101325 Pa, 1000 m 89875 Pa, 2000 m 79495 Pa
    assert atmosphere.pressure_at(0.0) == pytest.approx(101325.0)
    assert atmosphere.pressure_at(1000.0) == pytest.approx(89875, abs=5)
    assert atmosphere.pressure_at(2000.0) == pytest.approx(79495, abs=10)
    for h in (-100.0, 0.0, 588.0, 3000.0):
        assert atmosphere.altitude_from_pressure(atmosphere.pressure_at(h)) == pytest.approx(h, abs=1e-6)


def test_air_data_suite(default_run):
    w, tr, frames = default_run
    cfg = w.sensor_cfg
    tas = np.array([f.tas for f in frames])
    aoa = np.array([f.aoa for f in frames])
    aos = np.array([f.aos for f in frames])
    for i in range(3):
        check(tas[:, i], tr.va, cfg["airspeed"]["sigma"])
        check(aoa[:, i], tr.alpha, cfg["aoa"]["sigma"])
    for i in range(2):
        check(aos[:, i], tr.beta, cfg["aos"]["sigma"])
    # the three TAS sensors are independent
    assert abs(np.corrcoef(tas[:, 0], tas[:, 1])[0, 1]) < 0.05
    # the pitot of HIL_SENSOR is TAS1: q_c = 1/2 rho V^2
    qc = np.array([f.diff_pressure_hpa * 100 for f in frames])
    assert qc == pytest.approx(0.5 * 1.2682 * tas[:, 0] ** 2)
    assert all(f.airdata_valid == 0xFF for f in frames)


def test_attitude_unit(default_run):
    w, tr, frames = default_run
    att = np.array([f.attitude for f in frames])
    for i, truth in enumerate((tr.phi, tr.theta, tr.psi)):
        check(att[:, i], truth, w.sensor_cfg["attitude"]["sigma"][i])


def test_fields_updated_are_honest(default_run):
    _, _, frames = default_run
    assert all(f.fields_updated == ACC_BITS | GYRO_BITS | MAG_BITS | 0x200 | DIFF_PRESSURE | 0x800 | 0x1000
               for f in frames)


def test_gps_rate_position_and_velocity(default_run, tmp_path):
    w, tr, frames = default_run
    fixes = [f for f in frames if f.gps is not None]
    assert len(fixes) == pytest.approx(N / 100 * 5, abs=1)          # 5 Hz over 100 s
    assert fixes[0].time_usec == 0 and fixes[1].time_usec == 200_000
    # velocity: truth + white noise of the configured sigma
    cfg = w.sensor_cfg["gps"]
    vn = np.array([f.gps["vn"] for f in fixes])
    assert vn.std(ddof=1) == pytest.approx(cfg["velocity_sigma"][0], rel=0.15)     # 500 samples
    g = fixes[0].gps
    assert g["fix_type"] == 3 and g["satellites"] == 10
    # Gauss-Markov error, stationary sigma: use a fast process to sample it densely
    fast = tmp_path / "fast.toml"
    text = (PRESET_DIR / "default.toml").read_text()
    fast.write_text(text.replace("rate = 5.0", "rate = 50.0").replace("gm_rate = 0.000909", "gm_rate = 50.0"))
    w2, tr2, frames2 = frozen_samples(str(fast), n=N * 2, sensor_rate=100)
    fixes2 = [f for f in frames2 if f.gps is not None]
    assert len(fixes2) >= N
    ned = np.array([geodesy.geodetic_to_ned(f.gps["lat"], f.gps["lon"], f.gps["alt"], w2.home) for f in fixes2])
    stat = w2.sensors.gps_stationary_sigma
    for i, truth in enumerate((tr2.pn, tr2.pe, tr2.pd)):
        check(ned[:, i], truth, stat[i])


def test_gps_noise_increment_multiplies_the_receivers_error():
    """Eq. 3.22 on the GPS: its noise is the receiver's Gauss-Markov error, and a noise increment
    of 10 on the north axis makes that axis's error ten times the fault-free one (same seed, same
    error), the other axes untouched."""
    from sitl.faults import make_fault
    fixes = []
    for faults in (None, make_fault("gps", 1, "noise_increment", 10.0, axis=1)):
        w, tr, frames = frozen_samples(n=500, seed=3, faults=faults)
        fixes.append(np.array([geodesy.geodetic_to_ned(f.gps["lat"], f.gps["lon"], f.gps["alt"], w.home)
                               for f in frames if f.gps is not None]))
    clean, noisy = fixes
    truth = np.array([tr.pn, tr.pe, tr.pd])
    assert np.allclose(noisy[:, 0] - truth[0], 10.0 * (clean[:, 0] - truth[0]), atol=1e-3)
    assert np.allclose(noisy[:, 1:], clean[:, 1:], atol=1e-6)
    assert np.abs(clean[:, 0] - truth[0]).max() > 0.05        # an error there to multiply


def test_gm_stationary_sigma_does_not_depend_on_rate():
    """The GPS error's Gauss-Markov process has the same stationary sigma at 1, 5 and 20 Hz: its
    driving noise is scaled to the rate (the sigma given is that of one gm_step)."""
    import copy
    from sitl.faults import FaultTable
    from sitl.sensors.suite import SensorSuite
    cfg = load_sensor_config("default")
    k = cfg["gps"]["gm_rate"]
    expect = cfg["gps"]["gm_sigma"][0] / math.sqrt(1 - math.exp(-2 * k))
    assert World(sensors="default").sensors.gps_stationary_sigma[0] == pytest.approx(expect)   # about 4.9 m
    steps = {}
    for rate in (1.0, 5.0, 20.0):
        c = copy.deepcopy(cfg)
        c["gps"]["rate"] = rate
        suite = SensorSuite(c, seed=3, faults=FaultTable(), home=(47.0, 8.0, 400.0), rho=1.2)
        assert suite.gps_stationary_sigma[0] == pytest.approx(expect)
        phi, eta = suite._gm_phi, suite._gm_eta[0]
        # the process stepped at this rate: phi = exp(-k / rate), its stationary variance
        # eta^2 / (1 - phi^2) the same at every rate
        assert phi == pytest.approx(math.exp(-k / rate))
        assert eta ** 2 / (1 - phi ** 2) == pytest.approx(expect ** 2)
        steps[rate] = eta
    assert steps[1.0] > steps[5.0] > steps[20.0]          # the rate changes the step, not the sigma


def test_book_preset_gives_the_sigma_of_eq_4_36():
    w, tr, frames = frozen_samples("book")
    tas = np.array([f.tas[0] for f in frames])
    aoa = np.array([f.aoa[0] for f in frames])
    aos = np.array([f.aos[0] for f in frames])
    u = tas * np.cos(aoa) * np.cos(aos)          # Eq. 3.7
    wv = tas * np.sin(aoa) * np.cos(aos)
    att = np.array([f.attitude for f in frames])
    gyro = np.array([f.gyro for f in frames])
    h = np.array([atmosphere.altitude_from_pressure(f.abs_pressure_hpa * 100) for f in frames])
    sig = dict(zip(("u", "w", "q", "theta", "h", "beta", "p", "r", "phi"),
                   (0.92, 0.92, 0.083, 0.17, 0.2, 0.05, 0.083, 0.083, 0.17)))
    measured = {"u": u, "w": wv, "q": gyro[:, 1], "theta": att[:, 1], "h": h, "beta": aos,
                "p": gyro[:, 0], "r": gyro[:, 2], "phi": att[:, 0]}
    for name, values in measured.items():
        assert values.std(ddof=1) == pytest.approx(sig[name], rel=0.05), name


@pytest.mark.parametrize("preset", ["default", "book", "beard-mclain"])
def test_the_compiled_fault_free_frame_reads_what_the_python_one_reads(preset):
    """SensorSuite.sample without faults in one compiled call against its Python path: the same
    frames, bit for bit, across the noise streams' blocks (2048 normals each), in a gusty flight."""
    worlds = [World(sensors=preset, turbulence="moderate", seed=6) for _ in range(2)]
    worlds[1].sensors._sample_clean = lambda *a: None         # the Python path, every frame
    for w in worlds:
        w.set_controls([0.0, 0.0, 0.0, 0.6], True)
    for k in range(2200):
        a, b = (w.sample() for w in worlds)
        assert a == b, k
        for w in worlds:
            w.step()


def test_same_seed_same_stream_other_seed_other_stream():
    def stream(seed):
        w = World(sensors="default", seed=seed, turbulence="light")
        out = []
        for _ in range(100):
            f = w.sample()
            out.append((f.gyro, f.acc, f.mag, f.abs_pressure_hpa, f.tas, f.aoa, f.attitude, f.gps))
            w.step()
        return out
    assert stream(3) == stream(3)
    assert stream(3) != stream(4)


def test_bad_presets_are_refused(tmp_path):
    with pytest.raises(ValueError, match="no sensor preset"):
        load_sensor_config("nonesuch")
    p = tmp_path / "bad.toml"
    p.write_text("[gyro]\nsigma = -1\n")
    with pytest.raises(ValueError, match="bias|sigma|missing"):
        load_sensor_config(p)
