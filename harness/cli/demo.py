"""Run the main job on built-in defaults: simulate the paper's vehicle and rate its ride with Wz.

Builds artifacts/RailVehicle.fmu when it is missing or older than fmu_src/, prints its interface
and the vehicle's modes, simulates the paper's vehicle (Table 4) at 160 km/h on good track for
60 s through fmpy into artifacts/demo/demo.mcap, then measures Wz for ride quality and comfort at
the carbody centre and above the two bogies from that log, next to the value the frequency-domain
reference expects for a long run, and writes artifacts/demo/demo.png with the accelerations and
their spectra.
"""

from __future__ import annotations

import argparse

from railride.comfort.analysis import DEFAULT_TOPIC, analyse
from railride.files import check_output_dir, check_output_file, make_dir
from railride.fmi.build import DEFAULT_FMU, ensure_fmu
from railride.studies.demo import (
    DEMO_DIR,
    POINTS,
    expected_wz,
    print_interface,
    print_modes,
    print_wz_table,
    simulate_demo,
    write_plot,
)
from railride_model.parameters import VehicleParameters


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The demo takes no arguments: it runs on built-in defaults."""


def run(args: argparse.Namespace) -> int:
    log_path, plot = DEMO_DIR / "demo.mcap", DEMO_DIR / "demo.png"
    check_output_dir(DEMO_DIR, "the demo's folder")
    check_output_file(log_path, "the demo's log", kind="mcap", inputs=[("FMU", DEFAULT_FMU)])
    check_output_file(plot, "the demo's plot", inputs=[("FMU", DEFAULT_FMU), ("log", log_path)])
    fmu = ensure_fmu()
    params = VehicleParameters()
    print_interface(fmu)
    print_modes(params)
    make_dir(DEMO_DIR, "the demo's folder")
    simulate_demo(fmu, log_path)
    analysis = analyse(log_path, DEFAULT_TOPIC, list(POINTS))
    print_wz_table(analysis, expected_wz(params))
    write_plot(log_path, analysis, params, plot)
    print(f"\nwrote {plot}; open {log_path} in Foxglove with artifacts/foxglove-layout.json")
    print("the carbody is rigid here, as in the paper: --bending-frequency-hz F (simulate, "
          "reference, sweep) adds its first vertical bending mode; railride study bending compares")
    return 0
