"""The main job on built-in defaults: the paper's vehicle simulated through the FMU, rated with Wz.

Library pieces of ``railride demo``: the FMU's interface and the vehicle's modes as text, the
demo run, the reference's expectation and the plot.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from railride.comfort import ride_index
from railride.comfort.analysis import DEFAULT_TOPIC
from railride.files import pyplot, save_figure
from railride.fmi.simulate import SimulationConfig, simulate
from railride.log.reader import read_log
from railride.studies import reference
from railride_model.parameters import VehicleParameters
from railride_model.track import TRACK_QUALITY_A
from railride_model.vehicle import VehicleModel

DEMO_DIR = Path("artifacts") / "demo"
SPEED_KMH = 160.0
TRACK = "good"
#: simulated time: 12 records of 5 s, about 3 s of wall time on a 2-core machine [s]
DURATION_S = 60.0
POINTS = ("centre", "front", "rear")


def print_interface(fmu) -> None:
    """Print the FMU's variables with causality, start value and unit."""
    md = read_model_description(str(fmu))
    print(f"{fmu}: {md.modelName}, FMI {md.fmiVersion} co-simulation, GUID {md.guid}")
    print(f"{'variable':28s} {'causality':10s} {'start':>12s}  unit")
    for v in md.modelVariables:
        start = "" if v.start is None else str(v.start)
        print(f"{v.name:28s} {v.causality:10s} {start:>12s}  {v.unit or ''}")


def print_modes(params: VehicleParameters) -> None:
    """Print the undamped natural frequencies of the vehicle, each with its damped mode (the
    damped mode of the closest shape, :meth:`VehicleModel.paired_modes`)."""
    model = VehicleModel(params)
    undamped, shapes, damped, zeta = model.paired_modes()
    print(f"\nnatural frequencies (Table 4; zeta_secondary {params.zeta_secondary:.3f}, "
          f"zeta_primary {params.zeta_primary:.3f})")
    print(f"{'mode':34s} {'undamped [Hz]':>14s} {'damped [Hz]':>12s} {'damping [-]':>12s}")
    for i in range(len(undamped)):
        damped_text = (f"{damped[i]:12.3f} {zeta[i]:12.3f}" if np.isfinite(damped[i])
                       else f"{'overdamped':>25s}")
        print(f"{mode_label(shapes[:, i], model.M.diagonal()):34s} {undamped[i]:14.3f} "
              f"{damped_text}")


def mode_label(shape, masses) -> str:
    """Name a mode shape by the motion that holds most of its kinetic energy."""
    energy = shape**2 * masses
    groups = {"carbody bounce": [0], "carbody pitch": [1], "bogie bounce": [2, 4], "bogie pitch": [3, 5]}
    if len(shape) > 6:  # the flexible carbody's bending coordinate comes last
        groups["carbody bending"] = [6]
    label = max(groups, key=lambda g: energy[groups[g]].sum())
    if label == "bogie bounce":  # the two bogie pitch modes are degenerate: no phase to name
        front, rear = shape[groups[label]]
        label += ", bogies in phase" if front * rear > 0 else ", bogies in antiphase"
    return label


def simulate_demo(fmu: Path, out: Path):
    """Simulate the demo run into ``out``; raises RunError or Interrupted (saying where the
    log ends) if it does not complete."""
    config = SimulationConfig(out=out, fmu=fmu, speed_kmh=SPEED_KMH, duration_s=DURATION_S,
                              track=TRACK)
    outcome = simulate(config, progress=sys.stderr.isatty(), command="railride demo")
    outcome.check("the demo run")
    print(f"\nsimulated {DURATION_S:g} s at {SPEED_KMH:g} km/h on {TRACK} track "
          f"({outcome.steps} steps of {1e3 * config.step_size_s:g} ms) in {outcome.wall_s:.1f} s: "
          f"{out}")
    return outcome


def expected_wz(params: VehicleParameters) -> dict[str, np.ndarray]:
    """Wz the frequency-domain reference expects at POINTS, and its 1-sigma for DURATION_S."""
    model = [VehicleModel(params)]
    speed = [SPEED_KMH / 3.6]
    track_a = TRACK_QUALITY_A[TRACK]
    out = {}
    for index in ride_index.INDICES:
        out[index] = reference.wz(model, speed, POINTS, track_a, index)[0, 0]
        out[f"{index}_sd"] = out[index] * reference.relative_sd_of_energy_wz(
            model, speed, POINTS, track_a, DURATION_S, index)[0, 0]
    return out


def print_wz_table(analysis, expected: dict[str, np.ndarray]) -> None:
    """Measured Wz with rating words, next to the reference's expectation +- 1 sigma."""
    print(f"\nSperling Wz ({analysis.method} form, {analysis.record_s:g} s records) measured on "
          f"the log, and expected by the frequency-domain reference (+- 1 sigma for "
          f"{DURATION_S:g} s)")
    print(f"{'point':8s} {'index':8s} {'measured':>9s}  {'rating':44s} {'expected':>9s} "
          f"{'sigma':>6s}")
    for i, point in enumerate(POINTS):
        signal = analysis.signals[i]
        for index in ride_index.INDICES:
            print(f"{point:8s} {index:8s} {signal['wz'][index]:9.3f}  "
                  f"{signal['rating'][index]:44s} {expected[index][i]:9.3f} "
                  f"{expected[index + '_sd'][i]:6.3f}")


def write_plot(log_path: Path, analysis, params: VehicleParameters, path: Path) -> None:
    """PNG: the accelerations at POINTS over the run, and their PSD against the reference."""
    plt = pyplot()
    series = read_log(log_path, [DEFAULT_TOPIC])[DEFAULT_TOPIC]
    t = series.log_time_ns * 1e-9
    fig, (ax_t, ax_f) = plt.subplots(2, 1, figsize=(10, 8), constrained_layout=True)
    for point in POINTS:
        ax_t.plot(t, series.fields[point], linewidth=0.6, label=point)
    ax_t.set(xlabel="time [s]", ylabel="acceleration [m/s²]",
             title=f"carbody vertical acceleration, {SPEED_KMH:g} km/h, {TRACK} track")
    ax_t.legend(loc="upper right")
    f = reference.WZ_GRID_HZ
    psd = reference.acceleration_psd([VehicleModel(params)], [SPEED_KMH / 3.6], POINTS, f,
                                     TRACK_QUALITY_A[TRACK])[0, 0]
    for i, point in enumerate(POINTS):
        line, = ax_f.loglog(analysis.f_lines_hz[1:], analysis.psd_m2_s4_per_hz[i, 1:],
                            linewidth=0.8, label=f"{point}, measured")
        ax_f.loglog(f, psd[i], "--", color=line.get_color(), label=f"{point}, reference")
    ax_f.axvspan(*ride_index.BAND_HZ, color="0.93", zorder=0, label="Wz band")
    ax_f.set(xlabel="frequency [Hz]", ylabel="PSD [(m/s²)²/Hz]", xlim=(0.2, 60),
             title=f"one-sided PSD (Hann, {analysis.record_s:g} s records) and eq. (46)")
    ax_f.legend(fontsize="small", ncol=2)
    try:
        save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)
