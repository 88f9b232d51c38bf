"""Ride indices of logged accelerations: Sperling Wz, ISO 2631-1 and EN 12299 comfort.

Reads any MCAP file (JSON, protobuf or ROS 2 CDR messages with numeric fields), by default every
numeric field of /carbody/acceleration, using log time.  For each signal it prints Wz for ride
quality (eq. 4) and ride comfort (eq. 5) with the rating words of Tables 2 and 3, by the chosen
method:

  energy    (2 ∫ B² G1 df)^0.15 over 0.5-30 Hz, G1 the one-sided PSD in (cm/s²)²/Hz; independent
            of the resolution (default);
  per-line  GB 5599 practice: FFT of records of --record-s seconds, Wz_r = (Σ (A_k B_k)³)^(1/10),
            records combined as (mean Wz_r^10)^(1/10); shorter records give larger values;
  paper     the paper's eq. (3) literally, a(f) = sqrt(G1 / 2); for comparison with the paper;
  paper-table5
            eq. (3) as the paper evaluated it, a(f) = G1 / (2 pi^2) (the integrand of its eq. 47,
            no square root): reproduces its Table 5 for ride quality; for comparison only.

and, beyond the paper, ISO 2631-1 weighted RMS, MTVV (1 s running RMS) and VDV with ISO 8041's
weightings (Wb and Wk for vertical signals, Wd for horizontal), and EN 12299 continuous comfort Cc
(5 s running RMS) and mean comfort N_MV from 5 s RMS values with EN 12299's own weightings (Table
A.1: its Wb differs from ISO 8041's); one axis per signal, so N_MV is marked partial.  MTVV and
Cc max leave out the windows that start within the filters' settling time (3.9 s).

A damaged, truncated or killed log gives the indices from every intact chunk (the reader skips a
damaged record and resumes at the next intact one), with a warning saying how much was recovered;
no record of the indices spans a gap of the signal (a lost chunk, a pause of more than 10 samples),
which is never interpolated. A non-finite sample (NaN, infinity) is refused, naming how many each
field has and when the first is: no index can rate it. A field whose channel metadata gives a unit
(unit.<field>) other than m/s² is warned about: the indices take every value as m/s².

Measured data is read directly: a CSV/TSV, Parquet or MATLAB .mat file instead of LOG.mcap,
with a time column [s] (or --sample-rate-hz), columns chosen by --field, and units from the
header ("az [g]") or --unit; a non-uniform time base is reported and resampled linearly for
the indices, and a gap of more than 10 samples is reported and left out, as for a log.

--axes x=TOPIC.FIELD,y=TOPIC.FIELD,z=TOPIC.FIELD (any topics; x=COLUMN,.. for a table) rates the
floor accelerations of one point along the vehicle's axes: Wd on x and y, Wb on z, continuous
comfort Cc per axis and EN 12299's full mean comfort N_MV (standard method) with the words of
its scale.

--annotate OUT.mcap writes a copy of the log (its topics, metadata and attachments) with the
indices as topics next to the evaluated accelerations (Wz per window or record, at the midpoint
of the window; ISO 2631-1 running RMS and EN 12299 Cc(t) at 10 Hz), for Foxglove, at the log
times of the samples they describe; comfort topics the log already has (a simulate log's) are
replaced by the ones computed now. A table gets its evaluated columns as the topic instead.

Rating words of Wz: a value takes the words of the first scale value it does not exceed (Tables 2
and 3): quality Wz 2.0 is "good", 2.01 to 3.0 "satisfactory"; beyond the last value, the last
words. (EN 12299's scales read lower <= value < upper: N_MV 1.0 is "comfortable".)
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from contextlib import nullcontext
from pathlib import Path

from railride.comfort import ride_index
from railride.files import FIGURE_SUFFIXES, check_input_file, check_output_file, file_argument
from railride.comfort.analysis import (
    DEFAULT_TOPIC,
    analyse,
    analyse_axes,
    format_text,
    parse_axes,
    write_csv,
    write_plot,
)
from railride.data.tables import is_table, unit_factor
from railride.errors import UserError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``railride wz``."""
    parser.add_argument("log", type=Path, metavar="LOG.mcap",
                        help="MCAP log to evaluate, or a table (.csv, .tsv, .txt, .parquet, .mat)")
    parser.add_argument("--topic", default=None,
                        help=f"topic with the accelerations [m/s^2] (default {DEFAULT_TOPIC})")
    parser.add_argument("--field", dest="fields", action="append", metavar="NAME",
                        help="numeric field to evaluate, dotted for nested fields; repeatable "
                             "(default: every numeric field)")
    parser.add_argument("--direction", choices=ride_index.DIRECTIONS, default="vertical",
                        help="direction of the accelerations (default vertical)")
    parser.add_argument("--axes", metavar="x=TOPIC.FIELD,y=...,z=...",
                        help="the x, y, z floor accelerations of one point: full EN 12299 N_MV "
                             "(x=COLUMN,... for a table)")
    parser.add_argument("--sample-rate-hz", type=float, metavar="HZ",
                        help="sample rate of a table without a time column [Hz]")
    parser.add_argument("--unit", metavar="UNIT",
                        help="unit of a table's columns whose header states none: m/s2, g, "
                             "cm/s2, mm/s2")
    parser.add_argument("--time-column", metavar="NAME",
                        help="a table's time column (default: time, t, time_s, timestamp, ...)")
    parser.add_argument("--annotate", type=file_argument, metavar="OUT.mcap",
                        help="write a copy of the log with the indices as topics next to the "
                             "accelerations (replacing comfort topics it has)")
    parser.add_argument("--method", choices=ride_index.METHODS, default="energy",
                        help="Wz method (default energy)")
    parser.add_argument("--record-s", type=float, default=5.0,
                        help="record length of the spectra [s] (default 5)")
    parser.add_argument("--window-s", type=float, default=None,
                        help="also give Wz per window of this length, a whole number of "
                             "records [s]")
    parser.add_argument("--json", action="store_true", help="print JSON instead of tables")
    parser.add_argument("--csv", type=file_argument, metavar="PATH",
                        help="also write a CSV table")
    parser.add_argument("--plot", type=file_argument, metavar="PATH",
                        help="also write a PNG with the PSD, the weightings and Wz per window")


def run(args: argparse.Namespace) -> int:
    """Run ``railride wz``; warnings go to stderr, results to stdout."""
    check_input_file(args.log, "LOG")
    inputs = [("log", args.log), ("--annotate output", args.annotate)]
    if args.csv:
        check_output_file(args.csv, "--csv", inputs=inputs)
    if args.plot:
        check_output_file(args.plot, "--plot", inputs=inputs + [("--csv output", args.csv)],
                          suffixes=FIGURE_SUFFIXES)
    progress = None
    bar = None
    if sys.stderr.isatty():
        from tqdm import tqdm
        try:
            total = Path(args.log).stat().st_size
        except OSError:
            total = None
        bar = tqdm(total=total, unit="B", unit_scale=True, desc="reading", leave=False)

        def progress(done):
            bar.update(done - bar.n)
    table = is_table(args.log)
    if args.topic is not None and not args.topic.strip():
        raise UserError(f"--topic must name a topic (default {DEFAULT_TOPIC}); got "
                        f"{args.topic!r}")
    if args.unit is not None:
        try:
            unit_factor(args.unit, "acceleration")
        except UserError as exc:
            raise UserError(f"--unit: {exc}") from None
    if args.axes is not None and (args.fields or args.topic is not None):
        raise UserError("--axes names topics and fields itself; give it without --topic and "
                        "--field")
    if args.annotate is not None:
        check_input_file(args.log, "LOG")
        check_output_file(args.annotate, "--annotate", kind="mcap", inputs=[("LOG", args.log)])
        from railride.comfort.annotate import Annotator
        annotator = Annotator.to_file(args.annotate, args.log,
                                      shlex.join(["railride", *sys.argv[1:]]))
    else:
        annotator = None
    options = dict(sample_rate_hz=args.sample_rate_hz, unit=args.unit,
                   time_column=args.time_column)
    try:
        with annotator or nullcontext():
            axes = None if args.axes is None else parse_axes(args.axes, table)
            topic = args.topic or DEFAULT_TOPIC
            if axes is not None:
                prefix = f"{Path(args.log).name}:" if table else None
                analysis = analyse_axes(
                    args.log, axes, args.method, args.record_s, args.window_s, progress,
                        listener_for=None if annotator is None else (
                        lambda topic: annotator.listener(
                            prefix or f"{topic}.", topic,
                            table or not annotator.copies(topic))),
                    **options)
            else:
                listener = None if annotator is None else annotator.listener(
                    f"{Path(args.log).name}:" if table else f"{topic}.",
                    None if table else topic, table or not annotator.copies(topic))
                analysis = analyse(args.log, topic, args.fields, args.direction, args.method,
                                   args.record_s, args.window_s, progress, listener=listener,
                                   **options)
            if annotator is not None:
                if not table:  # once the log has proven readable: a refused one is not copied
                    annotator.copy_input(sorted({t for t, _ in axes.values()}) if axes
                                         else [topic])
                annotator.write_indices(analysis)
    finally:
        if bar is not None:
            bar.close()
    for warning in analysis.warnings:
        print(f"railride wz: warning: {warning}", file=sys.stderr)
    if args.json:
        print(json.dumps(analysis.as_json(), indent=2))
    else:
        print(format_text(analysis))
    if args.csv:
        write_csv(analysis, args.csv)
    if args.plot:
        write_plot(analysis, args.plot)
    return 0
