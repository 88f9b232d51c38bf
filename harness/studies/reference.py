"""Frequency-domain reference: carbody acceleration PSD (eq. 46), RMS (eq. 47) and Wz.

The same vehicle matrices as the FMU (:mod:`railride_model.vehicle`) give the
receptance to each axle; the geometric phases of the four axles and the track
spectrum (:mod:`railride_model.track`: ORE B176, FRA, TB/T 3352 or a measured profile's) turn it into the carbody acceleration PSD
at any point; :func:`railride.comfort.ride_index.wz_from_psd` turns that into the value
the post-processor would measure on a long run, by each of its methods, and
:func:`mean_comfort_vertical` into EN 12299's N_MV of the vertical vibration. Every
function is vectorised over vehicles (e.g. damping values or bending frequencies; rigid
and flexible carbodies may be mixed) x speeds x points x frequencies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from railride.comfort.ride_index import (BAND_HZ, expected_line_power, per_line_wz, weighting,
                                         wz_from_psd)
from railride.errors import UserError
from railride_model.parameters import ParameterError, VehicleParameters
from railride_model.simulation import SPEED_RANGE_KMH
from railride_model.skyhook import SkyhookParameters
from railride_model.track import temporal_psd
from railride_model.vehicle import VehicleModel, axle_receptance, geometric_phases

POINT_NAMES = ("centre", "front", "rear")
#: PSD grid for Wz [Hz]: 5 mHz up to 3 Hz resolves the lightest carbody resonance of a study
#: (zeta 0.03 at 1.2 Hz, half-power width 0.07 Hz); 20 mHz above, where the bogie modes are
#: damped by zeta > 0.3 and the geometric-filter notches lie at least V / 2 a_c = 0.29 Hz apart
#: (20 km/h). Against 5 mHz everywhere the study's Wz change by less than 2e-5.
WZ_GRID_HZ = np.round(np.concatenate([np.arange(0.45, 3.0, 0.005), np.arange(3.0, 30.5501, 0.02)]), 10)
#: PSD grid for the RMS of eq. (47) [Hz]: 0 to 500 Hz stands for 0 to infinity (the
#: acceleration PSD falls as f^-4 beyond the bogie modes)
RMS_GRID_HZ = np.concatenate([np.arange(0.0, 40.0, 0.005), np.geomspace(40.0, 500.0, 400)])


def point_abscissa(model: VehicleModel, point) -> float:
    """Abscissa from the carbody's front end of "centre", "front", "rear" or a number [m]."""
    if isinstance(point, str):
        if point not in POINT_NAMES:
            raise UserError(f"carbody point must be one of {', '.join(POINT_NAMES)} or x=METRES; "
                            f"got {point!r}")
        return getattr(model, f"point_{point}")
    return model.params.check_point("carbody point x", float(point))


def point_label(point) -> str:
    """How a point is named in tables and JSON: its name, or x=<metres>."""
    return point if isinstance(point, str) else f"x={float(point):g}"


def acceleration_psd(models, speeds, points, f_hz, track_a: float, normalisation: str = "one-sided"):
    """One-sided carbody vertical acceleration PSD per Hz, eq. (46) [(m/s^2)^2/Hz].

    ``G_ca(f, x) = omega^4 |H_c(f, x)|^2 G1(f)`` with G1 the one-sided track PSD per Hz
    met at speed V (paper-notes §4).

    Parameters
    ----------
    models
        Sequence of :class:`VehicleModel` (e.g. one per damping value).
    speeds
        Vehicle speeds [m/s].
    points
        Carbody points: "centre", "front", "rear" or an abscissa from the front end [m].
    f_hz
        Increasing frequency grid [Hz].
    track_a
        The track spectrum (:class:`railride_model.track.Spectrum`: ORE B176, FRA class,
        TB/T 3352, or a measured profile's estimate), or an ORE B176 coefficient A [m rad].
    normalisation
        "one-sided" or "paper" reading of the track PSD.

    Returns
    -------
    ndarray, shape (len(models), len(speeds), len(points), len(f_hz))
    """
    f = np.asarray(f_hz, dtype=float)
    v = np.asarray(speeds, dtype=float)
    groups = _structures(models)
    if len(groups) > 1:
        out = np.empty((len(models), v.size, len(points), f.size))
        for members in groups:
            out[members] = acceleration_psd([models[i] for i in members], v, points, f,
                                            track_a, normalisation)
        return out
    w = 2 * np.pi * f
    carbody = _carbody_dofs(models[0])
    receptance = axle_receptance(models, f)[..., carbody, :]               # (m, f, dofs, axle)
    offsets = np.stack([m.axle_offsets for m in models])                  # (m, axle)
    # the vehicles of a damping study share one geometry: their phases are computed once
    shared = bool(np.all(offsets == offsets[0]))
    rows = np.array([[m.carbody_point_row(point_abscissa(m, p))[carbody] for p in points]
                     for m in models])                                    # (m, point, dofs)
    # at f = 0 the acceleration PSD omega^4 |H|^2 G1 is 0 (FRA's G1 is infinite there)
    with np.errstate(divide="ignore", invalid="ignore"):
        track = np.where(f > 0, temporal_psd(f[None, :], v[:, None], track_a, normalisation), 0.0)
    out = np.empty((len(models), v.size, len(points), f.size))
    w4 = w**4
    for i, speed in enumerate(v):
        if shared:
            phases = geometric_phases(offsets[0], f, speed)                 # (f, axle)
            carbody_motion = (receptance @ phases[..., None])[..., 0]       # (m, f, dofs)
        else:
            phases = geometric_phases(offsets[:, None, :], f[None, :], speed)
            carbody_motion = np.einsum("mfkj,mfj->mfk", receptance, phases)
        h = np.einsum("mfk,mpk->mpf", carbody_motion, rows)                 # (m, point, f)
        out[:, i] = (h.real**2 + h.imag**2) * (w4 * track[i])
    return out


def acceleration_rms(models, speeds, points, track_a: float, normalisation: str = "one-sided",
                     f_hz=RMS_GRID_HZ):
    """RMS carbody acceleration, eq. (47): ``sqrt(integral_0^inf G1 df)`` [m/s^2].

    With ``normalisation="paper"`` this is the paper's ``sqrt((1/pi) integral G_ca d omega)``.
    Shape ``(len(models), len(speeds), len(points))``. The PSD is evaluated a block of
    vehicles and speeds at a time (about 32 MB), so memory does not grow with the grid.
    """
    models, speeds, points = list(models), np.atleast_1d(np.asarray(speeds, float)), list(points)
    out = np.empty((len(models), speeds.size, len(points)))
    per_speed = len(points) * len(f_hz) * 8
    model_block = max(1, int(BLOCK_BYTES // (per_speed * speeds.size)))
    speed_block = max(1, int(BLOCK_BYTES // per_speed)) if model_block == 1 else speeds.size
    for m in range(0, len(models), model_block):
        for s in range(0, speeds.size, speed_block):
            psd = acceleration_psd(models[m:m + model_block], speeds[s:s + speed_block], points,
                                   f_hz, track_a, normalisation)
            out[m:m + model_block, s:s + speed_block] = np.sqrt(np.trapezoid(psd, f_hz, axis=-1))
    return out


#: PSD bytes evaluated at once by the blocked functions [bytes]
BLOCK_BYTES = 32e6
#: spectra per call of wz_from_psd in :func:`wz_study` [-]
_SPECTRA_PER_CALL = 32


def study_memory_bytes(n_models: int, n_speeds: int, n_points: int, method: str,
                       record_s: float) -> float:
    """Memory a :func:`wz_study` of this size takes, results and work arrays [bytes].

    The results are (models, speeds, points) per index and method; the PSD block and its
    temporaries about six times :data:`BLOCK_BYTES`; the per-line form's quadrature grid has
    240 points per second of record up to 30 Hz, for each of 32 spectra, with two temporaries.
    """
    results = 2 * 8.0 * n_models * n_speeds * n_points
    work = 6 * BLOCK_BYTES
    if method == "per-line":
        fine = 240.0 * record_s + WZ_GRID_HZ.size
        work += 3 * 8.0 * _SPECTRA_PER_CALL * fine + 8.0 * _SPECTRA_PER_CALL * 30.0 * record_s
    return results + work


def wz(models, speeds, points, track_a: float, index: str, method: str = "energy",
       normalisation: str = "one-sided", direction: str = "vertical", record_s: float = 5.0):
    """Wz the post-processor would measure on a long run, shape (models, speeds, points) [-]."""
    psd = acceleration_psd(models, speeds, points, WZ_GRID_HZ, track_a, normalisation)
    return wz_from_psd(WZ_GRID_HZ, psd, index, direction, method, record_s)


def wz_study(models, speeds, points, track_a: float, indices=("quality", "comfort"),
             methods=("energy",), normalisation: str = "one-sided", direction: str = "vertical",
             record_s: float = 5.0) -> dict:
    """:func:`wz` for several indices and methods from one evaluation of the PSD.

    Returns ``{(index, method): ndarray (models, speeds, points)}`` [-], equal to :func:`wz` for
    each pair. The PSD is evaluated a few vehicles (or speeds) at a time and Wz is taken 32 spectra
    at a time, so memory does not grow with the grid and an interrupt is seen within a block:
    :func:`~railride.comfort.ride_index.wz_from_psd` makes several temporaries of its input, and blocks of
    1.5 MB keep them in cache (ten times faster than one call on a study's 100 MB). The per-line
    method's cost is the expected line power (:func:`~railride.comfort.ride_index.
    expected_line_power`), which does not depend on the index: it is computed once per block,
    all its spectra in one call (32 at a time rebuilt its kernel per call, fifteen times
    slower), and weighted for each index.
    """
    models, points = list(models), list(points)
    speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
    n_f = WZ_GRID_HZ.size
    per_speed = len(points) * n_f * 8
    model_block = max(1, int(BLOCK_BYTES // (per_speed * speeds.size)))
    speed_block = max(1, int(BLOCK_BYTES // per_speed)) if model_block == 1 else speeds.size
    out = {(i, m): np.empty((len(models), speeds.size, len(points)))
           for i in indices for m in methods}
    for first in range(0, len(models), model_block):
        block = models[first:first + model_block]
        for s in range(0, speeds.size, speed_block):
            part = slice(s, s + speed_block)
            psd = acceleration_psd(block, speeds[part], points, WZ_GRID_HZ, track_a,
                                   normalisation)
            spectra = psd.reshape(-1, n_f)
            lines = None
            for (index, method), values in out.items():
                if method == "per-line":
                    if lines is None:
                        lines = expected_line_power(WZ_GRID_HZ, spectra, record_s)
                    wz_flat = per_line_wz(lines[1], weighting(lines[0], index, direction))
                else:
                    wz_flat = np.concatenate([
                        wz_from_psd(WZ_GRID_HZ, spectra[r:r + _SPECTRA_PER_CALL], index,
                                    direction, method, record_s)
                        for r in range(0, spectra.shape[0], _SPECTRA_PER_CALL)])
                values[first:first + len(block), part] = wz_flat.reshape(psd.shape[:-1])
    return out


def bogie_receptance(models, points, f_hz):
    """Displacement of carbody points per unit in-phase displacement of one bogie's two axles.

    ``[..., 0]`` is the response to the front bogie's axles 1 and 2, ``[..., 1]`` to the rear
    bogie's axles 3 and 4 [m/m]. The carbody meets a bogie only through its bounce, which the
    two axles drive alike, so at speed V the track reaches a point as
    ``cos(omega a_b / V) (T_front exp(i omega a_c / V) + T_rear exp(-i omega a_c / V))``:
    the geometric filters of eqs. (28)-(29) split per bogie. At the centre T_front = T_rear and
    the bracket is ``2 T cos(omega a_c / V)``; above a bogie its own bogie's term meets the other
    bogie's, delayed (or, above the front bogie, advanced) by ``2 a_c / V``.

    Returns shape ``(len(models), len(points), len(f_hz), 2)``, complex.
    """
    f = np.asarray(f_hz, dtype=float)
    groups = _structures(models)
    if len(groups) > 1:
        out = np.empty((len(models), len(points), f.size, 2), complex)
        for members in groups:
            out[members] = bogie_receptance([models[i] for i in members], points, f)
        return out
    carbody = _carbody_dofs(models[0])
    receptance = axle_receptance(models, f)[..., carbody, :]               # (m, f, dofs, axle)
    per_bogie = receptance.reshape(receptance.shape[:-1] + (2, 2)).sum(axis=-1)
    rows = np.array([[m.carbody_point_row(point_abscissa(m, p))[carbody] for p in points]
                     for m in models])                                    # (m, point, dofs)
    return np.einsum("mfkb,mpk->mpfb", per_bogie, rows)


def _structures(models) -> list[list[int]]:
    """Indices of the models grouped by structure (degrees of freedom, Maxwell dampers), in order:
    :func:`~railride_model.vehicle.axle_receptance` batches one structure at a time."""
    groups: dict[tuple, list[int]] = {}
    for i, m in enumerate(models):
        groups.setdefault((m.n_dof, len(m.maxwell)), []).append(i)
    return list(groups.values())


def _carbody_dofs(model: VehicleModel):
    """The carbody's coordinates in q: bounce and pitch as the slice they were before the
    flexible carbody (the same arithmetic, bit for bit), and the bending coordinate with them."""
    return model.carbody_dofs if model.flexible else slice(0, 2)


def relative_sd_of_energy_wz(models, speeds, points, track_a: float, duration_s: float,
                             index: str, normalisation: str = "one-sided"):
    """Relative standard deviation of the energy-form Wz measured on a run of ``duration_s``.

    The energy form is ``(2 integral B^2 G1 df)^0.15``; its weighted variance estimated from a
    Gaussian record of length T has relative variance ``integral (B^2 G1)^2 df / (T (integral
    B^2 G1 df)^2)`` (one-sided PSD; Bendat & Piersol, variance of a mean-square estimate), so
    Wz's relative standard deviation is 0.15 times its square root [-].
    """
    f, weighted = _weighted_band_psd(models, speeds, points, track_a, index, normalisation)
    power = np.trapezoid(weighted, f, axis=-1)
    rel_var = np.trapezoid(weighted**2, f, axis=-1) / (duration_s * power**2)
    return 0.15 * np.sqrt(rel_var)


#: ``|u_m|^2 / u_0^2`` for the Fourier coefficients u_m of the squared periodic Hann window,
#: ``w^2 = 3/8 - (1/2) cos(2 pi t / T) + (1/8) cos(4 pi t / T)``, for m = 1, 2 (m = 0 gives 1)
_HANN_SQUARED_HARMONICS = (4.0 / 9.0, 1.0 / 36.0)


def relative_sd_of_recorded_energy_wz(models, speeds, points, track_a: float, duration_s: float,
                                      record_s: float, index: str,
                                      normalisation: str = "one-sided"):
    """Relative standard deviation of the energy-form Wz that the post-processor measures [-].

    :func:`railride.comfort.ride_index.wz_from_signal` averages the Hann-windowed periodograms of
    consecutive records of ``record_s``, which is the mean square of the weighted signal y
    under the weight ``u(t) = w^2(t)`` repeated every record. For a Gaussian y with one-sided
    weighted PSD ``G_y`` that estimate has relative variance
    ``sum_m c_m integral G_y(f) G_y(f + m / T_r) df / (T (integral G_y df)^2)``, m = -2..2,
    with ``c_m = |u_m|^2 / u_0^2`` (1, 4/9, 1/36): the m = 0 term is
    :func:`relative_sd_of_energy_wz`'s, the others are the price of the taper, between nothing
    for a spectrum narrower than 1 / T_r and ``sum c_m = 35/18`` in variance for a smooth one.
    It neglects the variation of B(f) across the window's kernel (±2 / T_r) and the dropped tail.
    """
    f, weighted = _weighted_band_psd(models, speeds, points, track_a, index, normalisation)
    df = WZ_GRID_HZ[1] - WZ_GRID_HZ[0]
    power = np.trapezoid(weighted, f, axis=-1)
    products = np.trapezoid(weighted**2, f, axis=-1)
    for m, c in enumerate(_HANN_SQUARED_HARMONICS, start=1):
        shift = int(round(m / (record_s * df)))
        if shift < f.size:
            # the +m and -m terms are equal: 2 c_m integral G(f) G(f + m / T_r) df, the shift
            # rounded to the grid (exact for whole-second records on 5 mHz)
            shifted = weighted[..., :f.size - shift] * weighted[..., shift:]
            products = products + 2.0 * c * np.trapezoid(shifted, dx=df, axis=-1)
    return 0.15 * np.sqrt(products / (duration_s * power**2))


#: PSD grid for the EN 12299 weighted RMS [Hz]: the Wz grid's resolution below 30 Hz (it resolves
#: bending peaks of damping ratio 0.01 to 2e-6 in Wz), then on to 250 Hz, where the Wb-weighted
#: acceleration PSD has fallen by more than 1e-6 of its peak
N_MV_GRID_HZ = np.concatenate([np.arange(0.005, 3.0, 0.005), np.arange(3.0, 40.0, 0.02),
                               np.geomspace(40.0, 250.0, 200)])
#: percentile of EN 12299's standard method [%]
N_MV_PERCENTILE = 95.0


def mean_comfort_vertical(models, speeds, points, track_a, normalisation: str = "one-sided",
                          rms_s: float = 5.0):
    """EN 12299 mean comfort from the vertical acceleration alone, as a long run would give it.

    ``N_MV = 6 a_ZP95`` (the standard method with the x and y terms left out), a_ZP95 the 95th
    percentile of the 5 s RMS values of the Wb-weighted acceleration
    (:func:`railride.comfort.standards.en12299_weighting` of axis z, the library's weighting).
    For the Gaussian response the weighted mean square over ``rms_s`` has mean
    ``sigma^2 = integral |Wb|^2 G_ca df`` and variance ``integral (|Wb|^2 G_ca)^2 df / T`` (the
    estimate of :func:`relative_sd_of_energy_wz`); taking it as ``sigma^2 chi^2_nu / nu`` with as
    many degrees of freedom, ``nu = 2 T (integral G_w)^2 / integral G_w^2``, its 95th percentile is
    ``sigma^2 chi^2_nu(0.95) / nu``. The variance formula neglects the correlation time against
    T (1 s for a bending mode of damping ratio 0.02 at 8 Hz against 5 s: some 10 % of the
    variance, about 1 % of N_MV).

    Returns ``(n_mv [-], a_zp95 [m/s^2], sigma [m/s^2])``, each of shape
    ``(len(models), len(speeds), len(points))``.
    """
    from scipy.stats import chi2

    from railride.comfort.standards import en12299_weighting, weighting_magnitude

    f = N_MV_GRID_HZ
    w2 = weighting_magnitude(f, en12299_weighting("z")) ** 2
    shape = (len(models), len(speeds), len(points))
    power, square = np.empty(shape), np.empty(shape)
    block = max(1, int(32e6 // (len(speeds) * len(points) * f.size * 8)))
    for first in range(0, len(models), block):
        weighted = w2 * acceleration_psd(models[first:first + block], speeds, points, f, track_a,
                                         normalisation)
        power[first:first + block] = np.trapezoid(weighted, f, axis=-1)
        square[first:first + block] = np.trapezoid(weighted**2, f, axis=-1)
    nu = 2.0 * rms_s * power**2 / square
    a_p95 = np.sqrt(power * chi2.ppf(N_MV_PERCENTILE / 100.0, nu) / nu)
    return 6.0 * a_p95, a_p95, np.sqrt(power)


def _weighted_band_psd(models, speeds, points, track_a, index, normalisation):
    """The Wz band of :data:`WZ_GRID_HZ` [Hz] and the weighted PSD ``B^2 G_ca`` on it [(m/s^2)^2/Hz]."""
    psd = acceleration_psd(models, speeds, points, WZ_GRID_HZ, track_a, normalisation)
    band = (WZ_GRID_HZ >= BAND_HZ[0]) & (WZ_GRID_HZ <= BAND_HZ[1])
    f = WZ_GRID_HZ[band]
    return f, weighting(f, index) ** 2 * psd[..., band]


def active_model(params: VehicleParameters, gain: float, time_constant: float = 0.0,
                 step_s: float = 0.0) -> VehicleModel:
    """The vehicle under skyhook control of its secondary suspension, for the frequency domain.

    The actuator force per unit absolute velocity above each pivot is
    :meth:`~railride_model.skyhook.SkyhookParameters.force_per_velocity` of gain C [N s/m] and
    lag ``time_constant`` [s], with the one-step delay and hold of a Jacobi co-simulation of
    step ``step_s`` [s] (0: continuous control). The model carries the controller's parameters
    as ``skyhook``.
    """
    sky = SkyhookParameters(gain=gain, time_constant=time_constant)
    model = VehicleModel(params, lambda f: sky.force_per_velocity(f, step_s))
    model.skyhook = sky
    return model


@dataclass(frozen=True)
class Case:
    """One vehicle of a study: its damping ratios of eq. (48) and its model."""

    zeta_secondary: float
    zeta_primary: float
    model: VehicleModel


def damping_cases(zetas_secondary, zetas_primary, base: VehicleParameters | None = None) -> list[Case]:
    """The vehicles of a damping grid (Table 4 otherwise); None keeps Table 4's value."""
    base = base or VehicleParameters()
    cases = []
    for zs in zetas_secondary or [None]:
        for zp in zetas_primary or [None]:
            try:
                params = base.with_damping_ratios(zs, zp)
            except ParameterError as exc:
                raise UserError(str(exc)) from None
            cases.append(Case(params.zeta_secondary, params.zeta_primary, VehicleModel(params)))
    return cases


def check_speeds(speeds_kmh, what: str = "speed") -> np.ndarray:
    """Speeds in km/h as an array, refusing values outside the range the model is meant for
    (:data:`~railride_model.simulation.SPEED_RANGE_KMH`)."""
    speeds = np.atleast_1d(np.asarray(speeds_kmh, dtype=float))
    low, high = SPEED_RANGE_KMH
    bad = speeds[~(np.isfinite(speeds) & (speeds >= low) & (speeds <= high))]
    if bad.size:
        raise UserError(f"{what} must be from {low:g} to {high:g} km/h, the speeds the model is "
                        f"meant for [km/h]; got {float(bad[0]):g}")
    return speeds
