"""Validate the FMU against the frequency-domain reference: Wz measured on logged runs vs expected.

For each track and speed (default ORE B176 good and poor track, 80, 160 and 250 km/h; with
--track-spectrum fra the FRA classes of --track-class, with tbt3352 the TB/T 3352 spectrum), and
for the flexible carbody on the first track (default bending frequencies 8 and 12 Hz at 160 and
250 km/h; --bending-frequency-hz none leaves it out), the FMU runs
through the harness (railride.fmi.simulate: fmpy, every step into an MCAP log) for a warm-up plus
--duration-s; the post-processor reads the carbody accelerations at the centre and above the
two bogies back from the log (railride.log.reader) and measures Wz after the warm-up by each
method (railride.comfort.ride_index.wz_from_signal). The frequency-domain reference gives the value a
long run converges to, for the same FMU parameter values, and the statistical uncertainty of the
energy form for the run length: relative_sd_of_energy_wz (an ideal, untapered estimate) and
relative_sd_of_recorded_energy_wz (the post-processor's Hann-windowed records, which the
deviations are measured in). Run i (tracks, then speeds) uses track seed --seed + i, so that the
runs are independent realisations: with one seed for both tracks the two levels would give the
same relative deviations, the response being linear in the track.

Start-up transient. The FMU starts from the quasi-static state of the initial track. validate
measures what that costs: it starts the FMU's own simulator (built from the same parameter values
by railride_model.interface, the arithmetic inside the FMU) quasi-statically at the end of the
warm-up, on the same track, and compares it with the logged run, which is steady by then. The
difference is that start's transient: validate reports how long it stays above 1 % of the RMS
and how much it would change Wz had it been part of the analysed run.

Active cases (default skyhook gains 20000 and 80000 N.s/m at 160 and 250 km/h on the first
track, with ORE B176 track only; --skyhook-gains none leaves them out): the vehicle FMU and the Skyhook FMU as an SSP system
run by railride cosim's master for the same warm-up and duration, Wz by the energy method
against the closed-loop reference (railride reference --skyhook-gain-ns-m) and its statistical
uncertainty; the runs take seeds after the passive ones.

Out: validation.csv (one row per run, point, index and method), validation.md (generated from
the numbers), validation_wz.png, validation_deviation.png, validation_transient.png,
validation_active.csv and validation_active.png; with
--keep-logs the MCAP logs go to OUT/logs, otherwise to a temporary folder.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import tempfile
from pathlib import Path

from railride.carbody import check_carbody_value
from railride.cli.args import parse_range
from railride.errors import UserError
from railride.files import check_output_dir, make_dir, write_csv, write_text
from railride.fmi.runner import check_fmu
from railride.fmi.simulate import log_bytes
from railride.limits import check_disk_space, check_memory
from railride.studies import reference
from railride.studies.validate import (
    DEFAULT_OUT,
    ENERGY_ACCEPTANCE,
    PLOT_FILES,
    POINTS,
    RunSettings,
    cases_from,
    track_labels,
    run_validation,
    summary_text,
    table,
    write_plots,
)
from railride.track import check_spectrum_flags
from railride_model.simulation import MAX_SEED
from railride_model.track import FRA_DEFAULT_CLASS, SPECTRA, TRACK_QUALITY_A


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help=f"folder for the table, plots and validation.md (default {DEFAULT_OUT})")
    parser.add_argument("--speeds", default="80,160,250", metavar="LIST|START:STOP:STEP",
                        help="speeds (default 80,160,250) [km/h]")
    parser.add_argument("--tracks", nargs="+", choices=sorted(TRACK_QUALITY_A),
                        default=None, help="ORE B176 track levels (default good poor)")
    parser.add_argument("--track-spectrum", choices=SPECTRA, default="ore",
                        help="track spectrum: ore (ORE B176, default), fra (FRA classes) or "
                             "tbt3352 (TB/T 3352-2014)")
    parser.add_argument("--track-class", type=int, nargs="+", default=None, metavar="N",
                        help="FRA track classes 1-6 with --track-spectrum fra (default 6)")
    parser.add_argument("--bending-frequency-hz", default="8,12", metavar="LIST|none",
                        help="bending frequencies of the flexible carbody's runs, on the first "
                             "track; none for no flexible runs (default 8,12) [Hz]")
    parser.add_argument("--bending-speeds", default="160,250", metavar="LIST|START:STOP:STEP",
                        help="speeds of the flexible carbody's runs (default 160,250) [km/h]")
    parser.add_argument("--skyhook-gains", default=None, metavar="LIST|none",
                        help="active cases: skyhook gains of the co-simulations of the vehicle "
                             "and the Skyhook FMU (railride cosim's master), on the first track "
                             "(ORE B176); none leaves them out (default 20000,80000 with ORE "
                             "B176, none with another spectrum) [N.s/m]")
    parser.add_argument("--skyhook-speeds", default="160,250", metavar="LIST|START:STOP:STEP",
                        help="speeds of the active cases (default 160,250) [km/h]")
    parser.add_argument("--skyhook-fmu", type=Path, metavar="PATH",
                        help="controller FMU of the active cases (default artifacts/Skyhook.fmu, "
                             "built when missing or stale)")
    parser.add_argument("--duration-s", type=float, default=300.0,
                        help="analysed duration of each run, after the warm-up (default 300) [s]")
    parser.add_argument("--warm-up-s", type=float, default=10.0,
                        help="simulated before the analysed part and discarded (default 10) [s]")
    parser.add_argument("--sample-rate-hz", type=float, default=500.0,
                        help="communication and log rate (default 500) [Hz]")
    parser.add_argument("--record-s", type=float, default=5.0,
                        help="record length of the Wz spectra (default 5) [s]")
    parser.add_argument("--seed", type=int, default=1,
                        help="track seed of the first run; run i uses seed + i (default 1)")
    parser.add_argument("--fmu", type=Path, help="FMU to validate (default: artifacts/RailVehicle.fmu, "
                        "built when missing or stale)")
    parser.add_argument("--keep-logs", action="store_true", help="keep the MCAP logs in OUT/logs")


#: the files validate writes into --out
OUTPUTS = ("validation.csv", "validation.md", *PLOT_FILES, "validation_active.csv",
           "validation_active.png")


def run(args: argparse.Namespace) -> int:
    speeds = reference.check_speeds(parse_range(args.speeds, "--speeds", "km/h"), "--speeds")
    if not 0 <= args.seed <= MAX_SEED:
        raise UserError(f"--seed must be an integer from 0 to {MAX_SEED} (an FMI Integer); got "
                        f"{args.seed}")
    settings = RunSettings(args.duration_s, args.warm_up_s, args.sample_rate_hz, args.record_s)
    settings.check()
    if args.tracks is not None and args.track_spectrum != "ore":
        raise UserError(f"--tracks are ORE B176 levels; the {args.track_spectrum} spectrum has "
                        "none (FRA has --track-class)")
    for c in args.track_class or []:
        check_spectrum_flags(args.track_spectrum, c, False)
    tracks = track_labels(args.track_spectrum, args.tracks or ("good", "poor"),
                          args.track_class or (FRA_DEFAULT_CLASS,))
    if args.bending_frequency_hz.strip().lower() == "none":
        bending, bending_speeds = (), ()
    else:
        bending = [check_carbody_value("bending_frequency_hz", float(f)) for f in
                   parse_range(args.bending_frequency_hz, "--bending-frequency-hz", "Hz")]
        if 0.0 in bending:
            raise UserError("--bending-frequency-hz lists 0, the rigid carbody, which the "
                            "--speeds runs validate; give positive frequencies or none [Hz]")
        bending_speeds = reference.check_speeds(
            parse_range(args.bending_speeds, "--bending-speeds", "km/h"), "--bending-speeds")
    cases = cases_from(tracks, speeds, args.seed, bending, bending_speeds)
    if cases[-1].seed > MAX_SEED:
        raise UserError(f"--seed {args.seed} gives the last of {len(cases)} runs seed "
                        f"{cases[-1].seed}, above {MAX_SEED} (an FMI Integer); use a smaller "
                        f"--seed")
    active_cases = _active_cases(args, tracks, args.seed + len(cases))
    if args.fmu is not None:
        check_fmu(args.fmu)
    check_output_dir(args.out, "--out", inputs=[("FMU", args.fmu)], names=OUTPUTS)
    run_bytes = log_bytes(settings.warm_up_s + settings.duration_s, settings.sample_rate_hz)
    logs = args.out / "logs" if args.keep_logs else Path(tempfile.gettempdir())
    check_disk_space(logs, run_bytes * (len(cases) if args.keep_logs else 1),
                     f"the logs of {len(cases)} runs of {settings.warm_up_s + settings.duration_s:g}"
                     f" s" if args.keep_logs else f"the log of a run of "
                     f"{settings.warm_up_s + settings.duration_s:g} s",
                     "validate shorter runs")
    check_memory(settings.memory_bytes(), f"the analysis of a run of "
                 f"{settings.warm_up_s + settings.duration_s:g} s at {settings.sample_rate_hz:g} "
                 f"Hz", "validate shorter runs")
    command = shlex.join(["railride", *sys.argv[1:]]) if sys.argv[0].endswith("railride") \
        else "railride validate"

    def progress(i, result):
        e = result.deviation("quality", "energy")
        print(f"[{i + 1}/{len(cases)}] {result.case.label}, "
              f"seed {result.case.seed}: energy quality deviation "
              + ", ".join(f"{pt} {100 * d:+.2f} %" for pt, d in zip(POINTS, e))
              + f" ({result.wall_s:.1f} s)", file=sys.stderr)

    make_dir(args.out, "--out")
    # the temporary logs go on every way out, an interrupt included
    with tempfile.TemporaryDirectory(prefix="railride_validate_") as tmp:
        log_dir = make_dir(args.out / "logs", "--out") if args.keep_logs else Path(tmp)
        results = run_validation(cases, settings, args.fmu, log_dir, progress)
        active_results = []
        if active_cases:
            from railride.studies.active import run_active

            def active_progress(i, result):
                e = result.deviation("quality")
                print(f"[active {i + 1}/{len(active_cases)}] {result.case.label}, seed "
                      f"{result.case.seed}: energy quality deviation "
                      + ", ".join(f"{pt} {100 * d:+.2f} %" for pt, d in zip(POINTS, e))
                      + f" ({result.wall_s:.1f} s, {1e3 * result.wall_s / result.steps:.2f} "
                      f"ms per step)", file=sys.stderr)

            active_results = run_active(active_cases, settings, args.fmu, args.skyhook_fmu,
                                        log_dir, active_progress)
    frame = table(results)
    csv = write_csv(frame, args.out / "validation.csv")
    files = [csv] + write_plots(results, args.out)
    section = ""
    if active_results:
        from railride.studies.active import active_plot, active_table, validation_section

        active_frame = active_table(active_results)
        files += [write_csv(active_frame, args.out / "validation_active.csv"),
                  active_plot(active_results, args.out / "validation_active.png")]
        section = "\n" + validation_section(active_results, active_frame)
    md = args.out / "validation.md"
    files.append(md)
    write_text(md, summary_text(results, frame, files, command) + section)
    energy = frame[frame["method"] == "energy"]
    print(f"energy method: {int((energy['deviation'].abs() <= ENERGY_ACCEPTANCE).sum())} of "
          f"{len(energy)} within {100 * ENERGY_ACCEPTANCE:g} %, largest "
          f"{100 * energy['deviation'].abs().max():.2f} % "
          f"({energy['deviation_in_sd_records'].abs().max():.2f} σ); wrote {len(files)} files to "
          f"{args.out}")
    return 0


def _active_cases(args: argparse.Namespace, tracks, first_seed: int):
    """The skyhook co-simulations: each gain at each speed, on the first track (ORE B176)."""
    from railride.studies.active import ActiveCase

    if args.skyhook_gains is None:
        text = "20000,80000" if args.track_spectrum == "ore" else "none"
    else:
        text = args.skyhook_gains
    if text.strip().lower() == "none":
        return []
    if args.track_spectrum != "ore":
        raise UserError(f"--skyhook-gains: the active cases run on ORE B176 track; with "
                        f"--track-spectrum {args.track_spectrum} leave them out")
    gains = parse_range(text, "--skyhook-gains", "N.s/m")
    if (gains < 0).any():
        raise UserError(f"--skyhook-gains must be non-negative [N.s/m]; got {gains.min():g}")
    speeds = reference.check_speeds(parse_range(args.skyhook_speeds, "--skyhook-speeds", "km/h"),
                                    "--skyhook-speeds")
    runs = [(float(v), float(g)) for v in speeds for g in gains]
    if first_seed + len(runs) - 1 > MAX_SEED:
        raise UserError(f"--seed {args.seed} gives the last of {len(runs)} active runs seed "
                        f"{first_seed + len(runs) - 1}, above {MAX_SEED} (an FMI Integer); use a "
                        f"smaller --seed")
    return [ActiveCase(v, g, first_seed + i, track_a=TRACK_QUALITY_A[tracks[0]])
            for i, (v, g) in enumerate(runs)]
