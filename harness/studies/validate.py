"""Validation of the FMU against the frequency-domain reference: Wz measured on logged runs.

:func:`run_validation` runs each :class:`Case` through the harness into MCAP, reads the
carbody accelerations back and compares Wz with the reference and its statistical uncertainty
(see ``railride validate --help`` for the method); :func:`table`, :func:`write_plots` and
:func:`summary_text` render the result.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from railride.comfort.ride_index import INDICES, METHODS, wz_from_signal
from railride.errors import RunError, UserError
from railride.files import pyplot, save_figure
from railride.fmi.runner import FmuRunner
from railride.fmi.simulate import (
    SimulationConfig,
    check_sample_rate,
    resolve_parameters,
    simulate,
)
from railride.log.reader import SignalReader, UniformSampler
from railride.log.writer import output_names
from railride.studies import reference
from railride_model.interface import simulator_from_values, spectrum_from_values, vehicle_from_values
from railride_model.track import NORMALISATIONS, TRACK_QUALITY_A
from railride_model.vehicle import VehicleModel

POINTS = reference.POINT_NAMES
TOPIC = "/carbody/acceleration"
DEFAULT_OUT = Path("artifacts") / "validation"
#: the transient is over once the difference stays below this fraction of the steady RMS [-]
SETTLED_FRACTION = 0.01
#: length of the transient comparison, a whole number of records [s]
TRANSIENT_WINDOW_S = 30.0
#: the transient figure draws the largest |difference| in each window of this length, its
#: envelope [s]. Between the peaks the difference crosses zero, and samples near a crossing dip
#: to the rounding of the arithmetic (1e-16 of the RMS), which another BLAS kernel, summation
#: order or machine computes otherwise: drawn sample by sample, those dips changed the figure's
#: bytes while every number stayed the same. Half a second holds half a period of the slowest
#: mode (carbody bounce, 1.18 Hz), so every window holds a peak.
TRANSIENT_ENVELOPE_S = 0.5
#: the issue's acceptance figure for the energy method on 300 s runs [-]
ENERGY_ACCEPTANCE = 0.03
#: the figures of :func:`write_plots`
PLOT_FILES = ("validation_wz.png", "validation_deviation.png", "validation_transient.png")


@dataclass(frozen=True)
class Case:
    """One validation run; ``track`` is a label of :func:`track_settings`;
    ``bending_frequency_hz`` 0 is the FMU's rigid carbody [Hz]."""

    track: str
    speed_kmh: float
    seed: int
    bending_frequency_hz: float = 0.0

    @property
    def label(self) -> str:
        """Track, speed and carbody in words."""
        carbody = (f", f_v {self.bending_frequency_hz:g} Hz" if self.bending_frequency_hz
                   else "")
        return f"{self.track} track, {self.speed_kmh:g} km/h{carbody}"


def track_labels(spectrum: str = "ore", qualities=("good", "poor"), classes=(6,)) -> list[str]:
    """The track labels of a validation: ORE B176 qualities, "fra<class>" or "tbt3352"."""
    if spectrum == "ore":
        return list(qualities)
    if spectrum == "fra":
        return [f"fra{c}" for c in classes]
    return [spectrum]


def track_settings(label: str) -> dict:
    """The :class:`SimulationConfig` track fields of a label of :func:`track_labels`."""
    if label.startswith("fra"):
        return {"track_spectrum": "fra", "track_class": int(label[3:])}
    if label in TRACK_QUALITY_A:
        return {"track": label}
    return {"track_spectrum": label}


@dataclass(frozen=True)
class RunSettings:
    """How every run is simulated and analysed."""

    duration_s: float = 300.0
    warm_up_s: float = 10.0
    sample_rate_hz: float = 500.0
    record_s: float = 5.0

    def check(self) -> None:
        """Refuse settings that cannot give a Wz [UserError]."""
        if not (np.isfinite(self.record_s) and self.record_s > 0):
            raise UserError(f"--record-s must be positive [s]; got {self.record_s!r}")
        if not (np.isfinite(self.duration_s) and self.duration_s >= self.record_s):
            raise UserError(f"--duration-s must hold at least one record of {self.record_s:g} s "
                            f"[s]; got {self.duration_s!r}")
        if not (np.isfinite(self.warm_up_s) and self.warm_up_s >= 0):
            raise UserError(f"--warm-up-s must be non-negative [s]; got {self.warm_up_s!r}")
        check_sample_rate(self.sample_rate_hz, "--sample-rate-hz")
        steps = self.warm_up_s * self.sample_rate_hz
        if abs(steps - round(steps)) > 1e-6:
            raise UserError(f"--warm-up-s must be a whole number of steps of "
                            f"{1 / self.sample_rate_hz:g} s [s]; got {self.warm_up_s!r}")

    def memory_bytes(self) -> float:
        """Memory the analysis of one run takes: the accelerations at three points, read back
        whole, and a few copies of them (the analysed part, the spliced transient) [bytes]."""
        samples = (self.warm_up_s + self.duration_s) * self.sample_rate_hz + 1
        return 6 * len(POINTS) * 8.0 * samples

    @property
    def transient_s(self) -> float:
        """Length of the transient comparison: whole records, at most TRANSIENT_WINDOW_S [s]."""
        records = max(1, int(min(TRANSIENT_WINDOW_S, self.duration_s) // self.record_s))
        return records * self.record_s


@dataclass
class Transient:
    """The start-up transient of one run, measured against the logged (steady) run."""

    t_s: np.ndarray
    #: simulator started quasi-statically minus the logged run, (points, samples) [m/s^2]
    difference_m_s2: np.ndarray
    #: RMS of the logged run over the analysed part, (points,) [m/s^2]
    rms_m_s2: np.ndarray
    #: time after which |difference| stays below SETTLED_FRACTION of the RMS, (points,) [s]
    settle_s: np.ndarray
    #: relative change of the energy-form Wz of the analysed run had it started with this
    #: transient, {index: (points,)} [-]
    wz_change: dict
    #: largest |difference| in the last record over the RMS: the FMU runs its simulator [-]
    residual: float


@dataclass
class CaseResult:
    """Measured and expected Wz of one run."""

    case: Case
    track_a: float
    #: the track spectrum the run realised (railride_model.track.Spectrum)
    spectrum: object
    normalisation: str
    settings: RunSettings
    #: (index, method) -> Wz at POINTS measured after the warm-up [-]
    measured: dict
    #: (index, method) -> Wz at POINTS by the frequency-domain reference [-]
    expected: dict
    #: index -> relative SD of the energy Wz: ideal estimate, post-processor's records [-]
    sd_ideal: dict
    sd_records: dict
    transient: Transient
    wall_s: float
    #: the FMU's parameter values of the run, by FMI name
    values: dict

    def deviation(self, index: str, method: str) -> np.ndarray:
        """Measured over expected, minus one, at POINTS [-]."""
        return self.measured[index, method] / self.expected[index, method] - 1.0


def _read_accelerations(log: Path) -> tuple[np.ndarray, float]:
    """The carbody accelerations at POINTS from a log, uniformly sampled [m/s^2], and fs [Hz]."""
    reader = SignalReader(log, TOPIC, list(POINTS))
    sampler = UniformSampler()
    blocks = [sampler.feed(t, x) for t, x in reader.blocks()]
    # the log was written a moment ago by this process: anything wrong with it is a failed run
    if not reader.recovery.complete:
        raise RunError(f"{log}: " + reader.recovery.summary(
            TOPIC, sampler.report.n_out / sampler.sample_rate_hz))
    if sampler.report.resampled or sampler.report.gaps:
        raise RunError(f"{log}: " + (sampler.report.warning(TOPIC)
                                     or sampler.report.gap_warning(TOPIC)))
    return np.concatenate(blocks, axis=1), sampler.sample_rate_hz


def _transient(values, settings: RunSettings, logged: np.ndarray, fs: float,
               measured_energy: dict) -> Transient:
    """Restart the FMU's simulator quasi-statically at the end of the warm-up; compare with the log."""
    sim = simulator_from_values(values)
    names = [o.name for o in sim.outputs]
    rows = [names.index(f"carbody.acc_{p}") for p in POINTS]
    h = 1.0 / fs
    first = int(round(settings.warm_up_s * fs))
    n = int(round(settings.transient_s * fs))
    started = np.empty((len(POINTS), n + 1))
    # the same track, met from its quasi-static state at the end of the warm-up
    sim.initialise(first * h)
    started[:, 0] = sim.output_values()[rows]
    for k in range(n):
        sim.step((first + k) * h, h)
        started[:, k + 1] = sim.output_values()[rows]
    steady = logged[:, first:first + n + 1]
    difference = started - steady
    analysed = logged[:, first:first + int(round(settings.duration_s * fs)) + 1]
    rms = np.sqrt(np.mean(analysed**2, axis=1))
    t = np.arange(n + 1) * h
    above = np.abs(difference) > SETTLED_FRACTION * rms[:, None]
    last_above = np.array([np.flatnonzero(a)[-1] if a.any() else -1 for a in above])
    settle = (last_above + 1) * h
    spliced = np.concatenate([started[:, :n], analysed[:, n:]], axis=1)
    change = {index: wz_from_signal(spliced, fs, index, method="energy",
                                    record_s=settings.record_s)
              / measured_energy[index] - 1.0 for index in INDICES}
    tail = int(round(settings.record_s * fs))
    residual = float(np.max(np.abs(difference[:, -tail:]) / rms[:, None]))
    return Transient(t, difference, rms, settle, change, residual)


def run_case(case: Case, settings: RunSettings, runner: FmuRunner, log: Path) -> CaseResult:
    """Simulate one case through the harness into ``log`` and compare it with the reference.

    Parameters
    ----------
    case
        Track level, speed and seed of the run.
    settings
        Duration, warm-up, sample rate and record length.
    runner
        Open FMU (reset between runs).
    log
        Where the MCAP log goes.
    """
    settings.check()
    started = time.monotonic()
    config = SimulationConfig(out=log, speed_kmh=case.speed_kmh,
                              duration_s=settings.warm_up_s + settings.duration_s,
                              sample_rate_hz=settings.sample_rate_hz, seed=case.seed,
                              bending_frequency_hz=case.bending_frequency_hz or None,
                              **track_settings(case.track))
    values = runner.parameter_values(resolve_parameters(config, runner))
    outcome = simulate(config, runner=runner, command="railride validate")
    outcome.check(f"the run ({case.label})")
    x, fs = _read_accelerations(log)
    first = int(round(settings.warm_up_s * fs))
    analysed = x[:, first:first + int(round(settings.duration_s * fs)) + 1]
    measured = {(i, m): wz_from_signal(analysed, fs, i, method=m, record_s=settings.record_s)
                for i in INDICES for m in METHODS}
    model = VehicleModel(vehicle_from_values(values))
    speed = [values["speed"]]
    spectrum = spectrum_from_values(values)
    normalisation = NORMALISATIONS[values["track.normalisation"] - 1]
    expected = reference.wz_study([model], speed, POINTS, spectrum, INDICES, METHODS,
                                  normalisation, record_s=settings.record_s)
    expected = {key: v[0, 0] for key, v in expected.items()}
    sd_ideal = {i: reference.relative_sd_of_energy_wz([model], speed, POINTS, spectrum,
                                                      settings.duration_s, i, normalisation)[0, 0]
                for i in INDICES}
    sd_records = {i: reference.relative_sd_of_recorded_energy_wz(
        [model], speed, POINTS, spectrum, settings.duration_s, settings.record_s, i,
        normalisation)[0, 0] for i in INDICES}
    transient = _transient(values, settings, x, fs,
                           {i: measured[i, "energy"] for i in INDICES})
    return CaseResult(case, values["track.A"], spectrum, normalisation, settings, measured,
                      expected, sd_ideal, sd_records, transient, time.monotonic() - started, dict(values))


def run_validation(cases, settings: RunSettings, fmu: Path | None, log_dir: Path,
                   progress=None) -> list[CaseResult]:
    """Every case on one FMU instance; ``progress(i, result)`` after each [-]."""
    settings.check()
    if fmu is None:
        from railride.fmi.build import ensure_fmu

        fmu = ensure_fmu()
    results = []
    with FmuRunner(fmu, output_names()) as runner:
        for i, case in enumerate(cases):
            bending = f"_fv{case.bending_frequency_hz:g}" if case.bending_frequency_hz else ""
            log = log_dir / f"{case.track}_{case.speed_kmh:g}kmh{bending}_seed{case.seed}.mcap"
            results.append(run_case(case, settings, runner, log))
            if progress is not None:
                progress(i, results[-1])
    return results


# ----------------------------------------------------------------------------- outputs

def table(results: list[CaseResult]):
    """One row per run, point, index and method (pandas DataFrame)."""
    import pandas as pd

    rows = []
    for r in results:
        for index in INDICES:
            for method in METHODS:
                dev = r.deviation(index, method)
                for p, point in enumerate(POINTS):
                    energy = method == "energy"
                    rows.append({
                        "track": r.case.track, "track_a_m_rad": r.track_a, "seed": r.case.seed,
                        "speed_kmh": r.case.speed_kmh,
                        "bending_frequency_hz": r.case.bending_frequency_hz,
                        "point": point, "index": index,
                        "method": method, "duration_s": r.settings.duration_s,
                        "sample_rate_hz": r.settings.sample_rate_hz,
                        "wz_time_domain": r.measured[index, method][p],
                        "wz_frequency_domain": r.expected[index, method][p],
                        "deviation": dev[p],
                        "sd_ideal": r.sd_ideal[index][p] if energy else np.nan,
                        "sd_records": r.sd_records[index][p] if energy else np.nan,
                        "deviation_in_sd_records": dev[p] / r.sd_records[index][p] if energy else np.nan,
                        "deviation_in_sd_ideal": dev[p] / r.sd_ideal[index][p] if energy else np.nan,
                        "transient_settle_s": r.transient.settle_s[p],
                        "transient_wz_change": r.transient.wz_change[index][p] if energy else np.nan,
                    })
    return pd.DataFrame(rows)


def write_plots(results: list[CaseResult], out: Path) -> list[Path]:
    """Wz time vs frequency domain, deviations in sigma, and the start-up transients."""
    plt = pyplot()
    paths = []
    # one row of panels per track and carbody (rigid, or flexible at one bending frequency)
    groups = list(dict.fromkeys((r.case.track, r.case.bending_frequency_hz) for r in results))
    settings = results[0].settings
    speeds_kmh = np.arange(20.0, 300.5, 2.0)
    fig, axes = plt.subplots(len(groups), 2, figsize=(12, 4.2 * len(groups)), squeeze=False,
                             constrained_layout=True)
    fig.suptitle(f"energy-method Wz: {settings.duration_s:g} s runs, FMU → MCAP → post-processor "
                 f"(markers, ±2σ_rec)\nagainst the frequency-domain reference (lines)")
    for row, (track, f_v) in enumerate(groups):
        mine = [r for r in results if (r.case.track, r.case.bending_frequency_hz) == (track, f_v)]
        model = VehicleModel(vehicle_from_values(mine[0].values))
        carbody = f", flexible carbody f_v = {f_v:g} Hz" if f_v else ""
        expected = reference.wz_study([model], speeds_kmh / 3.6, POINTS, mine[0].spectrum, INDICES,
                                      ("energy",), mine[0].normalisation)
        for col, index in enumerate(INDICES):
            ax = axes[row, col]
            for p, point in enumerate(POINTS):
                line, = ax.plot(speeds_kmh, expected[index, "energy"][0, :, p], label=point)
                v = np.array([r.case.speed_kmh for r in mine]) + (p - 1) * 3.0
                w = np.array([r.measured[index, "energy"][p] for r in mine])
                sd = np.array([r.sd_records[index][p] * r.expected[index, "energy"][p] for r in mine])
                ax.errorbar(v, w, yerr=2 * sd, fmt="o", color=line.get_color(), capsize=3,
                            markersize=4)
            ax.set(xlabel="speed V [km/h]", ylabel="Wz [-]",
                   title=f"{'ride quality' if index == 'quality' else 'ride comfort'}, {track} "
                         f"track ({mine[0].spectrum.label}){carbody}")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize="small", loc="lower right")
    paths.append(save_figure(fig, out / PLOT_FILES[0], dpi=100))
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(12, 4.5), constrained_layout=True)
    labels = [f"{r.case.track}\n{r.case.speed_kmh:g} km/h\n"
              + (f"f_v {r.case.bending_frequency_hz:g} Hz\n" if r.case.bending_frequency_hz else "")
              + f"seed {r.case.seed}" for r in results]
    markers = {"quality": "o", "comfort": "s"}
    for p, point in enumerate(POINTS):
        for index in INDICES:
            z = [r.deviation(index, "energy")[p] / r.sd_records[index][p] for r in results]
            ax.plot(np.arange(len(results)) + (p - 1) * 0.12, z, markers[index], color=f"C{p}",
                    label=f"{point}, {index}")
    for k, style in ((2, "--"), (3, ":")):
        for sign in (1, -1):
            ax.axhline(sign * k, color="0.5", linestyle=style, linewidth=1)
    ax.axhline(0, color="0.3", linewidth=0.8)
    ax.set_xticks(np.arange(len(results)), labels, fontsize="small")
    ax.set(ylabel="(Wz_time / Wz_frequency − 1) / σ [-]",
           title=f"energy-method deviation in units of the relative SD of the recorded estimate "
                 f"({settings.duration_s:g} s, {settings.record_s:g} s Hann records); "
                 f"dashed ±2σ, dotted ±3σ")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize="small", ncol=3)
    paths.append(save_figure(fig, out / PLOT_FILES[1], dpi=100))
    plt.close(fig)

    paths.append(write_transient_plot(results, out / PLOT_FILES[2]))
    return paths


def write_transient_plot(results: list[CaseResult], path: Path) -> Path:
    """The start-up transients of the runs: the envelope of |difference| over the RMS (its
    largest value in each TRANSIENT_ENVELOPE_S), at the middle of each window, against time."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(POINTS), figsize=(14, 4.2), sharey=True,
                             constrained_layout=True)
    fig.suptitle("start-up transient: simulator started quasi-statically minus the steady logged "
                 f"run, largest in each {TRANSIENT_ENVELOPE_S:g} s, over the run's RMS")
    for p, (ax, point) in enumerate(zip(axes, POINTS)):
        for r in results:
            tr = r.transient
            n = max(1, int(round(TRANSIENT_ENVELOPE_S / (tr.t_s[1] - tr.t_s[0]))))
            starts = np.arange(0, tr.t_s.size - n + 1, n)  # whole windows only
            peaks = np.maximum.reduceat(np.abs(tr.difference_m_s2[p]), starts)
            ax.semilogy(tr.t_s[starts + n // 2], peaks / tr.rms_m_s2[p], linewidth=0.9,
                        label=r.case.label)
        ax.axhline(SETTLED_FRACTION, color="0.3", linestyle="--", linewidth=1)
        ax.set(xlabel="time since the quasi-static start [s]", title=point, ylim=(1e-12, 10))
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel(f"largest |difference| in {TRANSIENT_ENVELOPE_S:g} s / RMS [-]")
    axes[-1].legend(fontsize="small")
    try:
        return save_figure(fig, path, dpi=100)
    finally:
        plt.close(fig)


def _md_table(headers, rows) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def summary_text(results: list[CaseResult], frame, files: list[Path], command: str) -> str:
    """validation.md, every number taken from the results."""
    s = results[0].settings
    energy = frame[frame["method"] == "energy"]
    dev = energy["deviation"].to_numpy()
    z = energy["deviation_in_sd_records"].to_numpy()
    z_ideal = energy["deviation_in_sd_ideal"].to_numpy()
    ratio = (energy["sd_records"] / energy["sd_ideal"]).to_numpy()
    within = np.abs(dev) <= ENERGY_ACCEPTANCE
    out = [
        "# Validation: Wz from FMU runs through MCAP against the frequency-domain reference",
        "",
        f"Generated by `{command}`: {len(results)} runs of {s.duration_s:g} s after a "
        f"{s.warm_up_s:g} s warm-up, sampled at {s.sample_rate_hz:g} Hz, Wz on {s.record_s:g} s "
        "records. Each run goes through the FMU (fmpy), an MCAP log and the post-processor; "
        "the expectation comes from eq. (46) with the same FMU parameter values.",
        "",
        "## Energy method",
        "",
        "σ is the relative standard deviation of the energy-form Wz for the run length: σ_rec "
        "for the post-processor's Hann-windowed records "
        "(`reference.relative_sd_of_recorded_energy_wz`), σ_ideal for an ideal untapered "
        "estimate (`reference.relative_sd_of_energy_wz`). The taper makes σ_rec larger by a "
        f"factor {ratio.min():.2f}-{ratio.max():.2f} here (at most sqrt(35/18) = 1.39, for a "
        "spectrum much wider than 1/T_record).",
        "",
    ]
    rows = []
    for _, r in energy.iterrows():
        rows.append([r["track"], f"{r['speed_kmh']:g}", _carbody(r["bending_frequency_hz"]),
                     r["seed"], r["point"], r["index"],
                     f"{r['wz_time_domain']:.3f}", f"{r['wz_frequency_domain']:.3f}",
                     f"{100 * r['deviation']:+.2f} %", f"{100 * r['sd_records']:.2f} %",
                     f"{r['deviation_in_sd_records']:+.2f}", f"{100 * r['sd_ideal']:.2f} %",
                     f"{r['deviation_in_sd_ideal']:+.2f}"])
    out += [_md_table(["track", "V [km/h]", "carbody", "seed", "point", "index", "Wz time", "Wz freq",
                       "deviation", "σ_rec", "dev/σ_rec", "σ_ideal", "dev/σ_ideal"], rows), ""]
    worst = int(np.argmax(np.abs(dev)))
    out += [
        f"- {within.sum()} of {within.size} energy-method values agree within "
        f"{100 * ENERGY_ACCEPTANCE:g} %; the largest deviation is {100 * dev[worst]:+.2f} % "
        f"({energy.iloc[worst]['track']} track, {energy.iloc[worst]['speed_kmh']:g} km/h, "
        f"{_carbody(energy.iloc[worst]['bending_frequency_hz'])} carbody, "
        f"{energy.iloc[worst]['point']}, {energy.iloc[worst]['index']}), {z[worst]:+.2f} σ_rec.",
        *_flexible_lines(energy),
        f"- In units of σ_rec: |dev| ≤ 2σ for {np.mean(np.abs(z) <= 2) * 100:.0f} % and ≤ 3σ for "
        f"{np.mean(np.abs(z) <= 3) * 100:.0f} % of the values (Gaussian: 95 %, 99.7 %); "
        f"mean of (dev/σ_rec)² = {np.mean(z**2):.2f} (1 expected; the three points and two "
        "indices of a run are correlated, so the values are not independent). In units of "
        f"σ_ideal the mean square is {np.mean(z_ideal**2):.2f}.",
        f"- σ_rec for {s.duration_s:g} s runs spans {100 * energy['sd_records'].min():.2f}-"
        f"{100 * energy['sd_records'].max():.2f} %: the acceptance figure of "
        f"{100 * ENERGY_ACCEPTANCE:g} % is {ENERGY_ACCEPTANCE / energy['sd_records'].max():.1f}-"
        f"{ENERGY_ACCEPTANCE / energy['sd_records'].min():.1f} σ_rec, so a value beyond it can "
        "be chance rather than error.",
        "",
        "## Per-line and paper methods",
        "",
        "No closed-form σ; the deviation from the frequency-domain expectation "
        "(`wz_from_psd`, per-line with the same record length):",
        "",
    ]
    rows = []
    for method in METHODS:
        if method == "energy":
            continue
        part = frame[frame["method"] == method]["deviation"].to_numpy()
        rows.append([method, f"{100 * part.mean():+.2f} %", f"{100 * part.min():+.2f} %",
                     f"{100 * part.max():+.2f} %"])
    out += [_md_table(["method", "mean deviation", "min", "max"], rows), "",
            "The energy form is linear in the measured PSD, so its estimate is unbiased; the "
            "per-line expectation models the records' leakage and the Rayleigh line amplitudes; "
            "the paper forms raise the mean Hann periodogram to the power 1.5 (paper) and 3 "
            "(paper-table5), so the window's smoothing of the resonant peaks and the "
            "periodogram's scatter bias them, paper-table5 twice as much (their mean deviations "
            "above).", ""]
    settle = np.array([r.transient.settle_s for r in results])
    change = np.array([[r.transient.wz_change[i] for i in INDICES] for r in results])
    sd = np.array([[r.sd_records[i] for i in INDICES] for r in results])
    residual = max(r.transient.residual for r in results)
    longest = np.unravel_index(np.argmax(settle), settle.shape)
    out += [
        "## Start-up transient",
        "",
        f"The FMU's simulator, restarted quasi-statically at t = {s.warm_up_s:g} s on the same "
        f"track, differs from the logged run by more than {100 * SETTLED_FRACTION:g} % of the "
        f"RMS for at most {settle.max():.2f} s (the longest: {results[longest[0]].case.label}, "
        f"{POINTS[longest[1]]}); the "
        f"difference keeps decaying, to {residual:.1e} of the RMS in the last record of the "
        f"{s.transient_s:g} s comparison, so the restarted simulator meets the logged run's track "
        "with the FMU's arithmetic. Had that transient been part of the analysed run, the "
        f"energy-form Wz would change by {100 * change.min():+.3f} % to "
        f"{100 * change.max():+.3f} % ({np.abs(change / sd).max():.2f} σ_rec at most): "
        + ("negligible against the statistical spread" if np.abs(change / sd).max() < 0.1 else
           "not negligible against the statistical spread")
        + f". The runs discard the first {s.warm_up_s:g} s "
        + ("(longer than the transient)." if settle.max() <= s.warm_up_s else
           f"(SHORTER than the measured transient of {settle.max():.2f} s)."),
        "",
        "## Files",
        "",
    ]
    out += [f"- `{f.name}`" for f in files]
    return "\n".join(out) + "\n"


def _carbody(bending_frequency_hz: float) -> str:
    """"rigid" or the bending frequency, for the tables."""
    return f"f_v {bending_frequency_hz:g} Hz" if bending_frequency_hz else "rigid"


def _flexible_lines(energy) -> list[str]:
    """The flexible carbody's share of the agreement, when the runs have one."""
    flexible = energy[energy["bending_frequency_hz"] > 0]
    if flexible.empty:
        return []
    rigid = energy[energy["bending_frequency_hz"] == 0]
    dev = flexible["deviation"].to_numpy()
    names = ", ".join(_carbody(f) for f in sorted(set(flexible["bending_frequency_hz"])))
    line = (f"- Flexible carbody ({names}): {int((np.abs(dev) <= ENERGY_ACCEPTANCE).sum())} of "
            f"{dev.size} values within {100 * ENERGY_ACCEPTANCE:g} %, largest |deviation| "
            f"{100 * np.abs(dev).max():.2f} %; σ_rec {100 * flexible['sd_records'].min():.2f}-"
            f"{100 * flexible['sd_records'].max():.2f} %")
    if not rigid.empty:
        line += (f" against {100 * rigid['sd_records'].min():.2f}-"
                 f"{100 * rigid['sd_records'].max():.2f} % for the rigid carbody")
    return [line + "."]


def cases_from(tracks, speeds_kmh, seed: int, bending_frequencies_hz=(),
               bending_speeds_kmh=()) -> list[Case]:
    """The runs: tracks, then speeds, then the flexible carbody (on the first track, each bending
    frequency at each of ``bending_speeds_kmh``); run i has seed + i."""
    runs = [(t, float(v), 0.0) for t in tracks for v in speeds_kmh]
    runs += [(tracks[0], float(v), float(f)) for f in bending_frequencies_hz
             for v in bending_speeds_kmh]
    return [Case(t, v, seed + i, f) for i, (t, v, f) in enumerate(runs)]
