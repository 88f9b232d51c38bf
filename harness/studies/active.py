"""Active secondary suspension: skyhook control, validated in the time domain and studied.

Time domain (:func:`run_active`): the vehicle FMU and the Skyhook FMU as an SSP system
(:func:`railride.fmi.ssp.write_skyhook_ssp`), run by ``railride cosim``'s master into MCAP, the
carbody accelerations read back and Wz measured after the warm-up, as ``railride validate`` does
for the passive vehicle; the expectation is the closed-loop reference
(:func:`railride.studies.reference.active_model`, with the coupling's one-step delay) and its
statistical uncertainty for the run length.

Frequency domain (:func:`actuator_statistics`): the actuators' RMS force and mean power from the
same closed-loop receptances. With ``H_q(f)`` the displacements per unit track irregularity
(the axle receptances summed with the geometric phases), the force of a bogie is
``F = K(f) i omega P H_q`` (K the force per absolute velocity, P the pivot's row) and the
secondary elongation rate ``d' = i omega g H_q`` (g the element's row); for the one-sided track
PSD G1, ``E[F^2] = integral |F|^2 G1 df`` and the mean power the actuator delivers to the
vehicle is ``E[F d'] = integral Re(conj(F) d') G1 df`` [W] (negative: it takes energy out, as a
damper does).

:func:`write_active` (``railride study active``) writes ``artifacts/active/``.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from railride.comfort.ride_index import INDICES, wz_from_signal
from railride.errors import RunError
from railride.log.reader import read_log
from railride.studies import reference
from railride.studies.validate import POINTS, RunSettings, _read_accelerations
from railride_model.parameters import VehicleParameters
from railride_model.track import temporal_psd
from railride_model.vehicle import axle_receptance, geometric_phases

DEFAULT_OUT = Path("artifacts") / "active"
#: the issue's acceptance figure for the energy method on 300 s runs [-]
ENERGY_ACCEPTANCE = 0.03


@dataclass(frozen=True)
class ActiveCase:
    """One co-simulation: speed [km/h], skyhook gain [N s/m], track seed, actuator lag [s] and
    force limit [N] (0: none), on the ORE B176 good track unless ``track_a`` [m rad] says."""

    speed_kmh: float
    gain: float
    seed: int
    time_constant: float = 0.0
    force_limit: float = 0.0
    track_a: float = 4.032e-7

    @property
    def label(self) -> str:
        """Speed, gain and actuator in words."""
        extra = (f", lag {1e3 * self.time_constant:g} ms" if self.time_constant else "") + (
            f", limit {self.force_limit:g} N" if self.force_limit else "")
        return f"{self.speed_kmh:g} km/h, C = {self.gain:g} N.s/m{extra}"


@dataclass
class ActiveResult:
    """Measured and expected energy-form Wz at POINTS, and the actuators' RMS forces."""

    case: ActiveCase
    settings: RunSettings
    measured: dict        # index -> (points,) [-]
    expected: dict        # index -> (points,) [-], the closed loop (linear: no force limit)
    sd_records: dict      # index -> (points,) [-]
    force_rms_n: np.ndarray        # measured, front and rear [N]
    force_rms_expected_n: np.ndarray
    wall_s: float
    steps: int

    def deviation(self, index: str) -> np.ndarray:
        """Measured over expected, minus one [-]."""
        return self.measured[index] / self.expected[index] - 1.0


def _vehicle_values(vehicle_fmu: Path, case: ActiveCase) -> tuple[dict, VehicleParameters]:
    """The vehicle FMU's parameter overrides for a case (checked as simulate checks them) and
    the vehicle they make."""
    from railride.fmi.runner import FmuRunner
    from railride.fmi.simulate import SimulationConfig, resolve_parameters
    from railride_model.interface import vehicle_from_values

    config = SimulationConfig(out=Path("unused.mcap"), fmu=vehicle_fmu, speed_kmh=case.speed_kmh,
                              track_a=case.track_a, seed=case.seed)
    with FmuRunner(vehicle_fmu, ()) as runner:
        overrides = resolve_parameters(config, runner)
        params = vehicle_from_values(runner.parameter_values(overrides))
    return overrides, params


def run_active_case(case: ActiveCase, settings: RunSettings, vehicle_fmu: Path,
                    skyhook_fmu: Path, log_dir: Path) -> ActiveResult:
    """Co-simulate one case through an SSP into MCAP and compare it with the closed loop."""
    from railride.fmi.cosim import cosimulate
    from railride.fmi.ssp import write_skyhook_ssp

    started = time.monotonic()
    h = 1.0 / settings.sample_rate_hz
    overrides, params = _vehicle_values(vehicle_fmu, case)
    stem = f"skyhook_{case.speed_kmh:g}kmh_C{case.gain:g}_tau{case.time_constant:g}_" \
           f"limit{case.force_limit:g}_seed{case.seed}"
    log = log_dir / f"{stem}.mcap"
    # the SSP carries both FMUs (tens of MB each when self-contained): a temporary file
    with tempfile.TemporaryDirectory(prefix="railride_ssp_") as tmp:
        ssp = write_skyhook_ssp(Path(tmp) / f"{stem}.ssp", vehicle_fmu, skyhook_fmu, overrides,
                                {"skyhook.gain": case.gain,
                                 "actuator.time_constant": case.time_constant,
                                 "actuator.force_limit": case.force_limit},
                                step_size_s=h,
                                stop_time_s=settings.warm_up_s + settings.duration_s)
        outcome = cosimulate(ssp, log, duration_s=settings.warm_up_s + settings.duration_s,
                             step_s=h, command="railride cosim (validate/study active)")
    if outcome.exit_code:
        raise RunError(f"the co-simulation ({case.label}) stopped: {outcome.stop_reason}; log "
                       f"finished at t = {outcome.end_time_s:g} s: {log}")
    x, fs = _read_accelerations(log)
    first = int(round(settings.warm_up_s * fs))
    last = first + int(round(settings.duration_s * fs)) + 1
    analysed = x[:, first:last]
    forces = read_log(log)["/controller"].fields
    force = np.array([forces["actuator_force_front"][first:last],
                      forces["actuator_force_rear"][first:last]])
    model = reference.active_model(params, case.gain, case.time_constant, h)
    speed = [case.speed_kmh / 3.6]
    measured = {i: wz_from_signal(analysed, fs, i, method="energy", record_s=settings.record_s)
                for i in INDICES}
    expected = {i: reference.wz([model], speed, POINTS, case.track_a, i)[0, 0] for i in INDICES}
    sd = {i: reference.relative_sd_of_recorded_energy_wz([model], speed, POINTS, case.track_a,
                                                         settings.duration_s, settings.record_s,
                                                         i)[0, 0] for i in INDICES}
    stats = actuator_statistics([model], speed, case.track_a)
    return ActiveResult(case, settings, measured, expected, sd,
                        np.sqrt(np.mean(force**2, axis=1)), stats["force_rms_n"][0, 0],
                        time.monotonic() - started, outcome.steps)


def run_active(cases, settings: RunSettings, vehicle_fmu: Path | None, skyhook_fmu: Path | None,
               log_dir: Path, progress=None) -> list[ActiveResult]:
    """Every case in turn; ``progress(i, result)`` after each."""
    from railride.fmi.build import ensure_fmu

    settings.check()
    vehicle_fmu, skyhook_fmu = ensure_fmu(vehicle_fmu), ensure_fmu(skyhook_fmu, model="skyhook")
    results = []
    for i, case in enumerate(cases):
        results.append(run_active_case(case, settings, vehicle_fmu, skyhook_fmu, log_dir))
        if progress is not None:
            progress(i, results[-1])
    return results


def active_table(results: list[ActiveResult]):
    """One row per run, point and index (pandas DataFrame)."""
    import pandas as pd

    rows = []
    for r in results:
        for index in INDICES:
            dev = r.deviation(index)
            for p, point in enumerate(POINTS):
                rows.append({
                    "speed_kmh": r.case.speed_kmh, "skyhook_gain_ns_m": r.case.gain,
                    "actuator_time_constant_s": r.case.time_constant,
                    "actuator_force_limit_n": r.case.force_limit, "seed": r.case.seed,
                    "point": point, "index": index, "duration_s": r.settings.duration_s,
                    "wz_time_domain": r.measured[index][p],
                    "wz_frequency_domain": r.expected[index][p], "deviation": dev[p],
                    "sd_records": r.sd_records[index][p],
                    "deviation_in_sd_records": dev[p] / r.sd_records[index][p],
                })
    return pd.DataFrame(rows)


def validation_section(results: list[ActiveResult], frame) -> str:
    """The active cases' section of validation.md, every number from the results."""
    s = results[0].settings
    dev = frame["deviation"].to_numpy()
    z = frame["deviation_in_sd_records"].to_numpy()
    rows = [[f"{r['speed_kmh']:g}", f"{r['skyhook_gain_ns_m']:g}", r["seed"], r["point"],
             r["index"], f"{r['wz_time_domain']:.3f}", f"{r['wz_frequency_domain']:.3f}",
             f"{100 * r['deviation']:+.2f} %", f"{100 * r['sd_records']:.2f} %",
             f"{r['deviation_in_sd_records']:+.2f}"] for _, r in frame.iterrows()]
    lines = ["| V [km/h] | C [N.s/m] | seed | point | index | Wz time | Wz freq | deviation | "
             "σ_rec | dev/σ_rec |", "|" + "---|" * 10]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    within = np.abs(dev) <= ENERGY_ACCEPTANCE
    force = [f"{r.case.label}: {r.force_rms_n[0]:.0f} / {r.force_rms_n[1]:.0f} N "
             f"(expected {r.force_rms_expected_n[0]:.0f} / {r.force_rms_expected_n[1]:.0f})"
             for r in results]
    return "\n".join([
        "## Active suspension: skyhook control through railride cosim",
        "",
        f"{len(results)} co-simulations of {s.duration_s:g} s after a {s.warm_up_s:g} s warm-up "
        f"at a {1e3 / s.sample_rate_hz:g} ms step: the vehicle FMU and the Skyhook FMU as an SSP "
        "system (railride build-ssp's), run by railride cosim's master (libcosim's fixed-step "
        "coupling) into MCAP, Wz by the energy method after the warm-up, against the closed-loop "
        "reference (`reference.active_model`, with the coupling's one-step delay and hold).",
        "",
        *lines,
        "",
        f"- {within.sum()} of {within.size} values agree within {100 * ENERGY_ACCEPTANCE:g} %; "
        f"the largest deviation is {100 * dev[np.argmax(np.abs(dev))]:+.2f} % "
        f"({z[np.argmax(np.abs(dev))]:+.2f} σ_rec); mean of (dev/σ_rec)² = {np.mean(z**2):.2f}.",
        "- RMS actuator force, front / rear: " + "; ".join(force) + ".",
        "",
    ])


def active_plot(results: list[ActiveResult], path: Path) -> Path:
    """Each co-simulation's energy-form Wz against the closed-loop reference, ±2σ_rec."""
    from railride.files import pyplot, save_figure

    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    fig.suptitle(f"skyhook control: Wz of {results[0].settings.duration_s:g} s co-simulations "
                 "(markers, ±2σ_rec) against the closed-loop reference (crosses)")
    labels = [f"{r.case.speed_kmh:g} km/h\nC = {r.case.gain / 1e3:g} kN.s/m" for r in results]
    x = np.arange(len(results))
    for ax, index in zip(axes, INDICES):
        for p, point in enumerate(POINTS):
            measured = np.array([r.measured[index][p] for r in results])
            expected = np.array([r.expected[index][p] for r in results])
            sd = np.array([r.sd_records[index][p] for r in results]) * expected
            ax.errorbar(x + (p - 1) * 0.15, measured, yerr=2 * sd, fmt="o", color=f"C{p}",
                        capsize=3, markersize=4, label=point)
            ax.plot(x + (p - 1) * 0.15, expected, "x", color=f"C{p}", markersize=8)
        ax.set_xticks(x, labels, fontsize="small")
        ax.set(ylabel="Wz [-]", title="ride quality" if index == "quality" else "ride comfort")
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize="small")
    try:
        return save_figure(fig, path, dpi=100)
    finally:
        plt.close(fig)


# -- frequency domain ---------------------------------------------------------------------------

def actuator_statistics(models, speeds, track_a, normalisation: str = "one-sided",
                        f_hz=reference.RMS_GRID_HZ) -> dict:
    """RMS actuator force [N] and mean actuator power [W] of each bogie (front, rear), shape
    (models, speeds, 2), from the closed-loop receptances (module docstring). Models without
    ``secondary_feedback`` have no actuator: 0."""
    f = np.asarray(f_hz, dtype=float)
    w = 2 * np.pi * f
    receptance = axle_receptance(models, f)                        # (m, f, n, 4)
    out = {"force_rms_n": np.zeros((len(models), len(speeds), 2)),
           "mean_power_w": np.zeros((len(models), len(speeds), 2))}
    gains = np.stack([np.zeros(f.shape, complex) if m.secondary_feedback is None
                      else np.broadcast_to(m.secondary_feedback(f), f.shape) for m in models])
    pivots = np.stack([[m.carbody_point_row(m.point_front), m.carbody_point_row(m.point_rear)]
                       for m in models])                           # (m, 2, n)
    elements = np.stack([[m.elements[0].g_q, m.elements[1].g_q] for m in models])
    with np.errstate(divide="ignore", invalid="ignore"):
        track = np.where(f > 0, temporal_psd(f[None, :], np.asarray(speeds)[:, None], track_a,
                                             normalisation), 0.0)   # (speeds, f)
    for s, v in enumerate(speeds):
        phases = geometric_phases(models[0].axle_offsets, f, v)     # (f, 4)
        q = np.einsum("mfnj,fj->mfn", receptance, phases)
        velocity = 1j * w[None, :, None] * np.einsum("mbn,mfn->mfb", pivots, q)
        force = gains[..., None] * velocity
        stroke_rate = 1j * w[None, :, None] * np.einsum("mbn,mfn->mfb", elements, q)
        g1 = track[s][None, :, None]
        out["force_rms_n"][:, s] = np.sqrt(np.trapezoid(np.abs(force)**2 * g1, f, axis=1))
        out["mean_power_w"][:, s] = np.trapezoid((force.conj() * stroke_rate).real * g1, f, axis=1)
    return out


#: the study's grids: skyhook gains [N s/m], speeds [km/h], actuator lags [s]
STUDY_GAINS = np.array([0.0, 1e4, 2e4, 4e4, 6e4, 8e4, 1.2e5, 1.6e5, 2.4e5])
STUDY_SPEEDS_KMH = np.arange(20.0, 300.5, 10.0)
STUDY_LAGS_S = np.array([0.0, 0.005, 0.01, 0.02, 0.04, 0.08])
#: the gains drawn against speed, and the gain of the lag and saturation studies [N s/m]
SHOWN_GAINS = (4e4, 1.6e5)
LAG_GAIN = 8e4
#: force limits of the time-domain saturation runs, as a fraction of the unlimited RMS [-]
LIMIT_FRACTIONS = (0.0, 2.0, 1.0, 0.5)
STEP_S = 0.002


def output_names() -> tuple[str, ...]:
    """The files :func:`write_active` writes."""
    return ("summary.md", "active_wz_speed.png", "active_gain.png", "active_actuator.png",
            "active_lag.png", "active_grid.csv", "active_lag.csv", "active_saturation.csv")


def write_active(out: Path, track_a: float, vehicle_fmu: Path | None = None,
                 skyhook_fmu: Path | None = None, saturation_s: float = 60.0,
                 log_dir: Path | None = None, command: str = "railride study active"):
    """The study: figures, tables and summary.md into ``out``; the paths written."""
    import pandas as pd

    from railride.files import pyplot, save_figure, write_csv, write_text

    params = VehicleParameters()
    speeds = STUDY_SPEEDS_KMH / 3.6
    models = [reference.active_model(params, g, 0.0, STEP_S) for g in STUDY_GAINS]
    study = reference.wz_study(models, speeds, POINTS, track_a)
    n_mv = reference.mean_comfort_vertical(models, speeds, POINTS, track_a)[0]
    actuator = actuator_statistics(models, speeds, track_a)
    rows = []
    for g, gain in enumerate(STUDY_GAINS):
        for s, v in enumerate(STUDY_SPEEDS_KMH):
            for p, point in enumerate(POINTS):
                rows.append({"skyhook_gain_ns_m": gain, "speed_kmh": v, "point": point,
                             "wz_quality": study["quality", "energy"][g, s, p],
                             "wz_comfort": study["comfort", "energy"][g, s, p],
                             "n_mv_vertical": n_mv[g, s, p],
                             "force_rms_front_n": actuator["force_rms_n"][g, s, 0],
                             "force_rms_rear_n": actuator["force_rms_n"][g, s, 1],
                             "mean_power_front_w": actuator["mean_power_w"][g, s, 0],
                             "mean_power_rear_w": actuator["mean_power_w"][g, s, 1]})
    grid = pd.DataFrame(rows)
    lag_models = [reference.active_model(params, LAG_GAIN, tau, STEP_S) for tau in STUDY_LAGS_S]
    lag_speeds = np.array([160.0, 250.0]) / 3.6
    lag_wz = reference.wz_study(lag_models, lag_speeds, POINTS, track_a)
    lag = pd.DataFrame([{"actuator_time_constant_s": tau, "speed_kmh": v * 3.6, "point": point,
                         "wz_quality": lag_wz["quality", "energy"][t, s, p],
                         "wz_comfort": lag_wz["comfort", "energy"][t, s, p]}
                        for t, tau in enumerate(STUDY_LAGS_S) for s, v in enumerate(lag_speeds)
                        for p, point in enumerate(POINTS)])
    # saturation: time domain, the only place a force limit is (the loop is then not linear)
    unlimited = actuator_statistics([reference.active_model(params, LAG_GAIN, 0.0, STEP_S)],
                                    [160 / 3.6], track_a)["force_rms_n"][0, 0].max()
    settings = RunSettings(duration_s=saturation_s, warm_up_s=5.0, sample_rate_hz=1 / STEP_S)
    cases = [ActiveCase(160.0, LAG_GAIN, 1, 0.0, round(fr * unlimited, 0), track_a)
             for fr in LIMIT_FRACTIONS]
    with tempfile.TemporaryDirectory(prefix="railride_active_") as tmp:
        results = run_active(cases, settings, vehicle_fmu, skyhook_fmu,
                             Path(tmp) if log_dir is None else log_dir)
    passive_td = reference.wz([models[0]], [160 / 3.6], POINTS, track_a, "comfort")[0, 0]
    saturation = pd.DataFrame([{"actuator_force_limit_n": r.case.force_limit,
                                "limit_over_unlimited_rms": fr, "point": point,
                                "wz_comfort_time_domain": r.measured["comfort"][p],
                                "wz_quality_time_domain": r.measured["quality"][p],
                                "wz_comfort_linear_reference": r.expected["comfort"][p],
                                "wz_comfort_passive_reference": passive_td[p],
                                "sd_records": r.sd_records["comfort"][p],
                                "force_rms_front_n": r.force_rms_n[0],
                                "force_rms_rear_n": r.force_rms_n[1]}
                               for fr, r in zip(LIMIT_FRACTIONS, results)
                               for p, point in enumerate(POINTS)])
    files = [write_csv(grid, out / "active_grid.csv"), write_csv(lag, out / "active_lag.csv"),
             write_csv(saturation, out / "active_saturation.csv")]
    plt = pyplot()
    files += _figures(plt, save_figure, out, study, n_mv, actuator, lag_wz, track_a)
    text = _summary(study, n_mv, actuator, lag_wz, saturation, unlimited, settings, command,
                    files)
    files.append(write_text(out / "summary.md", text))
    return files


def _ranges(values) -> str:
    """Speeds on the grid as runs, "20-60, 150-300" [km/h]."""
    step = STUDY_SPEEDS_KMH[1] - STUDY_SPEEDS_KMH[0]
    runs, start = [], None
    for i, v in enumerate(values):
        if start is None:
            start = v
        if i + 1 == len(values) or values[i + 1] - v > step + 1e-9:
            runs.append(f"{start:g}" if start == v else f"{start:g}-{v:g}")
            start = None
    return ", ".join(runs)


def _index(gain: float) -> int:
    return int(np.flatnonzero(STUDY_GAINS == gain)[0])


def _speed(v: float) -> int:
    return int(np.flatnonzero(STUDY_SPEEDS_KMH == v)[0])


def _figures(plt, save_figure, out, study, n_mv, actuator, lag_wz, track_a):
    files = []
    colours = {"centre": "C0", "front": "C1", "rear": "C2"}
    # the figure a reader looks at first: Wz against speed, passive against skyhook
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), constrained_layout=True)
    fig.suptitle(f"Skyhook control of the secondary suspension: Wz against speed (ORE B176, "
                 f"A = {track_a:.4g} m rad; passive dashed, skyhook solid)")
    for ax, index in zip(axes, INDICES):
        for p, point in enumerate(POINTS):
            ax.plot(STUDY_SPEEDS_KMH, study[index, "energy"][0, :, p], "--",
                    color=colours[point], label=f"{point}, passive")
            for gain, width in zip(SHOWN_GAINS, (1.2, 2.2)):
                ax.plot(STUDY_SPEEDS_KMH, study[index, "energy"][_index(gain), :, p], "-",
                        color=colours[point], linewidth=width,
                        label=f"{point}, C = {gain / 1e3:g} kN.s/m")
        ax.set(xlabel="speed [km/h]", ylabel="Wz [-]",
               title="ride quality" if index == "quality" else "ride comfort")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small", ncol=3)
    files.append(save_figure(fig, out / "active_wz_speed.png", dpi=100))
    plt.close(fig)

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5), constrained_layout=True)
    fig.suptitle("against the skyhook gain C, at 160 km/h (solid) and 250 km/h (dashed)")
    for v, style in ((160.0, "-"), (250.0, "--")):
        s = _speed(v)
        for p, point in enumerate(POINTS):
            axes[0].plot(STUDY_GAINS / 1e3, study["quality", "energy"][:, s, p], style,
                         color=colours[point], label=f"{point}, {v:g} km/h")
            axes[1].plot(STUDY_GAINS / 1e3, study["comfort", "energy"][:, s, p], style,
                         color=colours[point])
            axes[2].plot(STUDY_GAINS / 1e3, n_mv[:, s, p], style, color=colours[point])
    for ax, label in zip(axes, ("Wz ride quality [-]", "Wz ride comfort [-]",
                                "EN 12299 N_MV, vertical only [-]")):
        ax.set(xlabel="skyhook gain C [kN.s/m]", ylabel=label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="x-small")
    files.append(save_figure(fig, out / "active_gain.png", dpi=100))
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    fig.suptitle("the actuators: RMS force and mean power per bogie against the gain")
    for v, style in ((160.0, "-"), (250.0, "--")):
        s = _speed(v)
        for b, bogie in enumerate(("front", "rear")):
            axes[0].plot(STUDY_GAINS / 1e3, actuator["force_rms_n"][:, s, b] / 1e3, style,
                         color=f"C{b + 1}", label=f"{bogie} bogie, {v:g} km/h")
            axes[1].plot(STUDY_GAINS / 1e3, actuator["mean_power_w"][:, s, b], style,
                         color=f"C{b + 1}")
    axes[0].set(xlabel="skyhook gain C [kN.s/m]", ylabel="RMS actuator force [kN]")
    axes[1].set(xlabel="skyhook gain C [kN.s/m]",
                ylabel="mean power delivered to the vehicle [W] (< 0: absorbed)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small")
    files.append(save_figure(fig, out / "active_actuator.png", dpi=100))
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    fig.suptitle(f"actuator lag: Wz ride comfort at C = {LAG_GAIN / 1e3:g} kN.s/m against the "
                 "time constant (the dotted lines: passive)")
    for ax, (s, v) in zip(axes, enumerate((160.0, 250.0))):
        for p, point in enumerate(POINTS):
            ax.plot(STUDY_LAGS_S * 1e3, lag_wz["comfort", "energy"][:, s, p], "o-",
                    color=colours[point], label=point)
            ax.axhline(study["comfort", "energy"][0, _speed(v), p], color=colours[point],
                       linestyle=":")
        ax.set(xlabel="actuator time constant [ms]", ylabel="Wz ride comfort [-]",
               title=f"{v:g} km/h")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    files.append(save_figure(fig, out / "active_lag.png", dpi=100))
    plt.close(fig)
    return files


def _summary(study, n_mv, actuator, lag_wz, saturation, unlimited, settings, command,
             files) -> str:
    def drop(index, gain, v, p):
        s = _speed(v)
        return 1 - study[index, "energy"][_index(gain), s, p] / study[index, "energy"][0, s, p]

    lines = ["# Active secondary suspension: skyhook control", "",
             f"Generated by `{command}`. Frequency domain: the closed loop of the vehicle and its "
             "skyhook controller (`reference.active_model`: per bogie F = -C v on the carbody's "
             "absolute velocity above the pivot, the co-simulation's one-step delay and hold at "
             f"{1e3 * STEP_S:g} ms), Wz by the energy method, EN 12299 N_MV of the vertical "
             "vibration, the actuators' RMS force and mean power. Time domain: the force limit, "
             f"{len(LIMIT_FRACTIONS)} co-simulations of {settings.duration_s:g} s (railride "
             "cosim, the vehicle FMU and the Skyhook FMU).", "",
             "Look first at `active_wz_speed.png`.", "",
             "## Passive against skyhook: Wz (quality / comfort) and N_MV", "",
             "| V [km/h] | C [N.s/m] | centre | front | rear | N_MV centre | front | rear |",
             "|---|---|---|---|---|---|---|---|"]
    for v in (160.0, 250.0):
        for gain in (0.0, *SHOWN_GAINS):
            g, s = _index(gain), _speed(v)
            cells = [f"{study['quality', 'energy'][g, s, p]:.3f} / "
                     f"{study['comfort', 'energy'][g, s, p]:.3f}" for p in range(3)]
            lines.append(f"| {v:g} | {'passive' if gain == 0 else f'{gain:g}'} | "
                         + " | ".join(cells) + " | "
                         + " | ".join(f"{n_mv[g, s, p]:.3f}" for p in range(3)) + " |")
    g_hi = SHOWN_GAINS[-1]
    best = {p: STUDY_SPEEDS_KMH[np.argmax([drop("comfort", g_hi, v, p) for v in STUDY_SPEEDS_KMH])]
            for p in range(3)}
    lines += ["", "## Where it pays off", ""]
    for gain in SHOWN_GAINS:
        for v in (160.0, 250.0):
            lines.append(f"- C = {gain:g} N.s/m at {v:g} km/h lowers ride comfort Wz by "
                         + ", ".join(f"{100 * drop('comfort', gain, v, p):.1f} % at the {pt}"
                                     for p, pt in enumerate(POINTS)) + ".")
    ratio = np.array([[drop("comfort", g_hi, v, p) for v in STUDY_SPEEDS_KMH] for p in range(3)])
    # where the points above the bogies gain at least twice what the centre gains
    marked = (np.minimum(ratio[1], ratio[2]) >= 2 * ratio[0])
    lines += [
        f"- The largest reduction of ride comfort Wz at C = {g_hi:g} N.s/m is at "
        + ", ".join(f"{best[p]:g} km/h ({POINTS[p]}, {100 * ratio[p].max():.1f} %)"
                    for p in range(3)) + ".",
        (f"- Above both bogies the reduction is at least twice the centre's at "
         f"{_ranges(STUDY_SPEEDS_KMH[marked])} km/h (C = {g_hi:g} N.s/m): there the carbody's "
         "pitch, which the points above the bogies feel and the centre does not, carries most "
         "of their vibration, and skyhook damps it. At the other speeds the centre's reduction "
         "is more than half theirs: the carbody's bounce, which skyhook damps too, carries much "
         "of the vibration at every point."
         if marked.any() else
         f"- At no speed does the reduction above both bogies reach twice the centre's "
         f"(C = {g_hi:g} N.s/m)."),
    ]
    s160 = _speed(160.0)
    lines += ["", "## The actuators", "",
              "| C [N.s/m] | RMS force front / rear at 160 km/h [N] | mean power front / rear [W] |",
              "|---|---|---|"]
    for gain in (1e4, *SHOWN_GAINS, STUDY_GAINS[-1]):
        g = _index(gain)
        lines.append(f"| {gain:g} | {actuator['force_rms_n'][g, s160, 0]:.0f} / "
                     f"{actuator['force_rms_n'][g, s160, 1]:.0f} | "
                     f"{actuator['mean_power_w'][g, s160, 0]:.1f} / "
                     f"{actuator['mean_power_w'][g, s160, 1]:.1f} |")
    sign = "absorb" if (actuator["mean_power_w"][1:] < 0).all() else "deliver (somewhere)"
    lines += ["", f"- On average the actuators {sign} power: skyhook control here works as a "
              "damper would, so a semi-active damper could realise most of it." if sign ==
              "absorb" else f"- On average the actuators {sign} power to the vehicle: skyhook "
              "needs a fully active actuator there.", ""]
    lines += ["## Actuator lag", "",
              f"Wz ride comfort at C = {LAG_GAIN:g} N.s/m against the actuator's time constant:",
              "", "| τ [ms] | 160 km/h centre / front / rear | 250 km/h centre / front / rear |",
              "|---|---|---|"]
    for t, tau in enumerate(STUDY_LAGS_S):
        lines.append(f"| {1e3 * tau:g} | " + " | ".join(
            " / ".join(f"{lag_wz['comfort', 'energy'][t, s, p]:.3f}" for p in range(3))
            for s in range(2)) + " |")
    benefit = lag_wz["comfort", "energy"][:, 0, 1]
    passive_front = study["comfort", "energy"][0, s160, 1]
    kept = (passive_front - benefit) / (passive_front - benefit[0])
    half = STUDY_LAGS_S[np.flatnonzero(kept < 0.5)[0]] if (kept < 0.5).any() else None
    lines += ["", "- Above the front bogie at 160 km/h, the lag keeps " + ", ".join(
        f"{100 * k:.0f} % at {1e3 * tau:g} ms" for tau, k in zip(STUDY_LAGS_S[1:], kept[1:]))
        + " of the ideal actuator's reduction"
        + (f"; it halves by {1e3 * half:g} ms." if half is not None else "."), ""]
    lines += ["## Force limit (time domain)", "",
              f"C = {LAG_GAIN:g} N.s/m at 160 km/h, ideal actuator, the limit a multiple of the "
              f"unlimited RMS force ({unlimited:.0f} N, the larger bogie's); "
              f"{settings.duration_s:g} s co-simulations after a {settings.warm_up_s:g} s "
              "warm-up on one track realisation (seed 1). The statistical spread of Wz for this "
              f"length is {100 * saturation['sd_records'].min():.1f}-"
              f"{100 * saturation['sd_records'].max():.1f} % (σ_rec); every run meets the same "
              "realisation, so the differences between rows are better determined than that, "
              "and the unlimited run against its linear reference shows the realisation's own "
              "offset.", "",
              "| limit [N] | limit / RMS | Wz comfort centre / front / rear | RMS force front / rear [N] |",
              "|---|---|---|---|"]
    for limit, part in saturation.groupby("actuator_force_limit_n", sort=False):
        fraction = part['limit_over_unlimited_rms'].iloc[0]
        lines.append(f"| {'none' if limit == 0 else f'{limit:g}'} | "
                     f"{'-' if limit == 0 else f'{fraction:g}'} | "
                     + " / ".join(f"{w:.3f}" for w in part["wz_comfort_time_domain"]) + " | "
                     f"{part['force_rms_front_n'].iloc[0]:.0f} / "
                     f"{part['force_rms_rear_n'].iloc[0]:.0f} |")
    passive = saturation["wz_comfort_passive_reference"].iloc[:3].to_numpy()
    linear = saturation["wz_comfort_linear_reference"].iloc[:3].to_numpy()
    lines += ["", "References at 160 km/h (frequency domain), Wz comfort centre / front / rear: "
              "passive " + " / ".join(f"{w:.3f}" for w in passive) + ", skyhook without a limit "
              + " / ".join(f"{w:.3f}" for w in linear) + ".", "", "## Files", ""]
    lines += [f"- `{f.name}`" for f in files]
    return "\n".join(lines) + "\n"
