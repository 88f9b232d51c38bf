"""Sperling's ride index Wz: weighting curves, harmonic form and the three random-vibration forms.

This module owns the ride index of the seed paper (Dumitriu & Gheţi 2015, eqs. 1-5, Tables 1-3,
with the OCR corrections of ``shared/notes/paper-notes.md`` §1) and its evaluation on a measured
or computed acceleration:

* the weighting curves B(f) of eq. (4) (ride quality) and eq. (5) (ride comfort,
  k = 0.588 vertical, 0.737 horizontal), dimensionless for an acceleration in cm/s^2;
* the correction factor F(f) of Table 1 and the harmonic index of eqs. (1)-(2);
* three ways to get Wz from a random vibration (paper-notes §3), and the paper's own evaluation
  of its eq. (3) (``"paper-table5"``, found by ``railride paper``'s search: it reproduces the
  paper's Table 5 for ride quality), each available both on a one-sided PSD
  (:func:`wz_from_psd`, the expectation) and on a time series (:func:`wz_from_signal`, the
  measurement), so that a long run's measured value converges to the PSD value;
* the rating words of Tables 2 and 3 (:func:`rating`).

Accelerations cross every public boundary in m/s^2; the conversion to cm/s^2 happens inside the
Wz formulas only.  All functions are vectorised: frequency on the last axis, batch axes in front.

Record conventions shared by the measuring functions: a signal is cut into consecutive,
non-overlapping records of ``record_s`` seconds (an incomplete tail is dropped).

* per-line form: each record's DFT is taken with no window and no detrending, as GB 5599 practice
  takes the FFT of the record; the line amplitude is ``A_k = 2 |X_k| / N`` (peak amplitude;
  ``|X_k| / N`` at DC and Nyquist), so a sine of peak amplitude a that completes whole cycles in
  the record gives ``A = a`` on its line;
* energy and paper forms (both): each record gives a Hann-windowed periodogram scaled as a one-sided
  density (Welch's estimate with non-overlapping segments).  The Hann window keeps the energy of
  a sine that falls between lines within two lines of it; an unwindowed record would leak
  about 2 % of a 1.1 Hz sine's power below the 0.5 Hz band edge at 5 s records, and make the
  "resolution independent" form depend on resolution after all.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.signal import get_window

from railride.errors import UserError

#: lower and upper edges of the Wz band, eq. (3) [Hz]
BAND_HZ = (0.5, 30.0)

#: Sperling's harmonic constant for an acceleration in cm/s^2, eqs. (1)-(2) [-]
HARMONIC_CONSTANT = 0.896

#: gain k of the ride-comfort weighting, eq. (5) [-]
COMFORT_GAIN = {"vertical": 0.588, "horizontal": 0.737}

#: Table 1, as (upper edge of the branch [Hz], kind, coefficient): F = c f^2 ("rising"),
#: F = c / f^2 ("falling"), F = 1 above the last edge.  The OCR lost the squares and printed
#: 5.9 Hz for the horizontal break; the squares and 5.4 Hz are what makes F continuous
#: (0.325 f^2 = 400 / f^2 at 5.92 Hz; 0.8 f^2 = 650 / f^2 at 5.34 Hz) and what the
#: smooth fit of eq. (5) reproduces (paper-notes §2).
CORRECTION_TABLE = {
    "vertical": ((5.9, 0.325), (20.0, 400.0)),
    "horizontal": ((5.4, 0.8), (26.0, 650.0)),
}

#: Table 2, ride quality: (upper value of Wz, words) [-]
QUALITY_SCALE = (
    (1.0, "very good"),
    (2.0, "good"),
    (3.0, "satisfactory"),
    (4.0, "acceptable for running"),
    (4.5, "not acceptable for running"),
    (5.0, "dangerous"),
)

#: Table 3, ride comfort, with the row order corrected in paper-notes §1: (upper value, words) [-]
COMFORT_SCALE = (
    (1.0, "just noticeable"),
    (2.0, "clearly noticeable"),
    (2.5, "more pronounced but not unpleasant"),
    (3.0, "strong, irregular, but still tolerable"),
    (3.25, "very irregular"),
    (3.5, "extremely irregular, unpleasant, annoying; prolonged exposure intolerable"),
    (4.0, "extremely unpleasant; prolonged exposure harmful"),
)

INDICES = ("quality", "comfort")
DIRECTIONS = ("vertical", "horizontal")
METHODS = ("energy", "per-line", "paper", "paper-table5")
#: methods that need the mean PSD of a run: they have no value per record
MEAN_PSD_METHODS = ("paper", "paper-table5")
#: degree of homogeneity of each method's Wz in the acceleration PSD: ``Wz(c G) = c^d Wz(G)``
#: for any constant c > 0 (the energy form is (∫B²G)^0.15, the per-line and paper forms raise
#: G^1.5 to 1/10, paper-table5 raises G^3 to 1/10) [-]
PSD_DEGREE = {"energy": 0.15, "per-line": 0.15, "paper": 0.15, "paper-table5": 0.3}
#: a(f) of paper-table5 per one-sided acceleration PSD per Hz, 1 / (2 pi^2): the paper's G_ca(f)
#: of eq. (46) is the one-sided PSD per rad/s at omega = 2 pi f (eq. 42), G1 / (2 pi), and its
#: eq. (47) integrates (1/pi) G_ca(f) over f [Hz/(rad/s)]
PAPER_TABLE5_FACTOR = 1.0 / (2.0 * np.pi**2)

_CM_PER_M = 100.0
#: E[A^3] / E[A^2]^(3/2) for a Rayleigh-distributed amplitude A
_RAYLEIGH_THIRD_MOMENT = 3.0 * np.sqrt(np.pi) / 4.0


def _check_choice(name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise UserError(f"{name} must be one of {', '.join(choices)}; got {value!r}")


def weighting_quality(f_hz):
    """Ride-quality weighting B(f) of eq. (4).

    Parameters
    ----------
    f_hz : array_like
        Frequency [Hz].

    Returns
    -------
    ndarray
        B(f) for an acceleration in cm/s^2 [-]; a sine of peak amplitude a [cm/s^2] at f has
        Wz = (a B(f))^0.3.
    """
    f = np.asarray(f_hz, dtype=float)
    f2 = f * f
    num = ((1.0 - 0.056 * f2) ** 2 + (0.645 * f) ** 2) * 3.55 * f2
    den = ((1.0 - 0.252 * f2) ** 2 + (1.547 * f - 0.00444 * f2 * f) ** 2) * (1.0 + 3.55 * f2)
    return 1.14 * np.sqrt(num / den)


def weighting_comfort(f_hz, direction: str = "vertical"):
    """Ride-comfort weighting B(f) of eq. (5), k = 0.588 vertical and 0.737 horizontal.

    Parameters
    ----------
    f_hz : array_like
        Frequency [Hz].
    direction : {"vertical", "horizontal"}
        Direction of the carbody vibration [-].

    Returns
    -------
    ndarray
        B(f) for an acceleration in cm/s^2 [-].
    """
    _check_choice("direction", direction, DIRECTIONS)
    f = np.asarray(f_hz, dtype=float)
    f2 = f * f
    num = 1.911 * f2 + (0.25 * f2) ** 2
    den = (1.0 - 0.277 * f2) ** 2 + (1.563 * f - 0.0368 * f2 * f) ** 2
    return COMFORT_GAIN[direction] * np.sqrt(num / den)


def weighting(f_hz, index: str, direction: str = "vertical"):
    """B(f) of eq. (4) for ``index="quality"`` or eq. (5) for ``index="comfort"`` [-].

    Parameters
    ----------
    f_hz : array_like
        Frequency [Hz].
    index : {"quality", "comfort"}
        Which ride index [-].
    direction : {"vertical", "horizontal"}
        Direction, used by the comfort weighting only [-].
    """
    _check_choice("index", index, INDICES)
    if index == "quality":
        return weighting_quality(f_hz)
    return weighting_comfort(f_hz, direction)


def correction_factor(f_hz, direction: str = "vertical"):
    """Sperling's frequency correction factor F(f) of Table 1.

    Parameters
    ----------
    f_hz : array_like
        Frequency [Hz].
    direction : {"vertical", "horizontal"}
        Direction of the vibration [-].

    Returns
    -------
    ndarray
        F(f) [-]; NaN below 0.5 Hz, where the table does not define it.
    """
    _check_choice("direction", direction, DIRECTIONS)
    f = np.asarray(f_hz, dtype=float)
    (f_rise, c_rise), (f_fall, c_fall) = CORRECTION_TABLE[direction]
    with np.errstate(divide="ignore"):
        out = np.where(f < f_rise, c_rise * f * f, np.where(f < f_fall, c_fall / (f * f), 1.0))
    return np.where(f >= BAND_HZ[0], out, np.nan)


def wz_harmonic(amplitude_m_s2, f_hz, index: str = "quality", direction: str = "vertical"):
    """Harmonic ride index, eq. (1) (quality) and eq. (2) with Table 1 (comfort).

    ``Wz = 0.896 (a^3 / f)^(1/10)`` and ``Wz = 0.896 (a^3 F(f) / f)^(1/10)``, a in cm/s^2.

    Parameters
    ----------
    amplitude_m_s2 : array_like
        Peak amplitude of the sinusoidal acceleration [m/s^2].
    f_hz : array_like
        Frequency of the sine [Hz].
    index : {"quality", "comfort"}
        Which ride index [-].
    direction : {"vertical", "horizontal"}
        Direction, used by the comfort index only [-].

    Returns
    -------
    ndarray
        Wz [-]; NaN below 0.5 Hz for the comfort index (Table 1 is undefined there).
    """
    _check_choice("index", index, INDICES)
    a_cm = _CM_PER_M * np.asarray(amplitude_m_s2, dtype=float)
    f = np.asarray(f_hz, dtype=float)
    factor = 1.0 if index == "quality" else correction_factor(f, direction)
    return HARMONIC_CONSTANT * (a_cm**3 * factor / f) ** 0.1


def wz_sine(amplitude_m_s2, f_hz, index: str = "quality", direction: str = "vertical"):
    """Ride index of one sine from the weighting curves: ``Wz = (a B(f))^0.3``, a in cm/s^2.

    All three random-vibration forms reduce to this for a sine that completes whole cycles in
    each record (paper-notes §2).

    Parameters
    ----------
    amplitude_m_s2 : array_like
        Peak amplitude of the sinusoidal acceleration [m/s^2].
    f_hz : array_like
        Frequency of the sine [Hz].
    index : {"quality", "comfort"}
        Which ride index [-].
    direction : {"vertical", "horizontal"}
        Direction, used by the comfort index only [-].
    """
    a_cm = _CM_PER_M * np.asarray(amplitude_m_s2, dtype=float)
    return (a_cm * weighting(f_hz, index, direction)) ** 0.3


def interp_last_axis(x_new, x, y):
    """Linear interpolation of y(x) at x_new along the last axis of y; 0 outside [x0, x-1]."""
    idx = np.clip(np.searchsorted(x, x_new, side="right") - 1, 0, x.size - 2)
    w = (x_new - x[idx]) / (x[idx + 1] - x[idx])
    out = y[..., idx] * (1.0 - w) + y[..., idx + 1] * w
    inside = (x_new >= x[0]) & (x_new <= x[-1])
    return np.where(inside, out, 0.0)


def band_quadrature(f, psd):
    """Grid restricted to the Wz band (edges inserted) and the PSD interpolated on it."""
    lo, hi = BAND_HZ
    i0, i1 = np.searchsorted(f, [lo - 1e-9, hi + 1e-9])
    if i1 > i0 and abs(f[i0] - lo) <= 1e-9 and abs(f[i1 - 1] - hi) <= 1e-9:
        # the grid has the band edges already (the reference's grid): no interpolation needed
        return f[i0:i1], psd[..., i0:i1]
    inner = f[(f > lo) & (f < hi)]
    grid = np.concatenate(([lo], inner, [hi]))
    return grid, interp_last_axis(grid, f, psd)


def expected_line_power(f, psd, record_s):
    """E[A_k^2] of the DFT lines k / T in the band for a Gaussian signal with one-sided PSD psd.

    ``E[A_k^2] = 2 ∫ G1(|f|) sinc^2(T (f - f_k)) df`` over all f (both signs), the continuous-record
    limit of the Fejér kernel.  The PSD is taken as linear between its grid points and zero outside
    them; the quadrature grid adds points every 1/(8T) so the kernel is resolved whatever the
    caller's grid.  Linear in the PSD: for a PSD in (m/s^2)^2/Hz the powers are in (m/s^2)^2.
    Returns ``(f_lines [Hz], power)``, the lines on the last axis.
    """
    if not record_s > 0:
        raise UserError(f"record length must be positive [s]; got {record_s}")
    lo, hi = BAND_HZ
    df_line = 1.0 / record_s
    k = np.arange(np.ceil(lo * record_s - 1e-9), np.floor(hi * record_s + 1e-9) + 1)
    f_lines = k * df_line
    fine = np.union1d(f, np.arange(f[0], f[-1], df_line / 8.0))
    g = interp_last_axis(fine, f, psd)
    weights = np.gradient(fine) if fine.size > 1 else np.ones(1)
    weights[0] = (fine[1] - fine[0]) / 2.0
    weights[-1] = (fine[-1] - fine[-2]) / 2.0
    power = np.zeros(psd.shape[:-1] + f_lines.shape)
    # A dense (lines x grid) kernel matrix could reach gigabytes for a fine caller grid; columns in
    # slices keep it to a few megabytes.
    step = max(1, 200_000 // f_lines.size)
    for start in range(0, fine.size, step):
        sl = slice(start, start + step)
        nu = fine[sl, None]
        kernel = np.sinc(record_s * (nu - f_lines)) ** 2 + np.sinc(record_s * (nu + f_lines)) ** 2
        power = power + (g[..., sl] * weights[sl]) @ kernel
    return f_lines, 2.0 * power


def wz_from_psd(f_hz, psd_m2_s4_per_hz, index: str, direction: str = "vertical",
                method: str = "energy", record_s: float = 5.0, weighting_curve=None):
    """Ride index Wz from a one-sided acceleration PSD, for each method of :data:`METHODS`.

    Parameters
    ----------
    f_hz : array_like, shape (n,)
        Increasing frequency grid of the PSD [Hz].
    psd_m2_s4_per_hz : array_like, shape (..., n)
        One-sided acceleration PSD per Hz, ``∫_0^∞ G1 df`` = variance; batch axes in front
        [(m/s^2)^2/Hz].
    index : {"quality", "comfort"}
        Which ride index [-].
    direction : {"vertical", "horizontal"}
        Direction, used by the comfort weighting only [-].
    method : {"energy", "per-line", "paper", "paper-table5"}
        Which random-vibration form (see below) [-].
    record_s : float
        Record length T of the per-line form; ignored by the others [s].
    weighting_curve : callable, optional
        ``B(f_hz)`` to use instead of the weighting of ``index`` and ``direction`` (for studies of
        other weightings; ``index`` is then only checked) [-].

    Returns
    -------
    ndarray, shape (...)
        Wz [-].

    Notes
    -----
    With G1 in (cm/s^2)^2/Hz (the m/s^2 input times 10^4):

    ``"energy"`` (paper-notes §3.1, public codes and Swedish practice):
        ``Wz = (2 ∫_{0.5}^{30} B^2 G1 df)^0.15``; exact for a sine, independent of resolution.
    ``"per-line"`` (paper-notes §3.2, GB 5599 practice):
        the expectation of what :func:`wz_from_signal` measures with records of length T on a long
        Gaussian signal with this PSD.  Line k (f_k = k/T in the band) of a record has a Rayleigh
        distributed amplitude A_k with ``E[A_k^2] = 2 ∫ G1(|f|) sinc^2(T (f - f_k)) df`` (integral
        over positive and negative f; the sinc^2 is the leakage of the unwindowed record, in the
        continuous-record limit, so narrow resonances are handled as the measurement sees them),
        and for a Rayleigh variable ``E[A^3] = (3 sqrt(pi) / 4) E[A^2]^(3/2)``.  The records are
        combined by the mean of Wz_r^10 (see :func:`wz_from_signal`), whose expectation is
        ``Wz = ((3 sqrt(pi) / 4) Σ_k E[A_k^2]^(3/2) B(f_k)^3)^(1/10)``.
        For a smooth PSD ``E[A_k^2] ≈ 2 G1(f_k) / T``, so Wz grows as T^(-1/20) when records
        shorten: the record length is part of the result.  The lines are taken as circular
        Gaussian (true away from DC).
    ``"paper"`` (eq. 3 read literally, paper-notes §3.3):
        ``Wz = (∫_{0.5}^{30} a^3(f) B^3(f) df)^(1/10)`` with ``a(f) = sqrt(G_paper(f))`` and
        ``G_paper = G1 / 2``: the paper's RMS formula (47), ``a^2 = (1/pi) ∫_0^∞ G dω``, makes its
        PSD the two-sided density per Hz of the one-sided G1.  Dimensionally inconsistent; only for
        comparison with the paper.
    ``"paper-table5"`` (eq. 3 as the paper evaluated it, found by ``railride paper``'s search):
        ``Wz = (∫_{0.5}^{30} a^3(f) B^3(f) df)^(1/10)`` with ``a(f) = G_ca(f) / pi = G1 / (2 pi^2)``:
        the "amplitude of the spectral component" taken as the integrand of the paper's eq. (47),
        ``a^2 = (1/pi) ∫ G_ca(f) df``, without the square root, G_ca being the paper's eq. (46) on
        its eq. (42), the one-sided PSD per rad/s at ω = 2 pi f (G1 / (2 pi)).  It reproduces the
        ride-quality half of the paper's Table 5 within its printed digits (the comfort half only
        in the damping ratios; artifacts/paper/comparison.md).  Homogeneous of degree 0.3 in the
        PSD, twice the others, and dimensionally inconsistent; only for comparison with the paper.
    """
    _check_choice("method", method, METHODS)
    f = np.asarray(f_hz, dtype=float)
    psd_si = np.asarray(psd_m2_s4_per_hz, dtype=float)
    if f.ndim != 1 or f.size < 2 or np.any(np.diff(f) <= 0):
        raise UserError("f_hz must be an increasing 1-D grid of at least two frequencies [Hz]")
    if psd_si.shape[-1] != f.size:
        raise UserError(f"psd must have the frequency grid on its last axis; expected "
                        f"{f.size} values but found {psd_si.shape[-1]}")
    _check_choice("index", index, INDICES)
    if weighting_curve is None:
        def weighting_curve(freq):
            return weighting(freq, index, direction)
    if method == "per-line":
        f_lines, power = expected_line_power(f, psd_si, record_s)
        return per_line_wz(power, weighting_curve(f_lines))
    grid, g = band_quadrature(f, psd_si)
    # the trapezoid rule as weights, one product with the batch, and the unit (cm/s^2) and the
    # forms' constants as scalars: a study's batch is passed over once or twice, not six times
    weights = trapezoid_weights(grid) * weighting_curve(grid) ** (2 if method == "energy" else 3)
    cm2 = _CM_PER_M**2
    if method == "energy":
        return (2.0 * cm2 * (g @ weights)) ** 0.15
    if method == "paper":
        return ((cm2 / 2.0) ** 1.5 * (g**1.5 @ weights)) ** 0.1
    return ((PAPER_TABLE5_FACTOR * cm2) ** 3 * ((g * g * g) @ weights)) ** 0.1


def trapezoid_weights(x):
    """Weights w with ``y @ w`` equal to ``np.trapezoid(y, x, axis=-1)`` [unit of x]."""
    x = np.asarray(x, dtype=float)
    w = np.zeros_like(x)
    dx = np.diff(x)
    w[:-1] += dx / 2.0
    w[1:] += dx / 2.0
    return w


def per_line_wz(line_power_m2_s4, b):
    """Expected per-line Wz from the expected squared line amplitudes ``E[A_k^2]`` [-].

    ``Wz = ((3 sqrt(pi) / 4) Σ_k E[A_k^2]^(3/2) B_k^3)^(1/10)`` (see :func:`wz_from_psd`) with
    E[A_k^2] in (cm/s^2)^2; ``line_power_m2_s4`` is :func:`expected_line_power`'s in (m/s^2)^2,
    lines on the last axis, and ``b`` the weighting at the lines.
    """
    power = _CM_PER_M**2 * np.asarray(line_power_m2_s4, dtype=float)
    return (_RAYLEIGH_THIRD_MOMENT * np.sum(power**1.5 * b**3, axis=-1)) ** 0.1


def line_frequencies(record_samples: int, fs_hz: float):
    """Frequencies of the rfft lines of a record [Hz]."""
    return np.fft.rfftfreq(record_samples, 1.0 / fs_hz)


def line_amplitudes(records_m_s2):
    """Peak line amplitudes of unwindowed records, last axis = samples of one record [m/s^2].

    ``A_k = 2 |X_k| / N``, and ``|X_k| / N`` for DC and (N even) Nyquist.
    """
    n = records_m_s2.shape[-1]
    a = np.abs(np.fft.rfft(records_m_s2, axis=-1)) * (2.0 / n)
    a[..., 0] /= 2.0
    if n % 2 == 0:
        a[..., -1] /= 2.0
    return a


def band_weights(f_lines, record_s):
    """Share of each line's cell [f_k - df/2, f_k + df/2] that lies in the Wz band [-].

    Used by the energy and paper forms so that the line sum is a midpoint quadrature of the band
    integral whatever the resolution.
    """
    lo, hi = BAND_HZ
    half = 0.5 / record_s
    overlap = np.minimum(f_lines + half, hi) - np.maximum(f_lines - half, lo)
    return np.clip(overlap * record_s, 0.0, 1.0)


def per_line_mask(f_lines):
    """Lines that the per-line form sums: 0.5 Hz <= f_k <= 30 Hz [-]."""
    lo, hi = BAND_HZ
    return (f_lines >= lo - 1e-9) & (f_lines <= hi + 1e-9)


class RecordStatistics:
    """Per-record quantities from which the energy and per-line forms are combined.

    Built from the unwindowed line amplitudes and the Hann periodogram of records of
    ``record_len`` samples at ``fs_hz``, both of shape (..., n_records, n_lines).  ``energy`` is
    ``2 Σ_k w_k B_k^2 G1_k df`` and ``per_line`` is ``Σ_k (A_k B_k)^3``, in cm/s^2 units, one
    value per record [-].
    """

    def __init__(self, amplitudes_m_s2, psd_m2_s4_per_hz, record_len: int, fs_hz: float,
                 index: str, direction: str):
        energy_weights, mask, b_masked = _line_weights(record_len, fs_hz, index, direction)
        self.energy = np.sum(energy_weights * psd_m2_s4_per_hz, axis=-1)
        a_cm = _CM_PER_M * amplitudes_m_s2[..., mask]
        self.per_line = np.sum((a_cm * b_masked) ** 3, axis=-1)


@lru_cache(maxsize=32)
def _line_weights(record_len: int, fs_hz: float, index: str, direction: str):
    """What :class:`RecordStatistics` weights the lines of a record with, the same for every
    record (read-only): ``2 cm^2/m^2 w_k B_k^2 / T`` of the energy form, the per-line form's lines
    and their B_k."""
    f_lines = line_frequencies(record_len, fs_hz)
    b = weighting(f_lines, index, direction)
    record_s = record_len / fs_hz
    energy = 2.0 * _CM_PER_M**2 * (band_weights(f_lines, record_s) / record_s) * b**2
    mask = per_line_mask(f_lines)
    out = (energy, mask, b[mask])
    for a in out:
        a.flags.writeable = False
    return out


@lru_cache(maxsize=32)
def _hann(n: int):
    """The periodic Hann window of n samples and its sum of squares (read-only) [-]."""
    w = get_window("hann", n, fftbins=True)
    w.flags.writeable = False
    return w, float(np.sum(w * w))


def record_psd(records_m_s2, fs_hz: float):
    """Hann-windowed one-sided periodogram of each record, last axis = samples [(m/s^2)^2/Hz].

    ``G1_k = c |X_k|^2 / (fs Σ w^2)`` with c = 2 except at DC and Nyquist, w the periodic Hann
    window: the density normalisation, so that ``Σ_k G1_k df`` is the record's mean square.
    """
    n = records_m_s2.shape[-1]
    w, w2 = _hann(n)
    psd = np.abs(np.fft.rfft(records_m_s2 * w, axis=-1)) ** 2 / (fs_hz * w2)
    psd[..., 1:] *= 2.0
    if n % 2 == 0:
        psd[..., -1] /= 2.0
    return psd


def combine(energy_mean, per_line_mean, psd_mean, f_lines, record_s, index, direction, method):
    """Wz from record means of :class:`RecordStatistics` and the mean Hann PSD [-].

    energy: ``(mean_r 2 Σ_k w_k B_k^2 G1_k df)^0.15``;
    per-line: ``(mean_r Wz_r^10)^(1/10)`` with ``Wz_r = (Σ_k (A_k B_k)^3)^(1/10)``;
    paper and paper-table5: eq. (3) as a line sum on the mean PSD with the band weights.
    """
    if method == "energy":
        return energy_mean**0.15
    if method == "per-line":
        return per_line_mean**0.1
    b = weighting(f_lines, index, direction)
    g = _CM_PER_M**2 * psd_mean
    a = np.sqrt(g / 2.0) if method == "paper" else PAPER_TABLE5_FACTOR * g
    w = band_weights(f_lines, record_s) / record_s
    return np.sum(w * (a * b) ** 3, axis=-1) ** 0.1


def wz_from_signal(x_m_s2, fs_hz: float, index: str, direction: str = "vertical",
                   method: str = "energy", record_s: float = 5.0, axis: int = -1):
    """Measure Wz on a uniformly sampled acceleration, by the same methods as :func:`wz_from_psd`.

    Parameters
    ----------
    x_m_s2 : array_like
        Acceleration time series; samples on ``axis``, any other axes are a batch [m/s^2].
    fs_hz : float
        Sample rate; must be at least 60 Hz so the band reaches 30 Hz [Hz].
    index : {"quality", "comfort"}
        Which ride index [-].
    direction : {"vertical", "horizontal"}
        Direction, used by the comfort weighting only [-].
    method : {"energy", "per-line", "paper", "paper-table5"}
        Which form; see :func:`wz_from_psd` and :func:`combine` [-].
    record_s : float
        Record length; records are consecutive and unwindowed, the incomplete tail is dropped [s].
    axis : int
        Axis of the samples [-].

    Returns
    -------
    ndarray
        Wz with the sample axis removed [-].

    Notes
    -----
    Per-line form, what the public sources do and what we chose.  The text of GB 5599 itself was
    not available; public implementations of its practice agree on the per-line sum
    ``Wz = 0.896 (Σ_k A_k^3 F(f_k) / f_k)^(1/10)`` over the FFT lines of a record (A in cm/s^2),
    which the B(f) form here reproduces, but not on the record:

    * a public GB 5599-2019 post-processor for vehicle-bridge simulations takes one FFT of the
      whole signal (record = run);
    * a public course report ("Sperling 指标计算实验报告") also takes one FFT of a 10 000-point
      record and states that the number of FFT points "matters little", which the expectation
      of :func:`wz_from_psd` contradicts (Wz ∝ T^(-1/20): 7 % between 2.5 s and 10 s);
    * a public Sperling comfort profile (Roberts, after Forstberg and Gangadharan) evaluates
      fixed partitions and combines them with a duration-weighted L10 mean, ``(Σ T_r Wz_r^10 /
      Σ T_r)^(1/10)``.

    We use fixed records of ``record_s`` (default 5 s) combined by that L10 mean,
    ``(mean_r Wz_r^10)^(1/10)`` (all records have the same length): it treats the lines of all
    records as one tenth-power sum normalised per record, does not grow with run length, and has
    the closed-form expectation of :func:`wz_from_psd`.  The arithmetic mean of Wz_r would lie
    below it by about 0.045 Var(Wz_r^10) / E(Wz_r^10)^2 (a fraction of a percent for broadband
    spectra); one FFT of the whole run is ``record_s`` = duration.
    """
    _check_choice("method", method, METHODS)
    x = np.moveaxis(np.asarray(x_m_s2, dtype=float), axis, -1)
    n_rec = int(round(record_s * fs_hz))
    if fs_hz < 2.0 * BAND_HZ[1]:
        raise UserError(f"sample rate must be >= 60 Hz to cover the 30 Hz band [Hz]; got {fs_hz:g}")
    n_records = x.shape[-1] // n_rec if n_rec > 0 else 0
    if n_records < 1:
        raise UserError(f"signal is {x.shape[-1] / fs_hz:g} s long; Wz needs at least one "
                        f"record of {record_s:g} s [s]")
    records = x[..., : n_records * n_rec].reshape(x.shape[:-1] + (n_records, n_rec))
    f_lines = line_frequencies(n_rec, fs_hz)
    amplitudes = line_amplitudes(records)
    psd = record_psd(records, fs_hz)
    stats = RecordStatistics(amplitudes, psd, n_rec, fs_hz, index, direction)
    psd_mean = np.mean(psd, axis=-2)
    return combine(np.mean(stats.energy, axis=-1), np.mean(stats.per_line, axis=-1), psd_mean,
                   f_lines, n_rec / fs_hz, index, direction, method)


def rating(wz, index: str):
    """Rating words of Table 2 (quality) or Table 3 (comfort, corrected order) for Wz.

    A value gets the words of the first scale value it does not exceed (Wz = 2.4 on the quality
    scale is "satisfactory": worse than "good" at 2, not worse than 3); values beyond the last
    scale value get the last words.

    Parameters
    ----------
    wz : float or array_like
        Ride index [-].
    index : {"quality", "comfort"}
        Which scale [-].

    Returns
    -------
    str or ndarray of str
        The words, of the same shape as ``wz``.
    """
    _check_choice("index", index, INDICES)
    scale = QUALITY_SCALE if index == "quality" else COMFORT_SCALE
    edges = np.array([upper for upper, _ in scale])
    words = np.array([w for _, w in scale], dtype=object)
    value = np.asarray(wz, dtype=float)
    out = words[np.minimum(np.searchsorted(edges, value, side="left"), len(scale) - 1)]
    out = np.where(np.isnan(value), "undefined", out)
    return str(out) if out.ndim == 0 else out


class WzAccumulator:
    """Combines records of several signals, arriving block by block, into Wz for every method.

    Memory is bounded by one PSD sum per signal and window plus four numbers per record and
    signal; records are cut and transformed as in :func:`wz_from_signal`, so the results equal it
    on the concatenated signal.

    Parameters
    ----------
    fs_hz : float
        Sample rate [Hz].
    record_s : float
        Record length [s].
    direction : {"vertical", "horizontal"}
        Direction of every signal, used by the comfort weighting [-].
    n_signals : int
        Number of signals (leading axis of each block of records) [-].
    window_s : float, optional
        Window length for per-window values; a whole number of records [s].
    """

    def __init__(self, fs_hz: float, record_s: float, direction: str, n_signals: int,
                 window_s: float | None = None):
        _check_choice("direction", direction, DIRECTIONS)
        self.record_len = int(round(record_s * fs_hz))
        if self.record_len < 2:
            raise UserError(f"record length must hold at least two samples [s]; got {record_s:g}")
        self.record_s = self.record_len / fs_hz
        self.fs_hz = fs_hz
        self.direction = direction
        self.f_lines = line_frequencies(self.record_len, fs_hz)
        self.records_per_window = None
        if window_s is not None:
            ratio = window_s / record_s
            if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
                raise UserError(f"window length must be a whole number of records of "
                                f"{record_s:g} s [s]; got {window_s:g}")
            self.records_per_window = int(round(ratio))
        self.n_records = 0
        self._energy = {i: [] for i in INDICES}
        self._per_line = {i: [] for i in INDICES}
        self._psd_sum = np.zeros((n_signals, self.f_lines.size))
        self._window_psd: dict[int, np.ndarray] = {}

    def feed(self, records_m_s2):
        """Add complete records, shape (n_signals, m, record_len) [m/s^2]."""
        m = records_m_s2.shape[1]
        if m == 0:
            return
        amplitudes = line_amplitudes(records_m_s2)
        psd = record_psd(records_m_s2, self.fs_hz)
        for index in INDICES:
            stats = RecordStatistics(amplitudes, psd, self.record_len, self.fs_hz, index,
                                     self.direction)
            self._energy[index].append(stats.energy)
            self._per_line[index].append(stats.per_line)
        self._psd_sum += psd.sum(axis=1)
        if self.records_per_window:
            window_of = (self.n_records + np.arange(m)) // self.records_per_window
            for w in np.unique(window_of):
                part = psd[:, window_of == w].sum(axis=1)
                self._window_psd[int(w)] = self._window_psd.get(int(w), 0.0) + part
        self.n_records += m

    @property
    def psd_mean(self):
        """Mean Hann PSD of the records, shape (n_signals, n_lines) [(m/s^2)^2/Hz]."""
        return self._psd_sum / max(self.n_records, 1)

    def _series(self, store, index):
        """The values of every record so far, (n_signals, n_records): the store's list joined
        into one array, which it keeps (joined again only with the records added since)."""
        if len(store[index]) != 1:
            store[index] = [np.concatenate(store[index], axis=1)]
        return store[index][0]

    def wz(self, method: str, first: int = 0, stop: int | None = None, psd=None):
        """{"quality": Wz, "comfort": Wz} over records [first, stop), arrays (n_signals,) [-]."""
        _check_choice("method", method, METHODS)
        if self.n_records == 0:
            raise UserError("no complete record to compute Wz from [s]")
        out = {}
        for index in INDICES:
            energy = self._series(self._energy, index)[:, first:stop].mean(axis=1)
            per_line = self._series(self._per_line, index)[:, first:stop].mean(axis=1)
            out[index] = combine(energy, per_line, self.psd_mean if psd is None else psd,
                                 self.f_lines, self.record_s, index, self.direction, method)
        return out

    def windows(self, method: str):
        """Per complete window: (start_s, end_s, {"quality": ..., "comfort": ...}) [s], [-]."""
        if not self.records_per_window:
            return []
        return [self.window(method, w)
                for w in range(self.n_records // self.records_per_window)]

    def window(self, method: str, w: int):
        """Window ``w`` (complete): (start_s, end_s, {"quality": ..., "comfort": ...}) [s], [-]."""
        rpw = self.records_per_window
        psd = self._window_psd[w] / rpw
        return (w * rpw * self.record_s, (w + 1) * rpw * self.record_s,
                self.wz(method, w * rpw, (w + 1) * rpw, psd))

    def per_record(self, method: str, first: int = 0):
        """Wz of each record alone from record ``first`` on, {"quality": (n_signals, n_records
        - first), ...} [-].

        Only the energy and per-line forms have a per-record value.
        """
        if method in MEAN_PSD_METHODS:
            raise UserError(f"the {method} form needs a mean PSD; per-record values use energy "
                            "or per-line")
        out = {}
        for index in INDICES:
            store = self._energy if method == "energy" else self._per_line
            out[index] = (self._series(store, index)[:, first:]
                          ** (0.15 if method == "energy" else 0.1))
        return out
