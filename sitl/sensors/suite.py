"""The sensor suite: every sensor sampled from the truth, with its noise and its faults (Ch. 3)."""

from __future__ import annotations

import math

import numpy as np

from contract import atmosphere, geodesy
from contract.faults import Unit
from contract.hil import (ABS_PRESSURE, ACC_BITS, AOA_BIT, AOS_BIT, DIFF_PRESSURE, GYRO_BITS, MAG_BITS,
                          PRESSURE_ALT, TAS_BIT, TEMPERATURE)
from zagi_airframe.jit import njit

from ..faults import FaultTable
from .frame import SensorFrame, Truth

__all__ = ["NoiseStream", "SensorSuite"]

# fixed stream ids, so adding a sensor never shifts another sensor's noise
_STREAM = {(Unit.GYRO, 1): 1, (Unit.ACCEL, 1): 2, (Unit.MAG, 1): 3, (Unit.BARO, 1): 4,
           (Unit.GPS, 1): 5, (Unit.AIRSPEED, 1): 6, (Unit.AIRSPEED, 2): 7, (Unit.AIRSPEED, 3): 8,
           (Unit.AOA, 1): 9, (Unit.AOA, 2): 10, (Unit.AOA, 3): 11, (Unit.AOS, 1): 12,
           (Unit.AOS, 2): 13, (Unit.ATTITUDE, 1): 14}



#: every air-data sensor valid (ZAGI_AIR_DATA.valid)
_ALL_AIR_DATA = sum(1 << (TAS_BIT + i) for i in range(3)) | sum(1 << (AOA_BIT + i) for i in range(3)) | sum(
    1 << (AOS_BIT + i) for i in range(2))


BLOCK = 2048          # the normals one numpy call draws for a stream


class NoiseStream:
    """Seeded standard normals drawn in blocks of :data:`BLOCK` (one numpy call each): ``block``
    holds the present one (in place: a row of the suite's array, which the compiled fault-free
    frame reads), ``i`` the next unread sample."""

    def __init__(self, seed: int, stream_id: int, block: np.ndarray | None = None):
        self._rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(stream_id,)))
        self.block = np.empty(BLOCK) if block is None else block
        self._values: list = []
        self.i = BLOCK                     # (nothing drawn yet)

    def normal(self) -> float:
        i = self.i
        if i >= BLOCK:
            self.block[:] = self._rng.standard_normal(BLOCK)
            self._values = self.block.tolist()       # (a list's item: the cheapest read Python has)
            i = 0
        self.i = i + 1
        return self._values[i]


#: every sensor's valid bit of HIL_SENSOR (fields_updated) when none is faulty
_CLEAN_UPDATED = GYRO_BITS | ACC_BITS | MAG_BITS | ABS_PRESSURE | PRESSURE_ALT | TEMPERATURE | DIFF_PRESSURE
#: the streams of the fault-free frame (:func:`sample_clean`), in its order, and the normals it
#: reads of each
_CLEAN_STREAMS = ((Unit.GYRO, 1), (Unit.ACCEL, 1), (Unit.MAG, 1), (Unit.BARO, 1), (Unit.AIRSPEED, 1),
                  (Unit.AIRSPEED, 2), (Unit.AIRSPEED, 3), (Unit.AOA, 1), (Unit.AOA, 2), (Unit.AOA, 3),
                  (Unit.AOS, 1), (Unit.AOS, 2), (Unit.ATTITUDE, 1))
_CLEAN_NEEDS = (3, 3, 3, 2, 1, 1, 1, 1, 1, 1, 1, 1, 3)
_pressure_at = njit(atmosphere.pressure_at)
_temperature_at = njit(atmosphere.temperature_at)
_altitude_from_pressure = njit(atmosphere.altitude_from_pressure)


@njit
def barometer_truth(alt_msl, p0, t0, sigma, sigma_h):
    """The barometer's clean readings at the true MSL altitude: the ISA static pressure (Eq. 3.15),
    its noise's sigma (given as a height ``sigma_h`` > 0: sigma_h rho g = sigma_h g p / (R T), the
    pressure's change over that height) and the static temperature (degC)."""
    p_true = _pressure_at(alt_msl, p0, t0)
    if sigma_h > 0:
        sigma = sigma_h * atmosphere.G_ISA * p_true / (atmosphere.R_AIR * _temperature_at(alt_msl, t0))
    return p_true, sigma, _temperature_at(alt_msl, t0) - 273.15


@njit
def pressure_altitude(p_meas, p0, t0):
    """HIL_SENSOR.pressure_alt of a reading: Eq. 3.15 inverted; 0 for a pressure of none or below."""
    p_alt = _altitude_from_pressure(p_meas, p0, t0)
    if not math.isfinite(p_alt):
        p_alt = 0.0 if p_meas <= 0 else p_alt
    return p_alt


@njit
def sample_clean(blocks, idx, tr, c, bias_g, bias_a, walks, s_g, s_a, s_m, mag_ned, alt0, baro, s_air, s_att, rho):
    """The readings of :meth:`SensorSuite.sample` where no fault acts, in one compiled call, the
    same numbers: each sensor its clean value plus its own seeded noise (the rows of ``blocks``
    read from ``idx``, in :data:`_CLEAN_STREAMS` order). ``tr`` the truth's (p, q, r, fx, fy, fz,
    pd, va, alpha, beta, phi, theta, psi), ``c`` its direction cosines, ``walks`` the gyro and
    accelerometer biases' random walks this frame (whether each walks, its step's sigma: first
    three normals of the unit's stream each), ``baro`` (sea-level pressure, temperature, sigma,
    sigma as a height, temperature sigma), ``s_air`` the TAS, AoA and AoS sigmas. Returns ``(ok,
    idx, bias_g, bias_a, gyro, acc, mag, p_meas, temperature, p_alt, tas, aoa, aos, attitude,
    diff_pa)``; not ``ok`` (nothing read) when a stream would start its next block."""
    g_walks, g_step, a_walks, a_step = walks
    for k in range(13):
        need = _CLEAN_NEEDS[k] + (3 if (k == 0 and g_walks) or (k == 1 and a_walks) else 0)
        if idx[k] + need > blocks.shape[1]:
            z3 = (0.0, 0.0, 0.0)
            return False, idx, z3, z3, z3, z3, z3, 0.0, 0.0, 0.0, z3, z3, (0.0, 0.0), z3, 0.0
    i = idx[0]
    n = blocks[0]
    if g_walks:                                       # (the walk's normals come first: SensorSuite.sample)
        bias_g = (bias_g[0] + g_step * n[i], bias_g[1] + g_step * n[i + 1], bias_g[2] + g_step * n[i + 2])
        i += 3
    gyro = (tr[0] + bias_g[0] + s_g[0] * n[i], tr[1] + bias_g[1] + s_g[1] * n[i + 1],
            tr[2] + bias_g[2] + s_g[2] * n[i + 2])
    gi = i + 3
    i = idx[1]
    n = blocks[1]
    if a_walks:
        bias_a = (bias_a[0] + a_step * n[i], bias_a[1] + a_step * n[i + 1], bias_a[2] + a_step * n[i + 2])
        i += 3
    acc = (tr[3] + bias_a[0] + s_a[0] * n[i], tr[4] + bias_a[1] + s_a[1] * n[i + 1],
           tr[5] + bias_a[2] + s_a[2] * n[i + 2])
    ai = i + 3
    mn, me, md = mag_ned
    i = idx[2]
    n = blocks[2]
    mag = (c[0][0] * mn + c[1][0] * me + c[2][0] * md + s_m[0] * n[i],      # C_n^b H (Eq. 3.19)
           c[0][1] * mn + c[1][1] * me + c[2][1] * md + s_m[1] * n[i + 1],
           c[0][2] * mn + c[1][2] * me + c[2][2] * md + s_m[2] * n[i + 2])
    p0, t0, sigma, sigma_h, sigma_t = baro            # the barometer (Eq. 3.15)
    p_true, sigma_p, temp = barometer_truth(alt0 - tr[6], p0, t0, sigma, sigma_h)
    i = idx[3]
    p_meas = p_true + sigma_p * blocks[3, i]
    temp += sigma_t * blocks[3, i + 1]
    p_alt = pressure_altitude(p_meas, p0, t0)
    s_tas, s_aoa, s_aos = s_air
    va, alpha, beta = tr[7], tr[8], tr[9]
    tas = (va + s_tas * blocks[4, idx[4]], va + s_tas * blocks[5, idx[5]], va + s_tas * blocks[6, idx[6]])
    aoa = (alpha + s_aoa * blocks[7, idx[7]], alpha + s_aoa * blocks[8, idx[8]], alpha + s_aoa * blocks[9, idx[9]])
    aos = (beta + s_aos * blocks[10, idx[10]], beta + s_aos * blocks[11, idx[11]])
    diff_pa = 0.5 * rho * tas[0] * abs(tas[0])
    i = idx[12]
    n = blocks[12]
    att = (tr[10] + s_att[0] * n[i], tr[11] + s_att[1] * n[i + 1], tr[12] + s_att[2] * n[i + 2])
    new = (gi, ai, idx[2] + 3, idx[3] + 2, idx[4] + 1, idx[5] + 1, idx[6] + 1, idx[7] + 1,
           idx[8] + 1, idx[9] + 1, idx[10] + 1, idx[11] + 1, idx[12] + 3)
    return True, new, bias_g, bias_a, gyro, acc, mag, p_meas, temp, p_alt, tas, aoa, aos, att, diff_pa


class SensorSuite:
    """Samples every sensor from the :class:`Truth`, applying the faults of a :class:`FaultTable`."""

    def __init__(self, config: dict, seed: int, faults: FaultTable, home, rho: float):
        self.cfg = config
        self.faults = faults
        self.home = tuple(home)
        self.rho = rho
        # the streams the fault-free frame reads (:func:`sample_clean`) draw into the rows of one array
        self._blocks = np.empty((len(_CLEAN_STREAMS), BLOCK))
        rows = {key: self._blocks[k] for k, key in enumerate(_CLEAN_STREAMS)}
        self._streams = {key: NoiseStream(seed, sid, rows.get(key)) for key, sid in _STREAM.items()}
        self._clean_streams = [self._streams[key] for key in _CLEAN_STREAMS]
        self._normal = {key: stream.normal for key, stream in self._streams.items()}
        self._gyro_bias = list(config["gyro"]["bias"])
        self._acc_bias = list(config["accel"]["bias"])
        mag = config["mag"]
        dip, dec = math.radians(mag["dip"]), math.radians(mag["declination"])
        self._mag_ned = (mag["field"] * math.cos(dip) * math.cos(dec),
                         mag["field"] * math.cos(dip) * math.sin(dec),
                         mag["field"] * math.sin(dip))                       # Eq. 3.19
        gps = config["gps"]
        self._gps_period = 1.0 / gps["rate"]
        self._next_gps = 0.0
        k = gps["gm_rate"]
        # Gauss-Markov nu[n+1] = exp(-k Ts) nu[n] + eta: scale eta so the stationary sigma
        # does not depend on the rate (gm_sigma is eta's sigma at gm_step).
        a_ref = math.exp(-k * gps["gm_step"])
        self._gm_phi = math.exp(-k * self._gps_period)
        stat = [s / math.sqrt(1.0 - a_ref * a_ref) if k > 0 else s for s in gps["gm_sigma"]]
        self.gps_stationary_sigma = stat
        self._gm_eta = [s * math.sqrt(1.0 - self._gm_phi ** 2) if k > 0 else 0.0 for s in stat]
        g = self._streams[(Unit.GPS, 1)]
        self._gm = [s * g.normal() for s in stat]
        self._last_t = None
        self._hold = {}             # last valid readings, reported while a sensor is dropped out
        self._air_normals = [self._normal[(u, i)] for u, i in ((Unit.AIRSPEED, 1), (Unit.AIRSPEED, 2), (Unit.AIRSPEED, 3),
                                                              (Unit.AOA, 1), (Unit.AOA, 2), (Unit.AOA, 3),
                                                              (Unit.AOS, 1), (Unit.AOS, 2))]
        b = config["baro"]
        # what the fault-free frame takes of the configuration (:func:`sample_clean`)
        self._clean_config = (tuple(float(v) for v in config["gyro"]["sigma"]),
                              tuple(float(v) for v in config["accel"]["sigma"]),
                              tuple(float(v) for v in config["mag"]["sigma"]), tuple(float(v) for v in self._mag_ned),
                              float(self.home[2]),
                              tuple(float(b[k]) for k in ("sea_level_pressure", "sea_level_temperature", "sigma",
                                                          "sigma_altitude", "temperature_sigma")),
                              tuple(float(config[k]["sigma"]) for k in ("airspeed", "aoa", "aos")),
                              tuple(float(v) for v in config["attitude"]["sigma"]), float(rho))
        # the bias random walks: (bias, walk per sqrt(s), the unit's noise stream), those that walk
        self._walks = [(bias, config[key]["bias_walk"], self._streams[(unit, 1)].normal)
                       for bias, key, unit in ((self._gyro_bias, "gyro", Unit.GYRO), (self._acc_bias, "accel", Unit.ACCEL))
                       if config[key]["bias_walk"] > 0]
        self._walk_sigmas = (float(config["gyro"]["bias_walk"]), float(config["accel"]["bias_walk"]))

    # -- helpers ---------------------------------------------------------------------------------
    def _read(self, unit, inst, t, clean, sigmas):
        """One reading: clean part + seeded noise, through the fault table; holds when dropped."""
        normal = self._normal[(unit, inst)]
        if not self.faults.faults:                  # fast path: no fault anywhere
            return [c + sig * normal() for c, sig in zip(clean, sigmas)], True
        noise = [sig * normal() for sig in sigmas]
        vals, ok = self.faults.apply_sensor(unit, inst, t, clean, noise)
        if ok:
            self._hold[(unit, inst)] = vals
        else:
            vals = self._hold.get((unit, inst), clean)
        return vals, ok

    def _read1(self, unit, inst, t, clean: float, sigma: float):
        """A one-axis reading (the air-data sensors, the barometer): (value, valid)."""
        if not self.faults.faults:
            return clean + sigma * self._normal[(unit, inst)](), True
        (v,), ok = self._read(unit, inst, t, [clean], [sigma])
        return v, ok

    def sample(self, time_usec: int, tr: Truth) -> SensorFrame:
        """All sensor readings at ``time_usec`` (simulation time)."""
        t = time_usec * 1e-6
        dt = 0.0 if self._last_t is None else t - self._last_t
        self._last_t = t
        cfg = self.cfg
        updated = 0
        sq = math.sqrt(dt) if dt > 0 else 0.0
        if not self.faults.faults:
            frame = self._sample_clean(time_usec, t, tr, sq)     # (the bias walks in it)
            if frame is not None:
                return frame
        # gyro and accelerometer, slow biases as random walks
        if dt > 0:
            for bias, walk, normal in self._walks:
                bias[0] += walk * sq * normal()
                bias[1] += walk * sq * normal()
                bias[2] += walk * sq * normal()
        gyro, ok = self._read(Unit.GYRO, 1, t, [tr.p + self._gyro_bias[0], tr.q + self._gyro_bias[1],
                                                tr.r + self._gyro_bias[2]], cfg["gyro"]["sigma"])
        updated |= GYRO_BITS if ok else 0
        acc, ok = self._read(Unit.ACCEL, 1, t, [tr.fx + self._acc_bias[0], tr.fy + self._acc_bias[1],
                                                tr.fz + self._acc_bias[2]], cfg["accel"]["sigma"])
        updated |= ACC_BITS if ok else 0
        c = tr.c_bn
        mn, me, md = self._mag_ned
        mag_clean = [c[0][i] * mn + c[1][i] * me + c[2][i] * md for i in range(3)]   # C_n^b H
        mag, ok = self._read(Unit.MAG, 1, t, mag_clean, cfg["mag"]["sigma"])
        updated |= MAG_BITS if ok else 0
        # barometer: ISA static pressure at the true MSL altitude (Eq. 3.15)
        b = cfg["baro"]
        p0, t0 = b["sea_level_pressure"], b["sea_level_temperature"]
        p_true, sigma_p, temp = barometer_truth(self.home[2] - tr.pd, p0, t0, b["sigma"], b["sigma_altitude"])
        p_meas, ok = self._read1(Unit.BARO, 1, t, p_true, sigma_p)
        temp += b["temperature_sigma"] * self._streams[(Unit.BARO, 1)].normal()
        updated |= (ABS_PRESSURE | PRESSURE_ALT | TEMPERATURE) if ok else 0
        p_alt = pressure_altitude(p_meas, p0, t0)
        # air data (Ch. 7): three TAS, three AoA vanes, two AoS vanes
        s_tas, s_aoa, s_aos = cfg["airspeed"]["sigma"], cfg["aoa"]["sigma"], cfg["aos"]["sigma"]
        if not self.faults.faults:              # fast path: every sensor its clean value + its own noise
            n = self._air_normals
            va, alpha, beta = tr.va, tr.alpha, tr.beta
            tas = [va + s_tas * n[0](), va + s_tas * n[1](), va + s_tas * n[2]()]
            aoa = [alpha + s_aoa * n[3](), alpha + s_aoa * n[4](), alpha + s_aoa * n[5]()]
            aos = [beta + s_aos * n[6](), beta + s_aos * n[7]()]
            valid = _ALL_AIR_DATA
        else:
            tas, aoa, aos, valid = self._air_data_with_faults(t, tr, s_tas, s_aoa, s_aos)
        # pitot of HIL_SENSOR = TAS1: q_c = 1/2 rho V^2 (incompressible at these speeds)
        diff_pa = 0.5 * self.rho * tas[0] * abs(tas[0])
        updated |= DIFF_PRESSURE if valid & (1 << TAS_BIT) else 0
        att, ok = self._read(Unit.ATTITUDE, 1, t, [tr.phi, tr.theta, tr.psi], cfg["attitude"]["sigma"])
        gps = self._gps(t, tr) if t + 1e-9 >= self._next_gps else None
        return SensorFrame(time_usec, acc, gyro, mag, p_meas / 100.0, diff_pa / 100.0, p_alt, temp,
                           updated, gps, aoa, aos, tas, valid, att, 1 if ok else 0)

    def _sample_clean(self, time_usec: int, t: float, tr: Truth, sq: float) -> SensorFrame | None:
        """:meth:`sample` where no fault acts, ``sq`` the square root of the time step (0 for
        none): the bias walks and the readings in one compiled call (:func:`sample_clean`); None
        where a noise stream's block runs out (nothing done: the Python path draws the next)."""
        streams = self._clean_streams
        g_walk, a_walk = self._walk_sigmas
        walks = (sq > 0 and g_walk > 0, g_walk * sq, sq > 0 and a_walk > 0, a_walk * sq)
        ok, idx, bias_g, bias_a, gyro, acc, mag, p_meas, temp, p_alt, tas, aoa, aos, att, diff_pa = sample_clean(
            self._blocks, tuple([s.i for s in streams]),
            (tr.p, tr.q, tr.r, tr.fx, tr.fy, tr.fz, tr.pd, tr.va, tr.alpha, tr.beta, tr.phi, tr.theta, tr.psi),
            tr.c_bn, tuple(self._gyro_bias), tuple(self._acc_bias), walks, *self._clean_config)
        if not ok:
            return None
        for s, i in zip(streams, idx):
            s.i = i
        self._gyro_bias[:] = bias_g              # (in place: the Python path's walks hold these lists)
        self._acc_bias[:] = bias_a
        gps = self._gps(t, tr) if t + 1e-9 >= self._next_gps else None
        return SensorFrame(time_usec, list(acc), list(gyro), list(mag), p_meas / 100.0, diff_pa / 100.0, p_alt, temp,
                           _CLEAN_UPDATED, gps, list(aoa), list(aos), list(tas), _ALL_AIR_DATA, list(att), 1)

    def _air_data_with_faults(self, t, tr, s_tas, s_aoa, s_aos):
        """The air-data sensors through the fault table: (tas, aoa, aos, valid bits)."""
        valid = 0
        tas, aoa, aos = [], [], []
        read1 = self._read1
        for i in range(3):
            v, ok = read1(Unit.AIRSPEED, i + 1, t, tr.va, s_tas)
            tas.append(v)
            valid |= (1 << (TAS_BIT + i)) if ok else 0
        for i in range(3):
            v, ok = read1(Unit.AOA, i + 1, t, tr.alpha, s_aoa)
            aoa.append(v)
            valid |= (1 << (AOA_BIT + i)) if ok else 0
        for i in range(2):
            v, ok = read1(Unit.AOS, i + 1, t, tr.beta, s_aos)
            aos.append(v)
            valid |= (1 << (AOS_BIT + i)) if ok else 0
        return tas, aoa, aos, valid

    def _gps(self, t: float, tr: Truth) -> dict | None:
        self._next_gps += self._gps_period
        while self._next_gps <= t:
            self._next_gps += self._gps_period
        g = self.cfg["gps"]
        s = self._streams[(Unit.GPS, 1)]
        for i in range(3):
            self._gm[i] = self._gm_phi * self._gm[i] + self._gm_eta[i] * s.normal()
        # the receiver's error is its noise v of Eq. 3.22: a noise increment multiplies it
        pos, ok = self.faults.apply_sensor(Unit.GPS, 1, t, [tr.pn, tr.pe, tr.pd], list(self._gm))
        vel = [v + sig * s.normal() for v, sig in zip((tr.vn, tr.ve, tr.vd), g["velocity_sigma"])]
        if not ok:
            return None
        lat, lon, alt = geodesy.ned_to_geodetic(pos[0], pos[1], pos[2], self.home)
        eph = min(65534, int(round(100 * max(1.0, math.hypot(*self.gps_stationary_sigma[:2])))))
        epv = min(65534, int(round(100 * max(1.0, self.gps_stationary_sigma[2]))))
        ground = math.hypot(vel[0], vel[1])
        cog = math.degrees(math.atan2(vel[1], vel[0])) % 360.0
        return {"lat": lat, "lon": lon, "alt": alt, "vn": vel[0], "ve": vel[1], "vd": vel[2],
                "vel": ground, "cog": cog, "eph": eph, "epv": epv, "fix_type": 3,
                "satellites": int(g["satellites"])}
