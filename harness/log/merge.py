"""Several runs' logs in one, each run's topics under a prefix of its own.

``railride merge-logs OUT.mcap NAME=LOG.mcap ...`` copies each log under ``NAME``
(:func:`railride.log.copy.copy_logs`, the copy of ``railride wz --annotate``): every message
under ``/NAME`` (``/carbody/acceleration`` of the run "passive" becomes
``/passive/carbody/acceleration``), byte for byte at its own log time, with its schema and
channel metadata (units, and how a series is sampled); each log's metadata records and
attachments under ``NAME/``; and a ``railride.merge`` record naming the runs and their files.
The logs are read block by block in step and written in time blocks of
:data:`~railride.log.copy.BLOCK_NS`, every run's topics together, so memory stays bounded by a
few chunks of each log. Each log is checked as it is read (:class:`~railride.log.reader.LogReader`):
a damaged one is refused and no merged log is left. A topic not in railride's layout (of a
foreign log) cannot be copied: it is left out, and named on stderr.

Why: Foxglove and Lichtblick open several files together but merge topics of the same name
into one series, so two runs of railride, whose topics are the same, cannot be told apart
there; under prefixes they can (``artifacts/foxglove-layout-passive-active.json`` plots
``/passive`` against ``/active``). The runs keep their own time bases: two runs from time 0
are drawn over each other.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from railride.errors import UserError
from railride.files import check_input_file, check_output_file
from railride.log.copy import Source, copy_logs
from railride.log.writer import RideLogWriter, open_log

_RUN_NAME = re.compile(r"[a-z][a-z0-9_]*")


def _checked_runs(runs: list[tuple[str, Path]]) -> list[tuple[str, Path]]:
    if not runs:
        raise UserError("give at least one run as NAME=LOG.mcap")
    seen = set()
    for name, _ in runs:
        if not _RUN_NAME.fullmatch(name):
            raise UserError(f"run name {name!r} must be lower-case letters, digits and "
                            f"underscores, starting with a letter (it becomes the topic "
                            f"prefix /{name})")
        if name in seen:
            raise UserError(f"run name {name!r} is given twice; each run needs its own prefix")
        seen.add(name)
    return runs


@dataclass(frozen=True)
class Merged:
    """What :func:`merge_logs` wrote: messages per prefixed topic, and per run the topics of
    its log left out (not in railride's layout)."""

    counts: dict[str, int]
    left_out: dict[str, list[str]]


def merge_logs(out: str | Path, runs: list[tuple[str, str | Path]]) -> Merged:
    """Write ``out`` with every topic of each ``(name, log)`` under ``/name``."""
    runs = _checked_runs([(name, Path(path)) for name, path in runs])
    sources = [(name, check_input_file(path, f"log of run {name!r}")) for name, path in runs]
    out = check_output_file(out, "OUT", kind="mcap",
                            inputs=[(f"log of run {n!r}", p) for n, p in sources])
    with open_log(RideLogWriter(out, None, topics=())) as writer:
        writer.add_metadata("railride.merge", {name: str(path) for name, path in sources})
        copied = copy_logs([Source(path, name) for name, path in sources], writer)
    for (_, path), run in zip(sources, copied):
        if not run.reader.recovery.complete:
            out.unlink()
            raise UserError(run.reader.recovery.refusal(path, run.spans))
    return Merged({k: n for run in copied for k, n in run.counts.items()},
                  {name: run.foreign for (name, _), run in zip(sources, copied) if run.foreign})
