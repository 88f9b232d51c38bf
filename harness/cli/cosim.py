"""Run an SSP 1.0 system of FMI 2.0 co-simulation FMUs through fmpy into an MCAP log.

Any SSP whose components are FMUs inside the archive (railride build-ssp writes one: the
vehicle with its skyhook controller). The master steps every component at a fixed step from
the system's start time and then hands every connection's output to its input (libcosim's
fixed-step algorithm, Jacobi: the inputs over step k+1 are the outputs after step k; libcosim
gives the same numbers), with libcosim's initialisation. Every output of every component is
logged; a vehicle's under the topics of railride simulate, so railride wz LOG.mcap works as it
does on a simulate log. --duration-s and --step-s default to the SSP's default experiment
(stop time, osp:FixedStepAlgorithm baseStepSize), else 300 s and 2 ms. --set COMPONENT.VARIABLE=VALUE
overrides a parameter binding. Like simulate: the SSP and its FMUs are checked before the log
exists (exit 2 naming the element), an FMU error ends the run with a finished log and the
FMU's message (exit 1), Ctrl-C or SIGTERM after the current step (exit 130). --live serves the
run over the Foxglove WebSocket protocol as it logs, as simulate --live does.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from railride.cli.args import add_live_arguments, live_run, parse_settings
from railride.errors import UserError
from railride.files import file_argument


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("ssp", type=Path, metavar="SYSTEM.ssp", help="the SSP archive to run")
    parser.add_argument("--out", type=file_argument, required=True, metavar="LOG.mcap",
                        help="MCAP log to write")
    parser.add_argument("--duration-s", type=float, metavar="T",
                        help="simulated duration (default: the SSP's default experiment, else "
                             "300) [s]")
    parser.add_argument("--step-s", type=float, metavar="H",
                        help="communication step (default: the SSP's osp:FixedStepAlgorithm "
                             "baseStepSize, else 0.002) [s]")
    parser.add_argument("--set", dest="settings", action="append", default=[],
                        metavar="COMPONENT.VARIABLE=VALUE",
                        help="set a parameter of a component (repeatable), e.g. --set "
                             "controller.skyhook.gain=20000")
    parser.add_argument("--no-comfort", dest="comfort", action="store_false",
                        help="leave the comfort channels (Wz, ISO 2631 running RMS, EN 12299 Cc "
                             "of the vehicle's /carbody/acceleration) out of the log")
    parser.add_argument("--quiet", action="store_true", help="no summary")
    add_live_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from railride.fmi.cosim import cosimulate

    if not args.ssp.is_file():
        raise UserError(f"{args.ssp}: no such SSP file")

    def print_warning(component, message) -> None:
        if message.label == "warning":
            print(f"railride cosim: FMU warning ({component}): {message.message}",
                  file=sys.stderr)

    settings = parse_settings(args.settings, "COMPONENT.VARIABLE=VALUE")
    with live_run(args, "railride cosim") as (stop, live):
        outcome = cosimulate(args.ssp, args.out, duration_s=args.duration_s, step_s=args.step_s,
                             settings=settings, on_log=print_warning, stop=stop, tap=live,
                             comfort=args.comfort,
                             command=shlex.join(["railride", *sys.argv[1:]]))
    where = f"log finished at t = {outcome.end_time_s:g} s: {outcome.out}"
    if outcome.error is not None:
        print(f"railride cosim: FMU error: {outcome.error}; {where}", file=sys.stderr)
    elif outcome.stop_reason:
        print(f"railride cosim: {outcome.stop_reason}; {where}", file=sys.stderr)
    elif not args.quiet:
        print(f"wrote {outcome.out}: {outcome.steps + 1} samples, {outcome.end_time_s:g} s at "
              f"{1 / outcome.step_size_s:g} Hz, in {outcome.wall_s:.1f} s "
              f"({outcome.steps / max(outcome.wall_s, 1e-9):,.0f} steps/s)")
    return outcome.exit_code
