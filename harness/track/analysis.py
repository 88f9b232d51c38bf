"""Synthetic profiles from the standard spectra, and a profile's PSD against those spectra.

:func:`synthesise` samples the FMU's own track generator (:class:`~railride_model.track.
TrackGenerator`, the realisation the FMU meets for that spectrum and seed) at a chosen spacing.

:func:`analyse_profile` estimates a profile's one-sided PSD per rad/m by Welch's method (Hann
windows, 50 % overlap, a linear trend removed per segment, so that the long-wave drift of a
measured or FRA-like profile does not leak into the band), its standard deviation in the EN 13848
wavelength bands D1 (3-25 m) and D2 (25-70 m) as the square root of the PSD integrated over the
band (an ideal band-pass; EN 13848-1 prescribes filters that approximate it), and the standard
spectrum it is closest to: ORE B176 good and poor, the FRA classes 1-6 and TB/T 3352, compared
over third-octave bands from 3 to 70 m by the RMS of ``10 log10(measured / spectrum)`` [dB], the
distance reported for each. The ORE B176 coefficient A that fits best (the geometric mean of the
ratio over those bands) is reported too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import welch

from railride.errors import UserError
from railride.limits import check_memory
from railride.track.profile import Profile
from railride_model.track import (
    FRA_CLASSES,
    TRACK_QUALITY_A,
    FraClass,
    OreB176,
    Spectrum,
    Tabulated,
    Tbt3352,
    TrackGenerator,
)

#: EN 13848 wavelength bands of the longitudinal level [m]
EN13848_BANDS_M = {"D1": (3.0, 25.0), "D2": (25.0, 70.0)}
#: largest standard deviation of the level in D1 a real track has [m]: three times that of the
#: roughest standard spectrum railride knows (FRA class 1, 8.54 mm; ORE B176 poor 2.96 mm), above
#: any track EN 13848-6 classifies; a profile beyond it is most likely in a smaller unit than
#: its header states
MAX_PLAUSIBLE_D1_SD_M = 0.025
#: wavelengths over which a profile is compared with the standard spectra [m]
COMPARISON_M = (3.0, 70.0)
#: Welch segments: at least this many of the longest compared wavelength [-]
_WAVELENGTHS_PER_SEGMENT = 8
#: positions evaluated per call of the generator (bounded memory for long profiles)
_CHUNK = 1 << 18


def standard_spectra() -> list[Spectrum]:
    """The spectra a profile is compared with: ORE B176 good and poor, FRA 1-6, TB/T 3352."""
    return ([OreB176(TRACK_QUALITY_A["good"]), OreB176(TRACK_QUALITY_A["poor"])]
            + [FraClass(c) for c in FRA_CLASSES] + [Tbt3352()])


def synthesise(spectrum: Spectrum, seed: int, length_m: float, spacing_m: float,
               normalisation: str = "one-sided") -> Profile:
    """A realisation of ``spectrum`` from 0 to ``length_m`` every ``spacing_m`` [m].

    The samples are the FMU's track for this seed (at every speed from 18.9 km/h up): exact
    grid samples where the spacing is a multiple of the 25 mm grid, its Hermite interpolant
    elsewhere.
    """
    if not (math.isfinite(spacing_m) and spacing_m > 0):
        raise UserError(f"--spacing-m must be positive and finite [m]; got {spacing_m!r}")
    if not (math.isfinite(length_m) and length_m >= 4 * spacing_m):
        raise UserError(f"--length-m must be finite and hold at least 4 samples of "
                        f"{spacing_m:g} m [m]; got {length_m!r}")
    n = int(math.floor(length_m / spacing_m + 1e-9)) + 1
    # positions, levels, the generator's block and the written file's text: about 48 B each
    check_memory(48.0 * n, f"a profile of {n} samples ({length_m:g} m every {spacing_m:g} m)",
                 "shorten --length-m or widen --spacing-m")
    generator = TrackGenerator(spectrum, seed, normalisation)
    positions = np.arange(n) * spacing_m
    level = np.concatenate([generator(positions[i:i + _CHUNK])[0]
                            for i in range(0, n, _CHUNK)])
    return Profile(positions, level, f"{spectrum.label}, seed {seed}")


@dataclass(frozen=True)
class Candidate:
    """One standard spectrum against the profile."""

    spectrum: Spectrum
    #: RMS over third-octave bands (3-70 m) of 10 log10(measured / spectrum) [dB]
    distance_db: float
    #: the spectrum's standard deviation in D1 and D2 [m]
    band_sd_m: dict


@dataclass(frozen=True)
class ProfileAnalysis:
    """What :func:`analyse_profile` finds."""

    profile: Profile
    #: Welch estimate, one-sided per rad/m, as a spectrum usable by the reference
    psd: Tabulated
    segment_m: float
    #: standard deviation of the profile in D1 and D2 [m]
    band_sd_m: dict
    candidates: list
    #: the ORE B176 coefficient that fits best over 3-70 m [m rad]
    ore_fit_a: float
    notes: list

    @property
    def closest(self) -> Candidate:
        return min(self.candidates, key=lambda c: c.distance_db)


def estimate_psd(profile: Profile) -> tuple[Tabulated, float]:
    """Welch estimate of the profile's one-sided PSD per rad/m, and the segment length [m].

    Segments hold 8 wavelengths of 70 m when the profile allows (560 m), else a quarter of it.
    The estimate covers wavelengths from two spacings to one segment.
    """
    dx = profile.spacing_m
    n = profile.position_m.size
    wanted = _WAVELENGTHS_PER_SEGMENT * COMPARISON_M[1] / dx
    nperseg = int(min(2 ** math.ceil(math.log2(wanted)), max(16, n // 4)))
    f, p = welch(profile.level_m, fs=1 / dx, nperseg=nperseg, detrend="linear")
    keep = f > 0
    omega = 2 * np.pi * f[keep]
    return (Tabulated(tuple(omega), tuple(p[keep] / (2 * np.pi)), f"measured: {profile.source}"),
            nperseg * dx)


def _third_octaves(lo_m: float, hi_m: float) -> np.ndarray:
    """Band edges in Omega [rad/m], third octaves from 2 pi / hi to 2 pi / lo."""
    count = int(math.ceil(3 * math.log2(hi_m / lo_m)))
    return 2 * np.pi / hi_m * 2.0 ** (np.arange(count + 1) / 3)


def analyse_profile(profile: Profile) -> ProfileAnalysis:
    """PSD, EN 13848 band standard deviations and the closest standard spectrum of a profile."""
    psd, segment = estimate_psd(profile)
    notes = []
    lo_m, hi_m = psd.wavelengths_m
    if segment < 2 * COMPARISON_M[1] or lo_m > COMPARISON_M[0]:
        notes.append(f"the profile resolves wavelengths from {lo_m:.3g} to {hi_m:.3g} m only "
                     f"({profile.length_m:.6g} m long, spacing {profile.spacing_m:.3g} m): the "
                     f"D1/D2 figures and the comparison over {COMPARISON_M[0]:g}-"
                     f"{COMPARISON_M[1]:g} m are incomplete")
    band_sd = {name: math.sqrt(psd.variance(2 * np.pi / hi, 2 * np.pi / lo))
               for name, (lo, hi) in EN13848_BANDS_M.items()}
    omega = np.asarray(psd.omega_rad_m)
    values = np.asarray(psd.values)
    edges = _third_octaves(*COMPARISON_M)
    bands = [(omega >= a) & (omega < b) for a, b in zip(edges[:-1], edges[1:])]
    bands = [b for b in bands if b.any()]
    if not bands:
        raise UserError(f"{profile.source}: the profile resolves no wavelength between "
                        f"{COMPARISON_M[0]:g} and {COMPARISON_M[1]:g} m")
    measured = np.array([values[b].mean() for b in bands])

    def log_ratio(spectrum):
        expected = np.array([spectrum.psd(omega[b]).mean() for b in bands])
        return np.log10(measured / expected)

    candidates = []
    for spectrum in standard_spectra():
        ratio = log_ratio(spectrum)
        candidates.append(Candidate(
            spectrum, float(10 * np.sqrt(np.mean(ratio**2))),
            {name: math.sqrt(spectrum.variance(2 * np.pi / hi, 2 * np.pi / lo))
             for name, (lo, hi) in EN13848_BANDS_M.items()}))
    ore_fit_a = float(10 ** np.mean(log_ratio(OreB176(1.0))))
    return ProfileAnalysis(profile, psd, segment, band_sd, candidates, ore_fit_a, notes)


def level_unit_warning(profile: Profile, d1_sd_m: float | None = None) -> str | None:
    """A warning when the profile's D1 standard deviation (``d1_sd_m`` if known) [m] is beyond
    :data:`MAX_PLAUSIBLE_D1_SD_M`, naming the unit its levels are most likely in; else None."""
    if d1_sd_m is None:
        lo, hi = EN13848_BANDS_M["D1"]
        d1_sd_m = math.sqrt(estimate_psd(profile)[0].variance(2 * np.pi / hi, 2 * np.pi / lo))
    if not d1_sd_m > MAX_PLAUSIBLE_D1_SD_M:
        return None
    # the unit that puts it closest (in ratio) to a typical track, 2 mm
    unit, factor = min((("mm", 1e-3), ("cm", 1e-2)), key=lambda u: abs(math.log(
        d1_sd_m * u[1] / 2e-3)))
    return (f"{profile.source}: the level's standard deviation in D1 (3-25 m) is {d1_sd_m:.3g} m, "
            f"beyond any track's (at most {1e3 * MAX_PLAUSIBLE_D1_SD_M:g} mm); the levels are "
            f"likely in {unit} (D1 {d1_sd_m * factor * 1e3:.3g} mm): state the unit in the header "
            f"or give --profile-unit {unit}")


def write_psd_plot(analysis: ProfileAnalysis, path) -> None:
    """The profile's PSD against the standard spectra over wavelength, D1 and D2 shaded."""
    from railride.files import pyplot, save_figure

    plt = pyplot()

    omega = np.asarray(analysis.psd.omega_rad_m)
    wavelength = 2 * np.pi / omega
    fig, ax = plt.subplots(figsize=(9, 6), constrained_layout=True)
    for name, (lo, hi) in EN13848_BANDS_M.items():
        ax.axvspan(lo, hi, color="0.9" if name == "D1" else "0.82", zorder=0)
        ax.text(math.sqrt(lo * hi), 0.98, name, transform=ax.get_xaxis_transform(),
                ha="center", va="top")
    ax.loglog(wavelength, analysis.psd.values, color="k", linewidth=1.2,
              label=f"profile (Welch, {analysis.segment_m:.4g} m segments)")
    grid = np.geomspace(max(wavelength.min(), 0.1), min(wavelength.max(), 1000.0), 400)
    colours = plt.cm.viridis(np.linspace(0, 0.9, len(FRA_CLASSES)))
    for candidate in analysis.candidates:
        s = candidate.spectrum
        style = dict(linewidth=1.0)
        if isinstance(s, FraClass):
            style.update(color=colours[s.track_class - 1], linestyle="--")
        elif isinstance(s, OreB176):
            style.update(color="tab:red", linestyle="-" if s.track_a == TRACK_QUALITY_A["good"]
                         else ":")
        else:
            style.update(color="tab:orange", linewidth=1.8)
        lo, hi = s.wavelengths_m
        ax.loglog(grid, s.psd(2 * np.pi / grid), alpha=0.45, **style)
        inside = (grid >= lo) & (grid <= hi)
        ax.loglog(grid[inside], s.psd(2 * np.pi / grid[inside]),
                  label=f"{s.label} ({candidate.distance_db:.1f} dB)", **style)
    ax.invert_xaxis()
    ax.set(xlabel="wavelength λ [m]", ylabel="one-sided PSD of the level [m²/(rad/m)]",
           title=f"{analysis.profile.source}\nclosest: {analysis.closest.spectrum.label} "
                 f"(RMS log distance over 3-70 m; faint: outside a spectrum's stated range)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small", ncol=2)
    save_figure(fig, path)
    plt.close(fig)
