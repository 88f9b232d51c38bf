"""Simulate the vehicle with the FMU and stream every communication step into an MCAP log.

The FMU runs through fmpy at the fixed communication step h = 1/fs; every step goes to the log
as it completes (topics and metadata: railride.log.writer), so memory does not grow with the
duration. Without --fmu the default FMU is used, built first when it is missing or older than
fmu_src/. Parameters are checked before the run: an unknown --set name is refused naming the
nearest parameters, an invalid value naming the constraint.

Ctrl-C or SIGTERM stops the run after the current step and finishes the log (exit 130).
--live serves the run over the Foxglove WebSocket protocol as it logs, paced at
--realtime-factor (railride.log.live). An FMU
error prints the FMU's own message and finishes the log with a "railride.stop" record that
says when and why the run stopped (exit 1).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from railride.cli.args import (
    add_carbody_arguments,
    add_live_arguments,
    add_profile_arguments,
    add_spectrum_arguments,
    add_track_arguments,
    carbody_values,
    live_run,
    parse_settings,
    parse_start_time,
    track_profile,
)
from railride.files import file_argument
from railride.fmi.runner import LogMessage
from railride.fmi.simulate import SimulationConfig, simulate
from railride_model.simulation import SPEED_RANGE_KMH

#: simulated duration without --duration-s and without a profile [s]
DEFAULT_DURATION_S = 300.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fmu", type=Path, metavar="PATH", help="FMU to run (default: artifacts/RailVehicle.fmu, "
                        "built when missing or older than fmu_src/)")
    parser.add_argument("--out", type=file_argument, required=True, metavar="LOG.mcap",
                        help="MCAP log to write")
    parser.add_argument("--speed-kmh", type=float, metavar="KMH", help="vehicle speed (default 160) [km/h]")
    parser.add_argument("--duration-s", type=float, default=None, metavar="S",
                        help="simulated duration (default 300; with --track-profile, as long as "
                             "the profile lasts) [s]")
    parser.add_argument("--sample-rate-hz", type=float, default=500.0, metavar="HZ",
                        help="communication and log rate 1/h (default 500) [Hz]")
    add_track_arguments(parser)
    add_spectrum_arguments(parser)
    parser.add_argument("--seed", type=int, metavar="N", help="seed of the track realisation")
    add_profile_arguments(parser)
    parser.add_argument("--zeta-secondary", type=float, metavar="Z",
                        help="secondary damping ratio of eq. (48), sets secondary.damping [-]")
    parser.add_argument("--zeta-primary", type=float, metavar="Z",
                        help="primary damping ratio of eq. (48), sets primary.damping [-]")
    add_carbody_arguments(parser)
    parser.add_argument("--set", dest="settings", action="append", default=[],
                        metavar="NAME=VALUE", help="set any FMU parameter by its FMI name "
                        "(repeatable), e.g. --set carbody.point_x=3.0")
    parser.add_argument("--start-time", metavar="now|ISO8601",
                        help="log time of the first sample, a wall-clock instant with its UTC "
                             "offset (e.g. 2024-05-03T10:00:00Z) or now, so that Foxglove shows "
                             "the run at that date (default: log time = simulation time, from 0)")
    parser.add_argument("--no-comfort", dest="comfort", action="store_false",
                        help="leave the comfort channels (Wz, ISO 2631 running RMS, EN 12299 Cc "
                             "of /carbody/acceleration, computed as the run goes) out of the log")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    add_live_arguments(parser)


def run(args: argparse.Namespace) -> int:
    profile = track_profile(args)
    duration_s = args.duration_s
    if duration_s is None:
        # with a profile, an upper bound that the profile's end cuts (at the lowest speed)
        duration_s = DEFAULT_DURATION_S if profile is None else \
            profile.length_m / (SPEED_RANGE_KMH[0] / 3.6)
    config = SimulationConfig(
        out=args.out, fmu=args.fmu, speed_kmh=args.speed_kmh, duration_s=duration_s,
        track_profile=profile,
        sample_rate_hz=args.sample_rate_hz, track=args.track, track_a=args.track_a,
        seed=args.seed, track_spectrum=args.track_spectrum, track_class=args.track_class,
        zeta_secondary=args.zeta_secondary, zeta_primary=args.zeta_primary,
        **carbody_values(args),
        settings=parse_settings(args.settings),
        start_time_ns=0 if args.start_time is None else parse_start_time(args.start_time),
        comfort=args.comfort)
    show_progress = not args.quiet and sys.stderr.isatty()

    def print_warning(message: LogMessage) -> None:
        # errors come with the FMU error at the end; warnings would otherwise be lost
        if message.label == "warning":
            print(f"railride simulate: FMU warning: {message.message}", file=sys.stderr)

    with live_run(args, "railride simulate") as (stop, live):
        outcome = simulate(config, stop=stop, tap=live, progress=show_progress,
                           command=shlex.join(["railride", *sys.argv[1:]]), on_log=print_warning)
    where = f"log finished at t = {outcome.end_time_s:g} s: {outcome.out}"
    if outcome.error is not None:
        print(f"railride simulate: FMU error: {outcome.error.brief}; {where}", file=sys.stderr)
    elif outcome.write_error is not None:
        print(f"railride simulate: error: {outcome.write_error}; {where}", file=sys.stderr)
    elif outcome.stop_reason:
        print(f"railride simulate: {outcome.stop_reason}; {where}", file=sys.stderr)
    if profile is not None and outcome.exit_code == 0 and (
            args.duration_s is None or outcome.end_time_s < args.duration_s - outcome.step_size_s / 2):
        print(f"railride simulate: the profile bounds the run: {outcome.end_time_s:g} s, until the "
              f"front axle reaches the end of {profile.source} ({profile.length_m:g} m)",
              file=sys.stderr)
    if outcome.exit_code == 0 and not args.quiet:
        print(f"wrote {outcome.out}: {outcome.steps + 1} samples, "
              f"{outcome.steps * outcome.step_size_s:g} s at {config.sample_rate_hz:g} Hz, "
              f"in {outcome.wall_s:.1f} s ({outcome.steps / max(outcome.wall_s, 1e-9):,.0f} "
              f"steps/s)")
    return outcome.exit_code
