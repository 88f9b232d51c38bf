"""Sweep speed, damping ratios, track spectrum, bending frequency and seed in the time domain on Dask.

Every grid point is what `railride simulate` followed by `railride wz` does with the same
arguments, Wz for ride quality and ride comfort at the carbody centre, front and rear. With
--keep-logs that is what runs: the simulation streams the FMU's run into an MCAP log in DIR/logs,
and the post-processor reads Wz from that log. Without, no log is written: the run's
accelerations go, block by block as the FMU hands them over, into the same analysis the log
reader feeds, with the run's parameters as its log would record them; the Wz are those of the
point's log to rounding (only the block boundaries differ), and a point costs about half as much
(writing and reading back a log of 300 s at 500 Hz is some 65 MB of compressed CDR).

Runs go to dask.distributed: a local cluster with one single-threaded worker process per core, or
an existing cluster (--scheduler ADDRESS) whose workers have the same railride installed. A worker
plugin ships the FMU to every worker, present and future, extracts it into the worker's own
scratch folder and keeps one FMU instance per worker, reset between runs; the folder goes at
worker teardown, or with the worker's scratch space when the worker dies. The model inside the
FMU is imported under a name hashed from its sources, so a worker that ran another build cannot
mix the two up.

Results in --out DIR: results.csv and results.parquet (one row per grid point, carbody point and
index, with the bending frequency each run used, 0 for the rigid carbody), failures.csv, plots/
(heatmaps over speed and secondary damping ratio, or bending frequency when that is the grid's
axis; Wz against speed) and manifest.json. points.jsonl gets one line per point as it finishes, so a killed sweep keeps
every finished point, and re-running the same command skips every point whose key (all its
parameters and run settings, and the FMU's model hash) finished before. A failing point is
recorded with its error and the rest of the sweep completes (exit code 1).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from railride.cli.args import (
    add_carbody_arguments,
    add_spectrum_arguments,
    add_track_arguments,
    bending_frequencies,
    carbody_values,
    parse_range,
    track_a,
)
from railride.comfort.ride_index import METHODS
from railride.errors import Interrupted, UserError
from railride.interrupts import SignalStop, stop_on_signals
from railride.studies.sweep import (
    ANALYSE_DEFAULTS,
    DEFAULT_SEED,
    SIMULATE_DEFAULTS,
    Sweep,
    check_sweep,
    check_workers,
    dask_client,
    run_sweep,
    scheduler_address,
)
from railride_model.parameters import as_typed


def _grid_values(text: str | None, name: str, unit: str) -> tuple:
    """A grid axis from the command line; ``(None,)`` when the flag is not given."""
    if text is None:
        return (None,)
    # START + k*STEP carries rounding (0.05:0.4:0.05 gives 0.15000000000000002): as typed, so
    # that `railride simulate` with the value is the same run
    return tuple(as_typed(v) for v in parse_range(text, name, unit))


def _track_axis(args: argparse.Namespace) -> dict:
    """``track_spectra`` and ``track_classes`` of the Sweep from --track-spectrum/--track-class."""
    spectra = tuple(s.strip() for s in (args.track_spectrum or "ore").split(","))
    if args.track_class is not None and "fra" not in spectra:
        raise UserError("--track-class applies to the fra spectrum; add fra to --track-spectrum")
    if (args.track is not None or args.track_a is not None) and "ore" not in spectra:
        raise UserError("--track and --track-a set the ORE B176 coefficient A; add ore to "
                        "--track-spectrum")
    axis = {"track_spectra": spectra}
    if args.track_class is not None:
        axis["track_classes"] = tuple(parse_range(args.track_class, "--track-class", "-"))
    return axis


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="output folder; re-running into it resumes")
    parser.add_argument("--speeds", default="20:300:10", metavar="RANGE",
                        help="speeds, START:STOP:STEP or a list (default 20:300:10) [km/h]")
    parser.add_argument("--zeta-secondary", metavar="RANGE",
                        help="secondary damping ratios of eq. (48) (default: the FMU's damping) "
                             "[-]")
    parser.add_argument("--zeta-primary", metavar="RANGE",
                        help="primary damping ratios of eq. (48) (default: the FMU's damping) [-]")
    add_carbody_arguments(parser, several=True)
    parser.add_argument("--seeds", default=str(DEFAULT_SEED), metavar="LIST",
                        help=f"track seeds, a list or START:STOP:STEP (default {DEFAULT_SEED})")
    add_track_arguments(parser)
    add_spectrum_arguments(parser, several=True)
    parser.add_argument("--duration-s", type=float, default=SIMULATE_DEFAULTS["duration_s"],
                        metavar="S",
                        help="simulated duration of each run (default "
                             f"{SIMULATE_DEFAULTS['duration_s']:g}) [s]")
    parser.add_argument("--sample-rate-hz", type=float,
                        default=SIMULATE_DEFAULTS["sample_rate_hz"], metavar="HZ",
                        help="communication and log rate (default "
                             f"{SIMULATE_DEFAULTS['sample_rate_hz']:g}) [Hz]")
    parser.add_argument("--method", choices=METHODS, default=ANALYSE_DEFAULTS["method"],
                        help=f"Wz method (default {ANALYSE_DEFAULTS['method']})")
    parser.add_argument("--record-s", type=float, default=ANALYSE_DEFAULTS["record_s"],
                        metavar="S",
                        help=f"record length of the spectra (default "
                             f"{ANALYSE_DEFAULTS['record_s']:g}) [s]")
    parser.add_argument("--fmu", type=Path, metavar="PATH",
                        help="FMU to run (default: artifacts/RailVehicle.fmu, built when missing "
                             "or older than fmu_src/)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="run on this Dask cluster, e.g. tcp://10.0.0.5:8786 (default: a "
                             "local cluster)")
    parser.add_argument("--workers", type=int, metavar="N",
                        help="worker processes of the local cluster (default: one per core)")
    parser.add_argument("--keep-logs", action="store_true",
                        help="write every run's MCAP log into DIR/logs and read its Wz from there "
                             "(default: no log, Wz from the run's samples)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def run(args: argparse.Namespace) -> int:
    # SIGINT and SIGTERM only set `stop` for the whole command: raised at an arbitrary
    # instruction, an interrupt could land in a callback of Dask's that swallows it (its
    # garbage-collection diagnosis) or in the cluster's shutdown; the points in flight stop
    # after their step, the tables of the points finished so far are written, and a signal at
    # any moment before the end gives exit 130 and the line below
    with stop_on_signals() as stop:
        summary = _sweep(args, stop)
    if stop.is_set():
        raise Interrupted(f"{stop.reason}; {args.out} holds the points finished so far, re-run "
                          f"the command to resume")
    if not args.quiet:
        print(f"sweep: {summary.points} points, {summary.ran} run now, {summary.resumed} "
              f"finished before, {len(summary.failures)} failed, in {summary.wall_s:.1f} s; "
              f"results in {args.out / 'results.csv'}")
    return summary.exit_code


def _sweep(args: argparse.Namespace, stop: SignalStop):
    """The checks and the runs of ``railride sweep``; None when ``stop`` was set before the
    cluster would start."""
    sweep = Sweep(speeds_kmh=_grid_values(args.speeds, "--speeds", "km/h"),
                  zeta_secondary=_grid_values(args.zeta_secondary, "--zeta-secondary", "-"),
                  zeta_primary=_grid_values(args.zeta_primary, "--zeta-primary", "-"),
                  seeds=tuple(parse_range(args.seeds, "--seeds", "-")), track_a=track_a(args),
                  duration_s=args.duration_s, sample_rate_hz=args.sample_rate_hz,
                  method=args.method, record_s=args.record_s, **_track_axis(args),
                  bending_frequency_hz=bending_frequencies(args), **carbody_values(args))
    show_progress = not args.quiet and sys.stderr.isatty()

    def report(line: str, detail: str = "") -> None:
        """A failed point: one line; with --debug its whole error (an FMU's traceback) too."""
        from tqdm import tqdm

        tqdm.write(f"railride sweep: {line}", file=sys.stderr)
        if args.debug and detail.strip() and detail.strip() != line:
            tqdm.write(detail.rstrip(), file=sys.stderr)

    if args.scheduler is None:
        check_workers(args.workers)
    else:
        scheduler_address(args.scheduler)
    fmu = check_sweep(sweep, args.out, fmu=args.fmu, keep_logs=args.keep_logs)
    if stop.is_set():
        return None
    with dask_client(args.scheduler, args.workers) as client:
        return run_sweep(sweep, args.out, client, fmu=fmu, keep_logs=args.keep_logs,
                         progress=show_progress, on_failure=report,
                         command=shlex.join(["railride", *sys.argv[1:]]), stop=stop)
