"""Convert measured data (CSV/TSV, Parquet, MATLAB .mat) into an MCAP log like railride's own.

One topic (default /measured/acceleration) whose messages carry every numeric column as a named
float64 field in SI units (m/s² for g, cm/s², mm/s²), units in the schema comments and the
channel metadata, and a "railride.source" metadata record of the source file (path, SHA-256,
column mapping, time base).  A measured run then sits next to a simulated one in Foxglove, and
``railride wz`` reads it like any log.

The time base is the file's time column (time, t, time_s, timestamp, ... or --time-column;
its unit from the header, else seconds; ISO 8601 timestamps become wall-clock log times) or
--sample-rate-hz.  Units come from the header ("az [g]", "az (m/s^2)", a row of units, Parquet
field metadata "unit", MATLAB <name>_unit strings) or --unit for the columns that state none.
A non-uniform or gapped time base is reported and written as measured, never resampled.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from railride.data.convert import DEFAULT_TOPIC, convert_table
from railride.files import file_argument


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``railride convert``."""
    parser.add_argument("input", type=Path, metavar="IN",
                        help="table to convert: .csv, .tsv, .txt, .parquet or .mat")
    parser.add_argument("--out", type=file_argument, required=True, metavar="LOG.mcap",
                        help="MCAP log to write")
    parser.add_argument("--topic", default=DEFAULT_TOPIC,
                        help=f"topic of the messages (default {DEFAULT_TOPIC})")
    parser.add_argument("--column", dest="columns", action="append", metavar="NAME",
                        help="column to convert; repeatable (default: every numeric column)")
    parser.add_argument("--unit", metavar="UNIT",
                        help="unit of the columns whose header states none: m/s2, g, cm/s2, "
                             "mm/s2")
    parser.add_argument("--sample-rate-hz", type=float, metavar="HZ",
                        help="sample rate when the file has no time column [Hz]")
    parser.add_argument("--time-column", metavar="NAME",
                        help="the time column (default: time, t, time_s, timestamp, ...)")
    parser.add_argument("--quiet", action="store_true", help="no summary line")


def run(args: argparse.Namespace) -> int:
    """Run ``railride convert``; warnings go to stderr, the summary to stdout."""
    result = convert_table(args.input, args.out, topic=args.topic, columns=args.columns,
                           unit=args.unit, sample_rate_hz=args.sample_rate_hz,
                           time_column=args.time_column,
                           command=shlex.join(["railride", *sys.argv[1:]]))
    for warning in result.warnings:
        print(f"railride convert: warning: {warning}", file=sys.stderr)
    if not args.quiet:
        fields = ", ".join(f"{m.field} [{m.si_unit}]" for m in result.fields)
        print(f"wrote {result.out}: {result.rows} samples over {result.duration_s:g} s on "
              f"{result.topic} ({fields})")
    return 0
