"""Measure this machine's performance: FMU steps, simulate vs a bare fmpy loop, wz, paper, sweeps,
comfort channels.

Each figure is the min / median / max of repeated runs, printed with the machine (cores, CPU,
Python, numpy and its BLAS) and the 1-minute load average before and after each section:

  fmu    steps/s of fmi2DoStep alone and with one batched fmi2GetReal of every output, for the
         RailVehicle FMU and a no-op pythonfmu FMU with the same outputs (and each with the
         other binary: native bridge, pythonfmu's); the bare fmpy loop (FMU2Slave.doStep +
         getReal) and the `railride simulate` pipeline (FMU -> fmpy -> MCAP, every output
         logged: its cost per step and its fixed cost per run) on both; the ratios pipeline
         (real) / bare loop (no-op) and bare loop (real) / bare loop (no-op), each taken within
         one round of back-to-back loops;
  wz     samples/s that `railride wz` reads and evaluates, per encoding (ROS 2 CDR, protobuf,
         JSON);
  paper  wall time of the frequency-domain paper study;
  sweep  a sweep of full points (300 s at 500 Hz; 30 s with --quick) on one worker and on one
         worker per core, alternating: the time of a point and the speed-up;
  comfort
         the comfort channels a run computes as it goes: `railride simulate` with and without
         them (--no-comfort), 300 s at 500 Hz (60 s with --quick), back to back: their cost per
         step, their share of the run, and the log's size.

A full run takes a few minutes, --quick about one. On a shared machine the ratios are what to
compare; absolute rates follow the load.
"""

from __future__ import annotations

import argparse
import json
import sys

from railride.studies.bench import SECTIONS, run_bench


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true",
                        help="print the figures as JSON (every repeated value) instead of a table")
    parser.add_argument("--quick", action="store_true",
                        help="fewer and shorter runs: about a minute")
    parser.add_argument("--section", dest="sections", action="append", choices=SECTIONS,
                        help="measure only this section; repeatable (default: all)")


def run(args: argparse.Namespace) -> int:
    def say(line: str) -> None:
        print(f"railride bench: {line}", file=sys.stderr, flush=True)

    report = run_bench(quick=args.quick, sections=args.sections or SECTIONS, progress=say)
    if args.json:
        json.dump(report.as_json(), sys.stdout, indent=1)
        print()
    else:
        print(report.table())
    return 0
