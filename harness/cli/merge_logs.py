"""Write several runs' logs into one, each run's topics under /NAME, to compare them in Foxglove.

``railride merge-logs OUT.mcap passive=passive.mcap active=active.mcap`` (see
:mod:`railride.log.merge`); open OUT.mcap with ``artifacts/foxglove-layout-passive-active.json``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from railride.files import file_argument
from railride.log.merge import merge_logs


def _run(text: str) -> tuple[str, Path]:
    name, sep, path = text.partition("=")
    if not sep or not path:
        raise argparse.ArgumentTypeError(f"{text!r} must be NAME=LOG.mcap")
    return name, Path(path)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``railride merge-logs``."""
    parser.add_argument("out", type=file_argument, metavar="OUT.mcap", help="MCAP log to write")
    parser.add_argument("runs", type=_run, nargs="+", metavar="NAME=LOG.mcap",
                        help="a run's log and its name, the prefix /NAME of its topics")
    parser.add_argument("--quiet", action="store_true", help="no summary line")


def run(args: argparse.Namespace) -> int:
    """Run ``railride merge-logs``."""
    merged = merge_logs(args.out, args.runs)
    for name, topics in merged.left_out.items():
        print(f"railride merge-logs: warning: topics of run {name!r} not in railride's layout "
              f"(float64 ROS 2 CDR messages), left out: {', '.join(topics)}", file=sys.stderr)
    if not args.quiet:
        names = ", ".join(f"/{name}" for name, _ in args.runs)
        print(f"wrote {args.out}: {len(merged.counts)} topics under {names}, "
              f"{sum(merged.counts.values())} messages")
    return 0
