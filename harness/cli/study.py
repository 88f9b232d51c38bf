"""Studies beyond the paper, from the frequency-domain reference: railride study bending, railride study active.

railride study bending: the flexible carbody. Sperling's Wz (ride quality and ride comfort) and
EN 12299's N_MV of the vertical vibration at the carbody centre and above both bogies against
the first vertical bending frequency (6-20 Hz and the rigid carbody) and speed (20-300 km/h),
for the paper's Table 4 car and a lighter, longer one; along the carbody for a few bending
frequencies and where the worst point lies; against the bending damping ratio and the secondary
dampers' series stiffness; and the acceleration PSDs that show the bending peak. Into --out go
PNG figures, CSV tables and summary.md, whose statements are computed from the numbers.

railride study active: skyhook control of the secondary suspension. Wz (quality and comfort) and
EN 12299 N_MV at the three points against the skyhook gain and speed, passive against active,
the actuators' RMS force and mean power, and the effect of the actuator's lag, from the closed
loop in the frequency domain (with the co-simulation's one-step delay); the effect of a force
limit from co-simulations of the vehicle and Skyhook FMUs (railride cosim's master). Into --out
(default artifacts/active) go PNG figures, CSV tables and summary.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from railride.cli.args import add_track_arguments, track_a
from railride.files import check_output_dir
from railride.studies import bending


def add_arguments(parser: argparse.ArgumentParser) -> None:
    studies = parser.add_subparsers(dest="study", required=True, metavar="bending|active")
    p = studies.add_parser("bending", help=__doc__.split("\n\n")[1].split(". ")[0],
                           description=__doc__.split("\n\n")[1])
    p.add_argument("--out", type=Path, default=bending.DEFAULT_OUT,
                   help=f"folder for the figures, tables and summary.md (default "
                        f"{bending.DEFAULT_OUT})")
    add_track_arguments(p)
    p = studies.add_parser("active", help=__doc__.split("\n\n")[2].split(". ")[0],
                           description=__doc__.split("\n\n")[2])
    p.add_argument("--out", type=Path, default=Path("artifacts") / "active",
                   help="folder for the figures, tables and summary.md (default artifacts/active)")
    add_track_arguments(p)
    p.add_argument("--fmu", type=Path, metavar="PATH",
                   help="vehicle FMU of the saturation runs (default artifacts/RailVehicle.fmu, "
                        "built when missing or stale)")
    p.add_argument("--skyhook-fmu", type=Path, metavar="PATH",
                   help="controller FMU (default artifacts/Skyhook.fmu, built when missing or "
                        "stale)")
    p.add_argument("--saturation-duration-s", type=float, default=60.0, metavar="T",
                   help="length of each saturation co-simulation after its 5 s warm-up "
                        "(default 60) [s]")


def run(args: argparse.Namespace) -> int:
    a = track_a(args)
    if args.study == "active":
        import math
        import shlex
        import sys

        from railride.errors import UserError
        from railride.files import make_dir
        from railride.studies import active

        if not (math.isfinite(args.saturation_duration_s) and args.saturation_duration_s >= 5):
            raise UserError(f"--saturation-duration-s must be at least one 5 s record [s]; got "
                            f"{args.saturation_duration_s:g}")
        check_output_dir(args.out, "--out", inputs=[("--fmu", args.fmu),
                                                    ("--skyhook-fmu", args.skyhook_fmu)],
                         names=active.output_names())
        make_dir(args.out, "--out")
        files = active.write_active(args.out, a, args.fmu, args.skyhook_fmu,
                                    args.saturation_duration_s,
                                    command=shlex.join(["railride", *sys.argv[1:]])
                                    if sys.argv[0].endswith("railride") else
                                    "railride study active")
        print(f"railride study active: wrote {len(files)} files to {args.out}")
        return 0
    check_output_dir(args.out, "--out", names=bending.output_names())
    _, files = bending.write_bending(args.out, a)
    print(f"railride study bending: wrote {len(files)} files to {args.out}: "
          f"{sum(f.suffix == '.png' for f in files)} figures, "
          f"{sum(f.suffix == '.csv' for f in files)} tables, summary.md")
    return 0
