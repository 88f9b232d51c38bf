"""Track profiles: synthesise a realisation of a standard spectrum, or analyse a profile's PSD.

railride track synth --out FILE.csv|FILE.parquet|FILE.mcap writes position [m] and vertical level
[m] of the FMU's own track for a spectrum and seed (defaults as railride simulate: ORE B176, good
track, seed 1), sampled every --spacing-m (default 0.25 m, a recording car's spacing; multiples of
the generator's 25 mm grid are its exact samples). Replay it with
railride simulate --track-profile FILE.

railride track analyse FILE reads a profile (CSV/TSV/Parquet/.mat with a position column and a
level column, or MCAP with a /track/profile topic), estimates its one-sided PSD per rad/m
(Welch, Hann, linear detrend per segment), prints its standard deviation in the EN 13848 bands
D1 (3-25 m) and D2 (25-70 m) next to those of the standard spectra (ORE B176 good and poor, FRA
classes 1-6, TB/T 3352-2014), the distance of each spectrum to the profile over 3-70 m (RMS of
10 log10 of the PSD ratio over third octaves, dB) and the closest one, and plots the PSD against
the spectra (--plot, default FILE_psd.png).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from railride.cli.args import add_spectrum_arguments, add_track_arguments, track_spectrum
from railride.errors import UserError
from railride.files import FIGURE_SUFFIXES, check_output_file, file_argument
from railride.track import PROFILE_TOPIC
from railride_model.simulation import MAX_SEED
from railride_model.track import NORMALISATIONS

#: defaults of synth: the distance of simulate's default run (300 s at 160 km/h) and the
#: vehicle's 21.6 m between its outer axles, rounded up [m]; a recording car's spacing [m]
DEFAULT_LENGTH_M = 14_000.0
DEFAULT_SPACING_M = 0.25


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="track_command", required=True, metavar="synth|analyse")
    synth = sub.add_parser("synth", help="write a realisation of a standard spectrum",
                           description=__doc__)
    synth.add_argument("--out", type=file_argument, required=True, metavar="FILE",
                       help="profile to write: .csv, .parquet or .mcap")
    add_spectrum_arguments(synth)
    add_track_arguments(synth)
    synth.add_argument("--length-m", type=float, default=DEFAULT_LENGTH_M, metavar="L",
                       help=f"profile length (default {DEFAULT_LENGTH_M:g}: simulate's default "
                            "run at 160 km/h) [m]")
    synth.add_argument("--spacing-m", type=float, default=DEFAULT_SPACING_M, metavar="DX",
                       help=f"sample spacing (default {DEFAULT_SPACING_M:g}) [m]")
    synth.add_argument("--seed", type=int, default=1, metavar="N",
                       help="seed of the realisation, as simulate's --seed (default 1)")
    synth.add_argument("--normalisation", choices=NORMALISATIONS, default="one-sided",
                       help="reading of the PSD (default one-sided per rad/m)")
    analyse = sub.add_parser("analyse", help="PSD of a profile against the standard spectra",
                             description=__doc__)
    analyse.add_argument("profile", type=Path, metavar="FILE", help="profile to analyse")
    analyse.add_argument("--level-column", metavar="NAME",
                         help="level column (default: level, z, ... or the only one)")
    analyse.add_argument("--position-column", metavar="NAME",
                         help="position column (default: position, x, s, ...)")
    analyse.add_argument("--profile-unit", metavar="m|mm|cm",
                         help="unit of columns whose header states none")
    analyse.add_argument("--profile-topic", default=PROFILE_TOPIC, metavar="TOPIC",
                         help=f"MCAP topic (default {PROFILE_TOPIC})")
    analyse.add_argument("--plot", type=file_argument, metavar="PATH",
                         help="PSD plot (default FILE_psd.png next to FILE)")
    analyse.add_argument("--json", action="store_true", help="machine-readable output")


def run(args: argparse.Namespace) -> int:
    return _synth(args) if args.track_command == "synth" else _analyse(args)


def _synth(args: argparse.Namespace) -> int:
    from railride.track.analysis import synthesise
    from railride.track.profile import write_profile

    if not 0 <= args.seed <= MAX_SEED:
        raise UserError(f"--seed must be an integer from 0 to {MAX_SEED}; got {args.seed}")
    spectrum = track_spectrum(args)
    profile = synthesise(spectrum, args.seed, args.length_m, args.spacing_m, args.normalisation)
    out = write_profile(profile, args.out, {
        "spectrum": spectrum.label, "seed": str(args.seed), "normalisation": args.normalisation,
        "spacing_m": repr(profile.spacing_m), "length_m": repr(profile.length_m),
        "command": shlex.join(["railride", *sys.argv[1:]])})
    print(f"wrote {out}: {profile.position_m.size} samples of {spectrum.label}, seed {args.seed}, "
          f"every {profile.spacing_m:g} m over {profile.length_m:g} m")
    return 0


def _analyse(args: argparse.Namespace) -> int:
    from railride.track.analysis import analyse_profile, level_unit_warning, write_psd_plot
    from railride.track.profile import read_profile

    plot = args.plot or args.profile.with_name(args.profile.stem + "_psd.png")
    check_output_file(plot, "--plot", inputs=[("FILE", args.profile)], suffixes=FIGURE_SUFFIXES)
    profile = read_profile(args.profile, position=args.position_column, level=args.level_column,
                           unit=args.profile_unit, topic=args.profile_topic, what="FILE")
    result = analyse_profile(profile)
    write_psd_plot(result, plot)
    for note in result.notes:
        print(f"railride track analyse: note: {note}", file=sys.stderr)
    warning = level_unit_warning(profile, result.band_sd_m["D1"])
    if warning:
        print(f"railride track analyse: warning: {warning}", file=sys.stderr)
    if args.json:
        print(json.dumps({
            "profile": profile.source, "length_m": profile.length_m,
            "spacing_m": profile.spacing_m, "band_sd_m": result.band_sd_m,
            "closest": result.closest.spectrum.label, "ore_fit_a_m_rad": result.ore_fit_a,
            "spectra": [{"spectrum": c.spectrum.label, "distance_db": c.distance_db,
                         "band_sd_m": c.band_sd_m} for c in result.candidates],
            "plot": str(plot)}, indent=2))
        return 0
    print(f"{profile.source}: {profile.length_m:g} m every {profile.spacing_m:g} m; PSD by Welch "
          f"on {result.segment_m:.4g} m segments")
    print(f"standard deviation: D1 (3-25 m) {1e3 * result.band_sd_m['D1']:.3f} mm, "
          f"D2 (25-70 m) {1e3 * result.band_sd_m['D2']:.3f} mm")
    print(f"{'spectrum':38s} {'D1 [mm]':>8s} {'D2 [mm]':>8s} {'distance [dB]':>14s}")
    for c in sorted(result.candidates, key=lambda c: c.distance_db):
        print(f"{c.spectrum.label:38s} {1e3 * c.band_sd_m['D1']:8.3f} "
              f"{1e3 * c.band_sd_m['D2']:8.3f} {c.distance_db:14.2f}")
    print(f"closest: {result.closest.spectrum.label}; best-fitting ORE B176 A = "
          f"{result.ore_fit_a:.4g} m rad; plot: {plot}")
    return 0
