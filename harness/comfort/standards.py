"""Comfort measures beyond the paper: ISO 2631-1 / ISO 8041 weightings and EN 12299 comfort.

This module owns the frequency weightings, the ISO 2631-1 evaluation quantities computed on a
weighted acceleration (weighted RMS, running RMS with 1 s linear integration, MTVV, VDV) and the
EN 12299 comfort indices (continuous comfort Cc from the 5 s running RMS, mean comfort N_MV from
consecutive 5 s RMS values), both on whole arrays and streaming, block by block, for hour-long
logs.

Two standards, two Wb.  Each weighting is the product of a band-limiting high-pass (f1,
Q1 = 1/sqrt 2) and low-pass (f2, Q2 = 1/sqrt 2), an acceleration-velocity transition
``(1 + p/w3) / (1 + p/(Q4 w4) + (p/w4)^2)`` and an upward step
``(1 + p/(Q5 w5) + (p/w5)^2) / (1 + p/(Q6 w6) + (p/w6)^2)``, times a gain K.

* ISO 2631 quantities use ISO 8041's weightings: ISO 8041:2005 table of parameters and transfer
  functions of the frequency weightings (as reproduced in the Larson Davis HVM200 reference
  manual, Table 3.1, "source: ISO 8041", which notes that ISO 2631-4:2001 Table A.1 rounds Q1
  of Wb to 0.71), the same parameters as ISO 8041-1:2017 Table 3.  There the upward step is
  normalised to 1 at high frequency, ``x (w5/w6)^2``, and Wb has Q4 = 0.55, Q5 = 0.90,
  Q6 = 0.95, K = 1.024.  Tested against the tabulated weighting factors of ISO 8041-1:2017
  Annex B and ISO 2631-1:1997 Table 3.
* EN 12299 quantities (Cc, N_MV) use EN 12299's own weightings: EN 12299:2009 Annex A
  (normative), Table A.1.  There the upward step has unit gain at low frequency and Wb has
  Q4 = 0.63, Q5 = Q6 = 0.80, K = 0.4 (the same plateaux, 0.4 below 2 Hz and 1.024 between 4
  and 16 Hz, but a different shape in between: -7.6 % at 4 Hz, +13.3 % at 16 Hz against ISO
  8041's Wb).  Wd is the same in both tables.  The two EN 12299 implementations we compared
  with (comfpy's ``en12299`` filters and a Matlab EN 12299 implementation) use these
  parameters; we could not read the 2009 text itself here, so the values are cited from the
  standard's table as those implementations reproduce it (see tests/test_comfort.py).

A third convention exists: BS 6841:1987 writes Wb with ISO's Q values but K = 0.4 and the
step normalised at low frequency (the same curve as ISO 8041's).  Mixing conventions (K = 0.4
with a step normalised at high frequency) is off by (f6/f5)^2 = 2.56.

Start-up transient.  The filters start from rest (the signal is taken as zero before its first
sample), so the first seconds of a weighted signal carry a transient that decays with the
slowest pole of the weighting (the 0.4 Hz high-pass: exp(-1.78 t)).  Maxima of running RMS
values (ISO 2631-1 MTVV, EN 12299 Cc max) therefore leave out every window that starts within
the settling time :func:`settling_time_s` (3.9 s for Wb, Wd and Wk: the transient down to
1e-3 of its initial amplitude), and the results say so.  Weighted RMS, VDV and the 5 s values
of N_MV are taken over the whole record, as the standards define them.

Digital realisation.  The analogue response is sampled on a fine FFT grid and turned into a causal
FIR of 8 s (the 0.4 Hz high-pass decays as exp(-1.78 t): 7e-7 at 8 s), applied by FFT
convolution.  Unlike a bilinear-transformed IIR, whose frequency warping is 8 % at 30 Hz for a
200 Hz sample rate, this reproduces the analogue curve to 0.1 % up to 3/4 of Nyquist at any
sample rate; above that it rolls off to zero at Nyquist.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.fft import irfft, next_fast_len, rfft
from scipy.signal import fftconvolve

from railride.errors import UserError

_Q_BUTTERWORTH = 1.0 / np.sqrt(2.0)


@dataclass(frozen=True)
class Weighting:
    """Frequency weighting, parameters in Hz as the standard tabulates them; ``inf`` switches a
    stage off.

    ``step_unity`` says where the standard's upward step has unit gain: "high" (ISO 8041, the
    step carries ``(w5/w6)^2``) or "low" (EN 12299 Table A.1, BS 6841).
    """

    name: str
    standard: str
    f1: float
    f2: float
    f3: float
    f4: float
    q4: float
    f5: float
    q5: float
    f6: float
    q6: float
    k: float
    step_unity: str = "high"

    @property
    def label(self) -> str:
        """``name (standard)``, as the output names it [-]."""
        return f"{self.name} ({self.standard})"

    @property
    def poles_hz(self) -> tuple[tuple[float, float], ...]:
        """(natural frequency [Hz], Q [-]) of each finite second-order denominator."""
        stages = [(self.f1, _Q_BUTTERWORTH), (self.f2, _Q_BUTTERWORTH), (self.f4, self.q4)]
        if np.isfinite(self.f6):
            stages.append((self.f6, self.q6))
        return tuple((f, q) for f, q in stages if np.isfinite(f))

    def response(self, f_hz):
        """Complex analogue response H(j 2 pi f), weighted over input acceleration [-]."""
        p = 2j * np.pi * np.asarray(f_hz, dtype=float)
        w1, w2, w3, w4, w5, w6 = (2.0 * np.pi * f for f in
                                  (self.f1, self.f2, self.f3, self.f4, self.f5, self.f6))
        with np.errstate(divide="ignore", invalid="ignore"):
            high = 1.0 / (1.0 + w1 / (_Q_BUTTERWORTH * p) + (w1 / p) ** 2)
        high = np.where(p == 0, 0.0, high)
        low = 1.0 / (1.0 + p / (_Q_BUTTERWORTH * w2) + (p / w2) ** 2)
        transition = (1.0 + p / w3) / (1.0 + p / (self.q4 * w4) + (p / w4) ** 2)
        if np.isfinite(self.f5):
            step = ((1.0 + p / (self.q5 * w5) + (p / w5) ** 2)
                    / (1.0 + p / (self.q6 * w6) + (p / w6) ** 2))
            if self.step_unity == "high":
                step = step * (w5 / w6) ** 2
        else:
            step = 1.0
        return self.k * high * low * transition * step


ISO_8041 = "ISO 8041"
EN_12299 = "EN 12299:2009 Table A.1"

#: the weightings by key: ISO 8041 under their plain names, EN 12299's prefixed "EN12299:"
WEIGHTINGS = {
    "Wb": Weighting("Wb", ISO_8041, 0.4, 100.0, 16.0, 16.0, 0.55, 2.5, 0.9, 4.0, 0.95, 1.024),
    "Wd": Weighting("Wd", ISO_8041, 0.4, 100.0, 2.0, 2.0, 0.63, np.inf, 1.0, np.inf, 1.0, 1.0),
    "Wk": Weighting("Wk", ISO_8041, 0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91, 1.0),
    "EN12299:Wb": Weighting("Wb", EN_12299, 0.4, 100.0, 16.0, 16.0, 0.63, 2.5, 0.8, 4.0, 0.8,
                            0.4, step_unity="low"),
    "EN12299:Wd": Weighting("Wd", EN_12299, 0.4, 100.0, 2.0, 2.0, 0.63, np.inf, 1.0, np.inf,
                            1.0, 1.0, step_unity="low"),
}

#: ISO 2631 weightings of a direction: ISO 2631-4 rail (Wb, first) and ISO 2631-1 seat (Wk)
DIRECTION_WEIGHTINGS = {"vertical": ("Wb", "Wk"), "horizontal": ("Wd",)}

#: EN 12299 weighting of each vehicle axis: Wd for x (longitudinal) and y (lateral), Wb for z
EN12299_AXIS_WEIGHTINGS = {"x": "EN12299:Wd", "y": "EN12299:Wd", "z": "EN12299:Wb"}

#: the EN 12299 axis a single signal of a direction stands for
DIRECTION_AXIS = {"vertical": "z", "horizontal": "y"}

#: EN 12299:2009 6.7.2, mean comfort scale: (N_MV below which the words apply, words) [-]
N_MV_SCALE = ((1.0, "very comfortable"), (2.0, "comfortable"), (4.0, "medium"),
              (5.0, "uncomfortable"), (np.inf, "very uncomfortable"))

#: EN 12299:2009 6.7.1, continuous comfort scale: (Cc below which the words apply, words)
#: [m/s^2]
CC_SCALE = ((0.20, "very comfortable"), (0.30, "comfortable"), (0.40, "medium"),
            (np.inf, "less comfortable"))

#: FIR length of the digital weighting [s]
FIR_DURATION_S = 8.0
#: delay built into the FIR and removed again on output [samples]
FIR_DELAY_SAMPLES = 64
#: EN 12299 RMS period and N_MV evaluation period [s]
EN12299_RMS_S = 5.0
EN12299_PERIOD_S = 300.0
#: ISO 2631-1 running RMS integration time [s]
ISO2631_RUNNING_S = 1.0
#: what "settled" means: the start-up transient down to this fraction of its initial amplitude
SETTLING_TOLERANCE = 1e-3


def get_weighting(name: str) -> Weighting:
    """The :class:`Weighting` called ``name`` (a key of :data:`WEIGHTINGS`)."""
    try:
        return WEIGHTINGS[name]
    except KeyError:
        raise UserError(f"weighting must be one of {', '.join(WEIGHTINGS)}; got {name!r}") from None


def settling_time_s(name: str, tolerance: float = SETTLING_TOLERANCE) -> float:
    """Time for the start-up transient of weighting ``name`` to decay to ``tolerance`` [s].

    The transient of a filter started from rest decays with its slowest pole; a second-order
    stage of natural frequency f and quality Q decays as ``exp(-pi f t / Q)``.  For Wb, Wd and
    Wk that is the 0.4 Hz Butterworth high-pass, 1.78 /s, so 3.9 s for ``tolerance`` = 1e-3.
    """
    rate = min(np.pi * f / q for f, q in get_weighting(name).poles_hz)
    return float(np.log(1.0 / tolerance) / rate)


def en12299_weighting(axis: str) -> str:
    """Key of the EN 12299 weighting of vehicle axis ``axis`` ("x", "y" or "z")."""
    try:
        return EN12299_AXIS_WEIGHTINGS[axis]
    except KeyError:
        raise UserError(f"EN 12299 axis must be x, y or z; got {axis!r}") from None


def weighting_magnitude(f_hz, name: str):
    """Magnitude |W(f)| of the analogue weighting ``name`` [-].

    Parameters
    ----------
    f_hz : array_like
        Frequency [Hz].
    name : str
        Weighting, a key of :data:`WEIGHTINGS` [-].
    """
    return np.abs(get_weighting(name).response(f_hz))


@lru_cache(maxsize=32)
def fir_taps(name: str, fs_hz: float):
    """Causal FIR taps realising the analogue weighting, delayed by FIR_DELAY_SAMPLES [-].

    The analogue response is sampled on an rfft grid four times longer than the FIR, inverted, and
    the 8 s impulse response is kept with a half-Hann taper on its last 10 %.  Designed once per
    weighting and sample rate (every analysis of a sweep uses the same ones): read-only.
    """
    n_taps = int(round(FIR_DURATION_S * fs_hz)) + 1 + FIR_DELAY_SAMPLES
    n_fft = 1 << int(np.ceil(np.log2(4 * n_taps)))
    f = np.fft.rfftfreq(n_fft, 1.0 / fs_hz)
    # The analogue response cut at Nyquist is not the spectrum of a causal sequence: its inverse
    # rings on both sides of t = 0 (the cut-off causal half costs 8-20 % near fs/4).  Rolling the
    # target off to zero above 3/4 of Nyquist shortens that ringing to a few samples, and a delay
    # of FIR_DELAY_SAMPLES makes it causal; the error is then 1e-4 up to 3/4 of Nyquist.
    nyquist = fs_hz / 2.0
    ramp = np.clip((f - 0.75 * nyquist) / (0.25 * nyquist), 0.0, 1.0)
    delay = np.exp(-2j * np.pi * f * FIR_DELAY_SAMPLES / fs_hz)
    h = get_weighting(name).response(f) * np.cos(0.5 * np.pi * ramp) ** 2 * delay
    taps = np.fft.irfft(h, n_fft)[:n_taps]
    n_taper = n_taps // 10
    taps[n_taps - n_taper:] *= 0.5 * (1.0 + np.cos(np.pi * np.arange(1, n_taper + 1) / n_taper))
    taps.flags.writeable = False
    return taps


def weight(x_m_s2, fs_hz: float, name: str, axis: int = -1):
    """Frequency-weighted acceleration, starting from rest (the signal is zero before and after).

    Parameters
    ----------
    x_m_s2 : array_like
        Acceleration, samples on ``axis`` [m/s^2].
    fs_hz : float
        Sample rate [Hz].
    name : str
        Weighting, a key of :data:`WEIGHTINGS` [-].
    axis : int
        Axis of the samples [-].

    Returns
    -------
    ndarray
        Weighted acceleration, same shape [m/s^2].
    """
    x = np.moveaxis(np.asarray(x_m_s2, dtype=float), axis, -1)
    taps = fir_taps(name, fs_hz)
    y = fftconvolve(x, taps.reshape((1,) * (x.ndim - 1) + taps.shape), axes=-1)
    return np.moveaxis(y[..., FIR_DELAY_SAMPLES:FIR_DELAY_SAMPLES + x.shape[-1]], -1, axis)


def running_rms(aw_m_s2, fs_hz: float, tau_s: float = ISO2631_RUNNING_S, axis: int = -1):
    """Running RMS with linear integration over the last tau seconds, ISO 2631-1 eq. (2).

    ``a(t0) = sqrt(1/tau ∫_{t0-tau}^{t0} a_w^2 dt)``; before t0 = tau the signal is taken as zero.

    Parameters
    ----------
    aw_m_s2 : array_like
        Weighted acceleration, samples on ``axis`` [m/s^2].
    fs_hz : float
        Sample rate [Hz].
    tau_s : float
        Integration time [s].
    axis : int
        Axis of the samples [-].

    Returns
    -------
    ndarray
        Running RMS, same shape [m/s^2].
    """
    a = np.moveaxis(np.asarray(aw_m_s2, dtype=float), axis, -1)
    n = max(1, int(round(tau_s * fs_hz)))
    c = np.cumsum(a * a, axis=-1)
    lagged = np.concatenate((np.zeros(a.shape[:-1] + (min(n, a.shape[-1]),)), c[..., :-n]), axis=-1)
    return np.moveaxis(np.sqrt(np.maximum(c - lagged[..., : a.shape[-1]], 0.0) / n), -1, axis)


def weighted_rms(x_m_s2, fs_hz: float, name: str, axis: int = -1):
    """Overall frequency-weighted RMS a_w, ISO 2631-1 eq. (1) [m/s^2]."""
    aw = weight(x_m_s2, fs_hz, name, axis)
    return np.sqrt(np.mean(aw * aw, axis=axis))


def settled_maximum(running_m_s2, fs_hz: float, tau_s: float, settle_s: float,
                    axis: int = -1):
    """Maximum of a running RMS over the windows that start after ``settle_s`` [m/s^2].

    The running RMS at sample i covers samples i - n + 1 .. i (n = tau fs); it counts when its
    first sample lies at or after the settling time.  NaN when no window qualifies.
    """
    r = np.moveaxis(np.asarray(running_m_s2, dtype=float), axis, -1)
    first = int(np.ceil(settle_s * fs_hz - 1e-9)) + max(1, int(round(tau_s * fs_hz))) - 1
    if first >= r.shape[-1]:
        return np.full(r.shape[:-1], np.nan)[()]
    return np.max(r[..., first:], axis=-1)


def mtvv(x_m_s2, fs_hz: float, name: str, axis: int = -1, settle_s: float | None = None):
    """Maximum transient vibration value, ISO 2631-1 eq. (3) [m/s^2].

    The maximum of the 1 s running RMS of the weighted acceleration over the windows that start
    after the weighting has settled (``settle_s``, default :func:`settling_time_s`): the
    filters start from rest, and their start-up transient is no vibration of the vehicle.
    """
    settle = settling_time_s(name) if settle_s is None else settle_s
    running = running_rms(weight(x_m_s2, fs_hz, name, axis), fs_hz, axis=axis)
    return settled_maximum(running, fs_hz, ISO2631_RUNNING_S, settle, axis)


def vdv(x_m_s2, fs_hz: float, name: str, axis: int = -1):
    """Fourth-power vibration dose value ``(∫ a_w^4 dt)^(1/4)``, ISO 2631-1 eq. (5) [m/s^1.75]."""
    aw = weight(x_m_s2, fs_hz, name, axis)
    return (np.sum(aw**4, axis=axis) / fs_hz) ** 0.25


def block_rms(aw_m_s2, fs_hz: float, block_s: float = EN12299_RMS_S, axis: int = -1):
    """RMS of consecutive, non-overlapping blocks (incomplete tail dropped) [m/s^2]."""
    a = np.moveaxis(np.asarray(aw_m_s2, dtype=float), axis, -1)
    n = int(round(block_s * fs_hz))
    m = a.shape[-1] // n
    blocks = a[..., : m * n].reshape(a.shape[:-1] + (m, n))
    return np.moveaxis(np.sqrt(np.mean(blocks * blocks, axis=-1)), -1, axis)


def continuous_comfort(x_m_s2, fs_hz: float, vehicle_axis: str, axis: int = -1):
    """EN 12299 continuous comfort Cc(t): 5 s running RMS of the weighted acceleration [m/s^2].

    ``vehicle_axis`` "x" or "y" weights with EN 12299's Wd, "z" with its Wb (Table A.1).  The
    first 5 s integrate over the start of the record with the signal taken as zero before it.
    """
    name = en12299_weighting(vehicle_axis)
    return running_rms(weight(x_m_s2, fs_hz, name, axis), fs_hz, EN12299_RMS_S, axis)


def five_second_rms(x_m_s2, fs_hz: float, vehicle_axis: str, axis: int = -1):
    """Consecutive 5 s RMS values of the EN 12299-weighted acceleration of one axis [m/s^2]."""
    return block_rms(weight(x_m_s2, fs_hz, en12299_weighting(vehicle_axis), axis), fs_hz,
                     EN12299_RMS_S, axis)


def mean_comfort(a_x_5s=None, a_y_5s=None, a_z_5s=None):
    """EN 12299 mean comfort, standard method: ``N_MV = 6 sqrt(a_XP95^2 + a_YP95^2 + a_ZP95^2)``.

    Parameters
    ----------
    a_x_5s, a_y_5s, a_z_5s : array_like or None
        Consecutive 5 s RMS values of the Wd-weighted x, Wd-weighted y and Wb-weighted z
        accelerations over the evaluation period (5 min in the standard), values on the last axis;
        None for an axis that was not measured [m/s^2].

    Returns
    -------
    n_mv : ndarray
        Mean comfort index [-].
    partial : bool
        True when an axis is missing: the value is then a lower bound of the three-axis N_MV.

    Notes
    -----
    a_P95 is the 95th percentile of the 5 s values, linear interpolation between order
    statistics (numpy's default).
    """
    axes = [a for a in (a_x_5s, a_y_5s, a_z_5s) if a is not None]
    if not axes:
        raise UserError("mean comfort needs at least one axis of 5 s RMS values [m/s^2]")
    total = sum(np.percentile(np.asarray(a, dtype=float), 95.0, axis=-1) ** 2 for a in axes)
    return 6.0 * np.sqrt(total), len(axes) < 3


def mean_comfort_periods(a_x_5s=None, a_y_5s=None, a_z_5s=None,
                         period_s: float = EN12299_PERIOD_S) -> list[float]:
    """N_MV of each complete evaluation period (5 min: 60 consecutive 5 s values) [-].

    Axes are aligned by the index of their 5 s values; the shortest axis sets the periods.
    """
    axes = [None if a is None else np.asarray(a, dtype=float) for a in (a_x_5s, a_y_5s, a_z_5s)]
    per_period = int(round(period_s / EN12299_RMS_S))
    n = min(a.shape[-1] for a in axes if a is not None)
    return [float(mean_comfort(*[None if a is None else a[..., k:k + per_period]
                                 for a in axes])[0])
            for k in range(0, n - per_period + 1, per_period)]


def en12299_comfort(fs_hz: float, x_m_s2=None, y_m_s2=None, z_m_s2=None) -> dict:
    """EN 12299 continuous and mean comfort of floor accelerations, one array per axis.

    Parameters
    ----------
    fs_hz : float
        Sample rate of every axis [Hz].
    x_m_s2, y_m_s2, z_m_s2 : array_like or None
        Longitudinal, lateral and vertical acceleration (samples on the last axis, batch axes in
        front), None for an axis that was not measured [m/s^2].

    Returns
    -------
    dict
        ``n_mv`` (standard method, over every 5 s value), ``n_mv_partial`` (an axis missing),
        ``n_mv_rating`` (words of the EN 12299 scale; for a batch, of the largest value),
        ``a_p95_m_s2`` per axis, ``cc_max_m_s2`` per axis (windows after the settling time),
        ``weightings`` per axis and ``settling_s``.
    """
    signals = {"x": x_m_s2, "y": y_m_s2, "z": z_m_s2}
    measured = {k: np.asarray(v, dtype=float) for k, v in signals.items() if v is not None}
    if not measured:
        raise UserError("EN 12299 comfort needs at least one axis of accelerations [m/s^2]")
    five = {k: five_second_rms(v, fs_hz, k) for k, v in measured.items()}
    n_mv, partial = mean_comfort(five.get("x"), five.get("y"), five.get("z"))
    settle = max(settling_time_s(en12299_weighting(k)) for k in measured)
    cc = {k: settled_maximum(continuous_comfort(v, fs_hz, k), fs_hz, EN12299_RMS_S, settle)
          for k, v in measured.items()}
    return {"n_mv": n_mv, "n_mv_partial": partial,
            "n_mv_rating": scale_words(float(np.max(n_mv)), N_MV_SCALE),
            "a_p95_m_s2": {k: np.percentile(v, 95.0, axis=-1) for k, v in five.items()},
            "cc_max_m_s2": cc,
            "weightings": {k: get_weighting(en12299_weighting(k)).label for k in measured},
            "settling_s": settle}


def scale_words(value: float, scale) -> str:
    """Words of the first scale entry whose value the given one is below (EN 12299 scales
    read ``lower <= value < upper``)."""
    if not np.isfinite(value):
        return "undefined"
    for upper, words in scale:
        if value < upper:
            return words
    return scale[-1][1]


class StreamingWeighting:
    """Overlap-save FIR weightings for signals that arrive block by block.

    ``process(x)`` returns {name: weighted samples} aligned with the input, exactly as
    :func:`weight` gives them on the concatenated signal; because the FIR carries a delay of
    FIR_DELAY_SAMPLES, each call returns the samples up to that delay before the end of the input,
    and :meth:`finish` returns the rest.  All weightings share one FFT of the input and keep their
    kernel spectra per FFT size; the state is the last ``len(taps) - 1`` input samples.

    ``rows`` (optional, signals on one leading axis) gives the rows each weighting is computed on,
    {name: row indices}: its output then holds those rows only (default: every row).
    ``batched`` holds the blocks back until there are at least four FIR lengths (and 2^16
    samples) of them, so that each FFT serves many samples: ``process`` then returns nothing
    for most blocks, and more for the block that completes a batch.
    """

    def __init__(self, names, fs_hz: float, leading_shape=(), rows=None, batched: bool = False):
        self.taps = {}
        self._rows = {}  # name -> rows it is computed on (None: every row)
        self._alias = {}  # name -> name of the identical filter on the same rows that is computed
        for n in names:
            taps = fir_taps(n, fs_hz)
            r = None if rows is None else list(rows[n])
            if r is not None and r == list(range(leading_shape[0])):
                r = None
            same = next((m for m, t in self.taps.items()
                         if self._rows[m] == r and np.array_equal(t, taps)), None)
            if same is None:
                self.taps[n] = taps
                self._rows[n] = r
            self._alias[n] = same or n
        self.n_taps = next(iter(self.taps.values())).size
        self._history = np.zeros(tuple(leading_shape) + (self.n_taps - 1,))
        self._spectra: dict[int, dict[str, np.ndarray]] = {}
        self._to_drop = FIR_DELAY_SAMPLES
        self._batch = max(4 * self.n_taps, 1 << 16) if batched else 0
        self._pending: list[np.ndarray] = []
        self._pending_n = 0

    def process(self, x_m_s2):
        """Weighted accelerations after the next block, {name: array} [m/s^2]."""
        if self._batch:
            self._pending.append(x_m_s2)
            self._pending_n += x_m_s2.shape[-1]
            if self._pending_n < self._batch:
                lead = self._history.shape[:-1]
                return {name: np.zeros((lead if self._rows[c] is None
                                        else (len(self._rows[c]),)) + (0,))
                        for name, c in self._alias.items()}
            x_m_s2, self._pending, self._pending_n = np.concatenate(self._pending, -1), [], 0
        return self._weigh(x_m_s2)

    def _weigh(self, x_m_s2):
        n = x_m_s2.shape[-1]
        x = np.concatenate((self._history, x_m_s2), axis=-1)
        self._history = x[..., x.shape[-1] - (self.n_taps - 1):]
        n_fft = next_fast_len(x.shape[-1], real=True)
        if n_fft not in self._spectra:
            self._spectra = {n_fft: {k: rfft(t, n_fft) for k, t in self.taps.items()}}
        spectrum = rfft(x, n_fft, axis=-1)
        lo = self.n_taps - 1 + min(self._to_drop, n)
        self._to_drop -= min(self._to_drop, n)
        out = {k: irfft((spectrum if self._rows[k] is None else spectrum[self._rows[k]]) * h,
                        n_fft, axis=-1, overwrite_x=True)[..., lo:self.n_taps - 1 + n]
               for k, h in self._spectra[n_fft].items()}
        return {name: out[computed] for name, computed in self._alias.items()}

    def finish(self):
        """The last weighted samples, held back by the delay (and a batch), {name: array}
        [m/s^2]."""
        tail = np.zeros(self._history.shape[:-1] + (FIR_DELAY_SAMPLES,))
        x = np.concatenate(self._pending + [tail], axis=-1)
        self._pending, self._pending_n = [], 0
        return self._weigh(x)


class ComfortAccumulator:
    """Streams ISO 2631-1 and EN 12299 quantities for signals of one direction.

    Parameters
    ----------
    fs_hz : float
        Sample rate [Hz].
    direction : {"vertical", "horizontal"}
        Vertical signals get ISO 8041's Wb (ISO 2631-4 rail) and Wk (ISO 2631-1 seat) and
        EN 12299's Wb; horizontal get ISO 8041's and EN 12299's Wd [-].
    n_signals : int
        Number of signals processed together (leading axis of each block) [-].
    vehicle_axis : {"x", "y", "z"}, optional
        The EN 12299 axis the signals stand for (default: z for vertical, y for horizontal).

    Fed raw accelerations (:meth:`feed`), it weights them itself, batched (four FIR lengths
    before each FFT convolution, :class:`StreamingWeighting`); fed weighted ones
    (:meth:`feed_weighted`, as the caller's :class:`StreamingWeighting` gives them, its
    :meth:`~StreamingWeighting.finish` included), it shares them with whatever else uses them.
    Memory is bounded by that batch and one value per 5 s.
    """

    def __init__(self, fs_hz: float, direction: str, n_signals: int,
                 vehicle_axis: str | None = None):
        if direction not in DIRECTION_WEIGHTINGS:
            raise UserError(f"direction must be vertical or horizontal; got {direction!r}")
        self.fs_hz = fs_hz
        self.direction = direction
        self.vehicle_axis = vehicle_axis or DIRECTION_AXIS[direction]
        self.iso_names = DIRECTION_WEIGHTINGS[direction]
        self.en_name = en12299_weighting(self.vehicle_axis)
        if (self.vehicle_axis == "z") != (direction == "vertical"):
            raise UserError(f"EN 12299 axis {self.vehicle_axis} is not {direction}")
        self.names = (*self.iso_names, self.en_name)
        shape = (n_signals,)
        self._filters: StreamingWeighting | None = None  # its own, once fed raw samples
        self._sum2 = {n: np.zeros(shape) for n in self.iso_names}
        self._sum4 = {n: np.zeros(shape) for n in self.iso_names}
        self.settling_s = {n: settling_time_s(n) for n in self.names}
        self._running = {n: StreamingRunningRms(
            max(1, int(round(ISO2631_RUNNING_S * fs_hz))), shape,
            int(np.ceil(self.settling_s[n] * fs_hz - 1e-9))) for n in self.iso_names}
        self._cc = StreamingRunningRms(int(round(EN12299_RMS_S * fs_hz)), shape,
                                       int(np.ceil(self.settling_s[self.en_name] * fs_hz - 1e-9)))
        self._n_block = int(round(EN12299_RMS_S * fs_hz))
        self._block_tail = np.zeros(shape + (0,))  # squares of the incomplete 5 s block
        self._block_rms: list[np.ndarray] = []
        self._finished = False
        self.n_samples = 0

    def feed(self, x_m_s2):
        """Add the next samples, shape (n_signals, n) [m/s^2], weighted here."""
        if self._filters is None:
            self._filters = StreamingWeighting(self.names, self.fs_hz, self._cc.maximum.shape,
                                               batched=True)
        self.feed_weighted(self._filters.process(x_m_s2))

    def feed_weighted(self, weighted):
        """Add the next weighted samples, {name: (n_signals, m)} for each of :attr:`names`
        (other keys ignored) [m/s^2]: the signals' whole weighted stream, block after block,
        instead of :meth:`feed`.

        Returns the running RMS at those samples, {name: (n_signals, m)} [m/s^2]: the ISO
        2631-1 running RMS (1 s) of each ISO 8041 weighting, EN 12299 Cc(t) (5 s) of the EN
        12299 one, whose settled maxima are the MTVV and Cc max.
        """
        self.n_samples += weighted[self.names[0]].shape[-1]
        running = {}
        for name in self.iso_names:
            aw = weighted[name]
            sq = aw * aw
            self._sum2[name] += np.sum(sq, axis=-1)
            self._sum4[name] += np.sum(sq * sq, axis=-1)
            running[name] = self._running[name].feed(sq)
        sq = weighted[self.en_name] ** 2
        running[self.en_name] = self._cc.feed(sq)
        blocks = np.concatenate((self._block_tail, sq), axis=-1)
        m = blocks.shape[-1] // self._n_block
        if m:
            b = blocks[..., : m * self._n_block].reshape(blocks.shape[:-1] + (m, self._n_block))
            self._block_rms.append(np.sqrt(np.mean(b, axis=-1)))
        self._block_tail = blocks[..., m * self._n_block:]
        return running

    def _finish(self):
        if not self._finished:
            self._finished = True
            if self._filters is not None:
                self.feed_weighted(self._filters.finish())

    def five_second_rms(self) -> np.ndarray:
        """(n_signals, m) consecutive 5 s RMS values of the EN 12299-weighted signals; ends the
        stream [m/s^2]."""
        self._finish()
        return (np.concatenate(self._block_rms, axis=-1) if self._block_rms
                else np.zeros((len(self._cc.maximum), 0)))

    def result(self):
        """Per-signal dictionaries of the ISO 2631-1 and EN 12299 quantities; ends the stream.

        The EN 12299 N_MV here is the one-axis value of this signal's axis (``n_mv_partial``):
        the full N_MV needs the other axes' 5 s values, see :func:`mean_comfort`.
        """
        rms5 = self.five_second_rms()
        n = max(self.n_samples, 1)
        en_label = get_weighting(self.en_name).label
        out = []
        for i in range(len(self._cc.maximum)):
            iso = {name: {"weighting": get_weighting(name).label,
                          "rms_m_s2": float(np.sqrt(self._sum2[name][i] / n)),
                          "mtvv_m_s2": float(self._running[name].maximum[i]),
                          "mtvv_settling_s": self.settling_s[name],
                          "vdv_m_s1_75": float((self._sum4[name][i] / self.fs_hz) ** 0.25)}
                   for name in self.iso_names}
            cc_max = float(self._cc.maximum[i])
            en = {"axis": self.vehicle_axis, "weighting": en_label, "cc_max_m_s2": cc_max,
                  "cc_settling_s": self.settling_s[self.en_name],
                  "cc_rating": scale_words(cc_max, CC_SCALE), "n_5s_values": int(rms5.shape[-1])}
            if rms5.shape[-1]:
                axis_values = [rms5[i] if a == self.vehicle_axis else None for a in "xyz"]
                n_mv, partial = mean_comfort(*axis_values)
                en.update({"a_p95_m_s2": float(np.percentile(rms5[i], 95.0)),
                           "n_mv": float(n_mv), "n_mv_rating": scale_words(float(n_mv), N_MV_SCALE),
                           "n_mv_partial": partial,
                           "n_mv_note": (f"partial: {self.vehicle_axis} axis only; the other "
                                         "axes were not in this signal, so this is a lower bound "
                                         "of N_MV (give --axes for the full N_MV)"),
                           "n_mv_5min": mean_comfort_periods(*axis_values)})
            out.append({"iso2631": iso, "en12299": en})
        return out


class StreamingRunningRms:
    """Running RMS over the last n samples, sample by sample across blocks, the signal taken as
    zero before its start (as :func:`running_rms`), and its :attr:`maximum` over the windows
    that start at or after sample ``first_start`` (the settling time, as
    :func:`settled_maximum`; NaN while there is none); keeps the last n - 1 squares."""

    def __init__(self, n_window: int, leading_shape=(), first_start: int = 0):
        self.n = max(1, int(n_window))
        self._tail = np.zeros(tuple(leading_shape) + (self.n - 1,))
        self._first_counted = first_start + self.n - 1  # the value of the first such window
        self._seen = 0  # values given so far
        self.maximum = np.full(tuple(leading_shape), np.nan)

    def feed(self, a_squared):
        """Running RMS at each sample of the next block of squares, same shape [m/s^2]."""
        squares = np.concatenate((self._tail, a_squared), axis=-1)
        c = np.empty(squares.shape[:-1] + (squares.shape[-1] + 1,))
        c[..., 0] = 0.0
        np.cumsum(squares, axis=-1, out=c[..., 1:])
        rms = c[..., self.n:] - c[..., :-self.n]  # the sums of the windows, then in place:
        np.maximum(rms, 0.0, out=rms)
        rms /= self.n
        np.sqrt(rms, out=rms)
        self._tail = squares[..., squares.shape[-1] - (self.n - 1):]
        first = max(0, self._first_counted - self._seen)
        if first < rms.shape[-1]:
            self.maximum = np.fmax(self.maximum, np.max(rms[..., first:], axis=-1))
        self._seen += rms.shape[-1]
        return rms
