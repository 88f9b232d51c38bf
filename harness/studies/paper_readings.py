"""Which reading of the paper's formulas reproduces its Table 5: a documented search.

The paper evaluates Wz from the carbody acceleration PSD with eq. (3),
``Wz = (∫_{0.5}^{30} a³(f) B³(f) df)^(1/10)``, "a(f) the amplitude of the spectral component",
with the weightings of eqs. (4)-(5), the track PSD of eqs. (39)-(42), the acceleration PSD of
eq. (46) and the RMS of eq. (47), ``a = sqrt((1/π) ∫_0^∞ G_ca(f) df)``. Several of these are
ambiguous or garbled (paper-notes §1, §3-4). A *reading* is one choice on each axis below, every
choice with its source; :func:`search` evaluates every reading on the study's own vehicle against
the whole of Table 5 (``railride.studies.published``) and measures how well it reproduces the
optimal damping ratios, the minimal Wz and their trend with speed. Nothing is fitted: a reading
that needs a free factor to match is reported with the factor it would need.

* form (:data:`FORMS`): how eq. (3) turns the one-sided acceleration PSD G into Wz: the energy form;
  a(f) = √G; a line spectrum of T-second records (railride's per-line expectation, or the PSD
  sampled on lines of 1/T with amplitudes sqrt(2 G/T)); the harmonic formulas on the RMS; the PSD
  itself as a(f) (no square root); and the exponent slips 0.3-for-0.15.
* PSD constant (:data:`CONSTANT_AXES`): what the paper's G differs from railride's one-sided per-Hz
  G1 by: the sidedness of the track PSD, per Hz or per rad/s (eq. 42 evaluated at ω = 2πf), the
  1/π of eq. (47) inside a(f), eq. (40) as printed (G = S(ω/V), without 1/V), the unit of the
  acceleration (the weightings are for cm/s²), and the track quality.
* weighting (:data:`WEIGHTINGS`): eqs. (4)-(5) as printed, the harmonic eqs. (1)-(2) with Table 1
  (with its squares, or as the OCR prints it: F = 0.325 f, 400/f), F(f) applied twice, the other
  index's or direction's weighting, the frequency taken in rad/s.
* slip of the table (:func:`table_slips`): as printed; a transposed digit; the speed columns
  re-aligned. These are derived from the paper's own numbers (:func:`column_alignment`,
  :func:`digit_swaps`), not chosen to fit the model.

Each Wz form is homogeneous in the PSD (degree d), so a constant c multiplies Wz by c^d without
moving an optimum: the optimal damping ratios test the form and the weighting alone, the
magnitudes then test the constant.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from railride.comfort import ride_index
from railride.studies import paper, reference
from railride.studies.published import Table5, load_table5, load_text
from railride_model.track import TRACK_QUALITY_A

#: damping ratios of the search, wider than the paper's 0.05-0.4 so that every optimum of a
#: reading, also a wrong one, has a value to compare [-]
SEARCH_ZETAS = np.round(np.arange(0.02, 0.8005, 0.01), 3)
#: the speeds of Table 5 and of its re-aligned columns [km/h]
SEARCH_SPEEDS_KMH = np.arange(100.0, 300.5, 10.0)
#: an entry is reproduced when ζ and Wz both lie within one unit of the table's last printed
#: digit (rounding takes up half of it, the model and the damping grid the rest) [-]
TOLERANCE = 0.01
#: record lengths of the line-spectrum forms [s]
RECORD_LENGTHS_S = (1.0, 2.0, 5.0, 10.0)
#: speed offsets tried when aligning the table's columns [km/h]
OFFSETS_KMH = np.arange(-100.0, 100.5, 10.0)
#: least number of entries two columns must share to be compared at an offset [-]
MIN_PAIRS = 4
_CM_PER_M = 100.0


@dataclass(frozen=True)
class Form:
    """A way of evaluating eq. (3): ``wz(f, G [(cm/s²)²/Hz], B(f))`` for the PSD as given."""

    key: str
    label: str
    source: str
    #: Wz(c G) = c^degree Wz(G) [-]
    degree: float
    #: the railride Wz method this form is, with the constant that method applies, or None
    method: tuple | None = None


def _form_list():
    forms = [
        Form("energy", "(2 ∫ B² G df)^0.15",
             "the energy method (paper-notes §3.1); exact for a sine, resolution independent",
             0.15, ("energy", 1.0)),
        Form("energy^2", "(2 ∫ B² G df)^0.3",
             "exponent slip: the 0.3 of Wz = (aB)^0.3 put on the energy integral", 0.3),
        Form("root", "(∫ (√G)³ B³ df)^(1/10)",
             "eq. (3) literally with a(f) = √G (railride's paper method: G = G1/2)",
             0.15, ("paper", 0.5)),
        Form("root^2", "(∫ (√G)³ B³ df)^(1/5)",
             "exponent slip: a fifth root in eq. (3) for its tenth", 0.3),
        Form("psd", "(∫ G³ B³ df)^(1/10)",
             "eq. (3) with a(f) = G, the PSD itself as the amplitude (no square root)",
             0.3, ("paper-table5", 1.0 / (2.0 * math.pi**2))),
        Form("rms", "(√2 a_rms B(f_p))^0.3",
             "eqs. (1)-(2) on the RMS of eq. (47) over the band, as the amplitude of one sine at "
             "the peak f_p of B²G", 0.15),
    ]
    for t in RECORD_LENGTHS_S:
        forms.append(Form(f"per-line {t:g} s", f"((3√π/4) Σ_k E[A_k²]^1.5 B_k³)^(1/10), T = {t:g} s",
                          "eq. (3) as a line spectrum: FFT of records of T, Rayleigh lines "
                          "(railride's per-line expectation)", 0.15,
                          ("per-line", 1.0) if t == 5.0 else None))
        forms.append(Form(f"lines {t:g} s", f"(Σ_k (√(2 G(f_k)/T) B_k)³)^(1/10), T = {t:g} s",
                          "eq. (3) as a line spectrum of the PSD sampled every 1/T, line "
                          "amplitudes √(2 G Δf) (harmonic synthesis)", 0.15))
    return tuple(forms)


FORMS = _form_list()
FORM_BY_KEY = {form.key: form for form in FORMS}


def printed_correction_factor(f_hz):
    """Table 1 (vertical) as the OCR prints it: 0.325 f, 400/f, 1 (the squares missing) [-]."""
    f = np.asarray(f_hz, dtype=float)
    return np.where(f < 5.9, 0.325 * f, np.where(f < 20.0, 400.0 / f, 1.0))


def _harmonic(f, factor):
    """The weighting of eqs. (1)-(2): (aB)^0.3 = 0.896 (a³ F / f)^0.1, B = (0.896^10 F / f)^(1/3)."""
    return (ride_index.HARMONIC_CONSTANT**10 * factor / np.asarray(f, dtype=float)) ** (1.0 / 3.0)


@dataclass(frozen=True)
class Weighting:
    key: str
    index: str
    source: str
    curve: object = field(compare=False)


def _weighting_list():
    q, c = ride_index.weighting_quality, ride_index.weighting_comfort
    f_table = ride_index.correction_factor
    w = [
        Weighting("eq. (4)", "quality", "eq. (4) as printed", q),
        Weighting("eq. (1)", "quality", "eq. (1) as a weighting, (0.896¹⁰/f)^(1/3)",
                  lambda f: _harmonic(f, 1.0)),
        Weighting("eq. (4) at ω", "quality", "eq. (4) with f in rad/s", lambda f: q(2 * np.pi * f)),
        Weighting("eq. (5)", "comfort", "eq. (5) as printed, k = 0.588 (vertical)", c),
        Weighting("eq. (5), k = 0.737", "comfort", "eq. (5) with the horizontal k",
                  lambda f: c(f, "horizontal")),
        Weighting("eq. (2), Table 1", "comfort",
                  "eq. (2) as a weighting, (0.896¹⁰ F/f)^(1/3), F = 0.325 f², 400/f²",
                  lambda f: _harmonic(f, f_table(f))),
        Weighting("eq. (2), Table 1 as printed", "comfort",
                  "eq. (2) as a weighting with Table 1 as the OCR prints it, F = 0.325 f, 400/f",
                  lambda f: _harmonic(f, printed_correction_factor(f))),
        Weighting("eq. (4) × F^(1/3), Table 1 as printed", "comfort",
                  "eq. (3) with a³ corrected by F as in eq. (2), on the ride-quality weighting, "
                  "Table 1 as printed", lambda f: q(f) * printed_correction_factor(f) ** (1 / 3)),
        Weighting("eq. (5) × F^(1/3)", "comfort", "F(f) applied twice: in eq. (5) and on a³",
                  lambda f: c(f) * f_table(f) ** (1.0 / 3.0)),
        Weighting("eq. (4)", "comfort", "the ride-quality weighting used for comfort", q),
        Weighting("eq. (5) at ω", "comfort", "eq. (5) with f in rad/s", lambda f: c(2 * np.pi * f)),
    ]
    return tuple(w)


WEIGHTINGS = _weighting_list()
#: the weighting the paper names for each index
PAPER_WEIGHTING = {"quality": "eq. (4)", "comfort": "eq. (5)"}


@dataclass(frozen=True)
class Constant:
    """A PSD constant: the product of one choice on each of :data:`CONSTANT_AXES`."""

    label: str
    #: factor on the PSD, apart from the speed [-]
    value: float
    #: eq. (40) as printed: the PSD also grows with V [m/s]
    per_speed: bool

    def factor(self, speeds_m_s) -> np.ndarray:
        """Factor on the PSD at each speed [-]."""
        v = np.asarray(speeds_m_s, dtype=float)
        return self.value * (v if self.per_speed else np.ones_like(v))


#: (axis, ((choice, factor, source), ...)); the first choice of each axis is railride's
CONSTANT_AXES = (
    ("track PSD", (("one-sided", 1.0, "ORE B176 one-sided per rad/m (σ² = ∫_0^∞ S dΩ)"),
                   ("two-sided", 0.5, "ORE B176 read as a two-sided PSD"),
                   ("S/π", 1.0 / math.pi, "the track read so that eq. (47) holds (paper-notes §4)"))),
    ("density", (("per Hz", 1.0, "G1(f), per Hz"),
                 ("per rad/s", 1.0 / (2 * math.pi), "eq. (42): G(ω) at ω = 2πf, per rad/s"))),
    ("eq. (47)", (("-", 1.0, "a(f) without eq. (47)'s factor"),
                  ("1/π", 1.0 / math.pi, "a(f) with the 1/π of eq. (47)"))),
    ("eq. (40)", (("-", 1.0, "G(ω) = S(ω/V)/V (eq. 41)"),
                  ("no 1/V", math.nan, "eq. (40) as printed, G(ω) = S(ω/V): times V [m/s]"))),
    ("unit", (("cm/s²", 1.0, "acceleration in cm/s², as the weightings assume"),
              ("m/s²", 1e-4, "acceleration in m/s²"),
              ("mm/s²", 1e2, "acceleration in mm/s²"),
              ("g", (1.0 / 981.0) ** 2, "acceleration in g"))),
    ("track", (("good", 1.0, "good track, A = 4.032e-7 m.rad"),
               ("poor", TRACK_QUALITY_A["poor"] / TRACK_QUALITY_A["good"],
                "poor track, A = 1.080e-6 m.rad"))),
)


def constants() -> tuple[Constant, ...]:
    """Every product of one choice per axis, one per distinct value, simplest label first."""
    out, seen = [], set()
    choices = [axis for _, axis in CONSTANT_AXES]
    combos = sorted(itertools.product(*[range(len(a)) for a in choices]),
                    key=lambda c: (sum(i > 0 for i in c), c))
    for combo in combos:
        picked = [axis[i] for axis, i in zip(choices, combo)]
        per_speed = math.isnan(picked[3][1])
        value = math.prod(p[1] for k, p in enumerate(picked) if k != 3)
        key = (round(math.log(value), 9), per_speed)
        if key in seen:
            continue
        seen.add(key)
        parts = [f"{name} {p[0]}" for (name, _), p, i in zip(CONSTANT_AXES, picked, combo) if i > 0]
        out.append(Constant(", ".join(parts) or "railride's (one-sided per Hz, cm/s², good)",
                            value, per_speed))
    return tuple(out)


# ----------------------------------------------------------------------------- the table's slips

@dataclass(frozen=True)
class Alignment:
    """Quality column against comfort column of one point, comfort at V + offset."""

    point: str
    offset_kmh: float
    residual: float
    mean_difference: float
    pairs: int
    wz_ratio_mean: float
    wz_ratio_sd: float
    #: other offsets that align the columns as well (within 0.005 in residual)
    equally_good_kmh: tuple


def column_alignment(table: Table5, point: str, wz=None) -> Alignment:
    """The speed offset that makes the table's comfort column a copy of its quality column.

    The same geometric filter shapes both indices, so ζ(V) of the two columns should run alike:
    for each offset, comfort at V + offset is paired with quality at V, the mean difference of
    their ζ is removed and the RMS of the rest measures the misfit (at least :data:`MIN_PAIRS`
    pairs; ties, to rounding, go to the smallest offset). Uses the table only; ``wz`` replaces
    its Wz column for the ratio of the paired Wz (e.g. with a transposed digit read).
    """
    wz = table.wz if wz is None else np.asarray(wz, dtype=float)
    q, c = table.group(point, "quality"), table.group(point, "comfort")
    results = []
    for off in OFFSETS_KMH:
        pairs = [(i, j) for i in q for j in c if table.speed_kmh[j] == table.speed_kmh[i] + off]
        if len(pairs) < MIN_PAIRS:
            continue
        i, j = np.array(pairs).T
        d = table.zeta[j] - table.zeta[i]
        ratio = wz[j] / wz[i]
        residual = round(float(np.sqrt(np.mean((d - d.mean()) ** 2))), 9)
        results.append((residual, float(off), float(d.mean()), len(pairs), float(np.mean(ratio)),
                        float(np.std(ratio))))
    results.sort(key=lambda r: (r[0], abs(r[1])))
    best = results[0]
    ties = tuple(r[1] for r in results[1:] if r[0] <= best[0] + 0.005)
    return Alignment(point, best[1], best[0], best[2], best[3], best[4], best[5], ties)


def digit_swaps(table: Table5, relative: float = 0.1, match: float = 0.02):
    """Entries whose Wz breaks its column and whose two decimals swapped would not.

    An entry deviating from the mean of its two neighbours by more than ``relative`` is a
    transposition when swapping its decimals lands within ``match`` of that mean. Returns
    ``{row: (swapped value, neighbours' mean)}``.
    """
    swaps = {}
    for point in np.unique(table.point):
        for index in np.unique(table.index):
            rows = table.group(point, index)
            for a, b, c in zip(rows[:-2], rows[1:-1], rows[2:]):
                expected = 0.5 * (table.wz[a] + table.wz[c])
                if abs(table.wz[b] / expected - 1) <= relative:
                    continue
                text = f"{table.wz[b]:.2f}"
                swapped = float(text[:-2] + text[-1] + text[-2])
                if abs(swapped - expected) <= match:
                    swaps[int(b)] = (swapped, float(expected))
    return swaps


def _minimum_speed(table: Table5, point: str, index: str) -> float:
    rows = table.group(point, index)
    return float(table.speed_kmh[rows[np.argmin(table.wz[rows])]])


@dataclass(frozen=True)
class Slip:
    """A reading of the printed table: speeds shifted per column, digits swapped."""

    key: str
    label: str
    #: (point, index) -> shift of the printed speeds [km/h]
    shifts: dict
    #: row -> Wz read instead of the printed value [-]
    swaps: dict

    def apply(self, table: Table5) -> tuple[np.ndarray, np.ndarray]:
        """Speeds [km/h] and Wz [-] of every row under this reading."""
        speeds = table.speed_kmh.copy()
        for (point, index), shift in self.shifts.items():
            speeds[table.group(point, index)] += shift
        wz = table.wz.copy()
        for row, value in self.swaps.items():
            wz[row] = value
        return speeds, wz


def table_slips(table: Table5, text: dict) -> tuple[Slip, ...]:
    """As printed; with the transposed digits; and with the columns re-aligned as well.

    A column is re-aligned where :func:`column_alignment` finds an unambiguous non-zero offset
    between the point's two columns and the paper's text names the point's minimum speed: the
    column whose lowest Wz lies away from that speed is the misprinted one, and it is moved by
    the offset onto the other.
    """
    swaps = {row: value for row, (value, _) in digit_swaps(table).items()}
    digits = Slip("digits", "", {}, swaps)
    shifts = {}
    for point in np.unique(table.point):
        key = f"{point}_minimum_speed"
        alignment = column_alignment(table, point, digits.apply(table)[1])
        if key not in text or alignment.offset_kmh == 0 or alignment.equally_good_kmh:
            continue
        stated = text[key][0]
        misses = {i: abs(_minimum_speed(table, point, i) - stated) for i in ("quality", "comfort")}
        wrong = max(misses, key=misses.get)
        shifts[(point, wrong)] = alignment.offset_kmh if wrong == "quality" else -alignment.offset_kmh
    swap_text = ", ".join(f"{table.wz[r]:.2f} read {v:.2f} ({table.point[r]} {table.index[r]} "
                          f"{table.speed_kmh[r]:.0f} km/h)" for r, v in swaps.items())
    shift_text = ", ".join(f"{p} {i} speeds {s:+.0f} km/h" for (p, i), s in shifts.items())
    return (Slip("printed", "as printed", {}, {}),
            Slip("digits", f"digits: {swap_text or 'none'}", {}, swaps),
            Slip("aligned", f"aligned: {shift_text or 'no shift'}; {swap_text or 'no swap'}",
                 shifts, swaps))


# ----------------------------------------------------------------------------- evaluation

def _wz_forms(f, psd_cm, curves, forms=None):
    """Wz at unit constant: {(form key, weighting key, index): array (psd's batch shape)}.

    ``psd_cm`` is the one-sided acceleration PSD in (cm/s²)²/Hz on the grid ``f``; ``forms``
    limits the evaluation to those form keys (default: all of :data:`FORMS`). Forms that are a
    railride method go through :func:`railride.comfort.ride_index.wz_from_psd` with the method's
    own constant divided out (its :data:`~railride.comfort.ride_index.PSD_DEGREE`).
    """
    wanted = {form.key for form in FORMS} if forms is None else set(forms)
    out = {}
    psd_si = psd_cm / _CM_PER_M**2
    grid, g = ride_index.band_quadrature(f, psd_cm)
    rms = np.sqrt(g @ ride_index.trapezoid_weights(grid)) if "rms" in wanted else None
    for form in FORMS:
        base = {"energy^2": "energy", "root^2": "root"}.get(form.key, form.key)
        if form.key not in wanted or base.startswith(("per-line", "lines")):
            continue
        method, constant = FORM_BY_KEY[base].method or (None, None)
        for w in curves:
            if method is not None:
                value = ride_index.wz_from_psd(f, psd_si, w.index, method=method,
                                               weighting_curve=w.curve)
                value = value / constant ** ride_index.PSD_DEGREE[method]
                if base != form.key:
                    value = value**2
            else:  # rms: one sine at the peak of B^2 G, with the band's RMS
                bb = w.curve(grid)
                peak = np.argmax(bb**2 * g, axis=-1)
                value = (np.sqrt(2.0) * rms * bb[peak]) ** 0.3
            out[form.key, w.key, w.index] = value
    flat = psd_si.reshape(-1, f.size)
    for t in RECORD_LENGTHS_S:
        keys = (f"per-line {t:g} s", f"lines {t:g} s")
        if not wanted.intersection(keys):
            continue
        # the line kernel's temporaries grow with the spectra: 1000 at a time stay near 100 MB
        parts = [ride_index.expected_line_power(f, flat[r:r + 1000], t)
                 for r in range(0, flat.shape[0], 1000)]
        f_lines = parts[0][0]
        power = np.concatenate([p[1] for p in parts]).reshape(psd_si.shape[:-1] + f_lines.shape)
        amplitude = np.sqrt(2.0 * ride_index.interp_last_axis(f_lines, f, psd_cm) / t)
        for w in curves:
            b = w.curve(f_lines)
            out[keys[0], w.key, w.index] = ride_index.per_line_wz(power, b)
            out[keys[1], w.key, w.index] = np.sum((amplitude * b) ** 3, axis=-1) ** 0.1
    return out


def _measures(z, w, at_end, paper_z, paper_w, groups) -> dict:
    """Fit of optimal ζ ``z`` (entries) and Wz ``w`` (..., entries) to the paper's entries.

    The ζ measures are scalars; the Wz measures have ``w``'s leading shape (one per constant).
    ``wz_trend_rms`` is the RMS of log(ours / paper) about its mean in each column of the table:
    how differently Wz runs with speed, whatever the magnitude.
    """
    w = np.asarray(w, dtype=float)
    dz = z - paper_z
    lr = np.log(w / paper_w)
    centred = lr.copy()
    for g in np.unique(groups):
        centred[..., groups == g] -= lr[..., groups == g].mean(axis=-1, keepdims=True)
    ok_z = np.abs(dz) <= TOLERANCE + 1e-9
    ok_w = np.abs(w - paper_w) <= TOLERANCE + 1e-9
    return {"n_entries": z.size, "n_reproduced": np.sum(ok_z & ok_w, axis=-1),
            "n_zeta_tol": int(ok_z.sum()), "n_zeta_005": int(np.sum(np.abs(dz) <= 0.05 + 1e-9)),
            "zeta_mean_abs": float(np.mean(np.abs(dz))), "zeta_max_abs": float(np.max(np.abs(dz))),
            "n_wz_tol": np.sum(ok_w, axis=-1), "wz_ratio": np.exp(lr.mean(axis=-1)),
            "wz_log_rms": np.sqrt(np.mean(lr**2, axis=-1)),
            "wz_trend_rms": np.sqrt(np.mean(centred**2, axis=-1)), "n_at_grid_end": int(at_end.sum())}


def _pick(measures: dict, i: int) -> dict:
    """The measures of constant ``i`` (scalars pass through)."""
    return {k: (v[i].item() if isinstance(v, np.ndarray) and v.ndim else v)
            for k, v in measures.items()}


@dataclass
class Evaluation:
    """Optimal ζ and Wz (at unit constant) of every form and weighting on the search grid."""

    zetas: np.ndarray
    speeds_kmh: np.ndarray
    #: (form, weighting, index) -> (ζ optimum, Wz there, at a grid end), each (speeds, points)
    optima: dict
    #: the acceleration PSD, (zetas, speeds, points, f) [(cm/s²)²/Hz], for further weightings
    psd_cm: np.ndarray

    def entries(self, table: Table5, slip: Slip, index: str):
        """Rows of ``index`` the speed grid holds under ``slip``: rows, speed and point indices,
        the paper's ζ and Wz."""
        speed, wz_read = slip.apply(table)
        speed_of = {float(v): s for s, v in enumerate(self.speeds_kmh)}
        point_of = {p: k for k, p in enumerate(reference.POINT_NAMES)}
        rows = np.array([r for r in np.flatnonzero(table.index == index)
                         if float(speed[r]) in speed_of], dtype=int)
        s = np.array([speed_of[float(speed[r])] for r in rows], dtype=int)
        k = np.array([point_of[table.point[r]] for r in rows], dtype=int)
        return rows, s, k, table.zeta[rows], wz_read[rows]


def evaluate(track_a_m_rad: float = TRACK_QUALITY_A["good"], zetas=SEARCH_ZETAS,
             speeds_kmh=SEARCH_SPEEDS_KMH, forms=None, weightings=WEIGHTINGS) -> Evaluation:
    """The Table 4 vehicle's acceleration PSD on the grid, and every form's optimum under it."""
    speeds_kmh = np.asarray(speeds_kmh, dtype=float)
    models = [c.model for c in reference.damping_cases([float(z) for z in zetas], None)]
    psd_cm = reference.acceleration_psd(models, speeds_kmh / 3.6, reference.POINT_NAMES,
                                        reference.WZ_GRID_HZ, track_a_m_rad) * _CM_PER_M**2
    values = _wz_forms(reference.WZ_GRID_HZ, psd_cm, weightings, forms)
    optima = {key: paper.grid_minimum(zetas, v) for key, v in values.items()}
    return Evaluation(np.asarray(zetas), speeds_kmh, optima, psd_cm)


def _scale(evaluation: Evaluation, consts, form_key: str, s) -> np.ndarray:
    """Factor on Wz of each constant at the speeds of index ``s``, (constants, entries)."""
    factors = np.array([c.factor(evaluation.speeds_kmh / 3.6) for c in consts])
    return factors[:, s] ** FORM_BY_KEY[form_key].degree


def score(evaluation: Evaluation, table: Table5, slips, consts):
    """One row per index, form, weighting and slip, with the constant that fits best.

    The constant is chosen among ``consts`` by the number of reproduced entries, then by the
    RMS of log(ours / paper); ``needed_wz_factor`` is the free factor on Wz that the form and
    weighting would need at railride's constant (a diagnostic, not a reading).
    """
    import pandas as pd

    rows = []
    for (form_key, weighting_key, index), (z_opt, wz_opt, at_end) in evaluation.optima.items():
        degree = FORM_BY_KEY[form_key].degree
        for slip in slips:
            r, s, k, paper_z, paper_w = evaluation.entries(table, slip, index)
            z, w1 = z_opt[s, k], wz_opt[s, k]
            scaled = w1[None, :] * _scale(evaluation, consts, form_key, s)
            measures = _measures(z, scaled, at_end[s, k], paper_z, paper_w, table.point[r])
            ci = int(np.lexsort((measures["wz_log_rms"], -measures["n_reproduced"]))[0])
            needed = float(np.exp(-np.mean(np.log(w1 / paper_w))))
            rows.append({"index": index, "form": form_key, "weighting": weighting_key,
                         "slip": slip.key, "constant": consts[ci].label, "degree": degree,
                         **_pick(measures, ci), "needed_wz_factor": needed,
                         "needed_psd_factor": needed ** (1.0 / degree)})
    frame = pd.DataFrame(rows)
    order = ["n_reproduced", "n_zeta_tol", "zeta_mean_abs", "wz_log_rms"]
    # sorted on the measures to 9 significant digits: readings that tie in exact arithmetic
    # (the same optimal zeta at every entry) are ordered by the next measure, not by the last
    # bits of their rounding, which differ between machines
    rounded = frame.assign(**{c: [float(f"{v:.9g}") for v in frame[c]] for c in order})
    ranked = rounded.sort_values(["index"] + order, ascending=[True, False, False, True, True],
                                 kind="stable").index
    return frame.loc[ranked].reset_index(drop=True)


def measure(evaluation: Evaluation, table: Table5, slip: Slip, index: str, form_key: str,
            weighting_key: str, constant: Constant) -> dict:
    """The measures of one fully specified reading."""
    z_opt, wz_opt, at_end = evaluation.optima[form_key, weighting_key, index]
    r, s, k, paper_z, paper_w = evaluation.entries(table, slip, index)
    scaled = wz_opt[s, k][None] * _scale(evaluation, [constant], form_key, s)
    return _pick(_measures(z_opt[s, k], scaled, at_end[s, k], paper_z, paper_w,
                           table.point[r]), 0)


@dataclass
class Search:
    """The search's results (pandas DataFrames) and what they were computed from."""

    #: per index, form, weighting and slip: the best constant and the measures
    readings: object
    #: per index and weighting: the measures under the best ride-quality reading's form,
    #: constant and slip (one reading for both indices)
    shared: object
    #: entry by entry: railride's methods and the best readings
    entries: object
    #: diagnostic: power-law weightings f^s in the best form and constant
    slope: object
    #: long format (kind, point, index, key, value): the evidence for the table's slips
    evidence: object
    slips: tuple
    constants: tuple
    #: index -> (form, weighting, slip, constant label) of the best reading
    best: dict


#: railride's methods as readings: (name, form, constant label); their weightings are the paper's
RAILRIDE_READINGS = (
    ("energy", "energy", "railride's (one-sided per Hz, cm/s², good)"),
    ("per-line", "per-line 5 s", "railride's (one-sided per Hz, cm/s², good)"),
    ("paper", "root", "track PSD two-sided"),
    ("paper, S/π track", "root", "density per rad/s"),
    ("paper-table5", "psd", "density per rad/s, eq. (47) 1/π"),
)


def search(track_a_m_rad: float = TRACK_QUALITY_A["good"], zetas=SEARCH_ZETAS,
           speeds_kmh=SEARCH_SPEEDS_KMH, forms=None, weightings=WEIGHTINGS) -> Search:
    """Evaluate every reading against Table 5 on the Table 4 vehicle (see the module notes).

    ``forms`` and ``weightings`` restrict the search (all by default); the entry-by-entry values
    need the forms of :data:`RAILRIDE_READINGS` and the paper's weightings.
    """
    import pandas as pd

    table, text = load_table5(), load_text()
    slips = table_slips(table, text)
    aligned = slips[-1]
    consts = constants()
    by_label = {c.label: c for c in consts}
    ev = evaluate(track_a_m_rad, zetas, speeds_kmh, forms, weightings)
    readings = score(ev, table, slips, consts)
    best = {}
    for index in ride_index.INDICES:
        top = readings[readings["index"] == index].iloc[0]
        best[index] = tuple(top[["form", "weighting", "slip", "constant"]])

    form_q, _, slip_q, label_q = best["quality"]
    slip_q = next(s for s in slips if s.key == slip_q)
    shared = pd.DataFrame([
        {"index": index, "form": form_q, "weighting": w, "slip": slip_q.key, "constant": label_q,
         **measure(ev, table, slip_q, index, form_q, w, by_label[label_q])}
        for (f_key, w, index) in ev.optima if f_key == form_q])

    selections = [(name, form, PAPER_WEIGHTING, label) for name, form, label in RAILRIDE_READINGS
                  if all((form, PAPER_WEIGHTING[i], i) in ev.optima for i in ride_index.INDICES)]
    selections += [(f"best {index}", best[index][0], {index: best[index][1]}, best[index][3])
                   for index in ride_index.INDICES]
    selections.append(("best quality reading, comfort weighting of the best comfort reading",
                       form_q, {"comfort": best["comfort"][1]}, label_q))
    rows = []
    for name, form_key, weighting_of, label in selections:
        for index, weighting_key in weighting_of.items():
            z_opt, wz_opt, at_end = ev.optima[form_key, weighting_key, index]
            r, s, k, paper_z, paper_w = ev.entries(table, aligned, index)
            scale = _scale(ev, [by_label[label]], form_key, s)[0]
            for n, row in enumerate(r):
                rows.append({"reading": name, "form": form_key, "weighting": weighting_key,
                             "constant": label, "index": index, "point": table.point[row],
                             "speed_printed_kmh": table.speed_kmh[row],
                             "speed_read_kmh": ev.speeds_kmh[s[n]],
                             "paper_zeta": paper_z[n], "paper_wz": paper_w[n],
                             "zeta": z_opt[s[n], k[n]], "wz": wz_opt[s[n], k[n]] * scale[n],
                             "at_grid_end": bool(at_end[s[n], k[n]])})
    entries = pd.DataFrame(rows)
    return Search(readings, shared, entries, _slope(ev, table, aligned, form_q, by_label[label_q]),
                  pd.DataFrame(_evidence(table, text, slips, ev, best)), slips, consts, best)


#: exponents of the power-law weightings of the diagnostic [-]
SLOPES = np.round(np.arange(-1.0, 1.0001, 0.125), 3)


def _slope(ev: Evaluation, table, slip, form_key, constant):
    """Diagnostic, not a reading: Table 5 against a weighting f^s in the given form and constant.

    ``needed_weighting_factor`` is the constant the weighting would need for the magnitudes.
    """
    import pandas as pd

    degree = FORM_BY_KEY[form_key].degree
    rows = []
    for exponent in SLOPES:
        for index in ride_index.INDICES:
            curve = Weighting(f"f^{exponent:g}", index, "power law", lambda x, e=exponent: x**e)
            value = _wz_forms(reference.WZ_GRID_HZ, ev.psd_cm, [curve], forms=(form_key,))
            z_opt, wz_opt, at_end = paper.grid_minimum(ev.zetas, value[form_key, curve.key, index])
            r, s, k, paper_z, paper_w = ev.entries(table, slip, index)
            w1 = wz_opt[s, k]
            m = _pick(_measures(z_opt[s, k], w1[None] * _scale(ev, [constant], form_key, s),
                                at_end[s, k], paper_z, paper_w, table.point[r]), 0)
            needed = float(np.exp(-np.mean(np.log(w1 / paper_w))))
            rows.append({"index": index, "form": form_key, "constant": constant.label,
                         "slope": exponent, **m,
                         "needed_weighting_factor": needed ** (1.0 / (2.0 * degree))})
    return pd.DataFrame(rows)


def _evidence(table, text, slips, ev: Evaluation, best):
    """Long-format rows (kind, point, index, key, value): the evidence for the table's slips."""
    rows = []

    def add(kind, point, index, key, value):
        rows.append({"kind": kind, "point": point, "index": index, "key": key,
                     "value": float(value)})

    for point in reference.POINT_NAMES:
        a = column_alignment(table, point, slips[1].apply(table)[1])
        for key in ("offset_kmh", "residual", "mean_difference", "pairs", "wz_ratio_mean",
                    "wz_ratio_sd"):
            add("columns", point, "", key, getattr(a, key))
        add("columns", point, "", "equally_good_offsets", len(a.equally_good_kmh))
        if f"{point}_minimum_speed" in text:
            add("text", point, "", "minimum_speed_kmh", text[f"{point}_minimum_speed"][0])
        for index in ride_index.INDICES:
            add("text", point, index, "lowest_wz_speed_kmh", _minimum_speed(table, point, index))
    # the model: the offset that best matches each printed column under the best reading
    speed_of = {float(v): s for s, v in enumerate(ev.speeds_kmh)}
    for index in ride_index.INDICES:
        form_key, weighting_key, _, _ = best[index]
        z_opt = ev.optima[form_key, weighting_key, index][0]
        for k, point in enumerate(reference.POINT_NAMES):
            group = table.group(point, index)
            fits = {}
            for off in OFFSETS_KMH:
                s = [speed_of.get(float(table.speed_kmh[r] + off)) for r in group]
                if None not in s:
                    fits[float(off)] = float(np.mean(np.abs(z_opt[s, k] - table.zeta[group])))
            best_off = min(fits, key=lambda o: (fits[o], abs(o)))
            add("model", point, index, "offset_kmh", best_off)
            add("model", point, index, "zeta_mean_abs", fits[best_off])
            add("model", point, index, "zeta_mean_abs_as_printed", fits.get(0.0, math.nan))
    for row, (value, expected) in digit_swaps(table).items():
        for key, number in (("speed_kmh", table.speed_kmh[row]), ("printed", table.wz[row]),
                            ("read", value), ("neighbours_mean", expected)):
            add("digits", table.point[row], table.index[row], key, number)
    for (point, index), shift in slips[-1].shifts.items():
        add("shift", point, index, "shift_kmh", shift)
    return rows


SEARCH_FILES = {"readings": "search_readings.csv", "shared": "search_shared.csv",
                "entries": "search_entries.csv", "slope": "search_weighting_slope.csv",
                "evidence": "search_slips.csv"}


def write_search(result: Search, out) -> list:
    """The search's tables as CSV files in ``out`` (written atomically); their paths."""
    from pathlib import Path

    from railride.files import write_csv

    return [write_csv(getattr(result, attribute), Path(out) / name)
            for attribute, name in SEARCH_FILES.items()]
