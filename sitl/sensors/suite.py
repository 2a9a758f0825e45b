"""The sensor suite: every sensor sampled from the truth, with its noise and its faults (Ch. 3)."""

from __future__ import annotations

import math

import numpy as np

from contract import atmosphere, geodesy
from contract.faults import Unit
from contract.hil import (ABS_PRESSURE, ACC_BITS, AOA_BIT, AOS_BIT, DIFF_PRESSURE, GYRO_BITS, MAG_BITS,
                          PRESSURE_ALT, TAS_BIT, TEMPERATURE)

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


class NoiseStream:
    """Seeded standard normals drawn in blocks (one numpy call per 2048 samples)."""

    def __init__(self, seed: int, stream_id: int):
        self._rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(stream_id,)))
        self._it = iter(())

    def normal(self) -> float:
        try:
            return next(self._it)          # a list iterator: the cheapest read Python has
        except StopIteration:
            self._it = iter(self._rng.standard_normal(2048).tolist())
            return next(self._it)


class SensorSuite:
    """Samples every sensor from the :class:`Truth`, applying the faults of a :class:`FaultTable`."""

    def __init__(self, config: dict, seed: int, faults: FaultTable, home, rho: float):
        self.cfg = config
        self.faults = faults
        self.home = tuple(home)
        self.rho = rho
        self._streams = {key: NoiseStream(seed, sid) for key, sid in _STREAM.items()}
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
        # the bias random walks: (bias, walk per sqrt(s), the unit's noise stream), those that walk
        self._walks = [(bias, config[key]["bias_walk"], self._streams[(unit, 1)].normal)
                       for bias, key, unit in ((self._gyro_bias, "gyro", Unit.GYRO), (self._acc_bias, "accel", Unit.ACCEL))
                       if config[key]["bias_walk"] > 0]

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
        # gyro and accelerometer, slow biases as random walks
        if dt > 0:
            sq = math.sqrt(dt)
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
        alt_msl = self.home[2] - tr.pd
        p_true = atmosphere.pressure_at(alt_msl, b["sea_level_pressure"], b["sea_level_temperature"])
        sigma_p = b["sigma"]
        if b["sigma_altitude"] > 0:  # sigma given as height: sigma_p = sigma_h rho g (dp/dh)
            sigma_p = b["sigma_altitude"] * atmosphere.G_ISA * p_true / (
                atmosphere.R_AIR * atmosphere.temperature_at(alt_msl, b["sea_level_temperature"]))
        p_meas, ok = self._read1(Unit.BARO, 1, t, p_true, sigma_p)
        temp = atmosphere.temperature_at(alt_msl, b["sea_level_temperature"]) - 273.15
        temp += b["temperature_sigma"] * self._streams[(Unit.BARO, 1)].normal()
        updated |= (ABS_PRESSURE | PRESSURE_ALT | TEMPERATURE) if ok else 0
        p_alt = atmosphere.altitude_from_pressure(p_meas, b["sea_level_pressure"], b["sea_level_temperature"])
        if not math.isfinite(p_alt):
            p_alt = 0.0 if p_meas <= 0 else p_alt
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
