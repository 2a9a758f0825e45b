"""Flying without a unit's data: held samples, rates from the attitude unit, the barometer's gate,
and what is reported (autopilot.navigation.sample_hold, nav_filter)."""

import math

from autopilot.navigation.nav_filter import NavFilter
from autopilot.navigation.sample_hold import HOLD, SampleHold
from autopilot.navigation.state import Measurements
from autopilot.params import ParamStore
from contract import atmosphere
from contract.hil import TAS_BIT


def _frame(t, **kw):
    base = dict(t=t, gyro=(0.01, 0.02, 0.03), gyro_ok=True, acc=(0.0, 0.0, -9.81), acc_ok=True,
                attitude=(0.1, 0.05, 1.0), attitude_ok=True, pressure=100000.0, baro_ok=True, mag_ok=True,
                airdata_valid=0xFF)
    base.update(kw)
    return Measurements(**base)


def test_a_gap_shorter_than_a_book_filter_step_is_filled_with_the_last_reading_and_a_longer_one_is_not():
    sh = SampleHold()
    sh.frame(_frame(0.0))
    held = sh.frame(_frame(0.01, gyro=(0.0, 0.0, 0.0), gyro_ok=False))
    assert held.gyro_ok and held.gyro == (0.01, 0.02, 0.03)
    t = 0.01
    while t < HOLD + 0.02:
        t += 0.01
        out = sh.frame(_frame(t, gyro=(0.0, 0.0, 0.0), gyro_ok=False))
    assert not out.gyro_ok                             # past HOLD: a gap
    assert not sh.events                               # a dropout is not "intermittent"


def test_a_unit_losing_half_its_samples_is_reported_once_and_a_dropout_is_not():
    sh, t = SampleHold(), 0.0
    for k in range(600):                               # every other sample of the barometer lost
        t = k * 0.01
        sh.frame(_frame(t, baro_ok=k % 2 == 0))
    texts = [text for _, text in sh.events]
    assert len(texts) == 1 and texts[0].startswith("baro: intermittent data (") and "fault detected" in texts[0]
    for k in range(600, 2000):                         # back: said once
        sh.frame(_frame(k * 0.01))
    assert [text for _, text in sh.events][1:] == ["baro: samples no longer lost"]
    sh = SampleHold()
    for k in range(600):                               # stopped: the health watcher's, not this
        sh.frame(_frame(k * 0.01, baro_ok=k < 100))
    assert not sh.events


def test_an_air_data_sensor_that_stops_is_reported_by_name():
    sh = SampleHold()
    for k in range(200):
        valid = 0xFF if k < 100 else 0xFF & ~(1 << (TAS_BIT + 1))   # TAS2 stops at 1 s
        sh.frame(_frame(k * 0.01, airdata_valid=valid))
    assert [text for _, text in sh.events] == ["TAS2: no valid data, sensor fault detected"]


def test_without_the_gyros_the_rates_come_from_the_attitude_unit():
    """A rolling and pitching motion whose rates change after the gyros stop, measured by the
    attitude unit only: the body rates (Eq. 2.26b inverted) within a few hundredths of a rad/s."""
    nf = NavFilter(ParamStore())

    def motion(t):
        phi, dphi = 0.3 * math.sin(0.8 * t), 0.24 * math.cos(0.8 * t)
        theta, dtheta = 0.05 + 0.1 * math.sin(0.5 * t), 0.05 * math.cos(0.5 * t)
        return phi, theta, (dphi, dtheta * math.cos(phi), -dtheta * math.sin(phi))   # psi constant

    errors = []
    for k in range(400):
        t = k * 0.01
        phi, theta, rates = motion(t)
        gyro_ok = t < 0.5
        nav = nf.step(_frame(t, gyro=rates if gyro_ok else (0.0, 0.0, 0.0), gyro_ok=gyro_ok,
                             attitude=(phi, theta, 0.5)))
        if t > 1.5:
            errors.append(max(abs(e - r) for e, r in zip((nav.p, nav.q, nav.r), rates)))
            assert abs(nav.phi - phi) < 0.02          # the attitude follows the unit
    assert max(errors) < 0.03


def test_a_barometer_jump_is_not_fused_until_the_book_filter_has_judged_it():
    """A scale error of the pressure (x0.8: some 1,800 m at once) is not fused into the height and
    climb rate; the book filter's barometric height says what the barometer says meanwhile; after
    EST_BARO_RESET s the barometer is fused again (the prediction may be what is wrong)."""
    prm = ParamStore()
    nf = NavFilter(prm)
    reset = 10.0 + prm["EST_BARO_RESET"]
    nav = None
    for k in range(1800):
        t = k * 0.01
        gps = ({"lat": 47.0, "lon": 8.0, "alt": 500.0, "vn": 0.0, "ve": 0.0, "vd": 0.0, "fix_type": 3}
               if k % 20 == 0 else None)
        scale = 0.8 if t >= 10.0 else 1.0
        nav = nf.step(_frame(t, gyro=(0.0, 0.0, 0.0), attitude=(0.0, 0.0, 0.0),
                             pressure=scale * atmosphere.pressure_at(500.0), gps=gps))
        if 10.0 <= t < reset - 0.02:
            assert abs(nav.h) < 1.0 and abs(nav.vd) < 0.5 and nav.h_baro > 1000.0
    assert nav.h > 100.0                               # fused again after the reset
