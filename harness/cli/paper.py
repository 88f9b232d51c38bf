"""Regenerate the paper's Figures 4-10 and Tables 5-6 from the frequency-domain reference, and compare them with the paper's own numbers.

Every number comes from :mod:`railride.studies.reference` (the FMU's vehicle matrices, the geometric
phases of the four axles and the ORE B176 spectrum) and :mod:`railride.comfort.ride_index`: Wz along
the carbody and at its centre and above the two bogies against speed (20-300 km/h), against the
secondary and the primary damping ratio of eq. (48) (0.05-0.4), and the damping ratio that
minimises Wz for each speed and point; for ride quality and ride comfort, by every Wz method
(energy, per-line, the paper's eq. (3) read literally, and paper-table5, eq. (3) as the paper
evaluated it), in both readings of the track PSD. Into --out go PNG figures
(fig<N>_<what>_<index>_<method>_<normalisation>.png), CSV tables and summary.md, whose text is
generated from the computed numbers: where the minima are and how the geometric filtering of
eqs. (28)-(29) puts them there.

On the paper's good track (the default) it then searches for the reading of the paper's formulas
that reproduces its Table 5 (search_*.csv) and writes comparison.md: the paper's Table 5, its
minima speeds and its primary-damping statement next to ours, entry by entry, with the
differences and what explains them, generated from the tables (comparison_*.csv, figures).

The PSD reading only scales: the paper's divides the track PSD by pi, and every Wz form is
homogeneous in the PSD, so its Wz are the one-sided ones times pi^-0.15 (pi^-0.3 for
paper-table5) and no minimum or optimum moves (tests/test_paper.py checks this against the
reference).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from railride.cli.args import add_track_arguments, track_a
from railride.files import check_output_dir
from railride.studies.paper import DEFAULT_OUT, TABLE_FILES, figure_names, write_paper
from railride.studies.paper_comparison import COMPARISON_FILES
from railride.studies.paper_readings import SEARCH_FILES
from railride_model.track import TRACK_QUALITY_A


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help=f"folder for the figures, tables, summary.md and comparison.md "
                             f"(default {DEFAULT_OUT})")
    add_track_arguments(parser)


def run(args: argparse.Namespace) -> int:
    a = track_a(args)
    check_output_dir(args.out, "--out", names=[*TABLE_FILES.values(), *figure_names(),
                                               "summary.md", *SEARCH_FILES.values(),
                                               *COMPARISON_FILES.values()])
    started = time.perf_counter()
    study, files = write_paper(args.out, a)
    quality = {v: k for k, v in TRACK_QUALITY_A.items()}.get(a, "custom")
    print(f"railride paper: {quality} track (A = {a:g} m.rad); frequency-domain study in "
          f"{study.elapsed_s:.1f} s, everything in {time.perf_counter() - started:.1f} s")
    markdown = [f.name for f in files if f.suffix == ".md"]
    print(f"wrote {len(files)} files to {args.out}: "
          f"{sum(f.suffix == '.png' for f in files)} figures, "
          f"{sum(f.suffix == '.csv' for f in files)} tables, {', '.join(markdown)}")
    if "comparison.md" not in markdown:
        print("no comparison.md: the paper's Table 5 is for its good track (--track good)")
    return 0
