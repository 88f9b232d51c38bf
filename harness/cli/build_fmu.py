"""Build the RailVehicle FMU (or --model skyhook, its controller) from fmu_src/, for any FMI 2.0 co-simulation tool.

What it is for: the FMU is the model as a file that fmpy, OMSimulator, libcosimpy or any other
FMI 2.0 co-simulation importer can load, the same vehicle and track that railride's own commands
run. Those commands (simulate, demo, validate, sweep) build it themselves when it is missing or
older than fmu_src/, so you need this command only to hand the FMU to another tool, or to build
it somewhere else with --out.

--model skyhook builds the second FMU of fmu_src/: skyhook control of the secondary suspension
(parameters skyhook.gain [N.s/m], actuator.time_constant [s], actuator.force_limit [N]), the
controller of the systems that railride build-ssp describes.

The FMU's binary is the native bridge of fmu_src/railride_bridge, compiled with the system C
compiler ($CC, else cc or gcc), so that C hosts load it without any environment; where there
is none, pythonfmu's prebuilt binary is used, with a warning. By default the FMU carries the
Python it runs (libpython, the standard-library modules and the packages the model imports):
it runs on any Linux x86_64 machine, with no Python installed, next to any Python in the host.
--machine-bound leaves that out: a small FMU that runs this machine's Python from this
environment, for quick runs here only. The same sources build the same bytes. The model
package goes into the FMU under a name that carries the hash of its sources, so an FMU built
from other sources can never pick up this one's code in the same process. Without --out the
FMU goes to artifacts/RailVehicle.fmu, where the other commands look for it.
"""

from __future__ import annotations

import argparse

from railride.files import check_output_file, file_argument, hold_output
from railride.fmi.build import DEFAULT_FMU, DEFAULT_SKYHOOK_FMU, MODELS, build_fmu, source_hash


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", choices=tuple(MODELS), default="vehicle",
                        help="the vehicle (default), or the skyhook controller of its secondary "
                             "suspension (inputs carbody.vel_front/_rear [m/s], outputs "
                             "actuator.force_front/_rear [N]), to couple with it")
    parser.add_argument("--out", type=file_argument, metavar="PATH.fmu",
                        help=f"where to write the FMU, a file ending in .fmu (default "
                             f"{DEFAULT_FMU}, for the controller {DEFAULT_SKYHOOK_FMU}); an FMU "
                             f"there is replaced")
    parser.add_argument("--machine-bound", action="store_true",
                        help="run this machine's Python from this environment instead of "
                             "carrying one: a small FMU, quick to build, that runs only here "
                             "(for runs on the building machine; hand others the default)")


def run(args: argparse.Namespace) -> int:
    out = args.out or (DEFAULT_FMU if args.model == "vehicle" else DEFAULT_SKYHOOK_FMU)
    check_output_file(out, "--out", kind="zip", suffixes=(".fmu",))
    # the build renames a complete FMU over --out; the lock on --out refuses a second build-fmu
    # into it while this one runs
    with hold_output(out):
        path = build_fmu(out, model=args.model,
                         runtime="machine" if args.machine_bound else "bundled")
    kind = "machine-bound" if args.machine_bound else "self-contained"
    print(f"built {path} ({kind}, model sources {source_hash(args.model)})")
    return 0
