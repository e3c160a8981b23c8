"""Truth -> sensor log: the top-level synthesis of one run (pure computation).

:func:`synthesize` turns exact truth (:class:`sensors.truth.Truth`, e.g. 800 Hz) and a specification
(:class:`sensors.spec.SensorSpec`) into the AHRS's only input (:class:`ahrs.sensor_log.SensorLog`) and
the exact record of what it injected (:class:`sensors.errors.RealizedErrors`).

Per IMU row ``k`` (interval ``(tau_k-1, tau_k]``, nominal stamp ``t_s[k] = t0 + (k+1)/rate``, true
instant ``tau_k = t_s[k] + jitter``)::

    dtheta_k = Q_g[ inc_g,k + b_g(t_k) dt_k + N_g sqrt(dt_k) n_k ]
    dv_k     = Q_a[ inc_a,k + b_a(t_k) dt_k + N_a sqrt(dt_k) n_k ]
    b(t)     = b_room + b_turn_on + c1 dT + c2 dT^2 + flicker(B) + random walk(K),  dT = T(t) - T_ref

``inc`` are the exact sub-step compositions of :mod:`sensors.imu` (lever arm, bandwidth, scale factor,
nonlinearity, misalignment, g-sensitivity, saturation included) and ``Q`` the pulse counters with the
remainder carried.  The magnetometer (:mod:`sensors.magnetometer`) and air data (:mod:`sensors.airdata`)
are placed on the rows where their samples arrive, NaN elsewhere; ``temp_c`` is on every row.

The IMU's true mounting is the harmonized boresight (``installation.imu_misalignment_deg``, which the
metadata gives the AHRS) plus the harmonization residual drawn per unit, ``N(0, sigma^2)`` per Euler axis
(:func:`imu_mounting`); the log is in the IMU's axes.

Random numbers: the run's ``rng`` is split with ``rng.spawn`` into one independent stream per
component (static draws, jitter, gyro noise, accelerometer noise, magnetometer, air data, temperature,
and, eighth, the IMU's harmonization residual: spawned last, so that the first seven streams are those
the seed gave before it existed), and every draw is made whether or not its sigma is zero, so one seed
gives identical outputs and changing one parameter does not reshuffle the others.  Another power-on of
the same unit (``turn_on`` k > 0) keeps the static draws of the unit, the iron and the harmonization and
takes its turn-on bias, scale factor, jitter and noise from a ninth-and-later stream of its own.
"""

from __future__ import annotations

import datetime as _dt

import numba
import numpy as np

from ahrs import earth, geomag
from ahrs.rotations import Euler, dcm_from_euler
from ahrs.sensor_log import SensorLog, SensorMeta
from sensors import airdata, faults, imu, magnetometer, noise
from sensors.errors import ErrorSeries, MagErrors, MountAngles, RealizedErrors, TriadErrors
from sensors.spec import InstallationSpec, SensorSpec, TemperatureSpec
from sensors.truth import Truth

DEG = np.pi / 180.0
DEG_HR = DEG / 3600.0  # deg/h in rad/s
MG = 1e-3 * earth.G0  # milli-g in m/s^2
RT_HR = 60.0  # sqrt(3600 s): "per sqrt(h)" -> "per sqrt(s)" divides by 60


class SynthesisError(ValueError):
    """The truth or the specification cannot be synthesized (one-line message)."""


def _mount(rpy_deg) -> np.ndarray:
    """``C_sb`` from the ZYX misalignment (roll, pitch, yaw) of the sensor axes relative to body, deg."""
    r, p, y = (float(a) * DEG for a in rpy_deg)
    return dcm_from_euler(Euler(roll=np.float64(r), pitch=np.float64(p), heading=np.float64(y))).T


def imu_mounting(inst: InstallationSpec, g: np.random.Generator) -> MountAngles:
    """The IMU's true mounting of one run: the boresight ``inst.imu_misalignment_deg`` plus
    ``N(0, imu_harmonization_sigma_deg^2)`` per Euler axis (roll, pitch, yaw), three draws from ``g`` made
    whether or not the sigma is zero (a zero sigma gives the boresight exactly)."""
    z = g.standard_normal(3) * float(inst.imu_harmonization_sigma_deg)
    r, p, y = (float(a) for a in inst.imu_misalignment_deg)
    return MountAngles(roll=r + float(z[0]), pitch=p + float(z[1]), yaw=y + float(z[2]))


def _nonorth(g: np.random.Generator, sigma: float) -> np.ndarray:
    n = np.zeros((3, 3))
    off = g.standard_normal(6) * sigma
    n[[0, 0, 1, 1, 2, 2], [1, 2, 0, 2, 0, 1]] = off
    return n


def _temp_coeffs(g: np.random.Generator, sigma_at_ends: float, temp: TemperatureSpec) -> tuple[np.ndarray, np.ndarray]:
    """Quadratic temperature-bias coefficients whose bias has ``sigma_at_ends`` at the ends of the range."""
    d = max(abs(temp.range_c[0] - temp.ref_c), abs(temp.range_c[1] - temp.ref_c))
    z = g.standard_normal((2, 3))
    return z[0] * sigma_at_ends / (np.sqrt(2.0) * d), z[1] * sigma_at_ends / (np.sqrt(2.0) * d * d)


def temperature_profile(t: np.ndarray, temp: TemperatureSpec) -> np.ndarray:
    """True sensor temperature (degC) at times ``t`` (s since the start): exponential warm-up."""
    return temp.final_c + (temp.start_c - temp.final_c) * np.exp(-np.asarray(t, dtype=float) / temp.tau_s)


def _triad(g: np.random.Generator, *, sf_ppm, nl_ppm, mis_mrad, bias_room, bias_rep, sigma_temp, sigma_temp_raw,
           temp: TemperatureSpec, C_sb, lever, quantum, rng_limit, bw_hz, g_sens_sigma,
           g_turn_on: np.random.Generator | None = None) -> TriadErrors:
    """Draw one triad's static errors (fixed order; every draw made even when its sigma is zero).

    ``g_turn_on``: another turn-on of the same unit (:func:`synthesize`'s ``turn_on``): the per-run draws,
    the scale-factor and bias repeatability, come from it; the unit's own draws from ``g`` are unchanged."""
    sf = g.standard_normal(3) * sf_ppm * 1e-6
    nl = g.standard_normal(3) * nl_ppm * 1e-6
    N = _nonorth(g, mis_mrad * 1e-3)
    b_room = g.standard_normal(3) * bias_room
    b_rep = g.standard_normal(3) * bias_rep
    if g_turn_on is not None:
        sf = g_turn_on.standard_normal(3) * sf_ppm * 1e-6
        b_rep = g_turn_on.standard_normal(3) * bias_rep
    r1, r2 = _temp_coeffs(g, sigma_temp, temp)
    raw1, raw2 = _temp_coeffs(g, sigma_temp_raw, temp)
    # the raw thermal sensitivity is the compensation table plus the residual: raw = table + residual
    raw1, raw2 = raw1 + r1, raw2 + r2
    c1, c2 = (r1, r2) if temp.compensated else (raw1, raw2)
    G = g.standard_normal((3, 3)) * g_sens_sigma
    T = (np.eye(3) + np.diag(sf)) @ (np.eye(3) + N) @ C_sb
    tau = 1.0 / (2.0 * np.pi * bw_hz) if bw_hz else 0.0
    return TriadErrors(C_sb=C_sb, nonorthogonality=N, scale_factor=sf, nonlinearity=nl, T=T, bias_room=b_room,
                       bias_turn_on=b_rep, temp_c1=c1, temp_c2=c2, temp_raw_c1=raw1, temp_raw_c2=raw2,
                       g_sensitivity=G, lever_arm_b=np.asarray(lever, dtype=float), quantum=float(quantum),
                       range=float(rng_limit), tau_bandwidth_s=tau)


@numba.njit(cache=True)
def _bias_and_counts(b0, c1, c2, d_temp, flicker, rwalk, inc, dt_k, white, quantum):
    """Slowly varying bias and quantized increments of one triad, (K, 3) each, in one pass:

    ``b = b0 + c1 dT + c2 dT^2 + flicker + rwalk`` and ``Q[inc + b dt_k + white]`` with the pulse counter of
    :func:`sensors.noise.quantize_carry` (remainder carried; ``quantum`` 0 = none).  The same operations in
    the same order as the numpy expressions they replace, so the outputs are bit-identical to them."""
    k_count = inc.shape[0]
    b = np.empty((k_count, 3))
    out = np.empty((k_count, 3))
    for i in range(3):
        s = 0.0
        c_prev = 0.0
        for k in range(k_count):
            d = d_temp[k]
            bb = (((b0[i] + c1[i] * d) + c2[i] * (d * d)) + flicker[k, i]) + rwalk[k, i]
            b[k, i] = bb
            x = (inc[k, i] + bb * dt_k[k]) + white[k, i]
            if quantum > 0.0:
                s += x
                c = np.floor(s / quantum)
                out[k, i] = (c - c_prev) * quantum
                c_prev = c
            else:
                out[k, i] = x
    return b, out


def _rows_at_or_after(t_arrive: np.ndarray, t0: float, imu_dt: float, k_count: int) -> np.ndarray:
    """Index of the first IMU row with ``t_s >= t_arrive`` (``t_s[k] = t0 + (k+1) imu_dt``); -1 if none."""
    k = np.ceil((t_arrive - t0) / imu_dt - 1.0 - 1e-9).astype(np.int64)
    k = np.maximum(k, 0)
    return np.where(k < k_count, k, -1)


def _place(values: np.ndarray, rows: np.ndarray, k_count: int) -> np.ndarray:
    """Scatter samples onto rows (NaN elsewhere); when two land on one row the later one wins."""
    shape = (k_count,) + values.shape[1:]
    out = np.full(shape, np.nan)
    ok = rows >= 0
    out[rows[ok]] = values[ok]
    return out


def _truth_cached(truth: Truth, key: tuple, make):
    """``make()`` computed once per truth object and key: what depends only on the truth (and the fixed parts
    of the spec) is reused by every seed of a Monte Carlo.  Kept in the truth's ``__dict__`` beside its
    fields (never pickled, see :meth:`sensors.truth.Truth.__getstate__`); callers must not modify it."""
    cache = truth.__dict__.setdefault("_sensed", {})
    if key not in cache:
        if len(cache) >= 16:
            cache.pop(next(iter(cache)))
        cache[key] = make()
    return cache[key]


def _truth_facts(truth: Truth) -> tuple[int, float, bool, str | None]:
    """``(n, dt, uniform, first non-finite field)`` of the truth: the truth-only part of :func:`check_inputs`."""
    n = len(truth)
    if n < 2:
        return n, 0.0, False, None
    t = truth.t_s
    dts = np.diff(t)
    dt = (t[-1] - t[0]) / (n - 1)
    uniform = bool(np.all(np.isfinite(t)) and dt > 0 and np.max(np.abs(dts - dt)) <= 1e-6 * dt + 1e-9)
    bad = None
    for f in ("omega_ib_b", "omega_dot_ib_b", "f_b", "q_nb", "lat", "lon", "alt"):
        if not np.all(np.isfinite(getattr(truth, f))):
            bad = f
            break
    return n, float(dt), uniform, bad


def check_inputs(truth: Truth, spec: SensorSpec) -> tuple[float, float]:
    """Validate truth against the spec; returns ``(truth_dt, imu_dt)``.  Raises :class:`SynthesisError`."""
    n, dt, uniform, bad = _truth_cached(truth, ("facts",), lambda: _truth_facts(truth))
    if n < 2:
        raise SynthesisError("truth: at least 2 samples are needed")
    if not uniform:
        raise SynthesisError("truth: t_s must be finite, increasing and uniformly spaced")
    imu_dt = 1.0 / spec.imu_rate_hz
    if imu_dt < dt * (1 - 1e-9):
        raise SynthesisError(f"sensors.imu_rate_hz: {spec.imu_rate_hz} Hz exceeds the truth rate {1 / dt:.6g} Hz")
    for name, rate in (("mag.rate_hz", spec.mag.rate_hz), ("airdata.rate_hz", spec.airdata.rate_hz)):
        if rate > spec.imu_rate_hz:
            raise SynthesisError(f"sensors.{name}: {rate} Hz must not exceed imu_rate_hz {spec.imu_rate_hz} Hz")
    if (n - 1) * dt < imu_dt:
        raise SynthesisError("truth: shorter than one IMU interval")
    if bad is not None:
        raise SynthesisError(f"truth: {bad} contains NaN or infinite values")
    return float(dt), imu_dt


def sensor_meta(truth: Truth, spec: SensorSpec, date: _dt.date, start_heading_deg: float | None = None) -> SensorMeta:
    """The metadata that travels beside the log: start position, date, IMU rate, the interface timing of
    the magnetometer (serial latency) and the air-data computer (TAS lag), and the IMU's harmonization: its
    nominal boresight (not the run's true mounting) and the one-sigma of the residual."""
    r, p, y = (float(a) for a in spec.installation.imu_misalignment_deg)
    return SensorMeta(lat_deg=float(np.degrees(truth.lat[0])), lon_deg=float(np.degrees(truth.lon[0])), date=date,
                      imu_rate_hz=float(spec.imu_rate_hz), start_heading_deg=start_heading_deg,
                      alt_m=float(truth.alt[0]), increments=spec.increments,
                      mag_latency_s=float(spec.mag.latency_s), tas_lag_s=float(spec.airdata.tas_lag_s),
                      gyro_bandwidth_hz=float(spec.gyro.bandwidth_hz or 0.0),
                      accel_bandwidth_hz=float(spec.accel.bandwidth_hz or 0.0),
                      imu_boresight_roll_deg=r, imu_boresight_pitch_deg=p, imu_boresight_yaw_deg=y,
                      imu_boresight_sigma_deg=float(spec.installation.imu_harmonization_sigma_deg))


def synthesize(truth: Truth, spec: SensorSpec, meta_date: _dt.date,
               rng: np.random.Generator, turn_on: int = 0) -> tuple[SensorLog, RealizedErrors]:
    """Synthesize the sensor log of one run (see the module docstring for the model).

    Args:
        truth: exact truth, uniform step, e.g. 800 Hz (not modified).
        spec: what to inject.
        meta_date: the date of the flight (for the WMM2025 field).
        rng: the run's generator; one seed gives identical outputs.
        turn_on: which power-on of the unit the generator describes.  0, the first, draws everything from
            ``rng``.  ``k > 0`` is the same unit on another day: its mounting, room-temperature biases,
            temperature coefficients, misalignment, nonlinearity and the aircraft's iron are those of turn-on
            0; the per-run draws (the table 1/2 "repeatability" rows: the turn-on bias and scale factor), the
            sample-time jitter and every noise stream come from children of the ``k``-th generator that
            ``rng`` spawns after its first eight (index ``7 + k`` for a fresh generator).  A ground swing and
            the sortie it calibrates are two turn-ons (:func:`runner.pipeline.sense_swing`).

    Returns:
        ``(log, realized)``: the log (after faults) and every injected error, including the per-row
        overrange bitmask the unit reported (``realized.overrange``).
    """
    truth_dt, imu_dt = check_inputs(truth, spec)
    if turn_on < 0:
        raise SynthesisError(f"turn_on: {turn_on}; allowed: an integer >= 0")
    g_draw, g_jit, g_gn, g_an, g_mag, g_air, g_temp, g_mount = rng.spawn(8)
    g_mag_noise, g_turn = g_mag, None
    if turn_on > 0:  # another power-on: its own per-run draws and noise, the unit's constants as above
        g_turn, g_jit, g_gn, g_an, g_mag_noise, g_air, g_temp = rng.spawn(turn_on)[-1].spawn(7)
    gs, acs, inst = spec.gyro, spec.accel, spec.installation
    mount = imu_mounting(inst, g_mount)
    C_sb_imu = _mount((mount.roll, mount.pitch, mount.yaw))

    # ---- static draws (fixed order)
    gyro = _triad(g_draw, sf_ppm=gs.sf_repeatability_ppm, nl_ppm=gs.sf_nonlinearity_ppm, mis_mrad=gs.misalignment_mrad,
                  bias_room=gs.bias_room_deg_hr * DEG_HR, bias_rep=gs.bias_repeatability_deg_hr * DEG_HR,
                  sigma_temp=np.sqrt(gs.bias_full_temp_deg_hr**2 - gs.bias_room_deg_hr**2) * DEG_HR,
                  sigma_temp_raw=gs.temp_raw_deg_hr * DEG_HR, temp=spec.temperature,
                  C_sb=C_sb_imu, lever=inst.imu_lever_arm_m,
                  quantum=gs.quantum_arcsec * DEG / 3600.0, rng_limit=gs.range_deg_s * DEG, bw_hz=gs.bandwidth_hz,
                  g_sens_sigma=gs.g_sensitivity_deg_hr_g * DEG_HR / earth.G0, g_turn_on=g_turn)
    accel = _triad(g_draw, sf_ppm=acs.sf_repeatability_ppm, nl_ppm=acs.sf_nonlinearity_ppm,
                   mis_mrad=acs.misalignment_mrad, bias_room=acs.bias_room_mg * MG,
                   bias_rep=acs.bias_repeatability_mg * MG, sigma_temp=acs.bias_stability_mg * MG,
                   sigma_temp_raw=acs.temp_raw_mg * MG, temp=spec.temperature,
                   C_sb=C_sb_imu, lever=inst.imu_lever_arm_m, quantum=acs.quantum_mps,
                   rng_limit=acs.range_g * earth.G0, bw_hz=acs.bandwidth_hz, g_sens_sigma=0.0, g_turn_on=g_turn)
    accel.g_sensitivity = np.zeros((3, 3))
    ms = spec.mag
    sig_h = np.array([ms.hard_iron_horizontal_nT, ms.hard_iron_horizontal_nT, ms.hard_iron_vertical_nT])
    hard = g_mag.standard_normal(3) * sig_h * geomag.NT
    soft = g_mag.standard_normal((3, 3)) * ms.soft_iron_offdiag
    soft[np.diag_indices(3)] = g_mag.standard_normal(3) * ms.soft_iron_diag
    mag_nonorth = _nonorth(g_mag, ms.misalignment_mrad * 1e-3)
    mag = MagErrors(C_sb=_mount(inst.mag_misalignment_deg), nonorthogonality=mag_nonorth, hard_iron_b=hard,
                    soft_iron=soft, lever_arm_b=np.asarray(inst.mag_lever_arm_m, float), latency_s=ms.latency_s,
                    load_steps=[(s[0], s[1] * geomag.NT, s[2] * geomag.NT, s[3] * geomag.NT) for s in ms.load_steps])

    # ---- sample instants
    n_truth = len(truth)
    ratio_count = int(np.floor((n_truth - 1) * truth_dt / imu_dt + 1e-9))
    jit = np.clip(g_jit.standard_normal(ratio_count) * spec.jitter_s, -4 * spec.jitter_s, 4 * spec.jitter_s)
    jit = np.clip(jit, -0.4 * imu_dt, 0.4 * imu_dt)
    bounds = imu.sample_bounds(n_truth, truth_dt, imu_dt, jit)
    k_count = bounds.size - 1
    t0 = float(truth.t_s[0])
    t_s = t0 + np.arange(1, k_count + 1) * imu_dt
    tau = t0 + bounds[1:] * truth_dt
    dt_k = np.diff(bounds) * truth_dt

    # ---- sub-step sensing and composition
    inc_g, inc_a, over_g, over_a = imu.sense_increments(
        np.ascontiguousarray(truth.omega_ib_b, dtype=float), np.ascontiguousarray(truth.omega_dot_ib_b, dtype=float),
        np.ascontiguousarray(truth.f_b, dtype=float), truth_dt, accel.lever_arm_b, gyro.T, gyro.g_sensitivity,
        gyro.nonlinearity, gyro.range, accel.T, accel.nonlinearity, accel.range, gyro.tau_bandwidth_s,
        accel.tau_bandwidth_s, bounds, spec.increments == "raw")

    # ---- temperature, slowly varying biases, noise, quantization
    temp_true = temperature_profile(tau - t0, spec.temperature)
    d_temp = temp_true - spec.temperature.ref_c
    # b = b_room + b_turn_on + c1 dT + c2 dT^2 + flicker + random walk; increment = Q[inc + b dt + white]
    # (draws in this order; :func:`_bias_and_counts` does the arithmetic of the numpy expressions in one pass)
    fl = noise.flicker_rate(g_gn, k_count, imu_dt, gs.bias_instability_deg_hr * DEG_HR)
    rw = noise.random_walk_rate(g_gn, k_count, imu_dt, gs.rrw_deg_hr_rthr * DEG_HR / RT_HR)
    wn = noise.white_increments(g_gn, k_count, dt_k, gs.arw_deg_rthr * DEG / RT_HR)
    b_g, dtheta = _bias_and_counts(gyro.bias_room + gyro.bias_turn_on, gyro.temp_c1, gyro.temp_c2, d_temp, fl, rw,
                                   inc_g, dt_k, wn, float(gyro.quantum))
    fl = noise.flicker_rate(g_an, k_count, imu_dt, acs.bias_instability_mg * MG)
    rw = noise.random_walk_rate(g_an, k_count, imu_dt, acs.rrw_mps2_rthr / RT_HR)
    wn = noise.white_increments(g_an, k_count, dt_k, acs.vrw_mps_rthr / RT_HR)
    b_a, dv = _bias_and_counts(accel.bias_room + accel.bias_turn_on, accel.temp_c1, accel.temp_c2, d_temp, fl, rw,
                               inc_a, dt_k, wn, float(accel.quantum))
    del fl, rw, wn
    temp_meas = temp_true + g_temp.standard_normal(k_count) * spec.temperature.noise_c
    if spec.temperature.quantum_c > 0:
        temp_meas = np.round(temp_meas / spec.temperature.quantum_c) * spec.temperature.quantum_c

    # ---- magnetometer
    t_end = t0 + (n_truth - 1) * truth_dt
    t_m = t0 + np.arange(int(np.floor((t_end - t0) * ms.rate_hz + 1e-9)) + 1) / ms.rate_hz
    year = geomag.decimal_year(meta_date)
    m_b = _truth_cached(truth, ("mag_b", float(ms.rate_hz), tuple(mag.lever_arm_b.tolist()), year, ms.field_grid_s),
                        lambda: magnetometer.body_field(truth, t_m, mag.lever_arm_b, year, ms.field_grid_s)[0])
    m_s = magnetometer.apply_iron_and_sensor(m_b, t_m, mag.soft_iron, mag.hard_iron_b, mag.load_steps, mag.C_sb,
                                             mag.nonorthogonality)
    m_s = m_s + g_mag_noise.standard_normal(m_s.shape) * ms.noise_nT * geomag.NT
    m_s = magnetometer.quantize_round(m_s, ms.quantum_nT * geomag.NT, ms.range_nT * geomag.NT)
    mag_rows = _rows_at_or_after(t_m + ms.latency_s, t0, imu_dt, k_count)
    mag_col = _place(m_s, mag_rows, k_count)

    # ---- air data
    ad = spec.airdata
    t_a = t0 + np.arange(int(np.floor((t_end - t0) * ad.rate_hz + 1e-9)) + 1) / ad.rate_hz
    tas0, alt0 = _truth_cached(truth, ("airdata", float(ad.rate_hz), ad.tas_lag_s, ad.alt_lag_s), lambda: (
        airdata.sample(truth.t_s, airdata.first_order_lag(truth.tas, truth_dt, ad.tas_lag_s), t_a),
        airdata.sample(truth.t_s, airdata.first_order_lag(truth.alt_pressure, truth_dt, ad.alt_lag_s), t_a)))
    tas = tas0 + g_air.standard_normal(t_a.size) * ad.tas_noise_mps
    tas = np.where(tas >= ad.tas_valid_min_mps, tas, np.nan)  # the air-data computer's validity flag
    alt = alt0 + g_air.standard_normal(t_a.size) * ad.alt_noise_m
    air_rows = _rows_at_or_after(t_a, t0, imu_dt, k_count)

    log = SensorLog(t_s=t_s, dtheta_b=dtheta, dv_b=dv, mag_b=mag_col, tas=_place(tas, air_rows, k_count),
                    alt=_place(alt, air_rows, k_count), temp_c=temp_meas)
    overrange = ((over_g * faults.GYRO_BITS).sum(axis=1) + (over_a * faults.ACCEL_BITS).sum(axis=1)).astype(np.uint8)
    records: list = []
    if spec.faults:  # (apply_faults works on a copy; without faults the log just made is final)
        log, overrange, records = faults.apply_faults(log, overrange, spec.faults, imu_dt)

    series = ErrorSeries(t_s=t_s, sample_time_s=tau, temp_true_c=temp_true, gyro_bias_s=b_g, accel_bias_s=b_a,
                         gyro_overrange=over_g, accel_overrange=over_a, mag_sample_time_s=t_m, mag_row=mag_rows)
    realized = RealizedErrors(spec=spec.model_dump(mode="json"), increments=spec.increments, gyro=gyro, accel=accel,
                              mag=mag, faults=records, series=series, overrange=overrange, imu_mount_deg=mount)
    return log, realized


__all__ = ["SynthesisError", "check_inputs", "imu_mounting", "sensor_meta", "synthesize", "temperature_profile"]
