"""Several runs' logs in one, each run's topics under a prefix of its own.

``railride merge-logs OUT.mcap NAME=LOG.mcap ...`` writes every message of each log under
``/NAME`` (``/carbody/acceleration`` of the run "passive" becomes
``/passive/carbody/acceleration``), at its own log time, through the writer of every railride
log (:class:`~railride.log.writer.RideLogWriter`): the same schemas (float64 fields, units in
the schema comments and the channel metadata; a channel's other metadata, such as how a series
is sampled, is not carried over), messages interleaved in time blocks of :data:`BLOCK_NS`. Each
log is read whole first (about 28 MB of values for 300 s of a simulate log), and checked as
every railride reader checks a log: a damaged one is refused. Each log's metadata records and
attachments are copied under ``NAME/``, and a ``railride.merge`` record names the runs and
their files.

Why: Foxglove and Lichtblick open several files together but merge topics of the same name
into one series, so two runs of railride, whose topics are the same, cannot be told apart
there; under prefixes they can (``artifacts/foxglove-layout-passive-active.json`` plots
``/passive`` against ``/active``). The runs keep their own time bases: two runs from time 0
are drawn over each other.
"""

from __future__ import annotations

import mimetypes
import re
from pathlib import Path

import numpy as np

from railride.errors import UserError
from railride.files import check_input_file, check_output_file
from railride.log.reader import read_log
from railride.log.writer import LogField, LogTopic, RideLogWriter, open_log

#: messages are written in blocks of this much log time, every topic's together [ns]
BLOCK_NS = 1_000_000_000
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


def merge_logs(out: str | Path, runs: list[tuple[str, str | Path]]) -> dict[str, int]:
    """Write ``out`` with every topic of each ``(name, log)`` under ``/name``; the number of
    messages written per prefixed topic."""
    runs = _checked_runs([(name, Path(path)) for name, path in runs])
    sources = [(name, check_input_file(path, f"log of run {name!r}")) for name, path in runs]
    out = check_output_file(out, "OUT", kind="mcap",
                            inputs=[(f"log of run {n!r}", p) for n, p in sources])
    logs = [(name, read_log(path)) for name, path in sources]
    writer = RideLogWriter(out, None, topics=())
    series = []
    for name, log in logs:
        for topic, data in log.series.items():
            if not data.fields:
                continue
            new = LogTopic(f"/{name}{topic}", _schema_name(name, topic),
                           tuple(LogField(f, f, data.units.get(f, "")) for f in data.fields))
            series.append((writer.add_series(new), data.log_time_ns,
                           np.column_stack(list(data.fields.values()))))
    counts = {topic: 0 for topic, _, _ in series}
    with open_log(writer) as w:
        w.add_metadata("railride.merge", {name: str(path) for name, path in sources})
        for name, log in logs:
            for record, data in log.metadata.items():
                w.add_metadata(f"{name}/{record}", data)
            for attachment, data in log.attachments.items():
                media = mimetypes.guess_type(attachment)[0] or "application/octet-stream"
                w.add_attachment(f"{name}/{attachment}", media, data)
        starts = [t[0] for _, t, _ in series if t.size]
        ends = [t[-1] for _, t, _ in series if t.size]
        if starts:
            for block in range(min(starts), max(ends) + 1, BLOCK_NS):
                for topic, times, values in series:
                    first, last = np.searchsorted(times, [block, block + BLOCK_NS])
                    if last > first:
                        w.write_series(topic, times[first:last], values[first:last])
                        counts[topic] += int(last - first)
    return counts


def _schema_name(run: str, topic: str) -> str:
    words = re.split(r"[^A-Za-z0-9]+", f"{run}/{topic}")
    return "railride_msgs/msg/" + "".join(w[:1].upper() + w[1:] for w in words if w)
