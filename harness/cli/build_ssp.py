"""Write an SSP 1.0 system of the vehicle FMU and its skyhook controller, for railride cosim, libcosim or OMSimulator.

The archive holds SystemStructure.ssd (validated against the SSP 1.0 schema) and both FMUs
under resources/: the vehicle (component "vehicle", --fmu, by default artifacts/RailVehicle.fmu,
built when missing or stale) and the skyhook controller (component "controller",
--skyhook-fmu, by default artifacts/Skyhook.fmu, built when missing or stale). The vehicle's
carbody.vel_front/_rear feed the controller; its actuator.force_front/_rear drive the
vehicle's actuators. The options become SSP parameter bindings: the vehicle's as railride
simulate sets them (speed, track, carbody), the controller's skyhook.gain,
actuator.time_constant and actuator.force_limit. The default experiment says 300 s at a 2 ms
step (libcosim's osp:FixedStepAlgorithm annotation); railride cosim --duration-s and --step-s
override them.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from railride.cli.args import (add_carbody_arguments, add_spectrum_arguments,
                               add_track_arguments, carbody_values)
from railride.errors import UserError
from railride.files import check_output_file, file_argument

#: the default experiment written into the SSD
DEFAULT_DURATION_S, DEFAULT_STEP_S = 300.0, 0.002


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=file_argument, required=True, metavar="SYSTEM.ssp",
                        help="the SSP archive to write, ending in .ssp")
    parser.add_argument("--fmu", type=Path, metavar="PATH",
                        help="vehicle FMU (default artifacts/RailVehicle.fmu, built when missing "
                             "or older than fmu_src/)")
    parser.add_argument("--skyhook-fmu", type=Path, metavar="PATH",
                        help="controller FMU (default artifacts/Skyhook.fmu, built when missing "
                             "or older than fmu_src/)")
    parser.add_argument("--skyhook-gain-ns-m", type=float, required=True, metavar="C",
                        help="skyhook gain per bogie: force -C v on the carbody's absolute "
                             "velocity above the pivot; 0 = passive [N.s/m]")
    parser.add_argument("--actuator-time-constant-s", type=float, default=0.0, metavar="TAU",
                        help="first-order lag of the actuators (default 0, ideal) [s]")
    parser.add_argument("--actuator-force-limit-n", type=float, default=0.0, metavar="F",
                        help="saturation of the demanded force (default 0, none) [N]")
    parser.add_argument("--speed-kmh", type=float, metavar="KMH",
                        help="vehicle speed (default 160) [km/h]")
    add_track_arguments(parser)
    add_spectrum_arguments(parser)
    parser.add_argument("--seed", type=int, metavar="N", help="seed of the track realisation")
    add_carbody_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from railride.fmi.build import ensure_fmu
    from railride.fmi.runner import FmuRunner
    from railride.fmi.simulate import SimulationConfig, resolve_parameters
    from railride.fmi.ssp import write_skyhook_ssp
    from railride_model.skyhook import SkyhookParameters

    check_output_file(args.out, "--out", kind="zip", suffixes=(".ssp",),
                      inputs=[("--fmu", args.fmu), ("--skyhook-fmu", args.skyhook_fmu)])
    controller = {"skyhook.gain": args.skyhook_gain_ns_m,
                  "actuator.time_constant": args.actuator_time_constant_s,
                  "actuator.force_limit": args.actuator_force_limit_n}
    flags = ("--skyhook-gain-ns-m", "--actuator-time-constant-s", "--actuator-force-limit-n")
    for flag, (name, value) in zip(flags, controller.items()):
        if not (math.isfinite(value) and value >= 0):
            unit = {"skyhook.gain": "N.s/m", "actuator.time_constant": "s"}.get(name, "N")
            raise UserError(f"{flag} must be non-negative and finite [{unit}]; got {value:g}")
    SkyhookParameters(args.skyhook_gain_ns_m, args.actuator_time_constant_s,
                      args.actuator_force_limit_n)
    vehicle_fmu = ensure_fmu(args.fmu)
    skyhook_fmu = ensure_fmu(args.skyhook_fmu, model="skyhook")
    config = SimulationConfig(out=args.out, fmu=vehicle_fmu, speed_kmh=args.speed_kmh,
                              track=args.track, track_a=args.track_a, seed=args.seed,
                              track_spectrum=args.track_spectrum, track_class=args.track_class,
                              **carbody_values(args))
    if args.speed_kmh is not None:
        from railride.fmi.simulate import check_speed_kmh

        check_speed_kmh(args.speed_kmh, "--speed-kmh")
    from railride.track import check_spectrum_flags

    check_spectrum_flags(args.track_spectrum, args.track_class,
                         args.track is not None or args.track_a is not None)
    with FmuRunner(vehicle_fmu, ()) as runner:
        vehicle = resolve_parameters(config, runner)
    with FmuRunner(skyhook_fmu, ()) as runner:
        controller = runner.check_parameters(controller)
    path = write_skyhook_ssp(args.out, vehicle_fmu, skyhook_fmu, vehicle, controller,
                             step_size_s=DEFAULT_STEP_S, stop_time_s=DEFAULT_DURATION_S)
    print(f"wrote {path}: vehicle ({vehicle_fmu.name}) and skyhook controller "
          f"({skyhook_fmu.name}), C = {args.skyhook_gain_ns_m:g} N.s/m")
    return 0
