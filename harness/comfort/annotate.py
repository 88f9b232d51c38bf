"""Ride indices written as MCAP topics, next to the accelerations they were computed from.

The comfort channels, for each evaluated topic T (/carbody/acceleration in a run's log; a
table's columns as /measured/acceleration, the topic ``railride convert`` gives them):

* ``T/iso2631_rms_wb``, ``T/iso2631_rms_wk`` (vertical signals), ``T/iso2631_rms_wd``
  (horizontal): the ISO 2631-1 running RMS (1 s linear integration) of the ISO 8041-weighted
  acceleration [m/s2], whose maximum after the settling time is the MTVV;
* ``T/en12299_cc``: EN 12299 continuous comfort Cc(t), the 5 s running RMS of the EN 12299-
  weighted acceleration [m/s2];
* ``T/wz_quality`` and ``T/wz_comfort``: Sperling Wz per window (``--window-s``) or per record
  [-], each logged at the midpoint of the time span its window covers, so that a plot of the
  points sits over the data it rates; the channel metadata gives the window (``window_s``: the
  window [start, start + window_s) is stamped at start + window_s / 2, start the log time of
  its first sample).  Only complete windows are rated: the samples after the last one (a run
  that stopped, the tail of a log) have no Wz, which the metadata record says;

one field per signal, named as in T, so Foxglove plots ``T/wz_comfort.centre`` against time next
to ``T.centre``; and a "railride.ride_indices" metadata record with the whole report (JSON), the
source, what each topic holds and how far Wz reaches.

Two writers of them share this code (:class:`Annotator`, one :class:`_Pass` per topic, fed by
:class:`~railride.comfort.analysis.IndexStream`):

* ``railride wz LOG --annotate OUT.mcap`` (:meth:`Annotator.to_file`) writes OUT through the
  log writer of every railride log (:class:`railride.log.writer.RideLogWriter`, with its crash
  safety): the channels above as the analysis goes, then, once it succeeded, a copy of LOG's
  own topics, metadata and attachments (:func:`railride.log.copy.copy_log`), so the annotated
  log is complete (a refused log leaves what an annotation without the copy left).  An
  evaluated topic that cannot be copied (not in railride's layout, or a log without a summary)
  is written as the evaluated samples instead, as for a table.  Comfort channels LOG already has (a run's log carries them) and its
  "railride.ride_indices" record are replaced by the ones computed now, never duplicated.  A
  table has no log to copy: T is then written as the evaluated accelerations, uniform samples
  [m/s2] (as the indices saw them).
* ``railride simulate`` and ``railride cosim`` (:class:`LiveComfort`) write the channels of
  /carbody/acceleration into the run's own log as the run goes, block by block from the sink
  that receives the FMU's outputs: the same topics, fields and values as ``--annotate`` gives on
  the finished log (equal to rounding: the overlap-save FFTs and running sums see other block
  boundaries), and what a stopped run has computed stays in its log.

Log times are the true times of the samples each value describes: sample j of a gap-free
segment at t0 + j/fs, t0 the log time of the segment's first sample, so a gap in the log (a lost
chunk, a pause) is a gap in every topic.  The running RMS and Cc(t) are computed at the sample
rate and logged at :data:`SERIES_RATE_HZ` (10 Hz): every n-th value, n = round(fs / 10 Hz),
exactly as computed (not averaged), from the first sample of each segment; their channel
metadata says so (``sample_rate_hz``, ``sampling``).  They carry nothing above a few hertz, and
at the full rate they doubled the file and set off Foxglove's alert for high-frequency topics.
The peak between two logged values is in the report (MTVV, Cc max).
"""

from __future__ import annotations

import json
import math
from bisect import bisect_right
from collections import deque
from contextlib import ExitStack
from pathlib import Path

import numpy as np

from railride.comfort import ride_index, standards
from railride.comfort.analysis import DEFAULT_TOPIC, IndexStream
from railride.data.convert import DEFAULT_TOPIC as TABLE_TOPIC
from railride.errors import UserError
from railride.log.copy import copy_log, copyable
from railride.log.writer import RideLogWriter, float64_topic, log_times_ns, open_log, \
    ros2_field_name


#: rate of the running-RMS and Cc(t) topics [Hz]: a 1 s running RMS and a 5 s one carry
#: nothing above a few hertz, and at the sample rate Foxglove flags them as high-frequency topics
SERIES_RATE_HZ = 10.0

#: what the comfort topics of a topic T are named after T/ (iso2631_rms_ ends in the weighting)
COMFORT_SUFFIXES = ("iso2631_rms_wb", "iso2631_rms_wk", "iso2631_rms_wd", "en12299_cc",
                    "wz_quality", "wz_comfort")

#: the metadata record of the indices
RECORD = "railride.ride_indices"


def is_comfort_topic(name: str, evaluated: str) -> bool:
    """Whether ``name`` is one of the comfort topics of the evaluated topic ``evaluated``."""
    return name in {f"{evaluated}/{suffix}" for suffix in COMFORT_SUFFIXES}


class _Pass:
    """Annotations of one topic: gets the uniform samples and Wz values of an
    :class:`~railride.comfort.analysis.IndexStream` (its listener)."""

    def __init__(self, annotator: "Annotator", prefix: str, topic: str, samples: bool):
        self.annotator = annotator
        self.prefix = prefix
        self.topic = topic
        self.samples = samples  # whether T itself is written (a table's columns)
        self.names: list[str] = []
        self.fields: list[str] = []
        self.topics = []
        self.window_s = None
        self.wz_values = 0
        self._wz_end_ns: int | None = None
        self._last_ns: int | None = None

    def begin(self, fs_hz, t0_ns, names, weightings, record_len, records_per_value):
        self.fs, self.names = fs_hz, list(names)
        self.stride = max(1, round(fs_hz / SERIES_RATE_HZ))
        self.record_len, self.per_value = record_len, records_per_value
        self.window_s = record_len * records_per_value / fs_hz
        self.fields = []
        for name in names:
            field = base = ros2_field_name(name)
            k = 2
            while field in self.fields:
                field, k = f"{base}_{k}", k + 1
            self.fields.append(field)
        n = len(names)
        # the rows of each weighting's series: ISO 2631 running RMS of the ISO weightings, each
        # a topic, and EN 12299 Cc of the EN weightings, together one
        en_names = set(standards.EN12299_AXIS_WEIGHTINGS.values())
        iso = {w: rows for w, rows in weightings.items() if w not in en_names}
        self.iso = iso
        self.en = {w: rows for w, rows in weightings.items() if w in en_names}
        notes = {"sample_rate_hz": f"{fs_hz / self.stride:.9g}",
                 "sampling": f"every {self.stride}th value of the {fs_hz:.9g} Hz series, exactly "
                             f"(not averaged), from the first sample of each gap-free segment"}
        series = [float64_topic(f"{self.topic}/iso2631_rms_{w.lower()}",
                                [(self.fields[i], names[i], "m/s2") for i in rows], notes=notes)
                  for w, rows in iso.items()]
        series.append(float64_topic(f"{self.topic}/en12299_cc",
                                    [(f, nm, "m/s2") for f, nm in zip(self.fields, names)],
                                    notes=notes))
        wz_notes = {"window_s": f"{self.window_s:.9g}",
                    "log_time": f"midpoint of the window rated: the window [start, start + "
                                f"{self.window_s:.9g} s) is logged at start + "
                                f"{self.window_s / 2:.9g} s, start the log time of its first "
                                f"sample; only complete windows are rated"}
        wz = [float64_topic(f"{self.topic}/wz_{k}", [(f, nm, "1") for f, nm in
                                                     zip(self.fields, self.names)],
                            notes=wz_notes) for k in ride_index.INDICES]
        samples = float64_topic(self.topic, [(f, nm, "m/s2") for f, nm in zip(self.fields, names)])
        self.topics = [samples, *series, *wz] if self.samples else [*series, *wz]
        self.sample_key = self.annotator._add([samples]) if self.samples else None
        self.series_key = self.annotator._add(series)
        self.wz_key = self.annotator._add(wz)
        self._raw: list[np.ndarray] = []
        self._written = 0
        self._fed = 0
        # gap-free segments: the stream index of each one's first sample and its log time [ns]
        self._starts, self._origins = [0], [int(t0_ns)]
        # the records of the current segment, and the (start, end) log times [ns] of the
        # complete records not rated yet
        self._segment_fed = self._segment_records = 0
        self._spans: deque[tuple[int, int]] = deque()
        self.n = n

    def _time_ns(self, j: int) -> int:
        """Log time of sample j of the current segment (j may be its end) [ns]."""
        return int(log_times_ns(j, 1, 1.0 / self.fs)[0]) + self._origins[-1]

    def feed(self, samples):
        if self.samples:
            self._raw.append(samples)
        self._fed += samples.shape[1]
        self._segment_fed += samples.shape[1]
        self._last_ns = self._time_ns(self._segment_fed - 1)
        L = self.record_len
        for r in range(self._segment_records, self._segment_fed // L):
            self._spans.append((self._time_ns(r * L), self._time_ns((r + 1) * L)))
        self._segment_records = self._segment_fed // L

    def gap(self, t0_ns):
        """The samples fed from now on follow a gap; the first of them is at ``t0_ns`` [ns]."""
        if self._starts[-1] == self._fed:
            self._origins[-1] = int(t0_ns)
        else:
            self._starts.append(self._fed)
            self._origins.append(int(t0_ns))
        self._segment_fed = self._segment_records = 0

    def _pieces(self, first, stop):
        """(first, stop, segment's first index, its log time) of the parts of the stream
        indices [first, stop) in one segment each."""
        i = bisect_right(self._starts, first) - 1
        while first < stop:
            end = self._starts[i + 1] if i + 1 < len(self._starts) else stop
            end = min(end, stop)
            if end > first:
                yield first, end, self._starts[i], self._origins[i]
            first, i = end, i + 1

    def series(self, running):
        """The next running RMS values {weighting: (its rows, m)} [m/s^2] (ISO 2631-1's 1 s,
        EN 12299's Cc), out at :data:`SERIES_RATE_HZ`."""
        m = next(iter(running.values())).shape[-1]
        if not m:
            return
        if self.samples:
            raw = np.concatenate(self._raw, axis=-1)
            self._raw = [raw[:, m:]]
        cc = np.empty((self.n, m))
        columns = [running[w] for w in self.iso]
        for w, rows in self.en.items():
            cc[rows] = running[w]
        columns.append(cc)
        series = np.vstack(columns)
        writer, a = self.annotator.writer, self._written
        for first, stop, start, origin in self._pieces(a, a + m):
            times = log_times_ns(first - start, stop - first, 1.0 / self.fs) + np.uint64(origin)
            if self.samples:
                writer.write_series(self.sample_key, times, raw[:, first - a:stop - a].T)
            kept = np.arange((start - first) % self.stride, stop - first, self.stride)
            if kept.size:
                writer.write_series(self.series_key, times[kept], series[:, first - a + kept].T)
        self._written += m

    def wz(self, values) -> None:
        """Wz of the next complete windows (or records), {index: (signals, m)} [-]: each at the
        midpoint of the time span its window covers."""
        m = values[ride_index.INDICES[0]].shape[1]
        times = np.empty(m, np.uint64)
        for i in range(m):
            spans = [self._spans.popleft() for _ in range(self.per_value)]
            times[i] = (spans[0][0] + spans[-1][1]) // 2
            self._wz_end_ns = spans[-1][1]
        self.wz_values += m
        self.annotator.writer.write_series(
            self.wz_key, times, np.hstack([values[k].T for k in ride_index.INDICES]))

    def coverage(self) -> str:
        """How far Wz reaches: the windows rated and the samples after the last one."""
        if self.window_s is None:
            return f"{self.topic}: no samples"
        rated = f"{self.topic}: {self.wz_values} complete windows of {self.window_s:.9g} s rated"
        if self._last_ns is None:
            return rated
        h = 1.0 / self.fs
        end = self._wz_end_ns if self._wz_end_ns is not None else self._origins[0]
        tail = max(0.0, (self._last_ns - end) * 1e-9 + h)
        return (f"{rated}; the last {tail:.9g} s of samples, after the last complete window, "
                f"have no Wz (an incomplete window is not rated)" if tail > h / 2 else rated)


class Annotator:
    """The comfort channels of one or more topics, into one log's writer.

    Parameters
    ----------
    writer : RideLogWriter
        The log: a run's own, started and finished by the run (:class:`LiveComfort`), or an
        annotation log of its own (:meth:`to_file`), started by the first topic and finished
        (with a record of why it ends, whatever happens) on the way out of the context manager.
    source : Path
        The evaluated file, named in the metadata.
    command : str
        The command line, for the metadata.
    """

    def __init__(self, writer: RideLogWriter, source: Path, command: str = ""):
        self.writer = writer
        self.source = Path(source)
        self.command = command
        self.passes: list[_Pass] = []
        self.foreign: list[str] = []
        self._stack = ExitStack()

    @classmethod
    def to_file(cls, out: Path, source: Path, command: str = "") -> "Annotator":
        """An annotation log ``out`` (checked by the caller against the inputs) of ``source``."""
        return cls(RideLogWriter(Path(out), None, topics=()), source, command)

    def __enter__(self) -> "Annotator":
        return self

    def __exit__(self, *exc_info):
        return self._stack.__exit__(*exc_info)

    def _start(self) -> None:
        if not self.writer.started:
            self.writer.path.parent.mkdir(parents=True, exist_ok=True)
            self._stack.enter_context(open_log(self.writer))

    def copy_input(self, evaluated: list[str]) -> None:
        """Copy the source log's topics, metadata and attachments, but the comfort topics of
        the ``evaluated`` topics and the indices' record, which are computed anew."""
        self._start()
        written = {p.topic for p in self.passes if p.samples}
        self.foreign = [t for t in copy_log(
            self.source, self.writer,
            skip_topic=lambda name: name in written or any(is_comfort_topic(name, t)
                                                           for t in evaluated),
            skip_metadata=lambda name: name == RECORD) if t not in written]

    def copies(self, topic: str) -> bool:
        """Whether :meth:`copy_input` will copy ``topic`` of the source (railride's layout):
        if not, the pass over it writes the evaluated samples as the topic instead."""
        return copyable(self.source, topic)

    def listener(self, prefix: str, topic: str | None, samples: bool = False) -> _Pass:
        """The listener of an :class:`~railride.comfort.analysis.IndexStream` over ``topic``
        (None for a table), whose signals are named ``prefix + field``; ``samples``: also write
        the evaluated samples as the topic itself."""
        p = _Pass(self, prefix, topic or TABLE_TOPIC, samples)
        self.passes.append(p)
        return p

    def _add(self, topics) -> str:
        self._start()
        return self.writer.add_series(topics)

    def write_indices(self, analysis, **notes: str) -> None:
        """The report's metadata record (``analysis`` None when there is no report: ``notes``
        say why); call once the analysis is done."""
        topics = {t.name: t for p in self.passes for t in p.topics}
        record = {
            "source": str(self.source.resolve()),
            "command": self.command,
            "report_json": "" if analysis is None else json.dumps(analysis.as_json()),
            "log_time": "the true times of the samples described: sample j of a gap-free "
                        "segment at t0 + j / fs, t0 its first sample's log time; running RMS "
                        f"and Cc(t) every n-th value (n = round(fs / {SERIES_RATE_HZ:g} Hz)); Wz "
                        "at the midpoint of the window (or record) it rates",
            "wz_coverage": "; ".join(p.coverage() for p in self.passes),
            "topics": "; ".join(
                [f"{p.topic}: evaluated accelerations [m/s2]" for p in self.passes]
                + [f"{name}: ISO 2631-1 running RMS, 1 s, {name.rsplit('_', 1)[1].capitalize()}"
                   f" (ISO 8041) [m/s2]" for name in topics if "/iso2631_rms_" in name]
                + [f"{p.topic}/en12299_cc: EN 12299 Cc(t), 5 s running RMS, EN 12299:2009 "
                   f"Table A.1 weightings [m/s2]" for p in self.passes]
                + [f"{p.topic}/wz_quality, {p.topic}/wz_comfort: Sperling Wz "
                   f"({'-' if analysis is None else analysis.method}) per window of "
                   f"{p.window_s:.9g} s" for p in self.passes if p.window_s is not None]),
            **notes,
        }
        if self.foreign:
            record["not_copied"] = ("topics of the source not in railride's layout (float64 "
                                    "ROS 2 CDR messages), left out: " + ", ".join(self.foreign))
        self.writer.add_metadata(RECORD, record)


#: samples a run's comfort channels are computed over at once [s]: the weighting filters'
#: overlap-save FFTs (an 8 s FIR) and the running sums (over the last 5 s) cost less per sample
#: on longer blocks (5 s instead of 2 s: about a quarter less CPU time, measured), and the
#: channels lag the run by at most this much, one Wz record
LIVE_BLOCK_S = 5.0


class RunFeed:
    """The accelerations of one topic of a run's outputs, fed to an
    :class:`~railride.comfort.analysis.IndexStream` block by block as the run hands them over.

    A runner's sink (:meth:`write_samples`, as ``RideLogWriter.write_samples``: columns in
    :func:`~railride.log.writer.output_names` order of ``topics``, sample k at log time
    ``start_time_ns`` + k*h): every :data:`LIVE_BLOCK_S` of samples (the first block as soon as
    the sample rate can be known) the topic's columns go to ``stream`` with the log times a log
    would give them.  :meth:`analysis` ends the stream and gives its report, the same as
    :func:`~railride.comfort.analysis.analyse` gives on the log of the run (to rounding: only the
    block boundaries differ).  Behind :class:`LiveComfort` and a sweep's points without a log.
    """

    def __init__(self, stream: IndexStream, topics, topic: str, step_size_s: float,
                 start_time_ns: int = 0):
        self.stream = stream
        self.topic = topic
        names = [t.name for t in topics]
        i = names.index(topic)
        first = sum(len(t.fields) for t in topics[:i])
        self.columns = slice(first, first + len(topics[i].fields))
        self.fields = [f.name for f in topics[i].fields]
        self.step_size_s = step_size_s
        self.start_time_ns = int(start_time_ns)
        self.block = max(1, math.ceil(LIVE_BLOCK_S / step_size_s))
        self._pending: list[np.ndarray] = []
        self._pending_n = 0
        self._first = 0  # sample index of the first pending one
        self.fed = 0  # samples handed to the stream

    def write_samples(self, first_sample: int, outputs: np.ndarray) -> None:
        """Take the next rows of the run's outputs (samples, columns) and feed full blocks."""
        if not self._pending_n:
            self._first = first_sample
        self._pending.append(outputs[:, self.columns].T.copy())
        self._pending_n += len(outputs)
        # pieces that end at the same samples whatever rows the runner hands over (it cuts its
        # blocks by wall time too): the stream's blocks, and so every value to the bit, are
        # those of any run of the same samples, paced (--live) or not. The first piece is of
        # 3 samples, as soon as the sample rate can be known: a listener's channels are created
        # then, at the start of the run, where a live client subscribes before their first
        # message; then a block each
        while self._pending_n >= (size := self.block if self.fed else 3):
            self._feed(size)

    def flush(self) -> None:
        """Feed the samples held back."""
        if self._pending_n:
            self._feed(self._pending_n)

    def _feed(self, n: int) -> None:
        """Feed the first ``n`` samples held back."""
        x = np.concatenate(self._pending, axis=1)
        self._pending = [x[:, n:]] if n < x.shape[1] else []
        self._pending_n -= n
        t_ns = (log_times_ns(self._first, n, self.step_size_s)
                + np.uint64(self.start_time_ns)).astype(np.int64)
        self._first += n
        self.fed += n
        self.stream.feed(self.fields, t_ns, x[:, :n])

    def analysis(self):
        """Feed the rest, end the stream and give its report (raises UserError as
        :meth:`~railride.comfort.analysis.IndexStream.analysis` does)."""
        self.flush()
        self.stream.end()
        return self.stream.analysis(f"{self.topic}.", self.topic, self.fed)


class LiveComfort:
    """The comfort channels of /carbody/acceleration in a run's own log, computed as it runs.

    A sink for the runner in place of ``log.write_samples`` (:meth:`write_samples`, same
    arguments): each block goes to the log, and its accelerations through a :class:`RunFeed` to
    the same :class:`~railride.comfort.analysis.IndexStream` and :class:`Annotator` as
    ``railride wz --annotate`` (default options), whose series go into the same log through the
    same writer. :meth:`finish`, on the way out of any run that ends with a log (complete,
    stopped, FMU error), computes the rest and writes the report's record.

    Build it with :meth:`for_log`, which gives None for a log without the topic.
    """

    def __init__(self, log: RideLogWriter, topic: str, command: str = ""):
        self.log = log
        self.annotator = Annotator(log, log.path, command)
        self.feed = RunFeed(IndexStream(listener=self.annotator.listener(f"{topic}.", topic)),
                            log.topics, topic, log.step_size_s, log.start_time_ns)

    @classmethod
    def for_log(cls, log: RideLogWriter, command: str = "",
                topic: str = DEFAULT_TOPIC) -> "LiveComfort | None":
        """The comfort channels of ``topic`` in ``log``, None if the log has no such topic."""
        if topic not in {t.name for t in log.topics}:
            return None
        return cls(log, topic, command)

    def lag_s(self, chunk_samples: int) -> float:
        """The most log time its channels are written behind the latest sample logged [s], the
        runner handing over at most ``chunk_samples`` at once: a block (closed at the end of a
        chunk: up to :attr:`RunFeed.block` + ``chunk_samples`` - 1 samples), the weighting FIR's
        delay (standards.FIR_DELAY_SAMPLES, held back to the next block) and half a Wz window
        (each stamped at its window's midpoint). A live view runs this much behind the run
        (:meth:`railride.log.live.LiveServer.hold_back`)."""
        stream = self.feed.stream
        window_s = stream.window_s or stream.record_s
        samples = self.feed.block + chunk_samples - 1 + standards.FIR_DELAY_SAMPLES
        return samples * self.log.step_size_s + window_s / 2

    def write_samples(self, first_sample: int, outputs: np.ndarray) -> None:
        """Log the samples (``RideLogWriter.write_samples``) and feed their accelerations."""
        self.log.write_samples(first_sample, outputs)
        self.feed.write_samples(first_sample, outputs)

    def finish(self, stop_reason: str | None = None) -> None:
        """Compute the rest of the channels and write the report's record; ``stop_reason``:
        why the run stopped early (None: it completed)."""
        run = ("complete" if stop_reason is None else
               f"stopped early ({stop_reason}): the indices cover the samples logged")
        try:
            analysis = self.feed.analysis()
        except UserError as exc:
            self.annotator.write_indices(None, run=run, no_report=str(exc))
            return
        self.annotator.write_indices(analysis, run=run)
