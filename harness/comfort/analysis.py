"""Ride indices of a logged signal: Sperling Wz, ISO 2631-1 and EN 12299, streamed from an MCAP log.

:func:`analyse` reads a topic block by block and feeds every index accumulator
(:class:`IndexStream`, which a run also feeds with its own blocks as it goes, for the comfort
channels of its log), so memory does not grow with the log; :class:`Analysis` holds what
``railride wz`` reports, with its text, CSV and plot renderings.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from railride.comfort import ride_index, standards
from railride.data.tables import Table, is_table, read_table
from railride.errors import UserError
from railride.files import atomic_output, pyplot, save_figure
from railride.log.reader import RecordBuffer, Recovery, SignalReader, UniformSampler

DEFAULT_TOPIC = "/carbody/acceleration"


@dataclass
class Analysis:
    """Everything ``railride wz`` reports, plus the spectra it plots."""

    signals: list[dict]
    warnings: list[str]
    f_lines_hz: np.ndarray
    psd_m2_s4_per_hz: np.ndarray
    per_window: list = field(default_factory=list)
    per_record: dict = field(default_factory=dict)
    record_s: float = 5.0
    direction: str = "vertical"
    method: str = "energy"
    #: consecutive 5 s RMS values of the EN 12299-weighted signals, one array per signal
    five_second_rms: list = field(default_factory=list)
    #: EN 12299 mean comfort over the x, y and z axes, when they were given (:func:`analyse_axes`)
    mean_comfort: dict | None = None
    #: the log's metadata records, name -> {key: value}
    metadata: dict = field(default_factory=dict)

    def as_json(self) -> dict:
        """The ``--json`` document: {"signals": [...], "warnings": [...]} and, with three axes,
        "en12299_mean_comfort"."""
        doc = {"signals": self.signals, "warnings": self.warnings}
        if self.mean_comfort is not None:
            doc["en12299_mean_comfort"] = self.mean_comfort
        return _finite(doc)


def _finite(obj):
    """JSON has no NaN: non-finite numbers become null."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    return obj


class TableSignals:
    """Columns of a measured table as :class:`~railride.log.reader.SignalReader` yields a
    topic: blocks of (log time [ns], values (fields, n) [m/s^2]), converted to SI by unit."""

    BLOCK = 1 << 16

    def __init__(self, table: Table, fields: list[str] | None, unit: str | None):
        self.table = table
        self.fields = list(fields) if fields else list(table.columns)
        self._values = np.vstack([table.si(f, "acceleration", unit) for f in self.fields])
        self._t_ns = table.times_ns(negative=True)
        size = table.path.stat().st_size
        self.recovery = Recovery(file_bytes=size, bytes_read=size, chunks=0,
                                 messages=table.n_rows, complete=True)

    def blocks(self):
        for first in range(0, self._t_ns.size, self.BLOCK):
            yield (self._t_ns[first:first + self.BLOCK],
                   self._values[:, first:first + self.BLOCK])


def open_signals(path, topic: str, fields: list[str] | None, *,
                 sample_rate_hz: float | None = None, unit: str | None = None,
                 time_column: str | None = None):
    """A reader of the accelerations: a table (CSV/TSV, Parquet, .mat) or an MCAP topic.

    Returns (reader, label prefix of the signals, warnings); ``sample_rate_hz``, ``unit`` and
    ``time_column`` apply to tables only (an MCAP log has its log times and units).
    """
    if is_table(path):
        if sample_rate_hz is not None and not (math.isfinite(sample_rate_hz)
                                               and sample_rate_hz > 0):
            raise UserError(f"--sample-rate-hz must be positive and finite [Hz]; got "
                            f"{sample_rate_hz!r}")
        table = read_table(path, base=time_column, columns=fields,
                           step=None if sample_rate_hz is None else 1.0 / sample_rate_hz,
                           step_hint="--sample-rate-hz")
        warnings = []
        spacing = table.spacing.summary(f"{Path(path).name}: time", "s")
        if spacing:
            warnings.append(spacing)
        return TableSignals(table, fields, unit), f"{Path(path).name}:", warnings
    given = [flag for flag, v in (("--sample-rate-hz", sample_rate_hz), ("--unit", unit),
                                  ("--time-column", time_column)) if v is not None]
    if given:
        raise UserError(f"{' and '.join(given)} apply to tables (CSV/TSV, Parquet, .mat); "
                        f"{path} is read as an MCAP log, whose log times and units are its own")
    return SignalReader(path, topic, fields), f"{topic}.", []


@dataclass
class _Group:
    """Signals of one direction and EN 12299 axis, evaluated by one pair of accumulators.

    The Wz accumulator is created with the first complete record: its size follows the record
    length, which the data has then shown it can fill.
    """

    direction: str
    axis: str | None
    rows: list[int]
    fs_hz: float = 0.0
    record_s: float = 5.0
    window_s: float | None = None
    wz: ride_index.WzAccumulator | None = None
    records: RecordBuffer | None = None
    comfort: standards.ComfortAccumulator | None = None
    #: where the group's signals are among the rows of each of its weightings (None: all)
    picks: dict = field(default_factory=dict)

    def feed(self, samples: np.ndarray) -> None:
        """Uniform samples of the group's signals, (signals, n) [m/s^2], to Wz."""
        complete = self.records.feed(samples)
        if self.wz is None and complete.shape[1]:
            self.wz = ride_index.WzAccumulator(self.fs_hz, self.record_s, self.direction,
                                               len(self.rows), self.window_s)
        if self.wz is not None:
            self.wz.feed(complete)

    def feed_weighted(self, weighted: dict) -> dict:
        """The next weighted samples of every signal, {name: (its rows, m)} [m/s^2], to the ISO
        2631 and EN 12299 accumulators (the group's rows of its weightings); returns their
        running RMS, {name: (group's signals, m)} [m/s^2]
        (:meth:`~railride.comfort.standards.ComfortAccumulator.feed_weighted`)."""
        return self.comfort.feed_weighted({
            name: weighted[name] if self.picks[name] is None else weighted[name][self.picks[name]]
            for name in self.comfort.names})


def check_options(direction: str, method: str, record_s: float, window_s: float | None) -> None:
    """Refuse a direction, method, record or window length no analysis can use (UserError)."""
    if direction not in ride_index.DIRECTIONS:
        raise UserError(f"direction must be vertical or horizontal; got {direction!r}")
    if method not in ride_index.METHODS:
        raise UserError(f"method must be one of {', '.join(ride_index.METHODS)}; got {method!r}")
    if not (math.isfinite(record_s) and record_s > 0):
        raise UserError(f"--record-s must be positive and finite [s]; got {record_s:g}")
    if window_s is not None and not (math.isfinite(window_s) and window_s > 0):
        raise UserError(f"--window-s must be positive and finite [s]; got {window_s:g}")
    if window_s is not None:
        ratio = window_s / record_s
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise UserError(f"--window-s must be a whole number of records of {record_s:g} s "
                            f"(--record-s) [s]; got {window_s:g}")


class IndexStream:
    """Every index of one topic's signals, accumulated block by block from log-time samples.

    The one computation behind :func:`analyse` (which feeds it the blocks of a log or a table)
    and behind the comfort channels a run writes as it goes
    (:class:`railride.comfort.annotate.LiveComfort`, which feeds it the run's blocks through a
    :class:`~railride.comfort.annotate.RunFeed`, as a sweep's points without a log do): log
    times in, uniform samples (:class:`~railride.log.reader.UniformSampler`, gaps kept) out to
    the Wz, ISO 2631-1 and EN 12299 accumulators and to the ``listener``.  Memory is bounded by
    the weighting's batch (or a block), the accumulators' buffers and a few numbers per record.

    Each signal is weighted once per weighting (:class:`~railride.comfort.standards.
    StreamingWeighting`, one FFT of the samples for all of them): the report's ISO 2631 and
    EN 12299 accumulators take the weighted samples, and the listener's series are their
    running RMS (whose settled maxima are MTVV and Cc max).  With a listener the samples are
    weighted block by block as they come (its series lag no more than the blocks), without one
    in batches of four FIR lengths.

    ``listener`` (optional) gets ``begin(fs_hz, t0_ns, names, weightings, record_len,
    records_per_value)`` once the sample rate is known (``weightings``: {weighting: the rows
    (fields) it is computed on}, ISO 8041's then EN 12299's; ``record_len`` samples per record;
    ``records_per_value`` records per Wz value: the records of a window, or 1), ``feed(samples)``
    with every block of uniform samples (fields, n) [m/s^2], ``series(values)`` with the running
    RMS of the weighted samples that follow ({weighting: (its rows, m)} [m/s^2]: ISO 2631-1's
    1 s running RMS for an ISO 8041 weighting, EN 12299's Cc(t), 5 s, for an EN 12299 one; up to
    the FIR's delay behind the samples fed, the rest once the stream ends), ``gap(t0_ns)``
    before the samples that follow a gap (the log time of the first of them [ns]: samples after
    it continue from there) and ``wz(values)`` as soon as Wz values are complete ({"quality":
    (fields, m), "comfort": ...} [-], for the next m windows, or records without a window: only
    complete ones, an incomplete one never).
    """

    def __init__(self, direction: str = "vertical", method: str = "energy",
                 record_s: float = 5.0, window_s: float | None = None, *,
                 axes: dict[str, str] | None = None, listener=None):
        check_options(direction, method, record_s, window_s)
        self.direction, self.method = direction, method
        self.record_s, self.window_s = record_s, window_s
        self.axes, self.listener = axes, listener
        self.fields: list[str] | None = None
        self.sampler = UniformSampler()
        self.groups: list[_Group] = []
        self._weighting: standards.StreamingWeighting | None = None  # with the groups
        self._rows: dict[str, list[int]] = {}  # the rows (fields) of each weighting
        self._ended = False
        self._finite = _FiniteCheck()
        self._values_sent = 0  # Wz values handed to the listener

    def feed(self, fields: list[str], t_ns: np.ndarray, x: np.ndarray) -> None:
        """The next block of the signals ``fields``: log times (n,) [ns], values (fields, n)
        [m/s^2]."""
        sampler, listener = self.sampler, self.listener
        if self.fields is None:
            self.fields = list(fields)
        self._finite.feed(t_ns, x, sampler.report.t0_ns if sampler.sample_rate_hz
                          else int(t_ns[0]))
        if self._finite.found:
            return  # refused at the end: only the count goes on
        for after_gap, xu in sampler.feed_segments(t_ns, x):
            if not self.groups:
                self._begin(fields)
            for g in self.groups:
                if after_gap:
                    g.records.reset()  # no record spans a gap
                if xu.shape[1]:
                    g.feed(xu if len(g.rows) == xu.shape[0] else xu[g.rows])
            if listener is not None:
                if after_gap:
                    listener.gap(sampler.segment_t0_ns)
                if xu.shape[1]:
                    listener.feed(xu)
            if xu.shape[1]:
                self._feed_weighted(self._weighting.process(xu))
            if listener is not None:
                self._send_wz()

    def _feed_weighted(self, weighted: dict) -> None:
        """Weighted samples {weighting: (its rows, m)} [m/s^2] to the groups' accumulators, and
        their running RMS to the listener."""
        running = [g.feed_weighted(weighted) for g in self.groups]
        if self.listener is None:
            return
        series = {}
        for name, rows in self._rows.items():
            parts = [(g.picks[name], r[name]) for g, r in zip(self.groups, running) if name in r]
            if parts[0][0] is None:
                series[name] = parts[0][1]
                continue
            series[name] = np.empty((len(rows), parts[0][1].shape[-1]))
            for pick, values in parts:
                series[name][pick] = values
        self.listener.series(series)

    def _begin(self, fields: list[str]) -> None:
        """The sample rate is known: the groups, the weighting of every signal, the listener."""
        fs = self.sampler.sample_rate_hz
        self.groups = _make_groups(fields, self.direction, self.axes, fs, self.record_s,
                                   self.window_s)
        directions = [_direction_of(f, self.direction, self.axes) for f in fields]
        self._rows = _weighting_rows(directions, [(self.axes or {}).get(f) for f in fields])
        for g in self.groups:
            g.picks = {name: None if self._rows[name] == g.rows
                       else [self._rows[name].index(i) for i in g.rows]
                       for name in g.comfort.names}
        self._weighting = standards.StreamingWeighting(
            list(self._rows), fs, (len(fields),), self._rows, batched=self.listener is None)
        if self.listener is not None:
            rpw = 1 if self.window_s is None else int(round(self.window_s / self.record_s))
            self.listener.begin(fs, self.sampler.report.t0_ns, fields, self._rows,
                                self.groups[0].records.record_len, rpw)

    @property
    def _per_record_method(self) -> str:
        return "energy" if self.method in ride_index.MEAN_PSD_METHODS else self.method

    def _send_wz(self) -> None:
        """Hand the listener the Wz values completed since the last call."""
        wz = self.groups[0].wz
        if wz is None:
            return
        n = len(self.fields)
        if self.window_s is None:
            stop = wz.n_records
        else:
            stop = wz.n_records // wz.records_per_window
        if stop <= self._values_sent:
            return
        first = self._values_sent
        values = {k: np.empty((n, stop - first)) for k in ride_index.INDICES}
        for g in self.groups:
            if self.window_s is None:
                part = g.wz.per_record(self._per_record_method, first)
                for k in ride_index.INDICES:
                    values[k][g.rows] = part[k][:, :stop - first]
            else:
                for w in range(first, stop):
                    _, _, v = g.wz.window(self.method, w)
                    for k in ride_index.INDICES:
                        values[k][g.rows, w - first] = v[k]
        self._values_sent = stop
        self.listener.wz(values)

    def end(self) -> None:
        """No more samples: the accumulators and the listener get the weighted samples the
        filters held back (once; :meth:`analysis` ends the stream too)."""
        if self._ended or not self.groups:
            return
        self._ended = True
        self._feed_weighted(self._weighting.finish())

    def analysis(self, prefix: str, name: str, messages: int, *, recovery: Recovery | None = None,
                 field_units: Mapping[str, str] | None = None,
                 metadata: Mapping | None = None) -> Analysis:
        """The report of everything fed (ends the accumulators).

        ``prefix`` names the signals (``prefix + field``), ``name`` the topic or file in the
        messages, ``messages`` the samples read; ``recovery`` says how much of a damaged log was
        read, ``field_units`` the unit of each field by its channel metadata.
        """
        method, record_s, window_s = self.method, self.record_s, self.window_s
        self.end()
        groups, sampler = self.groups, self.sampler
        warnings: list[str] = []
        self._finite.check([f"{prefix}{f}" for f in self.fields or []])
        if not groups:
            raise UserError(f"{name} has only {messages} samples; a sample rate needs at least 3")
        fields = self.fields
        fs = sampler.sample_rate_hz
        # the time the samples span, as the log gives it: a 300 s run logs 150001 samples at
        # 500 Hz (t = 0 to 300 s), and each gap starts a segment of its own
        duration_s = (sampler.report.n_out - 1 - sampler.report.gaps) / fs
        if recovery is not None and not recovery.complete:
            warnings.append(recovery.summary(name, duration_s))
        for field_name, field_unit in (field_units or {}).items():
            if field_unit and field_unit.replace(" ", "") not in ACCELERATION_UNITS:
                warnings.append(f"{prefix}{field_name} is in {field_unit} by its channel "
                                f"metadata, not an acceleration in m/s²: the indices take its "
                                f"values as m/s²")
        for warning in (sampler.report.warning(name), sampler.report.gap_warning(name)):
            if warning:
                warnings.append(warning)
        first = groups[0].wz
        if first is None:
            raise UserError(f"{name} holds {duration_s:.3f} s of samples"
                            + (" between gaps" if sampler.report.gaps else "")
                            + f"; the {method} method needs at least one record of "
                              f"{record_s:g} s (--record-s) [s]")
        if duration_s < standards.EN12299_PERIOD_S:
            warnings.append(f"{name} holds {duration_s:.1f} s; EN 12299 evaluates N_MV over "
                            f"{standards.EN12299_PERIOD_S:.0f} s, so N_MV here uses the "
                            f"{int(duration_s // standards.EN12299_RMS_S)} 5 s values available")
        if window_s is not None and not first.windows(method):
            warnings.append(f"no complete window of {window_s:g} s in {duration_s:.3f} s")
        n = len(fields)
        per_signal: list[dict] = [{} for _ in range(n)]
        psd = np.zeros((n, first.f_lines.size))
        per_record = {index: np.zeros((n, first.n_records)) for index in ride_index.INDICES}
        windows = [(a, b, {index: np.zeros(n) for index in ride_index.INDICES})
                   for a, b, _ in first.windows(method)]
        five = [None] * n
        for g in groups:
            run_wz = g.wz.wz(method)
            g_windows = g.wz.windows(method)
            comfort = g.comfort.result()
            rms5 = g.comfort.five_second_rms()
            g_per_record = g.wz.per_record(self._per_record_method)
            for j, i in enumerate(g.rows):
                wz = {index: float(run_wz[index][j]) for index in ride_index.INDICES}
                psd[i] = g.wz.psd_mean[j]
                five[i] = rms5[j]
                for index in ride_index.INDICES:
                    per_record[index][i] = g_per_record[index][j]
                    for (_, _, values), (_, _, v) in zip(windows, g_windows):
                        values[index][i] = v[index][j]
                per_signal[i] = {
                    "signal": f"{prefix}{fields[i]}",
                    "direction": g.direction,
                    "method": method,
                    "duration_s": duration_s,
                    "sample_rate_hz": fs,
                    "record_s": g.wz.record_s,
                    "wz": wz,
                    "rating": {index: ride_index.rating(wz[index], index)
                               for index in ride_index.INDICES},
                    "windows": [{"start_s": a, "end_s": b,
                                 "wz": {index: float(v[index][j]) for index in ride_index.INDICES},
                                 "rating": {index: ride_index.rating(float(v[index][j]), index)
                                            for index in ride_index.INDICES}}
                                for a, b, v in g_windows],
                    **comfort[j],
                }
        directions = {g.direction for g in groups}
        return Analysis(per_signal, warnings, first.f_lines, psd, windows, per_record,
                        first.record_s, directions.pop() if len(directions) == 1 else "mixed",
                        method, five, metadata=dict(metadata or {}))


def analyse(path, topic: str = DEFAULT_TOPIC, fields: list[str] | None = None,
            direction: str = "vertical", method: str = "energy", record_s: float = 5.0,
            window_s: float | None = None, progress=None, *,
            axes: dict[str, str] | None = None, sample_rate_hz: float | None = None,
            unit: str | None = None, time_column: str | None = None,
            listener=None) -> Analysis:
    """Read accelerations and compute every index, streaming block by block (:class:`IndexStream`).

    Parameters
    ----------
    path : str or Path
        MCAP log, or a table (CSV/TSV, Parquet, .mat) [-].
    topic : str
        Topic whose numeric fields are the accelerations (MCAP) [-].
    fields : list of str, optional
        Fields (MCAP) or columns (table) to evaluate (default: every numeric one) [-].
    direction : {"vertical", "horizontal"}
        Direction of the accelerations, unless ``axes`` gives them [-].
    method : {"energy", "per-line", "paper", "paper-table5"}
        Wz method [-].
    record_s : float
        Record length of the spectra [s].
    window_s : float, optional
        Window length for per-window Wz, a whole number of records [s].
    progress : callable, optional
        Called with the number of bytes read so far [B].
    axes : dict of str to str, optional
        EN 12299 vehicle axis ("x", "y", "z") of each field: z is vertical, x and y horizontal.
    sample_rate_hz, unit, time_column
        For tables: sample rate when there is no time column [Hz], unit of the columns that
        state none, name of the time column.
    listener : object, optional
        Gets the uniform samples and the Wz values as they are computed (used by
        ``--annotate``); see :class:`IndexStream`.
    """
    stream = IndexStream(direction, method, record_s, window_s, axes=axes, listener=listener)
    reader, prefix, warnings = open_signals(path, topic, fields, sample_rate_hz=sample_rate_hz,
                                            unit=unit, time_column=time_column)
    name = prefix[:-1]  # the topic, or the table's file name
    span = _summary_span(reader, topic)
    if span is not None and record_s > span[1] * (1 + 1e-6) + 1e-9:
        # the summary says how long the log is: a record longer than that cannot be filled
        raise UserError(f"{name} holds {span[0]:.3f} s of samples; the {method} method needs at "
                        f"least one record of {record_s:g} s (--record-s) [s]")
    for t_ns, x in reader.blocks():
        stream.feed(reader.fields, t_ns, x)
        if progress is not None:
            progress(reader.recovery.bytes_read)
    stream.end()
    analysis = stream.analysis(prefix, name, reader.recovery.messages, recovery=reader.recovery,
                               field_units=getattr(reader, "field_units", {}),
                               metadata=getattr(reader, "metadata", {}))
    analysis.warnings[:0] = warnings
    return analysis


def _direction_of(field_name: str, direction: str, axes: dict[str, str] | None) -> str:
    axis = (axes or {}).get(field_name)
    if axis is None:
        return direction
    return "vertical" if axis == "z" else "horizontal"


def _weighting_rows(directions: list[str], axes: list[str | None]) -> dict[str, list[int]]:
    """The rows (signals) each weighting applies to, {weighting: rows}: ISO 8041's of each
    signal's direction (:data:`~railride.comfort.standards.DIRECTION_WEIGHTINGS`), then EN
    12299's of its axis (its direction's when it has none), each in the order of the signals."""
    iso: dict[str, list[int]] = {}
    en: dict[str, list[int]] = {}
    for i, (d, a) in enumerate(zip(directions, axes)):
        for w in standards.DIRECTION_WEIGHTINGS[d]:
            iso.setdefault(w, []).append(i)
        en.setdefault(standards.en12299_weighting(a or standards.DIRECTION_AXIS[d]),
                      []).append(i)
    return {**iso, **en}


def _make_groups(names, direction, axes, fs, record_s, window_s) -> list[_Group]:
    groups: dict[tuple[str, str | None], _Group] = {}
    for i, name in enumerate(names):
        axis = (axes or {}).get(name)
        d = _direction_of(name, direction, axes)
        groups.setdefault((d, axis), _Group(d, axis, [])).rows.append(i)
    for g in groups.values():
        g.fs_hz, g.record_s, g.window_s = fs, record_s, window_s
        g.records = RecordBuffer(_record_len(record_s, fs))
        g.comfort = standards.ComfortAccumulator(fs, g.direction, len(g.rows), g.axis)
    return list(groups.values())


def _summary_span(reader, topic: str) -> tuple[float, float] | None:
    """How long an MCAP log's topic lasts by the file's summary: from the first to the last
    sample, and the longest record its samples can fill (one more interval); None without a
    summary [s]."""
    summary = reader.summary() if isinstance(reader, SignalReader) else None
    if summary is None or not summary.topic_messages.get(topic):
        return None
    n = summary.topic_messages[topic]
    span_s = (summary.message_end_ns - summary.message_start_ns) * 1e-9
    return span_s, span_s * n / (n - 1) if n > 1 else 0.0


#: EN 12299 vehicle axes
AXES = ("x", "y", "z")


def parse_axes(text: str, table: bool) -> dict[str, tuple[str | None, str]]:
    """``x=TOPIC.FIELD,y=...,z=...`` (``x=COLUMN,..`` for a table) as {axis: (topic, field)}.

    The topic ends at the first "." after its last "/", so fields may be dotted
    (``/imu/data.linear_acceleration.z``).
    """
    out: dict[str, tuple[str | None, str]] = {}
    for item in [i.strip() for i in text.split(",") if i.strip()]:
        axis, sep, target = (p.strip() for p in item.partition("="))
        if not sep or not target:
            raise UserError(f"--axes expects AXIS=TOPIC.FIELD items separated by commas (AXIS "
                            f"x, y or z); got {item!r}")
        if axis not in AXES:
            raise UserError(f"--axes: axis must be x, y or z; got {axis!r}")
        if axis in out:
            raise UserError(f"--axes: axis {axis} given twice")
        if table:
            out[axis] = (None, target)
            continue
        slash = target.rfind("/")
        dot = target.find(".", slash + 1)
        if dot <= 0 or dot == len(target) - 1:
            raise UserError(f"--axes {axis}={target}: give TOPIC.FIELD, e.g. "
                            f"{axis}=/floor/acceleration.a{axis}")
        out[axis] = (target[:dot], target[dot + 1:])
    if not out:
        raise UserError("--axes needs at least one of x=, y=, z=")
    targets = list(out.values())
    if len(set(targets)) != len(targets):
        raise UserError("--axes: two axes name the same signal")
    return out


def analyse_axes(path, axes: dict[str, tuple[str | None, str]], method: str = "energy",
                 record_s: float = 5.0, window_s: float | None = None, progress=None, *,
                 sample_rate_hz: float | None = None, unit: str | None = None,
                 time_column: str | None = None, listener_for=None) -> Analysis:
    """Every index of the signals of the x, y and z axes, and EN 12299's full N_MV over them.

    ``axes`` maps an axis to (topic, field) (topic None for a table); x and y are evaluated as
    horizontal signals (Wd), z as vertical (Wb).  Signals of one topic are read in one pass;
    ``listener_for(topic)`` gives the ``listener`` of that pass (see :func:`analyse`).
    """
    by_topic: dict[str | None, dict[str, str]] = {}
    for axis in AXES:
        if axis in axes:
            topic, name = axes[axis]
            by_topic.setdefault(topic, {})[name] = axis
    passes = []
    for topic, fields in by_topic.items():
        passes.append(analyse(path, topic or DEFAULT_TOPIC, list(fields), "vertical", method,
                              record_s, window_s, progress, axes=fields,
                              sample_rate_hz=sample_rate_hz, unit=unit, time_column=time_column,
                              listener=None if listener_for is None else listener_for(topic)))
    order = sorted(((p, i) for p in passes for i in range(len(p.signals))),
                   key=lambda pi: AXES.index(pi[0].signals[pi[1]]["en12299"]["axis"]))
    signals = [p.signals[i] for p, i in order]
    warnings = list(dict.fromkeys(w for p in passes for w in p.warnings))
    first = passes[0]
    same = all(p.f_lines_hz.shape == first.f_lines_hz.shape
               and np.allclose(p.f_lines_hz, first.f_lines_hz)
               and p.per_record["quality"].shape[1] == first.per_record["quality"].shape[1]
               and len(p.per_window) == len(first.per_window) for p in passes)
    if not same:
        warnings.append("the axes' signals differ in sample rate or duration; the plot shows "
                        "the spectra of the first topic's signals only, and no Wz over time")
    five = {p.signals[i]["en12299"]["axis"]: p.five_second_rms[i] for p, i in order}
    psd = np.vstack([p.psd_m2_s4_per_hz[i] if same or p is first
                     else np.full_like(first.psd_m2_s4_per_hz[0], np.nan) for p, i in order])
    per_window = ([(a, b, {k: np.array([p.per_window[w][2][k][i] for p, i in order])
                           for k in ride_index.INDICES})
                   for w, (a, b, _) in enumerate(first.per_window)] if same else [])
    per_record = ({k: np.vstack([p.per_record[k][i] for p, i in order])
                   for k in ride_index.INDICES} if same else {})
    directions = {s["direction"] for s in signals}
    analysis = Analysis(signals, warnings, first.f_lines_hz, psd, per_window, per_record,
                        first.record_s, directions.pop() if len(directions) == 1 else "mixed",
                        method, [p.five_second_rms[i] for p, i in order])
    analysis.mean_comfort = full_mean_comfort(five, signals)
    return analysis


def full_mean_comfort(five: dict[str, np.ndarray], signals: list[dict]) -> dict:
    """EN 12299 standard-method N_MV from each axis' 5 s values, with what it rests on."""
    n_mv, partial = standards.mean_comfort(five.get("x"), five.get("y"), five.get("z"))
    counts = {axis: int(v.size) for axis, v in five.items()}
    by_axis = {s["en12299"]["axis"]: s for s in signals}
    return {
        "n_mv": float(n_mv),
        "n_mv_rating": standards.scale_words(float(n_mv), standards.N_MV_SCALE),
        "axes": {axis: {"signal": by_axis[axis]["signal"],
                        "weighting": by_axis[axis]["en12299"]["weighting"],
                        "a_p95_m_s2": float(np.percentile(five[axis], 95.0)),
                        "cc_max_m_s2": by_axis[axis]["en12299"]["cc_max_m_s2"],
                        "cc_rating": by_axis[axis]["en12299"]["cc_rating"],
                        "n_5s_values": counts[axis]}
                 for axis in AXES if axis in five},
        "partial": partial,
        "missing_axes": [a for a in AXES if a not in five],
        "n_mv_5min": standards.mean_comfort_periods(five.get("x"), five.get("y"),
                                                    five.get("z")),
        "formula": "N_MV = 6 sqrt(a_XP95^2 + a_YP95^2 + a_ZP95^2), a_P95 the 95th percentile of "
                   "consecutive 5 s RMS values (EN 12299 standard method)",
    }


#: units an acceleration field may declare in its channel metadata (``unit.<field>``)
ACCELERATION_UNITS = ("m/s2", "m/s^2", "m/s²", "m.s-2", "ms-2", "m·s⁻²", "m.s^-2", "m*s^-2")


def _record_len(record_s: float, fs_hz: float) -> int:
    """Samples per record; refused before anything is allocated when it cannot be one [-]."""
    n = record_s * fs_hz
    if n < 2:
        raise UserError(f"--record-s must hold at least two samples at {fs_hz:.6g} Hz [s]; got "
                        f"{record_s:g}")
    return int(round(n))


class _FiniteCheck:
    """Counts the non-finite samples (NaN, infinity) of each field and the first one's time."""

    def __init__(self):
        self.count: np.ndarray | None = None
        self.first_s: list[float | None] = []

    @property
    def found(self) -> bool:
        """Whether any non-finite sample was seen."""
        return self.count is not None and bool(self.count.any())

    def feed(self, t_ns: np.ndarray, x: np.ndarray, t0_ns: int) -> None:
        finite = np.isfinite(x)
        if self.count is None:
            self.count = np.zeros(x.shape[0], np.int64)
            self.first_s = [None] * x.shape[0]
        if finite.all():
            return
        bad = ~finite
        self.count += bad.sum(axis=1)
        for i in np.flatnonzero(bad.any(axis=1)):
            if self.first_s[i] is None:
                self.first_s[i] = (int(t_ns[np.argmax(bad[i])]) - t0_ns) * 1e-9

    def check(self, names: list[str]) -> None:
        """Refuse the log if any field had a non-finite sample (UserError)."""
        if self.count is None or not self.count.any():
            return
        worst = [f"{name}: {n} (the first at t = {t:.6g} s)"
                 for name, n, t in zip(names, self.count.tolist(), self.first_s) if n]
        raise UserError("the log has non-finite samples (NaN or infinity), which no index can "
                        "rate; non-finite samples per field: " + "; ".join(worst))


# ----------------------------------------------------------------------------- output

def _table(headers: list[str], rows: list[list]) -> str:
    """Aligned text table: numbers right-aligned, text left-aligned."""
    def cell(v):
        if isinstance(v, float):
            return "-" if not math.isfinite(v) else f"{v:.3f}"
        return str(v)
    cells = [[cell(v) for v in row] for row in rows]
    widths = [max(len(h), *(len(r[j]) for r in cells)) if cells else len(h)
              for j, h in enumerate(headers)]
    numeric = [all(isinstance(r[j], (int, float)) for r in rows) for j in range(len(headers))]

    def line(values):
        return "  ".join(v.rjust(w) if num else v.ljust(w)
                         for v, w, num in zip(values, widths, numeric)).rstrip()
    return "\n".join([line(headers), line(["-" * w for w in widths])] + [line(r) for r in cells])


def format_text(analysis: Analysis) -> str:
    """The terminal report: Wz table, comfort table, per-window table."""
    sig = analysis.signals
    out = [_table(
        ["signal", "direction", "method", "duration [s]", "fs [Hz]", "Wz quality", "rating",
         "Wz comfort", "rating"],
        [[s["signal"], s["direction"], s["method"], s["duration_s"], s["sample_rate_hz"],
          s["wz"]["quality"], s["rating"]["quality"], s["wz"]["comfort"], s["rating"]["comfort"]]
         for s in sig])]
    kinds = list(dict.fromkeys((tuple(s["iso2631"]), s["en12299"]["weighting"]) for s in sig))
    for names, en_label in kinds:
        group = [s for s in sig if (tuple(s["iso2631"]), s["en12299"]["weighting"])
                 == (names, en_label)]
        headers = ["signal"]
        for n in names:
            headers += [f"a_w {n} [m/s2]", f"MTVV {n} [m/s2]", f"VDV {n} [m/s1.75]"]
        headers += [f"Cc max {en_label.split()[0]} [m/s2]", "N_MV", "N_MV rating"]
        rows = []
        for s in group:
            row = [s["signal"]]
            for n in names:
                iso = s["iso2631"][n]
                row += [iso["rms_m_s2"], iso["mtvv_m_s2"], iso["vdv_m_s1_75"]]
            en = s["en12299"]
            row += [en["cc_max_m_s2"], en.get("n_mv", float("nan")),
                    en.get("n_mv_rating", "-") + (" (partial)" if en.get("n_mv_partial") else "")]
            rows.append(row)
        out += ["", _table(headers, rows), "", comfort_note(group[0])]
    if sig[0]["windows"]:
        rows = [[s["signal"], w["start_s"], w["end_s"], w["wz"]["quality"], w["rating"]["quality"],
                 w["wz"]["comfort"], w["rating"]["comfort"]] for s in sig for w in s["windows"]]
        out += ["", _table(["signal", "start [s]", "end [s]", "Wz quality", "rating",
                            "Wz comfort", "rating"], rows)]
    mc = analysis.mean_comfort
    if mc is not None:
        rows = [[axis, v["signal"], v["weighting"], v["n_5s_values"], v["a_p95_m_s2"],
                 v["cc_max_m_s2"], v["cc_rating"]] for axis, v in mc["axes"].items()]
        out += ["", "EN 12299 mean comfort, standard method: " + mc["formula"],
                _table(["axis", "signal", "weighting", "5 s values", "a_P95 [m/s2]",
                        "Cc max [m/s2]", "Cc rating"], rows),
                f"N_MV = {mc['n_mv']:.3f}: {mc['n_mv_rating']}"
                + (f" (partial: no {', '.join(mc['missing_axes'])} axis; a lower bound)"
                   if mc["partial"] else "")
                + (f"; per 5 min: {', '.join(f'{v:.3f}' for v in mc['n_mv_5min'])}"
                   if mc["n_mv_5min"] else "")]
    elif any(s["en12299"].get("n_mv_partial") for s in sig):
        out += ["", "N_MV " + sig[0]["en12299"]["n_mv_note"]]
    return "\n".join(out)


def comfort_note(signal: dict) -> str:
    """Which standard's weightings gave which quantity, and the settling time left out."""
    iso = ", ".join(v["weighting"] for v in signal["iso2631"].values())
    en = signal["en12299"]
    settle = max([v["mtvv_settling_s"] for v in signal["iso2631"].values()]
                 + [en["cc_settling_s"]])
    return (f"ISO 2631 a_w, MTVV, VDV: {iso}; EN 12299 Cc, N_MV: {en['weighting']}. "
            f"MTVV and Cc max leave out windows that start in the first {settle:.1f} s "
            f"(the weighting filters' start-up transient).")


def write_csv(analysis: Analysis, path: Path) -> None:
    """One row per signal for the whole run and one per window (written atomically)."""
    with atomic_output(path) as temporary, open(temporary, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["scope", "signal", "direction", "method", "start_s", "end_s", "wz_quality",
                    "rating_quality", "wz_comfort", "rating_comfort"])
        for s in analysis.signals:
            w.writerow(["run", s["signal"], s["direction"], s["method"], 0.0, s["duration_s"],
                        s["wz"]["quality"], s["rating"]["quality"], s["wz"]["comfort"],
                        s["rating"]["comfort"]])
            for win in s["windows"]:
                w.writerow(["window", s["signal"], s["direction"], s["method"], win["start_s"],
                            win["end_s"], win["wz"]["quality"], win["rating"]["quality"],
                            win["wz"]["comfort"], win["rating"]["comfort"]])


def write_plot(analysis: Analysis, path: Path) -> None:
    """PNG: acceleration PSD, weighting curves, and Wz per window (per record without windows)."""
    plt = pyplot()
    fig, (ax_psd, ax_w, ax_wz) = plt.subplots(3, 1, figsize=(9, 11), constrained_layout=True)
    f = analysis.f_lines_hz
    for s, psd in zip(analysis.signals, analysis.psd_m2_s4_per_hz):
        ax_psd.loglog(f[1:], psd[1:], label=s["signal"])
    ax_psd.axvspan(*ride_index.BAND_HZ, color="0.9", zorder=0, label="Wz band")
    ax_psd.set(xlabel="frequency [Hz]", ylabel="PSD [(m/s²)²/Hz]",
               title=f"acceleration PSD (Hann, {analysis.record_s:g} s records)")
    ax_psd.legend(fontsize="small")
    fw = np.logspace(-1, 2, 400)
    ax_w.loglog(fw, ride_index.weighting_quality(fw), label="B quality (eq. 4)")
    directions = sorted({s["direction"] for s in analysis.signals}, reverse=True)
    names = []
    for direction in directions:
        ax_w.loglog(fw, ride_index.weighting_comfort(fw, direction),
                    label=f"B comfort {direction} (eq. 5)")
        names += standards.DIRECTION_WEIGHTINGS[direction]
    names += sorted({standards.en12299_weighting(s["en12299"]["axis"]) for s in analysis.signals})
    for name in dict.fromkeys(names):
        ax_w.loglog(fw, standards.weighting_magnitude(fw, name), "--",
                    label=f"|{standards.get_weighting(name).label}|")
    ax_w.axvspan(*ride_index.BAND_HZ, color="0.9", zorder=0)
    ax_w.set(xlabel="frequency [Hz]", ylabel="weighting [-]", title="weighting curves")
    ax_w.legend(fontsize="small")
    if analysis.per_window:
        mids = [(a + b) / 2 for a, b, _ in analysis.per_window]
        for i, s in enumerate(analysis.signals):
            for index, style in (("quality", "-o"), ("comfort", "--s")):
                ax_wz.plot(mids, [v[index][i] for _, _, v in analysis.per_window], style,
                           label=f"{s['signal']} {index}")
        ax_wz.set_title(f"Wz per window ({analysis.method})")
    elif analysis.per_record:
        used = "energy" if analysis.method in ride_index.MEAN_PSD_METHODS else analysis.method
        for i, s in enumerate(analysis.signals):
            for index, style in (("quality", "-"), ("comfort", "--")):
                v = analysis.per_record[index][i]
                ax_wz.plot((np.arange(v.size) + 0.5) * analysis.record_s, v, style,
                           label=f"{s['signal']} {index}")
        ax_wz.set_title(f"Wz per {analysis.record_s:g} s record ({used}; no --window-s given)")
    ax_wz.set(xlabel="time [s]", ylabel="Wz [-]")
    ax_wz.legend(fontsize="small")
    try:
        save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)


# ----------------------------------------------------------------------------- command
