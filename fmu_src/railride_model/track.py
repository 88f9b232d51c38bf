"""Vertical track irregularity: three standard spectra and their synthesis along the track.

All spectra are one-sided PSDs per rad/m of the vertical level [m^2/(rad/m)], with Omega the
spatial angular frequency [rad/m] (paper-notes §1, §4): ``sigma^2 = integral_0^inf S dOmega``.
The FMU parameter ``track.spectrum`` selects one (:data:`SPECTRA`, value = index):

0. ``"ore"``, ORE B176 (ORE Question B176, RP 1, 1989; the paper's eq. 39; in the literature
   also the German low/high-disturbance spectrum, with the same constants):
   ``S = A Omega_c^2 / ((Omega^2 + Omega_r^2)(Omega^2 + Omega_c^2))``, Omega_c = 0.8246 rad/m,
   Omega_r = 0.0206 rad/m, A [m rad] set by the track quality (4.032e-7 good / low
   disturbance, 1.080e-6 poor / high disturbance). ORE states no wavelength range with the
   formula; the paper (and railride) applies it at every wavelength.
1. ``"fra"``, FRA track classes 1-6, vertical profile (Hamid, Rasmussen, Baluja & Yang,
   *Analytical descriptions of track geometry variations*, FRA report DOT/FRA/ORD-83/03, 1983;
   the six-class constants as tabulated by Lei & Noda, J. Sound Vib. 258(1), 2002, 147-165):
   ``S = k A_v Omega_c^2 / (Omega^2 (Omega^2 + Omega_c^2))``, k = 0.25, Omega_c = 0.8245 rad/m,
   A_v = 1.2107, 1.0181, 0.6816, 0.5376, 0.2095, 0.0339 cm^2 rad/m for classes 1 to 6
   (converted once: 1 cm^2 = 1e-4 m^2). The FRA analyses cover wavelengths of 5 to 1000 ft,
   i.e. 1.524 to 304.8 m (1 ft = 0.3048 m exactly).
2. ``"tbt3352"``, TB/T 3352-2014 (PSD of ballastless track irregularities of high-speed
   railway, China), vertical profile: ``S(f) = A_i / f^n_i`` [mm^2/(1/m)] with f = 1/lambda
   [1/m] in four segments, breaks at f = 0.0187, 0.0474, 0.1533 1/m, A = 1.0544e-5,
   3.5588e-3, 1.9784e-2, 3.9488e-4 and n = 3.3891, 1.9271, 1.3643, 3.4516, for wavelengths
   of 2 to 200 m. Per rad/m: ``S(Omega) = 1e-6 S(f = Omega / 2 pi) / (2 pi)`` [m^2/(rad/m)].
   Outside 2-200 m railride extends it (stated, not published): the last segment's power law
   continues below 2 m, and the level is held at its 200 m value above 200 m, so that the
   process is stationary with a finite variance.

Normalisation (paper-notes §4). ``"one-sided"`` (default): S as above. ``"paper"``: the
reading implied by the paper's eq. (47), whose one-sided PSD per Hz is ``2 G(2 pi f)``; the
track then has the one-sided PSD ``S / pi`` per rad/m, a variance smaller by pi. It applies
to every spectrum alike.

Synthesis. ORE B176 and FRA are rational: the profile is the output of the second-order
shaping filter ``H(p)`` with ``|H(i Omega)|^2 / pi = S``, driven by unit white noise in space,
``sqrt(pi A) Omega_c / ((p + Omega_r)(p + Omega_c))`` and ``sqrt(pi k A_v) Omega_c /
(p (p + Omega_c))``. The generator samples that Gauss-Markov process exactly on a fixed
spatial grid (matrix exponential and Van Loan covariance): ORE stationary from the first
sample; FRA, whose PSD grows as Omega^-2 at long wavelengths without limit, is a process with
stationary increments, started at level 0 with a stationary slope, so its level wanders like
a random walk (variance ``pi k A_v s`` after s metres, 0.2 m rms after 13 km on class 6: the
formula's own long-wave content, which the vehicle follows quasi-statically).
TB/T 3352 is not rational (fractional exponents). Its profile is white noise on the grid
filtered by a zero-phase FIR kernel of 6.5 km (2^18 samples at 25 mm) designed by frequency
sampling of ``sqrt(S)``, in overlap-save FFT blocks: a stationary Gaussian process whose PSD is
the kernel's, which matches S within 1 % from 0.1 m to 200 m wavelength (truncation ripple of
the kernel, largest near 200 m; measured in tests/test_track.py); the slope comes from the
same noise through the kernel of ``i Omega sqrt(S)``, so level and slope are consistent.
Either way the generator keeps only the stretch between the rear and the front axle, so
memory stays bounded for any run length, and a realisation depends only on (spectrum, seed,
normalisation, grid): the same seed gives the same track at every speed from 18.9 km/h up
(:func:`grid_spacing_for` refines the grid below, to resolve 30 Hz). Between grid points the
profile is the cubic Hermite interpolant of the sampled level and slope.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.linalg import cholesky

from .linalg import expm, solve_continuous_lyapunov
from .recursion import BlockRecursion

OMEGA_C = 0.8246  # [rad/m]
OMEGA_R = 0.0206  # [rad/m]
#: coefficient A of eq. (39) for the paper's two track qualities [m rad]
TRACK_QUALITY_A = {"good": 4.032e-7, "poor": 1.080e-6}
NORMALISATIONS = ("one-sided", "paper")
#: the spectra by FMI value of ``track.spectrum`` (the index)
SPECTRA = ("ore", "fra", "tbt3352")
SPECTRUM_LABELS = {"ore": "ORE B176", "fra": "FRA class", "tbt3352": "TB/T 3352-2014"}

#: FRA: k, Omega_c [rad/m] and A_v per class [cm^2 rad/m] as tabulated (module docstring)
FRA_K = 0.25
FRA_OMEGA_C = 0.8245
FRA_A_V_CM2 = {1: 1.2107, 2: 1.0181, 3: 0.6816, 4: 0.5376, 5: 0.2095, 6: 0.0339}
FRA_CLASSES = tuple(FRA_A_V_CM2)
#: default FRA class: class 6 admits passenger trains at 110 mph (177 km/h)
FRA_DEFAULT_CLASS = 6
_CM2 = 1e-4      # [m^2 / cm^2]
_FOOT = 0.3048   # [m / ft], exact
#: FRA wavelength range, 5 to 1000 ft [m]
FRA_WAVELENGTHS_M = (5 * _FOOT, 1000 * _FOOT)

#: TB/T 3352-2014 vertical profile: breaks [1/m], A_i [mm^2 (1/m)^(n_i - 1)], n_i [-]
TBT_BREAKS = (0.0187, 0.0474, 0.1533)
TBT_A = (1.0544e-5, 3.5588e-3, 1.9784e-2, 3.9488e-4)
TBT_N = (3.3891, 1.9271, 1.3643, 3.4516)
TBT_WAVELENGTHS_M = (2.0, 200.0)
_MM2 = 1e-6      # [m^2 / mm^2]

#: spatial grid of the generator [m]: 7 points per wavelength at 30 Hz down to 18.9 km/h
GRID_SPACING = 0.025
#: highest frequency of the Wz band that the grid must resolve at any speed [Hz]
_BAND_TOP_HZ = 30.0
_POINTS_PER_WAVELENGTH = 7
#: samples of one block of the Gauss-Markov generators
_BLOCK = 4096
#: length of the TB/T FIR kernel [m]: 2^18 samples at 25 mm
_FIR_LENGTH_M = 2**18 * GRID_SPACING


def grid_spacing_for(speed) -> float:
    """Grid spacing that keeps 7 points per wavelength of 30 Hz at ``speed`` [m].

    The default 25 mm holds from 18.9 km/h up, so that every faster run meets the same
    realisation of a seed; slower runs get a finer grid (and so another realisation).

    Parameters
    ----------
    speed
        Vehicle speed [m/s].
    """
    return min(GRID_SPACING, speed / (_POINTS_PER_WAVELENGTH * _BAND_TOP_HZ))


def _variance_factor(normalisation: str) -> float:
    if normalisation == "one-sided":
        return 1.0
    if normalisation == "paper":
        return 1 / math.pi
    raise ValueError(f"PSD normalisation must be one of {NORMALISATIONS}; got {normalisation!r}")


# -- the spectra ---------------------------------------------------------------------------------

class Spectrum:
    """A one-sided track PSD per rad/m; subclasses give the formula and how it is synthesised.

    Attributes
    ----------
    key
        Name in :data:`SPECTRA`.
    wavelengths_m
        Wavelength range of the published formula [m] (``(0, inf)``: none stated).
    """

    key = ""
    wavelengths_m = (0.0, math.inf)

    @property
    def label(self) -> str:
        """Human-readable name, e.g. "FRA class 6"."""
        raise NotImplementedError

    def psd(self, omega_rad_m, normalisation: str = "one-sided"):
        """One-sided PSD of the level per rad/m [m^2/(rad/m)] at Omega [rad/m]."""
        w = np.asarray(omega_rad_m, dtype=float)
        return self._psd(w) * _variance_factor(normalisation)

    def variance(self, omega_lo: float = 0.0, omega_hi: float = math.inf,
                 normalisation: str = "one-sided") -> float:
        """``integral S dOmega`` between two spatial angular frequencies, closed form [m^2]."""
        return self._variance(omega_lo, omega_hi) * _variance_factor(normalisation)

    def _psd(self, w):
        raise NotImplementedError

    def _variance(self, lo, hi):
        raise NotImplementedError

    def shaping_filter(self):
        """``(F, G)`` of the exact second-order shaping filter ``x' = F x + G w``, x = [level,
        slope], for a rational spectrum; None otherwise."""
        return None


@dataclass(frozen=True, eq=True)
class OreB176(Spectrum):
    """ORE B176 (eq. 39) with coefficient A [m rad]."""

    track_a: float
    key = "ore"

    def __post_init__(self):
        if not (math.isfinite(self.track_a) and self.track_a >= 0):
            raise ValueError(f"track.A must be non-negative and finite [m.rad]; got {self.track_a!r}")

    @property
    def label(self) -> str:
        quality = {a: q for q, a in TRACK_QUALITY_A.items()}.get(self.track_a)
        return f"ORE B176, A = {self.track_a:g} m rad" + (f" ({quality})" if quality else "")

    def _psd(self, w):
        return self.track_a * OMEGA_C**2 / ((w**2 + OMEGA_R**2) * (w**2 + OMEGA_C**2))

    def _variance(self, lo, hi):
        def primitive(w):
            return math.atan(w / OMEGA_R) / OMEGA_R - math.atan(w / OMEGA_C) / OMEGA_C

        coeff = self.track_a * OMEGA_C**2 / (OMEGA_C**2 - OMEGA_R**2)
        return coeff * (primitive(hi) - primitive(lo))

    def shaping_filter(self):
        gain = math.sqrt(math.pi * self.track_a) * OMEGA_C
        return (np.array([[0.0, 1.0], [-OMEGA_R * OMEGA_C, -(OMEGA_R + OMEGA_C)]]),
                np.array([[0.0], [gain]]))


@dataclass(frozen=True, eq=True)
class FraClass(Spectrum):
    """FRA vertical profile spectrum of a track class 1-6."""

    track_class: int
    key = "fra"
    wavelengths_m = FRA_WAVELENGTHS_M

    def __post_init__(self):
        if self.track_class not in FRA_A_V_CM2:
            raise ValueError(f"FRA track class must be one of {', '.join(map(str, FRA_CLASSES))}; "
                             f"got {self.track_class!r}")

    @property
    def label(self) -> str:
        return f"FRA class {self.track_class}"

    @property
    def a_v(self) -> float:
        """Roughness coefficient A_v [m^2 rad/m]."""
        return FRA_A_V_CM2[self.track_class] * _CM2

    def _psd(self, w):
        with np.errstate(divide="ignore"):
            return FRA_K * self.a_v * FRA_OMEGA_C**2 / (w**2 * (w**2 + FRA_OMEGA_C**2))

    def _variance(self, lo, hi):
        # k A_v (1 / Omega^2 - 1 / (Omega^2 + Omega_c^2)): infinite from Omega = 0
        def primitive(w):
            if w == 0:
                return -math.inf
            return -1 / w - math.atan(w / FRA_OMEGA_C) / FRA_OMEGA_C

        return FRA_K * self.a_v * (primitive(hi) - primitive(lo))

    def shaping_filter(self):
        gain = math.sqrt(math.pi * FRA_K * self.a_v) * FRA_OMEGA_C
        return np.array([[0.0, 1.0], [0.0, -FRA_OMEGA_C]]), np.array([[0.0], [gain]])


@dataclass(frozen=True, eq=True)
class Tbt3352(Spectrum):
    """TB/T 3352-2014 vertical profile, extended outside 2-200 m as the module doc says."""

    key = "tbt3352"
    wavelengths_m = TBT_WAVELENGTHS_M

    @property
    def label(self) -> str:
        return "TB/T 3352-2014"

    @staticmethod
    def per_cycle(f_per_m):
        """The standard's formula S(f) [mm^2/(1/m)] at f [1/m], as published (no extension)."""
        f = np.asarray(f_per_m, dtype=float)
        i = np.searchsorted(TBT_BREAKS, f, side="right")
        return np.asarray(TBT_A)[i] / f ** np.asarray(TBT_N)[i]

    def _psd(self, w):
        f = np.maximum(w / (2 * np.pi), 1 / TBT_WAVELENGTHS_M[1])
        return self.per_cycle(f) * _MM2 / (2 * np.pi)

    def _variance(self, lo, hi):
        # integral over f of the extended formula, segment by segment [mm^2] -> m^2
        f_lo, f_hi = lo / (2 * np.pi), hi / (2 * np.pi)
        f_min = 1 / TBT_WAVELENGTHS_M[1]
        edges = (0.0, f_min) + TBT_BREAKS + (math.inf,)
        total = 0.0
        for k in range(len(edges) - 1):
            a, b = max(edges[k], f_lo), min(edges[k + 1], f_hi)
            if b <= a:
                continue
            if k == 0:
                total += float(self.per_cycle(f_min)) * (b - a)
            else:
                amp, n = TBT_A[k - 1], TBT_N[k - 1]
                upper = 0.0 if math.isinf(b) else b ** (1 - n)
                total += amp * (upper - a ** (1 - n)) / (1 - n)
        return total * _MM2


@dataclass(frozen=True, eq=True)
class Tabulated(Spectrum):
    """A PSD given at points, e.g. estimated from a measured profile: log-log interpolation
    between them, zero outside [m^2/(rad/m)]."""

    omega_rad_m: tuple
    values: tuple
    name: str = "measured"
    key = "profile"

    @property
    def label(self) -> str:
        return self.name

    @property
    def wavelengths_m(self):
        return (2 * np.pi / self.omega_rad_m[-1], 2 * np.pi / self.omega_rad_m[0])

    def _psd(self, w):
        x, y = np.log(self.omega_rad_m), np.log(np.maximum(self.values, 1e-300))
        with np.errstate(divide="ignore"):
            out = np.exp(np.interp(np.log(w), x, y))
        return np.where((w >= self.omega_rad_m[0]) & (w <= self.omega_rad_m[-1]), out, 0.0)

    def _variance(self, lo, hi):
        w = np.asarray(self.omega_rad_m)
        inside = w[(w > lo) & (w < hi)]
        grid = np.concatenate([[max(lo, w[0])], inside, [min(hi, w[-1])]])
        return float(np.trapezoid(self._psd(grid), grid)) if grid[-1] > grid[0] else 0.0


def make_spectrum(spectrum: str = "ore", *, track_a: float | None = None,
                  track_class: int | None = None) -> Spectrum:
    """The spectrum by name: "ore" (A, default good track), "fra" (class, default 6), "tbt3352"."""
    if spectrum == "ore":
        return OreB176(TRACK_QUALITY_A["good"] if track_a is None else float(track_a))
    if spectrum == "fra":
        return FraClass(FRA_DEFAULT_CLASS if track_class is None else int(track_class))
    if spectrum == "tbt3352":
        return Tbt3352()
    raise ValueError(f"track spectrum must be one of {', '.join(SPECTRA)}; got {spectrum!r}")


def _as_spectrum(spectrum) -> Spectrum:
    """A Spectrum, or an ORE B176 coefficient A [m rad] (the interface before issue 14)."""
    return spectrum if isinstance(spectrum, Spectrum) else OreB176(float(spectrum))


# -- ORE B176 functions (the paper's spectrum) ---------------------------------------------------

def ore_b176_psd(omega_rad_m, track_a: float, normalisation: str = "one-sided"):
    """One-sided PSD of the ORE B176 irregularity per rad/m, eq. (39) [m^2 / (rad/m)].

    Parameters
    ----------
    omega_rad_m
        Spatial angular frequency Omega [rad/m].
    track_a
        Track quality coefficient A [m rad].
    normalisation
        ``"one-sided"`` (S itself) or ``"paper"`` (S / pi, paper-notes §4).
    """
    return OreB176(track_a).psd(omega_rad_m, normalisation)


def ore_b176_variance(track_a: float, normalisation: str = "one-sided",
                      omega_lo: float = 0.0, omega_hi: float = math.inf) -> float:
    """Variance of the ORE B176 irregularity between two spatial angular frequencies [m^2].

    Closed form of ``integral S dOmega`` (partial fractions of eq. 39); with the
    defaults it is ``A pi Omega_c / (2 Omega_r (Omega_r + Omega_c))`` = 74.39 A.
    """
    return OreB176(track_a).variance(omega_lo, omega_hi, normalisation)


def temporal_psd(f_hz, speed, spectrum, normalisation: str = "one-sided"):
    """One-sided PSD per Hz of the irregularity met at speed V [m^2/Hz].

    ``G1(f) = (2 pi / V) S(2 pi f / V)`` (paper-notes §4: ``G(omega) = S(omega/V)/V``).

    Parameters
    ----------
    f_hz
        Temporal frequency [Hz].
    speed
        Vehicle speed V [m/s].
    spectrum
        A :class:`Spectrum`, or an ORE B176 coefficient A [m rad].
    """
    v = np.asarray(speed, dtype=float)
    omega = 2 * np.pi * np.asarray(f_hz) / v
    return 2 * np.pi / v * _as_spectrum(spectrum).psd(omega, normalisation)


# -- synthesis -----------------------------------------------------------------------------------

class _GaussMarkov:
    """Exact samples of a second-order shaping filter's state [level, slope] on the grid.

    The recursion ``x_{i+1} = Phi x_i + w_i`` runs a block at a time
    (:class:`~.recursion.BlockRecursion`, in the state's own coordinates): the samples equal
    those of the step-by-step recursion to rounding, 2e-14 of the level's RMS over 4 km for
    ORE B176 (pole 0.9995); for FRA, whose pole at 1 makes the level a random walk, the
    rounding grows along the track as the step-by-step recursion's own does (4e-14 over 4 km;
    tests/test_track.py, tests/test_linalg.py).
    """

    def __init__(self, F: np.ndarray, G: np.ndarray, grid_spacing: float):
        self.block = _BLOCK
        # Van Loan: exp([[-F, G G^T], [0, F^T]] ds) gives Phi and the noise covariance Q
        vl = expm(np.block([[-F, G @ G.T], [np.zeros((2, 2)), F.T]]) * grid_spacing)
        self._phi = vl[2:, 2:].T
        self._recursion = BlockRecursion(self._phi)
        q = self._phi @ vl[:2, 2:]
        self._chol_q = _cholesky_psd((q + q.T) / 2)
        if F[1, 0] == 0.0:
            # a pole at 0 (FRA): no stationary level; start at level 0 with a stationary slope
            p0 = np.diag([0.0, G[1, 0] ** 2 / (-2 * F[1, 1])])
        else:
            p_inf = solve_continuous_lyapunov(F, -G @ G.T)
            p0 = (p_inf + p_inf.T) / 2
        self._chol_p = _cholesky_psd(p0)

    def start(self, rng: np.random.Generator) -> None:
        self._state = self._chol_p @ rng.standard_normal(2)

    def next_block(self, rng: np.random.Generator) -> np.ndarray:
        """The next ``block`` samples of [level, slope], (block, 2) [m, m/m]."""
        noise = rng.standard_normal((_BLOCK, 2)) @ self._chol_q.T
        after = self._recursion(self._state, noise)   # x_1 .. x_N from x_0
        samples = np.vstack([self._state, after[:-1]])
        self._state = after[-1]
        return samples


class _Fir:
    """White noise on the grid through the zero-phase kernels of sqrt(S) and i Omega sqrt(S).

    For unit white noise per sample filtered by h, the one-sided PSD per cycle/m is
    ``2 ds |H(f)|^2``, so the kernel samples ``|H| = sqrt(S_f / (2 ds))`` on the FFT grid of
    its length M and is rolled by M/2 (a delay, the same for level and slope). Overlap-save:
    each block filters 2M noise samples, the previous M and M new ones, and keeps the M outputs
    that are a linear convolution.
    """

    def __init__(self, spectrum: Spectrum, factor: float, grid_spacing: float):
        n = 1 << max(10, math.ceil(math.log2(_FIR_LENGTH_M / grid_spacing)))
        self.block = n
        f = np.fft.rfftfreq(n, grid_spacing)                        # [1/m]
        s_per_cycle = 2 * np.pi * spectrum.psd(2 * np.pi * f) * factor   # [m^2/(1/m)]
        amp = np.sqrt(s_per_cycle / (2 * grid_spacing))
        level = np.roll(np.fft.irfft(amp, n), n // 2)
        slope = np.roll(np.fft.irfft(2j * np.pi * f * amp, n), n // 2)
        self.kernel = level
        self._level = np.fft.rfft(level, 2 * n)
        self._slope = np.fft.rfft(slope, 2 * n)

    def start(self, rng: np.random.Generator) -> None:
        self._previous = rng.standard_normal(self.block)

    def next_block(self, rng: np.random.Generator) -> np.ndarray:
        new = rng.standard_normal(self.block)
        spectrum = np.fft.rfft(np.concatenate([self._previous, new]))
        self._previous = new
        n = self.block
        return np.column_stack([np.fft.irfft(spectrum * self._level, 2 * n)[n:],
                                np.fft.irfft(spectrum * self._slope, 2 * n)[n:]])


class TrackGenerator:
    """Streaming realisation of a track spectrum along the track.

    Positions ``s`` [m] start at 0; queries may go backwards only within the stretch
    kept (everything after the smallest position asked for last time), so that memory
    stays bounded.

    Parameters
    ----------
    spectrum
        A :class:`Spectrum` (ORE B176, FRA class or TB/T 3352), or an ORE B176 coefficient A
        [m rad].
    seed
        Seed of the random generator; the same seed gives the same profile.
    normalisation
        PSD normalisation, see the module docstring.
    grid_spacing
        Spatial grid of the samples [m].
    """

    def __init__(self, spectrum, seed: int, normalisation: str = "one-sided",
                 grid_spacing: float = GRID_SPACING):
        self.spectrum = _as_spectrum(spectrum)
        factor = _variance_factor(normalisation)
        self.seed, self.normalisation = int(seed), normalisation
        self.track_a = getattr(self.spectrum, "track_a", None)
        self.grid_spacing = grid_spacing
        filt = self.spectrum.shaping_filter()
        if filt is not None:
            F, G = filt
            self._source = _GaussMarkov(F, G * math.sqrt(factor), grid_spacing)
        else:
            self._source = _Fir(self.spectrum, factor, grid_spacing)
        self._block = self._source.block
        self.reset()

    def reset(self) -> None:
        """Start the same realisation again from s = 0."""
        self._rng = np.random.Generator(np.random.PCG64(self.seed))
        self._source.start(self._rng)
        self._first = 0          # grid index of the first sample kept
        # the samples kept are columns start .. stop-1 of the buffer: the level [m] and the
        # slope times the grid spacing [m] (the Hermite tangents), each row contiguous, so that
        # a block is appended in place and a query gathers from two plain arrays
        self._buffer = np.empty((2, 2 * self._block))
        self._start = self._stop = 0
        self._extend()

    @property
    def kept(self) -> int:
        """Grid samples kept, from the first one still kept on [-]."""
        return self._stop - self._start

    def _extend(self) -> None:
        """Append one block of samples of [level, slope]."""
        block = self._source.next_block(self._rng)
        kept, new = self.kept, len(block)
        if self._stop + new > self._buffer.shape[1]:
            # no room after the samples kept: move them to the front, into a buffer twice as
            # large if they fill more than half of this one
            buffer = self._buffer
            if 2 * (kept + new) > buffer.shape[1]:
                buffer = np.empty((2, 2 * (kept + new)))
            buffer[:, :kept] = self._buffer[:, self._start:self._stop]
            self._buffer, self._start, self._stop = buffer, 0, kept
        stop = self._stop + new
        self._buffer[0, self._stop:stop] = block[:, 0]
        np.multiply(block[:, 1], self.grid_spacing, out=self._buffer[1, self._stop:stop])
        self._stop = stop

    def _drop_before(self, u_min: float) -> None:
        """Forget whole blocks behind grid coordinate ``u_min``, keeping one block of margin."""
        drop = min(int(u_min) - self._first - self._block, self.kept)
        if drop > 0:
            drop -= drop % self._block
            self._start += drop
            self._first += drop

    def forget_before(self, s_min: float) -> None:
        """Forget what lies behind ``s_min`` [m], as a query from there on does (with a block
        of margin): after a query with ``keep``, once the queries have caught up with it."""
        self._drop_before(s_min / self.grid_spacing)

    def __call__(self, s, keep: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Irregularity [m] and its slope d(eta)/ds [m/m] at positions ``s`` [m].

        ``keep``: forget nothing behind ``s`` (a query ahead of the next ones, which may then
        still start where the last query did; :meth:`forget_before` once they caught up)."""
        s = np.asarray(s, dtype=float)
        u = s / self.grid_spacing
        if u.size == 0:
            return u.copy(), u.copy()
        lo, hi = float(u.min()), float(u.max())
        # a NaN makes the minimum NaN
        if not (lo >= self._first and hi < np.inf):
            raise ValueError(
                f"track position must be finite and at least {self._first * self.grid_spacing:.3f} m "
                f"(the stretch still kept) [m]; got {s.min()!r}")
        while hi + 2 >= self._first + self.kept:
            self._extend()
            if not keep:
                self._drop_before(lo)
        if not keep:
            self._drop_before(lo)
        kept = self._buffer[:, self._start:self._stop]
        return hermite(kept[0], kept[1], u - self._first, self.grid_spacing)


def hermite(level: np.ndarray, tangent: np.ndarray, u: np.ndarray,
            spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Hermite interpolant of samples on a uniform grid, and its slope.

    ``value = h00 y0 + h10 d0 + h01 y1 + h11 d1`` on each interval (t in [0, 1) from its start,
    h the Hermite basis, d the tangents), evaluated with the basis terms shared between the
    value and its slope.

    Parameters
    ----------
    level
        Level [m] at grid points 0 .. n-1.
    tangent
        Slope [m/m] times the grid spacing at the same points [m].
    u
        Positions in grid units (0 <= u < n - 1).
    spacing
        Grid spacing [m].
    """
    i = u.astype(np.intp)          # floor: u >= 0
    t = u - i
    y0, d0 = level.take(i), tangent.take(i)
    y1, d1 = level[1:].take(i), tangent[1:].take(i)
    t2 = t * t
    t3 = t2 * t
    t2x3 = 3 * t2
    # h00 = p + 1, h01 = -p; on the slope dh00/dt = q, dh01/dt = -q
    p = 2 * t3
    p -= t2x3
    value = p + 1
    value *= y0
    term = t3 - 2 * t2             # h10
    term += t
    term *= d0
    value += term
    value -= p * y1
    term = t3 - t2                 # h11
    term *= d1
    value += term
    q = 6 * t2
    q -= 6 * t
    slope = q * y0
    term = t2x3 - 4 * t            # dh10/dt
    term += 1
    term *= d0
    slope += term
    slope -= q * y1
    term = t2x3 - 2 * t            # dh11/dt
    term *= d1
    slope += term
    slope /= spacing
    return value, slope


def _cholesky_psd(m: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor, tolerating a zero row and column (a flat track, or a level
    started at 0)."""
    keep = np.diag(m) > 0
    out = np.zeros_like(m)
    if keep.any():
        out[np.ix_(keep, keep)] = cholesky(m[np.ix_(keep, keep)])
    return out
