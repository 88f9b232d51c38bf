"""The paper's study (Figures 4-10, Tables 5-6) from the frequency-domain reference.

:func:`compute_study` evaluates Wz on the study grid, :func:`geometric_filtering` finds the
notch speeds of eqs. (28)-(29), and :func:`write_paper` writes the figures, tables and the
generated summary.md, then the side-by-side comparison with the paper's own numbers
(:mod:`railride.studies.paper_comparison`, from these tables and the search of
:mod:`railride.studies.paper_readings`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from railride.comfort.ride_index import INDICES, METHODS, PSD_DEGREE
from railride.files import make_dir, pyplot, save_figure, write_csv, write_text
from railride.studies import reference
from railride.studies.demo import mode_label
from railride_model.track import NORMALISATIONS, ore_b176_psd
from railride_model.vehicle import VehicleModel

#: (Wz method, reading of the track PSD) pairs of the tables: every method under both readings,
#: except paper-table5, whose a(f) already holds the paper's constants (eq. 47's 1/pi among them)
READINGS = tuple((m, n) for m in METHODS for n in NORMALISATIONS
                 if not (m == "paper-table5" and n == "paper"))
#: the readings drawn in Figs. 4-10; per-line is in the tables only (its curves follow the paper
#: form's, the same G^1.5 B^3 sum seen through 5 s records, and would add a third more figures)
FIGURE_READINGS = tuple((m, n) for m, n in READINGS if m != "per-line")
FIGURE_METHODS = tuple(dict.fromkeys(m for m, _ in FIGURE_READINGS))
POINTS = reference.POINT_NAMES
#: the paper's range of damping ratios, eq. (48) [-]
ZETA_LIMITS = (0.05, 0.4)
#: other bogie's contribution over the own one above which the two cancel to at least -20 dB
INTERFERENCE_RATIO = 0.9
#: a local minimum is put down to a filter zero within this distance of it [-]
MATCH_TOLERANCE = 0.05
DEFAULT_OUT = Path("artifacts") / "paper"
_LABELS = {"quality": "ride quality", "comfort": "ride comfort"}
_METHOD_LABELS = {"energy": "energy method", "per-line": "per-line method (5 s records)",
                  "paper": "paper's eq. (3)", "paper-table5": "eq. (3) as the paper evaluated it"}
_NORM_LABELS = {"one-sided": "one-sided PSD", "paper": "PSD of eq. (47)"}


@dataclass(frozen=True)
class StudyGrid:
    """What the study evaluates; the defaults are the paper's ranges, finely sampled.

    The damping grid reaches past 0.05-0.4 so that an optimum close to a limit still has a
    sample on each side for its parabola, and an optimum beyond it is recognised as such.
    """

    #: speeds of Wz against speed at the three points (Figs. 5-6); 1 km/h locates the minima [km/h]
    speeds_kmh: np.ndarray = field(default_factory=lambda: np.arange(20.0, 300.5, 1.0))
    #: speeds along the carbody (Fig. 4) and of the damping studies (Figs. 7-10, Tables 5-6) [km/h]
    map_speeds_kmh: np.ndarray = field(default_factory=lambda: np.arange(20.0, 300.5, 10.0))
    #: damping ratios of eq. (48), uniform [-]
    zetas: np.ndarray = field(default_factory=lambda: np.round(np.arange(0.03, 0.425, 0.01), 3))
    #: number of abscissae along the carbody, front end to rear end [-]
    n_abscissae: int = 27
    #: speeds drawn as curves in Figs. 4(b) and 7-10 (must be among map_speeds_kmh) [km/h]
    curve_speeds_kmh: tuple = (50.0, 100.0, 150.0, 200.0, 250.0, 300.0)


@dataclass
class Study:
    """The computed study; Wz arrays are for the one-sided PSD (see :meth:`values`)."""

    grid: StudyGrid
    track_a: float
    model: VehicleModel
    abscissae_m: np.ndarray
    #: (index, method) -> Wz (speeds, points) [-]
    speed: dict
    #: (index, method) -> Wz (map speeds, abscissae) [-]
    along: dict
    #: (index, method) -> Wz (map speeds, points) of the Table 4 vehicle [-]
    nominal: dict
    #: (index, method) -> Wz (zetas, map speeds, points) [-]
    secondary: dict
    primary: dict
    elapsed_s: float

    def values(self, table: str, index: str, method: str, normalisation: str) -> np.ndarray:
        """Wz of one of the tables above under a PSD reading [-]."""
        return getattr(self, table)[index, method] * normalisation_factor(normalisation, method)


def normalisation_factor(normalisation: str, method: str = "energy") -> float:
    """Wz under a reading of the track PSD relative to the one-sided reading [-].

    Every Wz form is homogeneous in the acceleration PSD (degree
    :data:`~railride.comfort.ride_index.PSD_DEGREE`: 0.15, and 0.3 for paper-table5), and the
    reading scales the track PSD by a constant.
    """
    ratio = ore_b176_psd(1.0, 1.0, normalisation) / ore_b176_psd(1.0, 1.0, "one-sided")
    return float(ratio) ** PSD_DEGREE[method]


def compute_study(track_a_m_rad: float, grid: StudyGrid | None = None) -> Study:
    """Evaluate every Wz of the study through :func:`railride.studies.reference.wz_study`.

    Parameters
    ----------
    track_a_m_rad
        ORE B176 coefficient A [m rad].
    grid
        What to evaluate (the paper's ranges by default).
    """
    grid = grid or StudyGrid()
    started = time.perf_counter()
    nominal = reference.damping_cases(None, None)[0].model
    abscissae = np.linspace(0.0, nominal.params.carbody_length, grid.n_abscissae)
    map_speeds = np.asarray(grid.map_speeds_kmh) / 3.6

    def study(models, speeds_m_s, points):
        return reference.wz_study(models, speeds_m_s, points, track_a_m_rad, INDICES, METHODS)

    def first(values):
        return {key: v[0] for key, v in values.items()}

    zetas = [float(z) for z in grid.zetas]
    secondary = [c.model for c in reference.damping_cases(zetas, None)]
    primary = [c.model for c in reference.damping_cases(None, zetas)]
    result = Study(
        grid=grid, track_a=track_a_m_rad, model=nominal, abscissae_m=abscissae,
        speed=first(study([nominal], np.asarray(grid.speeds_kmh) / 3.6, POINTS)),
        along=first(study([nominal], map_speeds, list(abscissae))),
        nominal=first(study([nominal], map_speeds, POINTS)),
        secondary=study(secondary, map_speeds, POINTS),
        primary=study(primary, map_speeds, POINTS),
        elapsed_s=0.0)
    result.elapsed_s = time.perf_counter() - started
    return result


# ----------------------------------------------------------------------------- minima

def grid_minimum(x, y, axis: int = 0):
    """Minimum of samples ``y(x)`` on a uniform grid, refined by a parabola.

    The parabola goes through the lowest sample and its two neighbours; when the lowest sample
    is an end of the grid, that sample is returned (the minimum lies at or beyond it).

    Returns ``(x_min, y_min, at_end)`` with ``axis`` removed.
    """
    x = np.asarray(x, dtype=float)
    h = x[1] - x[0]
    if not np.allclose(np.diff(x), h, rtol=1e-6, atol=0.0):
        raise ValueError("grid_minimum needs a uniform grid")
    y = np.moveaxis(np.asarray(y, dtype=float), axis, 0)
    i = np.argmin(y, axis=0)
    inner = np.clip(i, 1, x.size - 2)

    def at(k):
        return np.take_along_axis(y, k[None], axis=0)[0]

    y0, y1, y2 = at(inner - 1), at(inner), at(inner + 1)
    curvature = y0 - 2.0 * y1 + y2
    at_end = (i == 0) | (i == x.size - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_min = np.where(at_end, x[i], x[inner] + 0.5 * h * (y0 - y2) / curvature)
        y_min = np.where(at_end, at(i), y1 - (y0 - y2) ** 2 / (8.0 * curvature))
    return x_min, y_min, at_end


def local_minima(x, y):
    """Interior local minima of samples ``y(x)`` on a uniform grid, each refined by its parabola.

    Returns arrays ``(x_min, y_min)``, in increasing x.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    h = x[1] - x[0]
    i = np.flatnonzero((y[1:-1] < y[:-2]) & (y[1:-1] <= y[2:])) + 1
    y0, y1, y2 = y[i - 1], y[i], y[i + 1]
    curvature = y0 - 2.0 * y1 + y2
    return x[i] + 0.5 * h * (y0 - y2) / curvature, y1 - (y0 - y2) ** 2 / (8.0 * curvature)


def optimum_label(zeta: float, limits=ZETA_LIMITS) -> str:
    """The optimal damping ratio as the paper reports it: a number, or beyond a limit [-]."""
    lo, hi = limits
    if zeta >= hi:
        return f"> {hi:g}"
    if zeta <= lo:
        return f"< {lo:g}"
    return f"{zeta:.3f}"


def _at(x, y, value):
    """y(x) at one x by linear interpolation along axis 0 of y."""
    k = int(np.clip(np.searchsorted(x, value) - 1, 0, len(x) - 2))
    w = (value - x[k]) / (x[k + 1] - x[k])
    return y[k] * (1.0 - w) + y[k + 1] * w


@dataclass(frozen=True)
class Optimum:
    """Damping ratio minimising Wz for each map speed and point, arrays (map speeds, points).

    ``zeta`` is the refined optimum (±inf beyond the grid) [-], ``labels`` as the paper reports
    it, ``wz`` Wz at the optimum or at the limit it lies beyond, ``wz_lower`` and ``wz_upper``
    Wz at the limits of :data:`ZETA_LIMITS` [-].
    """

    zeta: np.ndarray
    wz: np.ndarray
    labels: np.ndarray
    wz_lower: np.ndarray
    wz_upper: np.ndarray


def optimum(zetas, wz) -> Optimum:
    """Optimum of Wz (zetas, ...) within :data:`ZETA_LIMITS`; Wz at a limit when beyond it.

    An optimum at an end of the damping grid lies somewhere beyond it: its ``zeta`` is -inf or
    +inf.
    """
    zeta, wz_min, at_end = grid_minimum(zetas, wz)
    zeta = np.where(at_end, np.where(zeta >= zetas[-1], np.inf, -np.inf), zeta)
    lower, upper = _at(zetas, wz, ZETA_LIMITS[0]), _at(zetas, wz, ZETA_LIMITS[1])
    labels = np.vectorize(optimum_label, otypes=[object])(zeta)
    inside = (zeta > ZETA_LIMITS[0]) & (zeta < ZETA_LIMITS[1])
    wz_best = np.where(inside, wz_min, np.where(zeta >= ZETA_LIMITS[1], upper, lower))
    return Optimum(zeta, wz_best, labels, lower, upper)


# ----------------------------------------------------------------------------- geometric filter

@dataclass(frozen=True)
class GeometricFiltering:
    """Speeds at which eqs. (28)-(29) remove the carbody's resonances from the excitation [km/h]."""

    f_bounce_hz: float
    f_pitch_hz: float
    #: (n, V) for the zeros of cos(2 pi f_b a_c / V), n = 0, 1, ...: V = 4 a_c f_b / (2n + 1)
    bounce_notches_kmh: tuple
    #: (n, V) for the zeros of sin(2 pi f_p a_c / V), n = 1, 2, ...: V = 2 a_c f_p / n
    pitch_notches_kmh: tuple
    #: (n, V) for the zeros of cos(2 pi f_b a_b / V): V = 4 a_b f_b / (2n + 1)
    bogie_notches_kmh: tuple
    #: band where the other bogie's contribution above a bogie is >= INTERFERENCE_RATIO of the own [Hz]
    band_hz: tuple
    #: phase of other / own over the band [rad]
    phase_rad: tuple
    #: point -> ((m, V_lo, V_hi), ...): where the two bogies' contributions cancel over the band
    cancellation_kmh: dict


def carbody_frequencies(model: VehicleModel) -> tuple[float, float]:
    """Undamped carbody bounce and pitch frequencies [Hz]."""
    f, shapes = model.natural_frequencies()
    labels = [mode_label(shapes[:, i], model.M.diagonal()) for i in range(f.size)]
    return float(f[labels.index("carbody bounce")]), float(f[labels.index("carbody pitch")])


def _in_range(orders, speeds_m_s, speed_range_kmh):
    """((order, speed [km/h]), ...) of the speeds within the range [km/h]."""
    lo, hi = speed_range_kmh
    return tuple((int(n), float(3.6 * v)) for n, v in zip(orders, speeds_m_s) if lo <= 3.6 * v <= hi)


def geometric_filtering(model: VehicleModel, speed_range_kmh=(20.0, 300.0)) -> GeometricFiltering:
    """Filter zeros at the carbody modes and the two bogies' interference above the bogies.

    Above a bogie (:func:`railride.studies.reference.bogie_receptance`) the response is
    ``own (1 + r exp(-i theta))`` at the front and ``own (1 + r exp(+i theta))`` at the rear,
    with ``theta = omega 2 a_c / V`` and ``r = other / own = |r| exp(i psi)``; where |r| is near 1
    the two cancel for ``theta = (2m+1) pi + psi`` (front) and ``theta = (2m+1) pi - psi`` (rear).
    """
    a_c, a_b = model.params.a_c, model.params.a_b
    f_b, f_p = carbody_frequencies(model)
    n = np.arange(0, 40)
    f = np.arange(0.5, 3.0, 0.005)
    t = reference.bogie_receptance([model], ["front", "rear"], f)[0]
    own = {"front": t[0, :, 0], "rear": t[1, :, 1]}
    other = {"front": t[0, :, 1], "rear": t[1, :, 0]}
    ratio = other["rear"] / own["rear"]
    peak = int(np.argmax(np.abs(ratio)))
    strong = np.abs(ratio) >= INTERFERENCE_RATIO
    lo = peak - int(np.argmin(strong[peak::-1])) + 1 if not strong.all() else 0
    hi = peak + int(np.argmin(strong[peak:])) - 1 if not strong.all() else f.size - 1
    band = slice(lo, hi + 1)
    psi = np.angle(ratio[band])
    cancellation = {}
    for point, sign in (("front", 1.0), ("rear", -1.0)):
        ranges = []
        for m in range(12):
            theta = (2 * m + 1) * np.pi + sign * psi
            if np.any(theta <= 0):
                continue
            v = 3.6 * 2 * np.pi * f[band] * 2 * a_c / theta
            if v.max() >= speed_range_kmh[0] and v.min() <= speed_range_kmh[1]:
                ranges.append((m, float(v.min()), float(v.max())))
        cancellation[point] = tuple(ranges)
    return GeometricFiltering(
        f_bounce_hz=f_b, f_pitch_hz=f_p,
        bounce_notches_kmh=_in_range(n, 4 * a_c * f_b / (2 * n + 1), speed_range_kmh),
        pitch_notches_kmh=_in_range(n[1:], 2 * a_c * f_p / n[1:], speed_range_kmh),
        bogie_notches_kmh=_in_range(n, 4 * a_b * f_b / (2 * n + 1), speed_range_kmh),
        band_hz=(float(f[lo]), float(f[hi])), phase_rad=(float(psi.max()), float(psi.min())),
        cancellation_kmh=cancellation)


def filter_gains(model: VehicleModel, speeds_kmh, f_hz):
    """|H+| / 4 and |H-| / 4 of eqs. (28)-(29) at a frequency against speed [-]."""
    a_c, a_b = model.params.a_c, model.params.a_b
    w_over_v = 2 * np.pi * f_hz / (np.asarray(speeds_kmh) / 3.6)
    bogie = np.cos(w_over_v * a_b)
    return np.abs(np.cos(w_over_v * a_c) * bogie), np.abs(np.sin(w_over_v * a_c) * bogie)


def explain_minimum(speed_kmh: float, point: str, filtering: GeometricFiltering):
    """The nearest filter zero of a local minimum: (description, predicted speed, deviation) [km/h]."""
    candidates = [(f"bounce notch n={n}", v) for n, v in filtering.bounce_notches_kmh]
    candidates += [(f"bogie-wheelbase notch n={n}", v) for n, v in filtering.bogie_notches_kmh]
    if point != "centre":
        candidates += [(f"pitch notch n={n}", v) for n, v in filtering.pitch_notches_kmh]
        for m, v_lo, v_hi in filtering.cancellation_kmh[point]:
            v = min(max(speed_kmh, v_lo), v_hi)
            candidates.append((f"{point} bogie cancellation m={m} ({v_lo:.0f}-{v_hi:.0f} km/h)", v))
    name, v = min(candidates, key=lambda c: abs(c[1] - speed_kmh))
    return name, v, speed_kmh / v - 1.0


# ----------------------------------------------------------------------------- tables

def _tables(study: Study, filtering: GeometricFiltering):
    import pandas as pd

    g = study.grid
    rows = {"speed": [], "along": [], "secondary": [], "primary": [], "table5": [],
            "table6": [], "minima": []}
    for index in INDICES:
        for method, norm in READINGS:
            key = {"index": index, "method": method, "normalisation": norm}
            speed = study.values("speed", index, method, norm)
            for p, point in enumerate(POINTS):
                rows["speed"].append(pd.DataFrame({**key, "point": point,
                                                   "speed_kmh": g.speeds_kmh,
                                                   "wz": speed[:, p]}))
                for v, w in zip(*local_minima(g.speeds_kmh, speed[:, p])):
                    name, predicted, deviation = explain_minimum(v, point, filtering)
                    rows["minima"].append({**key, "point": point, "speed_kmh": v, "wz": w,
                                           "nearest_filter_zero": name,
                                           "predicted_speed_kmh": predicted,
                                           "deviation": deviation})
            along = study.values("along", index, method, norm)
            xs, vs = np.meshgrid(study.abscissae_m, g.map_speeds_kmh)
            rows["along"].append(pd.DataFrame({**key, "speed_kmh": vs.ravel(),
                                               "x_from_front_m": xs.ravel(),
                                               "wz": along.ravel()}))
            nominal = study.values("nominal", index, method, norm)
            for table, part in (("secondary", "table5"), ("primary", "table6")):
                wz = study.values(table, index, method, norm)
                zz, vv, pp = np.meshgrid(g.zetas, g.map_speeds_kmh, POINTS, indexing="ij")
                inside = (zz >= ZETA_LIMITS[0] - 1e-9) & (zz <= ZETA_LIMITS[1] + 1e-9)
                rows[table].append(pd.DataFrame({**key, f"zeta_{table}": zz[inside],
                                                 "speed_kmh": vv[inside],
                                                 "point": pp[inside], "wz": wz[inside]}))
                best = optimum(g.zetas, wz)
                for s, speed_kmh in enumerate(g.map_speeds_kmh):
                    for p, point in enumerate(POINTS):
                        rows[part].append({
                            **key, "speed_kmh": speed_kmh, "point": point,
                            f"zeta_{table}_optimal": best.labels[s, p],
                            "zeta_refined": best.zeta[s, p],
                            "wz_optimal": best.wz[s, p],
                            f"wz_zeta_{ZETA_LIMITS[0]:g}": best.wz_lower[s, p],
                            f"wz_zeta_{ZETA_LIMITS[1]:g}": best.wz_upper[s, p],
                            "wz_table4": nominal[s, p],
                            "change_lower_to_upper": best.wz_upper[s, p] / best.wz_lower[s, p] - 1})
    frames = {k: pd.concat(v, ignore_index=True) for k, v in rows.items()
              if k in ("speed", "along", "secondary", "primary")}
    frames.update({k: pd.DataFrame(rows[k]) for k in ("table5", "table6", "minima")})
    return frames


TABLE_FILES = {
    "speed": "wz_vs_speed.csv",
    "along": "wz_along_carbody.csv",
    "secondary": "wz_vs_zeta_secondary.csv",
    "primary": "wz_vs_zeta_primary.csv",
    "table5": "table5_optimal_zeta_secondary.csv",
    "table6": "table6_optimal_zeta_primary.csv",
    "minima": "local_minima_vs_speed.csv",
}


def write_tables(study: Study, filtering: GeometricFiltering, out: Path) -> list[Path]:
    """The CSV tables, long format: one row per value, with index, method and normalisation."""
    paths = []
    for key, frame in _tables(study, filtering).items():
        paths.append(write_csv(frame, out / TABLE_FILES[key]))
    return paths


# ----------------------------------------------------------------------------- figures

def _title(index: str, method: str, norm: str) -> str:
    return f"{_LABELS[index]}, {_METHOD_LABELS[method]}, {_NORM_LABELS[norm]}"


def _suffix(index: str, method: str, norm: str) -> str:
    return f"{index}_{method}_{norm}"


def _three_panels(plt, title: str):
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), sharey=True, constrained_layout=True)
    fig.suptitle(title)
    names = {"centre": "(a) carbody centre", "front": "(b) above the front bogie",
             "rear": "(c) above the rear bogie"}
    for ax, point in zip(axes, POINTS):
        ax.set_title(names[point])
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("Wz [-]")
    return fig, axes


def _curve_rows(grid: StudyGrid):
    speeds = list(np.asarray(grid.map_speeds_kmh))
    return [(v, speeds.index(v)) for v in grid.curve_speeds_kmh if v in speeds]


def figure_names() -> list[str]:
    """The names of the figures :func:`write_figures` writes, for the checks before a run."""
    names = []
    for index in INDICES:
        for method, norm in FIGURE_READINGS:
            suffix = _suffix(index, method, norm)
            names += [f"fig4_wz_along_carbody_{suffix}.png",
                      f"{'fig5' if index == 'quality' else 'fig6'}_wz_vs_speed_{suffix}.png"]
            names += [f"fig{number if index == 'quality' else number + 1}_wz_vs_zeta_{table}_"
                      f"{suffix}.png" for table, number in (("secondary", 7), ("primary", 9))]
    names += [f"{name}_optimal_zeta_{table}_{method}.png"
              for table, name in (("secondary", "table5"), ("primary", "table6"))
              for method in FIGURE_METHODS]
    return names + ["fig_geometric_filtering.png"]


def write_figures(study: Study, filtering: GeometricFiltering, out: Path) -> list[Path]:
    """Figs. 4-10 for each index and figure reading, and the optimum and filter figures."""
    plt = pyplot()
    g, model = study.grid, study.model
    paths = []

    def save(fig, name):
        path = out / name
        try:
            save_figure(fig, path, dpi=100)
        finally:
            plt.close(fig)
        paths.append(path)

    pivots = {"front bogie": model.point_front, "centre": model.point_centre,
              "rear bogie": model.point_rear}
    for index in INDICES:
        for method, norm in FIGURE_READINGS:
            title, suffix = _title(index, method, norm), _suffix(index, method, norm)
            along = study.values("along", index, method, norm)
            fig, (ax_map, ax_lines) = plt.subplots(1, 2, figsize=(14, 4.8),
                                                   constrained_layout=True)
            fig.suptitle(f"Wz along the carbody: {title}")
            mesh = ax_map.pcolormesh(study.abscissae_m, g.map_speeds_kmh, along,
                                     shading="gouraud", cmap="viridis")
            ax_map.contour(study.abscissae_m, g.map_speeds_kmh, along, colors="white",
                           linewidths=0.5, levels=10)
            fig.colorbar(mesh, ax=ax_map, label="Wz [-]")
            ax_map.set(xlabel="distance from the front end x [m]", ylabel="speed V [km/h]",
                       title="(a) Wz over position and speed")
            for v, s in _curve_rows(g):
                ax_lines.plot(study.abscissae_m, along[s], label=f"{v:g} km/h")
            for name, x in pivots.items():
                for ax in (ax_map, ax_lines):
                    ax.axvline(x, color="0.5", linestyle=":", linewidth=1)
                ax_lines.annotate(name, (x, 0.02), xycoords=("data", "axes fraction"),
                                  rotation=90, ha="right", va="bottom", fontsize="small",
                                  color="0.4")
            ax_lines.set(xlabel="distance from the front end x [m]", ylabel="Wz [-]",
                         title="(b) Wz along the carbody at several speeds")
            ax_lines.grid(True, alpha=0.3)
            ax_lines.legend(fontsize="small", ncol=2)
            save(fig, f"fig4_wz_along_carbody_{suffix}.png")

            speed = study.values("speed", index, method, norm)
            fig, axes = _three_panels(plt, f"Wz against speed: {title}")
            for ax, (p, point) in zip(axes, enumerate(POINTS)):
                ax.plot(g.speeds_kmh, speed[:, p], color="C0")
                for v, w in zip(*local_minima(g.speeds_kmh, speed[:, p])):
                    ax.plot(v, w, "o", color="C3")
                    ax.annotate(f"{v:.0f}", (v, w), textcoords="offset points",
                                xytext=(0, -14), ha="center", fontsize="small", color="C3")
                ax.set_xlabel("speed V [km/h]")
            axes[-1].plot([], [], "o", color="C3", label="local minimum [km/h]")
            axes[-1].legend(loc="lower right", fontsize="small")
            save(fig, f"{'fig5' if index == 'quality' else 'fig6'}_wz_vs_speed_{suffix}.png")

            for table, number, symbol, nominal_zeta in (
                    ("secondary", 7, r"$\zeta_{zc}$", model.params.zeta_secondary),
                    ("primary", 9, r"$\zeta_{zb}$", model.params.zeta_primary)):
                wz = study.values(table, index, method, norm)
                best = optimum(g.zetas, wz)
                inside = (g.zetas >= ZETA_LIMITS[0] - 1e-9) & (g.zetas <= ZETA_LIMITS[1] + 1e-9)
                fig, axes = _three_panels(plt, f"Wz against the {table} damping ratio: {title}")
                for ax, (p, point) in zip(axes, enumerate(POINTS)):
                    for v, s in _curve_rows(g):
                        line, = ax.plot(g.zetas[inside], wz[inside, s, p], label=f"{v:g} km/h")
                        if ZETA_LIMITS[0] < best.zeta[s, p] < ZETA_LIMITS[1]:
                            ax.plot(best.zeta[s, p], best.wz[s, p], "o", color=line.get_color())
                    ax.axvline(nominal_zeta, color="0.5", linestyle=":", linewidth=1)
                    ax.set_xlabel(f"{table} damping ratio {symbol} [-]")
                axes[0].plot([], [], "ko", label="minimum")
                axes[0].plot([], [], ":", color="0.5", label=f"Table 4 ({nominal_zeta:.3f})")
                axes[0].legend(fontsize="small", ncol=2)
                fig_number = number if index == "quality" else number + 1
                save(fig, f"fig{fig_number}_wz_vs_zeta_{table}_{suffix}.png")

    for table, name in (("secondary", "table5"), ("primary", "table6")):
        for method in FIGURE_METHODS:
            fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True, constrained_layout=True)
            fig.suptitle(f"damping ratio of the {table} suspension minimising Wz, "
                         f"{_METHOD_LABELS[method]} (either PSD reading)")
            for ax, index in zip(axes, INDICES):
                best = optimum(g.zetas, getattr(study, table)[index, method])
                for p, point in enumerate(POINTS):
                    z = best.zeta[:, p]
                    inside = (z > ZETA_LIMITS[0]) & (z < ZETA_LIMITS[1])
                    line, = ax.plot(g.map_speeds_kmh, np.where(inside, z, np.nan), "o-",
                                    label=point, markersize=4)
                    beyond = z >= ZETA_LIMITS[1]
                    ax.plot(g.map_speeds_kmh[beyond], np.full(beyond.sum(), ZETA_LIMITS[1]), "^",
                            color=line.get_color(), markersize=6)
                ax.axhline(ZETA_LIMITS[1], color="0.5", linestyle=":", linewidth=1)
                ax.set(xlabel="speed V [km/h]", title=_LABELS[index], ylim=(0, ZETA_LIMITS[1] + 0.03))
                ax.grid(True, alpha=0.3)
            axes[0].set_ylabel("optimal damping ratio [-]")
            axes[0].plot([], [], "k^", label=f"> {ZETA_LIMITS[1]:g}")
            axes[0].legend(fontsize="small")
            save(fig, f"{name}_optimal_zeta_{table}_{method}.png")

    save(_filter_figure(plt, study, filtering), "fig_geometric_filtering.png")
    return paths


def _filter_figure(plt, study: Study, filtering: GeometricFiltering):
    g, model = study.grid, study.model
    speeds = np.asarray(g.speeds_kmh)
    h_plus, _ = filter_gains(model, speeds, filtering.f_bounce_hz)
    _, h_minus = filter_gains(model, speeds, filtering.f_pitch_hz)
    fig, (ax_f, ax_w) = plt.subplots(2, 1, figsize=(11, 8), sharex=True, constrained_layout=True)
    ax_f.plot(speeds, h_plus, label=f"|H+| / 4 at the bounce frequency {filtering.f_bounce_hz:.2f} Hz")
    ax_f.plot(speeds, h_minus, label=f"|H-| / 4 at the pitch frequency {filtering.f_pitch_hz:.2f} Hz")
    for m, lo, hi in filtering.cancellation_kmh["rear"]:
        ax_f.axvspan(lo, hi, color="C3", alpha=0.15)
    ax_f.axvspan(np.nan, np.nan, color="C3", alpha=0.15,
                 label=f"rear: bogies cancel over {filtering.band_hz[0]:.2f}-"
                       f"{filtering.band_hz[1]:.2f} Hz")
    ax_f.set(ylabel="filter gain [-]", title="geometric filtering of eqs. (28)-(29)")
    ax_f.legend(fontsize="small", loc="upper right")
    ax_f.grid(True, alpha=0.3)
    wz = study.speed["quality", "energy"]
    for p, point in enumerate(POINTS):
        line, = ax_w.plot(speeds, wz[:, p], label=point)
        for v, w in zip(*local_minima(speeds, wz[:, p])):
            ax_w.plot(v, w, "o", color=line.get_color())
            for ax in (ax_f, ax_w):
                ax.axvline(v, color=line.get_color(), linestyle=":", linewidth=0.8)
    ax_w.set(xlabel="speed V [km/h]", ylabel="Wz [-]",
             title="ride quality, energy method, one-sided PSD; dotted: local minima")
    ax_w.legend(fontsize="small")
    ax_w.grid(True, alpha=0.3)
    return fig


# ----------------------------------------------------------------------------- summary

def _fmt_speeds(values) -> str:
    return ", ".join(f"{v:.0f}" for v in values) if len(values) else "none"


def _fmt_notches(notches) -> str:
    return ", ".join(f"{v:.1f} (n = {n})" for n, v in notches) if notches else "none in the range"


def _md_table(headers, rows) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def summary_text(study: Study, filtering: GeometricFiltering, files: list[Path]) -> str:
    """The markdown summary, every number taken from the study."""
    g, model, p = study.grid, study.model, study.model.params
    speeds = np.asarray(g.speeds_kmh)
    factor = normalisation_factor("paper")
    factor_table5 = normalisation_factor("paper", "paper-table5")
    quality = study.speed["quality", "energy"]
    comfort = study.speed["comfort", "energy"]
    centre_lowest = np.mean((quality[:, 0] <= quality[:, 1]) & (quality[:, 0] <= quality[:, 2]))
    asym = np.abs(quality[:, 1] / quality[:, 2] - 1)
    worst = int(np.argmax(asym))
    along = study.along["quality", "energy"]
    ends_highest = np.mean(np.argmax(along, axis=1) % (along.shape[1] - 1) == 0)
    out = [
        "# Wz against speed and suspension damping: the paper's Figures 4-10 and Tables 5-6",
        "",
        f"Generated by `railride paper` from the frequency-domain reference (eq. 46 with the FMU's "
        f"vehicle matrices): track A = {study.track_a:g} m.rad, the Table 4 vehicle (secondary "
        f"damping ratio ζ_zc = {p.zeta_secondary:.3f}, primary ζ_zb = {p.zeta_primary:.3f}), "
        f"carbody bounce at {filtering.f_bounce_hz:.3f} Hz and pitch at "
        f"{filtering.f_pitch_hz:.3f} Hz, 2a_c = {2 * p.a_c:g} m, 2a_b = {2 * p.a_b:g} m.",
        "",
        "Four Wz methods: energy `(2∫B²G1 df)^0.15`; per-line (5 s records, the expectation of "
        "`(Σ (A_k B_k)³)^(1/10)`); the paper's eq. (3) read literally, `a(f) = sqrt(G1/2)`; and "
        "eq. (3) as the paper evaluated it (`paper-table5`, `a(f) = G1/(2π²)`, which reproduces "
        "its Table 5 for ride quality: comparison.md). Two readings of the track PSD: one-sided "
        "per rad/m, and the paper's eq. (47), variance smaller by π; paper-table5 holds the "
        "paper's constants itself and is given for the one-sided reading only. The reading only "
        "scales: every Wz form is homogeneous in the PSD (degree 0.15; 0.3 for paper-table5), so "
        f"the eq. (47) reading multiplies every Wz by π^-0.15 = {factor:.4f} (π^-0.3 = "
        f"{factor_table5:.4f} for paper-table5) and moves no minimum and no optimum. Speeds and "
        "damping ratios below hold for both readings; Wz values are quoted for the one-sided "
        "reading. The paper's own Table 5 and minima are compared entry by entry in "
        "comparison.md.",
        "",
        "## Wz along the carbody and at the three points (Figs. 4-6)",
        "",
        f"- Wz is lowest at the centre at {100 * centre_lowest:.0f} % of the speeds from "
        f"{speeds[0]:.0f} to {speeds[-1]:.0f} km/h (ride quality, energy), and along the carbody "
        f"(Fig. 4) it is highest at an end at {100 * ends_highest:.0f} % of the speeds.",
        f"- At {speeds[-1]:.0f} km/h: ride quality {quality[-1, 0]:.2f} at the centre, "
        f"{quality[-1, 1]:.2f} above the front bogie, {quality[-1, 2]:.2f} above the rear bogie; "
        f"ride comfort {comfort[-1, 0]:.2f}, {comfort[-1, 1]:.2f}, {comfort[-1, 2]:.2f}.",
        f"- Front and rear differ by up to {100 * asym[worst]:.1f} % (at {speeds[worst]:.0f} "
        f"km/h): the asymmetry of the paper's Figs. 5(b)-(c), explained below.",
        "- Wz grows with speed, but not uniformly: local minima against speed at [km/h]",
        "",
    ]
    rows = []
    for point_i, point in enumerate(POINTS):
        row = [point]
        for index in INDICES:
            for method in METHODS:
                v, _ = local_minima(speeds, study.speed[index, method][:, point_i])
                row.append(_fmt_speeds(v))
        rows.append(row)
    out += [_md_table(["point"] + [f"{i}, {m}" for i in INDICES for m in METHODS], rows), ""]

    h_plus, _ = filter_gains(model, np.asarray(g.map_speeds_kmh), filtering.f_bounce_hz)
    cancel = filtering.cancellation_kmh
    out += [
        "## Why: the geometric filtering of eqs. (28)-(29)",
        "",
        "The four axles meet the same irregularity at ±a_c ± a_b from the carbody centre, so the "
        "symmetric (bounce) and antisymmetric (pitch) excitations are the track filtered by "
        "`H+ = 4 cos(ω a_c/V) cos(ω a_b/V)` and `H- = 4 i sin(ω a_c/V) cos(ω a_b/V)`. "
        "The carbody centre moves with the bounce only: its excitation at the bounce frequency "
        f"vanishes where `cos(2π f_b a_c/V) = 0`, V = 4 a_c f_b/(2n+1) = "
        f"{_fmt_notches(filtering.bounce_notches_kmh)} km/h, and where `cos(2π f_b a_b/V) = 0`, "
        f"V = 4 a_b f_b/(2n+1) = {_fmt_notches(filtering.bogie_notches_kmh)} km/h. The pitch "
        f"excitation at the pitch frequency vanishes where `sin(2π f_p a_c/V) = 0`, "
        f"V = 2 a_c f_p/n = {_fmt_notches(filtering.pitch_notches_kmh)} km/h. "
        "Each local minimum (ride quality and comfort, energy method) against its nearest filter zero:",
        "",
    ]
    rows, explained = [], set()
    for index in INDICES:
        for point_i, point in enumerate(POINTS):
            for v, w in zip(*local_minima(speeds, study.speed[index, "energy"][:, point_i])):
                name, predicted, deviation = explain_minimum(v, point, filtering)
                explained.add((point, name))
                verdict = "yes" if abs(deviation) <= MATCH_TOLERANCE else "no"
                rows.append([index, point, f"{v:.1f}", f"{w:.3f}", name, f"{predicted:.1f}",
                             f"{100 * deviation:+.1f} %", verdict])
    out += [_md_table(["index", "point", "minimum [km/h]", "Wz", "nearest filter zero",
                       "predicted [km/h]", "deviation", f"within {100 * MATCH_TOLERANCE:.0f} %"],
                      rows), ""]
    unmatched = [(n, v) for n, v in filtering.bounce_notches_kmh
                 if ("centre", f"bounce notch n={n}") not in explained]
    out += [
        f"Bounce notches with no local minimum at the centre: {_fmt_notches(unmatched)} km/h "
        "(there the rise of the track excitation with speed outweighs the notch: a shoulder, no "
        "minimum)." if unmatched else "Every bounce notch in the range gives a local minimum at "
        "the centre.",
        "",
        "Above a bogie, bounce and pitch add (eq. 38). Per bogie "
        "(`railride.studies.reference.bogie_receptance`) the point sees its own bogie's excitation and "
        "the other bogie's, which the irregularity reaches 2a_c/V later (rear point) or earlier "
        "(front point): the response is `own (1 + r e^(∓iθ))`, θ = ω 2a_c/V, r = other/own = "
        f"|r| e^(iψ). Between the two carbody frequencies, {filtering.band_hz[0]:.2f}-"
        f"{filtering.band_hz[1]:.2f} Hz, |r| ≥ {INTERFERENCE_RATIO:g}, and ψ runs from "
        f"{filtering.phase_rad[0]:+.2f} to {filtering.phase_rad[1]:+.2f} rad across that band. "
        "The two bogies cancel where θ = (2m+1)π − ψ above the rear bogie, i.e. at "
        + "; ".join(f"{lo:.0f}-{hi:.0f} km/h (m = {m})" for m, lo, hi in cancel["rear"])
        + ", and where θ = (2m+1)π + ψ above the front bogie, at "
        + "; ".join(f"{lo:.0f}-{hi:.0f} km/h (m = {m})" for m, lo, hi in cancel["front"])
        + ". Where the cancellation speed stays put across the band, the whole band between the "
        "bounce and pitch frequencies is cancelled at one speed and Wz has a minimum; where it "
        "sweeps a wide range of speeds, the cancellation is smeared out. The sign of ψ, which "
        "the direction of travel sets, is what makes the front and rear differ.",
        "",
    ]

    out += ["## Optimal damping ratios (Figs. 7-10, Tables 5-6)", ""]
    summary_speeds = [v for v in (20, 50, 100, 150, 200, 250, 300) if v in list(g.map_speeds_kmh)]
    s_idx = [list(g.map_speeds_kmh).index(v) for v in summary_speeds]
    for table, number in (("secondary", 5), ("primary", 6)):
        for method in METHODS:
            rows = []
            for s, v in zip(s_idx, summary_speeds):
                row = [f"{v:g}"]
                for index in INDICES:
                    best = optimum(g.zetas, getattr(study, table)[index, method])
                    row += [best.labels[s, p] for p in range(len(POINTS))]
                rows.append(row)
            out += [f"Table {number}, {table} suspension, {_METHOD_LABELS[method]}: damping "
                    f"ratio minimising Wz (full speed grid in table{number}_optimal_zeta_"
                    f"{table}.csv)", "",
                    _md_table(["V [km/h]"] + [f"{i} {pt}" for i in INDICES for pt in POINTS], rows),
                    ""]
    lowest = []
    for index in INDICES:
        best = optimum(g.zetas, study.secondary[index, "energy"])
        for k, point in enumerate(POINTS):
            s = int(np.argmin(best.zeta[:, k]))
            name, _, _ = explain_minimum(g.map_speeds_kmh[s], point, filtering)
            lowest.append(f"{index} {point} {best.labels[s, k]} at {g.map_speeds_kmh[s]:.0f} "
                          f"km/h ({name})")
    best = optimum(g.zetas, study.secondary["quality", "energy"])
    centre = best.zeta[:, 0]
    finite = centre < ZETA_LIMITS[1]
    low = int(np.argmin(centre))
    from scipy.stats import spearmanr

    rho = spearmanr(np.minimum(centre, ZETA_LIMITS[1]), h_plus).statistic
    beyond_gain = h_plus[~finite]
    rel = {}  # Wz at the upper limit over Wz at the lower one, minus 1: (index, speeds, points)
    for t in ("secondary", "primary"):
        limits = [optimum(g.zetas, getattr(study, t)[i, "energy"]) for i in INDICES]
        rel[t] = np.array([b.wz_upper / b.wz_lower - 1 for b in limits])
    primary_best = optimum(g.zetas, study.primary["quality", "energy"])
    primary_beyond = np.mean(primary_best.zeta >= ZETA_LIMITS[1])
    monotone = np.mean(np.all(np.diff(study.primary["quality", "energy"], axis=0) <= 0, axis=0))
    out += [
        f"- Secondary damping: the optimum depends on speed and point (ride quality, energy "
        f"method, centre: from {centre[low]:.3f} at {g.map_speeds_kmh[low]:.0f} km/h to beyond "
        f"{ZETA_LIMITS[1]:g} at {_fmt_speeds(g.map_speeds_kmh[~finite])} km/h). It follows the "
        f"bounce filter: the lowest optimum sits at a bounce notch (|H+|/4 = "
        f"{h_plus[low]:.2f} at f_b there), the optimum lies beyond {ZETA_LIMITS[1]:g} where the "
        f"filter passes the resonance (|H+|/4 from {beyond_gain.min():.2f} to "
        f"{beyond_gain.max():.2f} at those speeds), and the rank correlation of optimum and "
        f"|H+(f_b)|/4 over the {len(h_plus)} speeds is {rho:.2f}. Damping lowers the resonant "
        "peak but its force, proportional to the relative velocity, passes more of the track "
        "above √2 f_b to the carbody: where the filter keeps the resonance from being excited, "
        "only the second effect remains and the optimum drops. The lowest optimum of each "
        "point (energy method) and the filter zero nearest to its speed: "
        + "; ".join(lowest) + ".",
        f"- From ζ_zc = {ZETA_LIMITS[0]:g} to {ZETA_LIMITS[1]:g}, Wz changes by "
        f"{100 * rel['secondary'].min():+.0f} % to {100 * rel['secondary'].max():+.0f} % "
        f"(energy method, both indices, all speeds and points); from ζ_zb = {ZETA_LIMITS[0]:g} "
        f"to {ZETA_LIMITS[1]:g} by {100 * rel['primary'].min():+.1f} % to "
        f"{100 * rel['primary'].max():+.1f} %, at {speeds[-1]:.0f} km/h by "
        + ", ".join(f"{100 * rel['primary'][0, -1, k]:+.1f} % ({pt})" for k, pt in enumerate(POINTS))
        + " for ride quality. The primary damper acts through the bogie mass, whose inertia "
        "stands between the two suspension levels, on the bogie modes at "
        f"{_bogie_frequencies(model)} Hz, where the secondary suspension already isolates the "
        f"carbody. Wz falls monotonically with ζ_zb for {100 * monotone:.0f} % of the speed-point "
        f"pairs (ride quality, energy), and the optimum lies beyond {ZETA_LIMITS[1]:g} for "
        f"{100 * primary_beyond:.0f} % of them.",
        "",
        "## Files",
        "",
        "Figures `fig<N>_<what>_<index>_<method>_<normalisation>.png` for "
        + ", ".join(f"{m}/{n}" for m, n in FIGURE_READINGS)
        + " (method/normalisation); tables in long format, one row per value, for "
        + ", ".join(f"{m}/{n}" for m, n in READINGS) + ":",
        "",
    ]
    out += [f"- `{f.name}`" for f in files if f.suffix == ".csv"]
    out += ["", "In the table5/table6 files, `zeta_*_optimal` is the optimum as reported "
            f"(\"> {ZETA_LIMITS[1]:g}\" when the minimum lies at or beyond the limit), "
            "`zeta_refined` the vertex of the parabola through the lowest sample of the "
            f"{g.zetas[1] - g.zetas[0]:g}-step damping grid and its neighbours (inf beyond the "
            f"grid's {g.zetas[-1]:g}), `wz_optimal` Wz there or at the limit it lies beyond, then "
            "Wz at both limits and at the Table 4 damping, and the relative change from the lower "
            "to the upper limit.", ""]
    out += ["- " + ", ".join(f"`{f.name}`" for f in files if f.suffix == ".png"), ""]
    return "\n".join(out)


def _bogie_frequencies(model: VehicleModel) -> str:
    f, shapes = model.natural_frequencies()
    labels = [mode_label(shapes[:, i], model.M.diagonal()) for i in range(f.size)]
    bogie = sorted({round(float(v), 1) for v, label in zip(f, labels) if label.startswith("bogie")})
    return f"{bogie[0]:g}-{bogie[-1]:g}"


# ----------------------------------------------------------------------------- command


def write_paper(out: Path, track_a_m_rad: float, grid: StudyGrid | None = None,
                compare: bool | None = None):
    """Compute the study and write every figure, table and the summary into ``out``.

    With ``compare`` (default: when the track is the paper's good track, which its Table 5 is
    for) the search for the paper's reading runs too and comparison.md is written from the
    tables (:mod:`railride.studies.paper_readings`, :mod:`railride.studies.paper_comparison`).
    """
    from railride_model.track import TRACK_QUALITY_A

    if compare is None:
        compare = track_a_m_rad == TRACK_QUALITY_A["good"]
    study = compute_study(track_a_m_rad, grid)
    filtering = geometric_filtering(study.model, (study.grid.speeds_kmh[0], study.grid.speeds_kmh[-1]))
    make_dir(out, "--out")
    files = write_tables(study, filtering, out) + write_figures(study, filtering, out)
    files.append(write_text(out / "summary.md", summary_text(study, filtering, files)))
    if compare:
        from railride.studies import paper_comparison, paper_readings

        files += paper_readings.write_search(paper_readings.search(track_a_m_rad), out)
        files += paper_comparison.write_comparison(out)
    return study, files
