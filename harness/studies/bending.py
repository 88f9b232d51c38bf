"""The flexible carbody study: where the first vertical bending mode makes the ride worse.

:func:`compute_study` evaluates the frequency-domain reference (:mod:`railride.studies.reference`:
the FMU's matrices, the seven-degree-of-freedom carbody of :mod:`railride_model.vehicle`) for two
vehicles, the paper's Table 4 car and a lighter, longer one (:func:`vehicles`): Sperling's Wz
(ride quality and ride comfort, energy method) and EN 12299's N_MV of the vertical vibration
(:func:`railride.studies.reference.mean_comfort_vertical`, Wb) at the carbody centre and above
both bogies against the bending frequency (6-20 Hz and the rigid carbody) and speed (20-300
km/h); along the carbody for a few bending frequencies, and where the worst point lies; against
the bending damping ratio and the secondary dampers' series stiffness; and the acceleration
PSDs that show the bending peak. :func:`write_bending` writes PNG figures, CSV tables and a
``summary.md`` whose every statement is computed from the numbers.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from railride.comfort.ride_index import INDICES
from railride.files import make_dir, pyplot, save_figure, write_csv, write_text
from railride.studies import reference
from railride_model.parameters import VehicleParameters
from railride_model.track import TRACK_QUALITY_A
from railride_model.vehicle import VehicleModel, bending_shape_at

DEFAULT_OUT = Path("artifacts") / "bending"
POINTS = reference.POINT_NAMES
#: the bending frequencies of the maps [Hz]; 0 is the rigid carbody
BENDING_FREQUENCIES_HZ = np.concatenate([[0.0], np.arange(6.0, 20.001, 0.5)])
#: the bending frequencies of the summary's table, of the curves and of the profiles [Hz]
TABLE_FREQUENCIES_HZ = (0.0, 6.0, 8.0, 10.0, 12.0, 14.0, 20.0)
SPEEDS_KMH = np.arange(20.0, 300.001, 5.0)
#: speeds of the table, the profiles and the PSDs [km/h]
TABLE_SPEEDS_KMH = (160.0, 250.0)
#: abscissae along the carbody, as fractions of its length [-]
ALONG_FRACTIONS = np.linspace(0.0, 1.0, 41)
#: the bending damping ratios compared, and the bending frequencies they are compared at [-], [Hz]
DAMPING_RATIOS = (0.005, 0.01, 0.02, 0.03, 0.05, 0.1)
DAMPING_FREQUENCIES_HZ = (8.0, 12.0)
#: the secondary dampers' series stiffnesses compared, 0 = Kelvin-Voigt [N/m], and the carbodies
SERIES_STIFFNESSES_N_M = (0.0, 5e7, 2e7, 1e7, 5e6, 2e6, 1e6)
SERIES_FREQUENCIES_HZ = (0.0, 10.0)
#: the carbodies whose PSDs are drawn [Hz]
PSD_FREQUENCIES_HZ = (0.0, 8.0, 10.0, 12.0)
#: PSD grid of the figures and psd.csv [Hz]: 0.5 % steps resolve a peak of damping ratio 0.02
PSD_GRID_HZ = np.geomspace(0.5, 30.0, 800)
#: where the centre counts as the middle of the carbody: within this fraction of L of it [-]
MIDDLE_FRACTION = 0.25
TABLE_FILES = {
    "maps": "wz_vs_bending_frequency.csv",
    "table": "table.csv",
    "along": "wz_along_carbody.csv",
    "worst": "worst_point.csv",
    "damping": "bending_damping_ratio.csv",
    "series": "damper_series_stiffness.csv",
    "psd": "psd.csv",
}
_INDEX_LABELS = {"quality": "ride quality Wz", "comfort": "ride comfort Wz", "n_mv": "N_MV (vertical)"}
_MEASURES = ("quality", "comfort", "n_mv")


@dataclass(frozen=True)
class BendingGrid:
    """The grids of the study (the module constants by default; tests use smaller ones)."""

    bending_frequencies_hz: np.ndarray = field(default_factory=BENDING_FREQUENCIES_HZ.copy)
    speeds_kmh: np.ndarray = field(default_factory=SPEEDS_KMH.copy)
    table_frequencies_hz: tuple = TABLE_FREQUENCIES_HZ
    table_speeds_kmh: tuple = TABLE_SPEEDS_KMH
    along_fractions: np.ndarray = field(default_factory=ALONG_FRACTIONS.copy)
    damping_ratios: tuple = DAMPING_RATIOS
    damping_frequencies_hz: tuple = DAMPING_FREQUENCIES_HZ
    series_stiffnesses_n_m: tuple = SERIES_STIFFNESSES_N_M
    series_frequencies_hz: tuple = SERIES_FREQUENCIES_HZ
    psd_frequencies_hz: tuple = PSD_FREQUENCIES_HZ
    psd_grid_hz: np.ndarray = field(default_factory=PSD_GRID_HZ.copy)

    def __post_init__(self):
        for name in ("bending_frequencies_hz", "speeds_kmh", "along_fractions", "psd_grid_hz"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        # the table's carbodies are rows of the maps; the rigid one is every comparison's base
        missing = [f for f in (0.0, *self.table_frequencies_hz, *self.damping_frequencies_hz,
                               *self.series_frequencies_hz, *self.psd_frequencies_hz)
                   if not np.isclose(self.bending_frequencies_hz, f).any()]
        if missing:
            raise ValueError(f"bending frequencies {missing} [Hz] must be on the map grid")
        if not all(np.isclose(self.speeds_kmh, v).any() for v in self.table_speeds_kmh):
            raise ValueError("the table's speeds must be on the speed grid [km/h]")


@dataclass(frozen=True)
class Vehicle:
    """One vehicle of the study: a short name, its description and its parameters."""

    name: str
    description: str
    params: VehicleParameters

    def with_carbody(self, bending_frequency_hz: float, **changes) -> VehicleModel:
        """The model of this vehicle with that bending frequency (0 = rigid) and other changes."""
        return VehicleModel(replace(self.params, carbody_bending_frequency=float(bending_frequency_hz),
                                    **changes))


def vehicles() -> tuple[Vehicle, Vehicle]:
    """The paper's Table 4 car and a lighter, longer one with the same suspension tuning.

    The second carbody is 24 t and 28 m long (pivots 20 m apart, J_c of a uniform body), like a
    light high-speed trailer car; its secondary stiffness is scaled with its mass and its
    damping set to Table 4's damping ratio of eq. (48), so that its rigid modes stay where Table
    4's are (bounce 1.22 Hz, pitch 1.51 Hz) and the comparison shows the carbody, not another
    suspension. Bogies and primary suspension are Table 4's.
    """
    table4 = VehicleParameters()
    mass, length = 24_000.0, 28.0
    light = replace(table4, carbody_mass=mass, carbody_length=length, carbody_wheelbase=20.0,
                    carbody_pitch_inertia=mass * length**2 / 12,
                    secondary_stiffness=table4.secondary_stiffness * mass / table4.carbody_mass
                    ).with_damping_ratios(zeta_secondary=table4.zeta_secondary)
    return (Vehicle("table4", "Table 4 (34 t, 26.33 m, pivots 19 m apart)", table4),
            Vehicle("light", "lighter, longer (24 t, 28 m, pivots 20 m apart)", light))


@dataclass
class VehicleResults:
    """Everything computed for one vehicle; measures are "quality", "comfort", "n_mv"."""

    vehicle: Vehicle
    grid: BendingGrid
    #: measure -> (bending frequencies, speeds, points) [-]
    maps: dict
    #: abscissae along the carbody [m]
    along_m: np.ndarray
    #: measure -> (g.table_frequencies_hz, speeds, abscissae) [-]
    along: dict
    #: measure -> (g.damping_frequencies_hz, g.damping_ratios, speeds, points) [-]
    damping: dict
    #: measure -> (g.series_frequencies_hz, g.series_stiffnesses_n_m, speeds, points) [-]
    series: dict
    #: (g.psd_frequencies_hz, g.table_speeds_kmh, points, g.psd_grid_hz) [(m/s^2)^2/Hz]
    psd: np.ndarray
    #: natural frequency of the carbody's bending mode with the suspension, per bending frequency [Hz]
    suspended_hz: np.ndarray


@dataclass
class BendingStudy:
    """The study's results and settings."""

    track_a: float
    grid: BendingGrid
    results: list


def _measures(models, speeds_m_s, points, track_a) -> dict:
    """Wz (both indices, energy) and N_MV for models x speeds x points."""
    out = {index: values for (index, _), values in
           reference.wz_study(models, speeds_m_s, points, track_a, INDICES, ("energy",)).items()}
    out["n_mv"] = reference.mean_comfort_vertical(models, speeds_m_s, points, track_a)[0]
    return out


def _bending_mode_hz(model: VehicleModel) -> float:
    """Undamped natural frequency of the mode in which the carbody's bending holds most energy."""
    f, shapes = model.natural_frequencies()
    energy = shapes**2 * model.M.diagonal()[:, None]
    return float(f[np.argmax(energy[-1])])


def compute_study(track_a: float = TRACK_QUALITY_A["good"],
                  grid: BendingGrid | None = None) -> BendingStudy:
    """Evaluate every grid of the study for both vehicles (see module docstring)."""
    g = grid or BendingGrid()
    speeds = g.speeds_kmh / 3.6
    results = []
    for vehicle in vehicles():
        models = [vehicle.with_carbody(f) for f in g.bending_frequencies_hz]
        maps = _measures(models, speeds, list(POINTS), track_a)
        along_m = g.along_fractions * vehicle.params.carbody_length
        along = _measures([vehicle.with_carbody(f) for f in g.table_frequencies_hz], speeds,
                          list(along_m), track_a)
        damped = [vehicle.with_carbody(f, carbody_bending_damping_ratio=z)
                  for f in g.damping_frequencies_hz for z in g.damping_ratios]
        damping = {k: v.reshape(len(g.damping_frequencies_hz), len(g.damping_ratios), *v.shape[1:])
                   for k, v in _measures(damped, speeds, list(POINTS), track_a).items()}
        mounted = [vehicle.with_carbody(f, secondary_damper_series_stiffness=k)
                   for f in g.series_frequencies_hz for k in g.series_stiffnesses_n_m]
        series = {k: v.reshape(len(g.series_frequencies_hz), len(g.series_stiffnesses_n_m), *v.shape[1:])
                  for k, v in _measures(mounted, speeds, list(POINTS), track_a).items()}
        psd = reference.acceleration_psd([vehicle.with_carbody(f) for f in g.psd_frequencies_hz],
                                         np.array(g.table_speeds_kmh) / 3.6, list(POINTS),
                                         g.psd_grid_hz, track_a)
        suspended = np.array([_bending_mode_hz(m) if m.flexible else np.nan for m in models])
        results.append(VehicleResults(vehicle, g, maps, along_m, along, damping, series, psd,
                                      suspended))
    return BendingStudy(track_a, g, results)


# ----------------------------------------------------------------------------- analysis

def _f_label(f_v: float) -> str:
    return "rigid" if f_v == 0 else f"{f_v:g} Hz"


def _index_of(values, value) -> int:
    return int(np.flatnonzero(np.isclose(values, value))[0])


def worst_points(r: VehicleResults) -> dict:
    """Per measure: the worst of the three points (index into POINTS) and the worst abscissa [m]
    over the map grid (bending frequencies x speeds), and whether the latter is in the middle."""
    out = {}
    for measure in _MEASURES:
        of_three = np.argmax(r.maps[measure], axis=-1)                       # (f, V)
        along = r.along[measure]                                             # (f_table, V, x)
        x_worst = r.along_m[np.argmax(along, axis=-1)]
        middle = np.abs(x_worst - r.vehicle.params.carbody_length / 2) \
            <= MIDDLE_FRACTION * r.vehicle.params.carbody_length
        out[measure] = {"of_three": of_three, "x_m": x_worst, "middle": middle,
                        "wz": np.max(along, axis=-1)}
    return out


def bending_notches_kmh(params: VehicleParameters, f_v: float, speed_range_kmh=(20.0, 300.0)):
    """Speeds at which the track cannot excite the bending mode at its natural frequency [km/h].

    The symmetric mode is driven by the in-phase (bounce) excitation of the axles, filtered by
    ``H+ = 4 cos(omega a_c / V) cos(omega a_b / V)`` (eqs. 28-29): it vanishes at
    ``V = 4 a_c f / (2n + 1)`` and ``V = 4 a_b f / (2n + 1)``. Returns ``{"pivots": [...],
    "bogie": [...]}`` within the speed range.
    """
    lo, hi = speed_range_kmh
    out = {}
    for name, half in (("pivots", params.a_c), ("bogie", params.a_b)):
        n = np.arange(0, 200)
        v = 3.6 * 4 * half * f_v / (2 * n + 1)
        out[name] = sorted(float(x) for x in v if lo <= x <= hi)
    return out


# ----------------------------------------------------------------------------- tables

def _tables(study: BendingStudy) -> dict:
    import pandas as pd

    g = study.grid
    maps, table, along, worst, damping, series, psd = [], [], [], [], [], [], {}
    psd["f_hz"] = g.psd_grid_hz
    for r in study.results:
        name = r.vehicle.name
        for i, f_v in enumerate(g.bending_frequencies_hz):
            for s, v in enumerate(g.speeds_kmh):
                for p, point in enumerate(POINTS):
                    maps.append({"vehicle": name, "bending_frequency_hz": f_v, "speed_kmh": v,
                                 "point": point,
                                 **{f"{m}": r.maps[m][i, s, p] for m in _MEASURES}})
        for f_v in g.table_frequencies_hz:
            i = _index_of(g.bending_frequencies_hz, f_v)
            for v in g.table_speeds_kmh:
                s = _index_of(g.speeds_kmh, v)
                for p, point in enumerate(POINTS):
                    table.append({"vehicle": name, "bending_frequency_hz": f_v, "speed_kmh": v,
                                  "point": point,
                                  **{m: r.maps[m][i, s, p] for m in _MEASURES}})
        w = worst_points(r)
        for i, f_v in enumerate(g.table_frequencies_hz):
            for s, v in enumerate(g.speeds_kmh):
                for x, x_m in enumerate(r.along_m):
                    along.append({"vehicle": name, "bending_frequency_hz": f_v, "speed_kmh": v,
                                  "x_m": x_m, **{m: r.along[m][i, s, x] for m in _MEASURES}})
                worst.append({"vehicle": name, "bending_frequency_hz": f_v, "speed_kmh": v,
                              **{f"worst_x_m_{m}": w[m]["x_m"][i, s] for m in _MEASURES},
                              **{f"worst_{m}": w[m]["wz"][i, s] for m in _MEASURES},
                              **{f"worst_of_three_{m}": POINTS[w[m]["of_three"][
                                  _index_of(g.bending_frequencies_hz, f_v), s]] for m in _MEASURES}})
        for rows, values, frequencies, column, settings in (
                (damping, r.damping, g.damping_frequencies_hz, "bending_damping_ratio",
                 g.damping_ratios),
                (series, r.series, g.series_frequencies_hz, "damper_series_stiffness_n_m",
                 g.series_stiffnesses_n_m)):
            for (a, f_v), (b, setting), (s, v), (p, point) in itertools.product(
                    enumerate(frequencies), enumerate(settings), enumerate(g.speeds_kmh),
                    enumerate(POINTS)):
                rows.append({"vehicle": name, "bending_frequency_hz": f_v, column: setting,
                             "speed_kmh": v, "point": point,
                             **{m: values[m][a, b, s, p] for m in _MEASURES}})
        for a, f_v in enumerate(g.psd_frequencies_hz):
            for s, v in enumerate(g.table_speeds_kmh):
                for p, point in enumerate(POINTS):
                    psd[f"{name}_{_f_label(f_v).replace(' ', '')}_{v:g}kmh_{point}"] = r.psd[a, s, p]
    frames = {"maps": maps, "table": table, "along": along, "worst": worst, "damping": damping,
              "series": series}
    out = {key: pd.DataFrame(rows) for key, rows in frames.items()}
    out["psd"] = pd.DataFrame(psd)
    return out


def write_tables(study: BendingStudy, out: Path) -> list[Path]:
    """The CSV tables (long format except psd.csv, one column per curve)."""
    paths = []
    for key, frame in _tables(study).items():
        paths.append(write_csv(frame, out / TABLE_FILES[key]))
    return paths


# ----------------------------------------------------------------------------- figures

def write_figures(study: BendingStudy, out: Path) -> list[Path]:
    """Maps over bending frequency and speed, curves, profiles, worst points, damping, PSDs."""
    plt = pyplot()
    g = study.grid
    paths = []

    def save(fig, name):
        path = out / name
        try:
            save_figure(fig, path, dpi=100)
        finally:
            plt.close(fig)
        paths.append(path)

    flexible = g.bending_frequencies_hz > 0
    for r in study.results:
        name, desc = r.vehicle.name, r.vehicle.description
        # maps: measure over (bending frequency, speed), one panel per point
        fig, axes = plt.subplots(len(_MEASURES), len(POINTS), figsize=(15, 11), sharex=True,
                                 sharey=True, constrained_layout=True)
        fig.suptitle(f"{desc}: ride measures over bending frequency and speed")
        for row, measure in enumerate(_MEASURES):
            values = r.maps[measure]
            low, high = values.min(), values.max()
            for col, point in enumerate(POINTS):
                ax = axes[row, col]
                mesh = ax.pcolormesh(g.speeds_kmh, g.bending_frequencies_hz[flexible],
                                     values[flexible, :, col], shading="gouraud", cmap="viridis",
                                     vmin=low, vmax=high)
                ax.contour(g.speeds_kmh, g.bending_frequencies_hz[flexible], values[flexible, :, col],
                           colors="white", linewidths=0.5, levels=8)
                ax.set_title(f"{_INDEX_LABELS[measure]}, {point}")
                if row == len(_MEASURES) - 1:
                    ax.set_xlabel("speed V [km/h]")
                if col == 0:
                    ax.set_ylabel("bending frequency f_v [Hz]")
            fig.colorbar(mesh, ax=axes[row].tolist(), label=f"{_INDEX_LABELS[measure]} [-]")
        save(fig, f"map_{name}.png")

        # curves against speed at the three points for the table's bending frequencies
        fig, axes = plt.subplots(len(_MEASURES), len(POINTS), figsize=(15, 11), sharex=True,
                                 sharey="row", constrained_layout=True)
        fig.suptitle(f"{desc}: against speed for several bending frequencies (good track)")
        for row, measure in enumerate(_MEASURES):
            for col, point in enumerate(POINTS):
                ax = axes[row, col]
                for f_v in g.table_frequencies_hz:
                    i = _index_of(g.bending_frequencies_hz, f_v)
                    ax.plot(g.speeds_kmh, r.maps[measure][i, :, col], "k--" if f_v == 0 else "-",
                            label=_f_label(f_v), linewidth=1.5 if f_v == 0 else 1.0)
                ax.set_title(f"{_INDEX_LABELS[measure]}, {point}")
                ax.grid(True, alpha=0.3)
                if row == len(_MEASURES) - 1:
                    ax.set_xlabel("speed V [km/h]")
            axes[row, 0].set_ylabel(f"{_INDEX_LABELS[measure]} [-]")
        axes[0, -1].legend(fontsize="small", title="f_v")
        save(fig, f"wz_vs_speed_{name}.png")

        # along the carbody at the table's speeds
        fig, axes = plt.subplots(len(_MEASURES), len(g.table_speeds_kmh), figsize=(12, 11),
                                 sharex=True, sharey="row", constrained_layout=True)
        fig.suptitle(f"{desc}: along the carbody (x from the front end; pivots dotted)")
        L = r.vehicle.params.carbody_length
        pivots = (L / 2 - r.vehicle.params.a_c, L / 2 + r.vehicle.params.a_c)
        for row, measure in enumerate(_MEASURES):
            for col, v in enumerate(g.table_speeds_kmh):
                ax = axes[row, col]
                s = _index_of(g.speeds_kmh, v)
                for i, f_v in enumerate(g.table_frequencies_hz):
                    ax.plot(r.along_m, r.along[measure][i, s], "k--" if f_v == 0 else "-",
                            label=_f_label(f_v))
                for x in pivots:
                    ax.axvline(x, color="0.5", linestyle=":")
                ax.set_title(f"{_INDEX_LABELS[measure]}, {v:g} km/h")
                ax.grid(True, alpha=0.3)
                if row == len(_MEASURES) - 1:
                    ax.set_xlabel("x [m]")
            axes[row, 0].set_ylabel(f"{_INDEX_LABELS[measure]} [-]")
        axes[0, -1].legend(fontsize="small", title="f_v")
        save(fig, f"wz_along_carbody_{name}.png")

        # where the worst point lies: of the three points over the whole map, and along
        w = worst_points(r)
        fig, axes = plt.subplots(2, len(_MEASURES), figsize=(15, 8), constrained_layout=True)
        fig.suptitle(f"{desc}: the worst point")
        cmap = plt.get_cmap("tab10", 3)
        for col, measure in enumerate(_MEASURES):
            ax = axes[0, col]
            image = ax.pcolormesh(g.speeds_kmh, np.arange(g.bending_frequencies_hz.size),
                                  w[measure]["of_three"], cmap=cmap, vmin=-0.5, vmax=2.5,
                                  shading="nearest")
            ax.set_yticks(np.arange(0, g.bending_frequencies_hz.size, 4),
                          [_f_label(f) for f in g.bending_frequencies_hz[::4]])
            ax.set(title=f"worst of three, {_INDEX_LABELS[measure]}",
                   xlabel="speed V [km/h]", ylabel="bending frequency")
            bar = fig.colorbar(image, ax=ax, ticks=[0, 1, 2])
            bar.ax.set_yticklabels(list(POINTS))
            ax = axes[1, col]
            for i, f_v in enumerate(g.table_frequencies_hz):
                # a small offset per carbody keeps coinciding markers apart
                ax.plot(g.speeds_kmh, w[measure]["x_m"][i] + (i - 3) * 0.25 * L / 26,
                        "kx" if f_v == 0 else "o", markersize=3, label=_f_label(f_v))
            ax.axhline(L / 2, color="0.5", linestyle=":")
            ax.set(title=f"worst x along the carbody, {_INDEX_LABELS[measure]}",
                   xlabel="speed V [km/h]", ylabel="x [m]", ylim=(-1.5, L + 1.5))
            ax.grid(True, alpha=0.3)
        axes[1, -1].legend(fontsize="small", title="f_v", loc="center right")
        save(fig, f"worst_point_{name}.png")

        # bending damping ratio and damper series stiffness
        fig, axes = plt.subplots(2, len(POINTS), figsize=(15, 8), sharex=True, sharey="row",
                                 constrained_layout=True)
        fig.suptitle(f"{desc}: ride comfort Wz against the bending damping ratio (top, "
                     f"f_v = {g.damping_frequencies_hz[0]:g} Hz)\nand the secondary dampers' series "
                     f"stiffness (bottom, f_v = {g.series_frequencies_hz[1]:g} Hz; thin dashed: the "
                     "rigid carbody)")
        for col, point in enumerate(POINTS):
            ax = axes[0, col]
            for b, zeta in enumerate(g.damping_ratios):
                ax.plot(g.speeds_kmh, r.damping["comfort"][0, b, :, col], label=f"ζ_v {zeta:g}")
            i = _index_of(g.bending_frequencies_hz, 0.0)
            ax.plot(g.speeds_kmh, r.maps["comfort"][i, :, col], "k--", label="rigid")
            ax.set_title(point)
            ax.grid(True, alpha=0.3)
            ax = axes[1, col]
            for b, k_s in enumerate(g.series_stiffnesses_n_m):
                label = "Kelvin-Voigt" if k_s == 0 else f"k_s {k_s:.0e} N/m"
                drawn, = ax.plot(g.speeds_kmh, r.series["comfort"][1, b, :, col], label=label)
                ax.plot(g.speeds_kmh, r.series["comfort"][0, b, :, col], "--",
                        color=drawn.get_color(), linewidth=0.7)
            ax.set_xlabel("speed V [km/h]")
            ax.grid(True, alpha=0.3)
        axes[0, 0].set_ylabel("ride comfort Wz [-]")
        axes[1, 0].set_ylabel("ride comfort Wz [-]")
        axes[0, -1].legend(fontsize="small")
        axes[1, -1].legend(fontsize="small")
        save(fig, f"damping_{name}.png")

        # PSDs with the bending peak
        fig, axes = plt.subplots(len(g.table_speeds_kmh), len(POINTS), figsize=(15, 8),
                                 sharex=True, sharey=True, constrained_layout=True)
        fig.suptitle(f"{desc}: carbody acceleration PSD (good track)")
        for row, v in enumerate(g.table_speeds_kmh):
            for col, point in enumerate(POINTS):
                ax = axes[row, col]
                for a, f_v in enumerate(g.psd_frequencies_hz):
                    ax.loglog(g.psd_grid_hz, r.psd[a, row, col], "k--" if f_v == 0 else "-",
                              label=_f_label(f_v))
                ax.set_title(f"{point}, {v:g} km/h")
                ax.set_ylim(1e-8 * r.psd.max(), 3 * r.psd.max())
                ax.grid(True, which="both", alpha=0.3)
                if row == len(g.table_speeds_kmh) - 1:
                    ax.set_xlabel("frequency [Hz]")
            axes[row, 0].set_ylabel("PSD [(m/s²)²/Hz]")
        axes[0, -1].legend(fontsize="small", title="f_v")
        save(fig, f"psd_{name}.png")
    return paths


# ----------------------------------------------------------------------------- summary

def _md_table(headers, rows) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _range_text(values, unit: str, step: float | None = None) -> str:
    """Sorted values as ranges: "160-250 km/h"; with ``step``, runs of consecutive grid values
    each become a range ("20-35, 180-255 km/h")."""
    values = sorted(values)
    if not values:
        return "none"
    runs = [[values[0], values[0]]]
    for v in values[1:]:
        if step is not None and v - runs[-1][1] > 1.5 * step:
            runs.append([v, v])
        else:
            runs[-1][1] = v
    return ", ".join(f"{a:g}" if a == b else f"{a:g}-{b:g}" for a, b in runs) + f" {unit}"


def _vehicle_summary(r: VehicleResults) -> list[str]:
    g = r.grid
    p, name = r.vehicle.params, r.vehicle.description
    maps = r.maps
    rigid = _index_of(g.bending_frequencies_hz, 0.0)
    flexible = g.bending_frequencies_hz > 0
    centre = POINTS.index("centre")
    out = [f"## {name[0].upper()}{name[1:]}", ""]
    model = VehicleModel(p)
    f_rigid = model.natural_frequencies()[0]
    phi_p = float(bending_shape_at(model.point_front, p.carbody_length))
    out += [f"Carbody bounce {f_rigid[0]:.2f} Hz, pitch {f_rigid[1]:.2f} Hz (rigid); the bending "
            f"mode shape is {phi_p:+.3f} at the pivots (1 at the centre), so the secondary "
            f"suspension drives it there. With the suspension the bending mode sits "
            f"{np.nanmin(r.suspended_hz[flexible] - g.bending_frequencies_hz[flexible]):+.2f} to "
            f"{np.nanmax(r.suspended_hz[flexible] - g.bending_frequencies_hz[flexible]):+.2f} Hz "
            f"from the free carbody's f_v.", ""]
    # the table the issue asks for
    rows = []
    for f_v in g.table_frequencies_hz:
        i = _index_of(g.bending_frequencies_hz, f_v)
        for v in g.table_speeds_kmh:
            s = _index_of(g.speeds_kmh, v)
            cells = [f"{maps['quality'][i, s, k]:.3f} / {maps['comfort'][i, s, k]:.3f} / "
                     f"{maps['n_mv'][i, s, k]:.2f}" for k in range(len(POINTS))]
            worst = [POINTS[int(np.argmax(maps[m][i, s]))] for m in _MEASURES]
            rows.append([_f_label(f_v), f"{v:g}", *cells, " / ".join(worst)])
    out += ["Wz quality / Wz comfort / N_MV (vertical) at the three points, and the worst of the "
            "three by each measure:", "",
            _md_table(["f_v", "V [km/h]", *POINTS, "worst (quality / comfort / N_MV)"], rows), ""]
    # the centre's gain
    gain = {m: maps[m][flexible, :, centre] / maps[m][rigid, :, centre] - 1 for m in _MEASURES}

    def flex_row(f_v):
        """The row of a bending frequency among the flexible carbodies (the rows of gain)."""
        return _index_of(g.bending_frequencies_hz[flexible], f_v)
    lines = []
    for m in _MEASURES:
        i, s = np.unravel_index(np.argmax(gain[m]), gain[m].shape)
        lines.append(f"{_INDEX_LABELS[m]} by up to {100 * gain[m][i, s]:.0f} % "
                     f"(f_v = {g.bending_frequencies_hz[flexible][i]:g} Hz, {g.speeds_kmh[s]:g} km/h)")
    front_rear = {m: np.max(np.abs(maps[m][flexible][:, :, 1:] / maps[m][rigid][:, 1:] - 1))
                  for m in _MEASURES}
    out += [f"- At the centre the bending raises {'; '.join(lines)} over the rigid carbody; "
            f"above the bogies it changes them by at most "
            + ", ".join(f"{100 * front_rear[m]:.0f} %" for m in _MEASURES)
            + " (quality, comfort, N_MV)."]
    # the worst point
    w = worst_points(r)
    dv = g.speeds_kmh[1] - g.speeds_kmh[0]
    for m in _MEASURES:
        centre_worst = w[m]["of_three"][flexible] == centre
        rigid_worst = sorted({POINTS[k] for k in w[m]["of_three"][rigid]})
        text = (f"- Worst of the three points by {_INDEX_LABELS[m]}: the rigid carbody's is "
                f"{' or '.join(rigid_worst)} at every speed; with bending the centre is the worst "
                f"in {int(centre_worst.sum())} of the {centre_worst.size} (f_v, V) cells")
        where = [f"{f_v:g} Hz at {_range_text(g.speeds_kmh[row], 'km/h', dv)}"
                 for f_v, row in zip(g.bending_frequencies_hz[flexible], centre_worst) if row.any()]
        out.append(text + (": " + "; ".join(where) + "." if where else "."))
    L = p.carbody_length
    for m in _MEASURES:
        x = w[m]["x_m"]
        middle = w[m]["middle"]
        at_end = np.isclose(x, 0.0) | np.isclose(x, L)
        per_f = []
        for i, f_v in enumerate(g.table_frequencies_hz):
            speeds = g.speeds_kmh[middle[i]]
            per_f.append(f"{_f_label(f_v)}: "
                         + (f"{_range_text(speeds, 'km/h', dv)}" if speeds.size else "never"))
        rest = ~middle
        where_else = ("at an end of the carbody" if at_end[rest].all() else
                      f"at an end of the carbody in {int(at_end[rest].sum())} of {int(rest.sum())} "
                      f"cases, elsewhere between x = {x[rest & ~at_end].min():.1f} and "
                      f"{x[rest & ~at_end].max():.1f} m")
        head = (f"- Along the carbody ({g.along_fractions.size} points, x from the front end), "
                f"the worst point by {_INDEX_LABELS[m]}")
        carbodies = ", ".join(_f_label(f) for f in g.table_frequencies_hz)
        if middle.any():
            out.append(f"{head} lies within {MIDDLE_FRACTION:g} L of the centre for "
                       + "; ".join(per_f) + f"; otherwise {where_else}.")
        else:
            out.append(f"{head} is never within {MIDDLE_FRACTION:g} L of the centre ({carbodies}; "
                       f"every speed): it is {where_else}.")
    # geometric filtering of the bending excitation
    lines = []
    for f_v in [f for f in g.psd_frequencies_hz if f > 0]:
        notches = bending_notches_kmh(p, f_v, (100.0, g.speeds_kmh[-1]))
        peak = g.speeds_kmh[int(np.argmax(gain["comfort"][flex_row(f_v)]))]
        lines.append(f"f_v = {f_v:g} Hz: notches above 100 km/h at "
                     + ", ".join(f"{v:.0f}" for v in notches["pivots"]) + " km/h, the centre's "
                     f"comfort gain peaks at {peak:g} km/h")
    out += ["- The bending mode is symmetric: the track drives it through the bounce "
            "excitation, filtered by H+ = 4 cos(ω a_c/V) cos(ω a_b/V) (eqs. 28-29), which "
            "vanishes at its frequency for V = 4 a_c f_v/(2n+1): " + "; ".join(lines) + "."]
    # damping ratio, at the speed where each bending frequency raises the centre most
    lines = []
    for a, f_v in enumerate(g.damping_frequencies_hz):
        s = int(np.argmax(gain["comfort"][flex_row(f_v)]))
        values = r.damping["comfort"][a, :, s, centre]
        lines.append(f"f_v = {f_v:g} Hz at {g.speeds_kmh[s]:g} km/h: " + ", ".join(
            f"{v:.2f} (ζ_v {z:g})" for z, v in zip(g.damping_ratios, values))
            + f", rigid {maps['comfort'][rigid, s, centre]:.2f}")
    out += ["- Bending damping ratio, ride comfort Wz at the centre, at the speed where the "
            "bending frequency raises it most: " + "; ".join(lines) + "."]
    s250 = _index_of(g.speeds_kmh, g.table_speeds_kmh[-1])
    # series stiffness
    lines = []
    for a, f_v in enumerate(g.series_frequencies_hz):
        for k, point in enumerate(POINTS):
            values = r.series["comfort"][a, :, s250, k]
            lines.append(f"{_f_label(f_v)}, {point}: {values[0]:.2f} → " + ", ".join(
                f"{v:.2f}" for v in values[1:]))
    out += ["- Secondary dampers' series stiffness k_s = "
            + ", ".join(f"{k:.0e}" for k in g.series_stiffnesses_n_m[1:])
            + f" N/m against Kelvin-Voigt, ride comfort Wz at {g.table_speeds_kmh[-1]:g} km/h: "
            + "; ".join(lines) + "."]
    # PSD peak
    lines = []
    for a, f_v in enumerate(g.psd_frequencies_hz):
        if f_v == 0:
            continue
        near = np.abs(g.psd_grid_hz - f_v) <= 0.25 * f_v
        for s, v in enumerate(g.table_speeds_kmh):
            k = int(np.argmax(np.where(near, r.psd[a, s, centre], 0)))
            ratio = r.psd[a, s, centre, k] / r.psd[0, s, centre, k]
            lines.append(f"{f_v:g} Hz at {v:g} km/h: peak at {g.psd_grid_hz[k]:.2f} Hz, "
                         f"{ratio:.0f} x the rigid carbody's PSD there")
    out += ["- The centre's acceleration PSD, its largest value within ±25 % of f_v: "
            + "; ".join(lines) + ".", ""]
    return out


def _in_short(study: BendingStudy) -> list[str]:
    """The findings of both vehicles in a few lines, from the numbers of :func:`worst_points`."""
    out = ["## In short", ""]
    centre = POINTS.index("centre")
    for r in study.results:
        g = r.grid
        flexible = g.bending_frequencies_hz > 0
        rigid = _index_of(g.bending_frequencies_hz, 0.0)
        w = worst_points(r)
        parts = []
        for m in _MEASURES:
            cells = w[m]["of_three"][flexible] == centre
            if cells.any():
                fs = g.bending_frequencies_hz[flexible][cells.any(axis=1)]
                parts.append(f"by {_INDEX_LABELS[m]} in {int(cells.sum())} of {cells.size} "
                             f"(f_v, V) cells, all at f_v <= {fs.max():g} Hz")
            else:
                parts.append(f"never by {_INDEX_LABELS[m]}")
        gain = r.maps["comfort"][flexible, :, centre] / r.maps["comfort"][rigid, :, centre] - 1
        ends = all((np.isclose(w[m]["x_m"], 0) | np.isclose(w[m]["x_m"], r.vehicle.params.carbody_length)).all()
                   for m in _MEASURES)
        end_ratio = abs(float(bending_shape_at(0.0, r.vehicle.params.carbody_length)))
        carbodies = ", ".join(_f_label(f) for f in g.table_frequencies_hz)
        desc = r.vehicle.description
        out.append(f"- {desc[0].upper()}{desc[1:]}: the bending raises the centre's ride comfort Wz "
                   f"by up to {100 * gain.max():.0f} %; of the three reference points the centre "
                   f"becomes the worst " + "; ".join(parts) + ". "
                   + (f"Along the carbody the worst point stays at an end ({carbodies}, every "
                      f"speed): the free-free mode moves the ends {end_ratio:.2f} times as much as "
                      "the centre." if ends else "Along the carbody the worst point leaves the "
                      "ends (see below)."))
    return out + [""]


def summary_text(study: BendingStudy, files: list[Path]) -> str:
    """summary.md, every statement computed from the study's numbers."""
    quality = {a: q for q, a in TRACK_QUALITY_A.items()}.get(study.track_a, "custom")
    g = study.grid
    out = [
        "# The flexible carbody: first vertical bending mode",
        "",
        f"Generated by `railride study bending` from the frequency-domain reference (the FMU's "
        f"seven-degree-of-freedom matrices): {quality} track (ORE B176, A = {study.track_a:g} "
        f"m.rad), Wz by the energy method, N_MV = 6 a_ZP95 of the vertical acceleration alone "
        f"(EN 12299 Wb, the 95th percentile of 5 s RMS values of a long run). Bending frequencies "
        f"{g.bending_frequencies_hz[1]:g}-{g.bending_frequencies_hz[-1]:g} Hz in steps of "
        f"{g.bending_frequencies_hz[2] - g.bending_frequencies_hz[1]:g} Hz and the rigid carbody, "
        f"speeds {g.speeds_kmh[0]:g}-{g.speeds_kmh[-1]:g} km/h in steps of "
        f"{g.speeds_kmh[1] - g.speeds_kmh[0]:g} km/h, bending damping ratio "
        f"{study.results[0].vehicle.params.carbody_bending_damping_ratio:g} unless stated, "
        "Kelvin-Voigt secondary dampers unless stated.",
        "",
        "The carbody is a free-free uniform Euler-Bernoulli beam whose first bending mode adds "
        "to bounce and pitch (railride_model.vehicle); f_v is the free carbody's bending "
        "frequency. The model is the one of Dumitriu & Dihoru (2021) and Dumitriu, Apostol & "
        "Stănică (2023); their vehicles and numbers are not used here.",
        "",
    ]
    out += _in_short(study)
    for r in study.results:
        out += _vehicle_summary(r)
    out += ["## Files", ""] + [f"- `{f.name}`" for f in files]
    return "\n".join(out) + "\n"


# ----------------------------------------------------------------------------- command

def output_names() -> list[str]:
    """The files :func:`write_bending` writes into its folder."""
    figures = [f"{kind}_{v.name}.png" for v in vehicles()
               for kind in ("map", "wz_vs_speed", "wz_along_carbody", "worst_point", "damping",
                            "psd")]
    return [*TABLE_FILES.values(), *figures, "summary.md"]


def write_bending(out: Path, track_a: float = TRACK_QUALITY_A["good"],
                  grid: BendingGrid | None = None):
    """Compute the study and write every table, figure and the summary into ``out``."""
    study = compute_study(track_a, grid)
    make_dir(out, "--out")
    files = write_tables(study, out) + write_figures(study, out)
    summary = write_text(out / "summary.md", summary_text(study, files))
    return study, files + [summary]
