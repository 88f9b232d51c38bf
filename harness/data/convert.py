"""Measured tables into MCAP logs with railride's conventions.

:func:`convert_table` writes a table (:mod:`railride.data.tables`) as an MCAP log through the
same writer as a simulation (:class:`railride.log.writer.RideLogWriter`): one topic whose
messages carry every column as a named float64 field in SI units (accelerations in m/s², lengths
in m; a unit railride does not know is refused, as `wz` refuses it), units in the schema comments
and the channel metadata, and a "railride.source" metadata record of the file it came from
(path, format, size, SHA-256, column mapping, time base, irregularities).  The log times are the
table's own: a non-uniform or gapped time base is reported and written as it is, never
resampled.  A table with timestamps keeps them as wall-clock log times, so Foxglove shows the
date of the measurement.
"""

from __future__ import annotations

import datetime
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from railride import __version__
from railride.data.tables import Table, parse_unit, read_table, unit_factor
from railride.errors import UserError
from railride.files import check_input_file, check_output_file
from railride.log.writer import RideLogWriter, float64_topic, open_log, ros2_field_name

DEFAULT_TOPIC = "/measured/acceleration"
#: SI unit of each quantity of :data:`railride.data.tables.UNITS`
SI_UNITS = {"acceleration": "m/s2", "length": "m", "time": "s"}
#: rows per block handed to the writer
BLOCK_ROWS = 1 << 15


@dataclass(frozen=True)
class FieldMap:
    """How a column became a field: name, source column, unit read, factor, unit written."""

    field: str
    column: str
    unit: str
    factor: float
    si_unit: str

    def describe(self) -> str:
        if self.factor == 1.0:
            return f"{self.field} <- {self.column} [{self.unit}]"
        return f"{self.field} <- {self.column} [{self.unit}] x {self.factor:.9g} = [{self.si_unit}]"


@dataclass(frozen=True)
class Conversion:
    """What :func:`convert_table` wrote and what the user should know about it."""

    out: Path
    topic: str
    rows: int
    duration_s: float
    fields: tuple[FieldMap, ...]
    warnings: tuple[str, ...] = field(default_factory=tuple)


def field_maps(table: Table, unit: str | None = None) -> list[FieldMap]:
    """Field name, unit and SI factor of every column of ``table``; ``unit`` for the columns
    that state none (refused where it contradicts a stated one)."""
    if unit is not None:
        try:
            unit_factor(unit, "acceleration")  # --unit as wz reads it
        except UserError as exc:
            raise UserError(f"--unit: {exc}") from None
    maps, names = [], set()
    for column in table.columns:
        stated = table.unit_of(column, unit)
        if not stated:
            raise UserError(f"{table.path}: column {column!r} states no unit; give it in the "
                            f"header ('{column} [g]') or with --unit m/s2|g|cm/s2")
        try:
            canonical, quantity, factor = parse_unit(stated)
        except UserError as exc:
            raise UserError(f"{table.path}: column {column!r}: {exc}") from None
        name = base = ros2_field_name(column)
        k = 2
        while name in names:
            name, k = f"{base}_{k}", k + 1
        names.add(name)
        maps.append(FieldMap(name, column, canonical, factor,
                             SI_UNITS[quantity]))
    return maps


def convert_table(source: str | Path, out: str | Path, *, topic: str = DEFAULT_TOPIC,
                  columns: Sequence[str] | None = None, unit: str | None = None,
                  sample_rate_hz: float | None = None, time_column: str | None = None,
                  command: str = "") -> Conversion:
    """Write the table ``source`` as an MCAP log ``out``.

    Parameters
    ----------
    source : str or Path
        CSV/TSV, Parquet or MATLAB file.
    out : str or Path
        MCAP log to write; must not be the source.
    topic : str
        Topic of the messages.
    columns : sequence of str, optional
        Columns to convert (default: every numeric column but the time).
    unit : str, optional
        Unit of the columns that state none ("m/s2", "g", "cm/s2", ...).
    sample_rate_hz : float, optional
        Sample rate when the file has no time column [Hz].
    time_column : str, optional
        Name of the time column (default: looked for as time, t, ...).
    command : str
        The command line, for the source record.

    Raises
    ------
    UserError
        Bad input, before anything is written.
    """
    source = check_input_file(source, "input")
    out = check_output_file(out, "--out", kind="mcap", inputs=[("input", source)])
    if sample_rate_hz is not None and not (np.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        raise UserError(f"--sample-rate-hz must be positive and finite [Hz]; got "
                        f"{sample_rate_hz!r}")
    table = read_table(source, base=time_column, columns=columns,
                       step=None if sample_rate_hz is None else 1.0 / sample_rate_hz,
                       step_hint="--sample-rate-hz")
    maps = field_maps(table, unit)
    try:
        log_topic = float64_topic(topic, [(m.field, m.column, m.si_unit) for m in maps])
    except ValueError as exc:
        raise UserError(f"--topic {topic!r}: {exc}") from None
    warnings = []
    spacing = table.spacing.summary(f"{source.name}: {table.base_quantity}", "s")
    if spacing:
        warnings.append(spacing + "; written as measured, not resampled")
    for m in maps:
        missing = int(np.isnan(table.columns[m.column]).sum())
        if missing:
            warnings.append(f"column {m.column!r} has {missing} missing values, written as NaN")
    start_ns = int(table.source.get("start_time_ns", 0))
    uniform_step = 1.0 / sample_rate_hz if sample_rate_hz is not None else None
    record = {**table.source, "topic": topic,
              "fields": "; ".join(m.describe() for m in maps),
              "spacing": spacing or f"uniform, {table.spacing.step:.9g} s",
              "log_time": ("start + k / sample_rate_hz" if uniform_step
                           else "the table's time base, to the nearest ns") + (
                  f", start {start_ns} ns since the Unix epoch" if start_ns else ""),
              "converted_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(
                  timespec="seconds"),
              "railride": __version__}
    if command:
        record["command"] = command
    times_ns = None if uniform_step is not None else start_ns + table.times_ns(start_ns)
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = RideLogWriter(out, uniform_step, topics=[log_topic], start_time_ns=start_ns)
    factors = np.array([m.factor for m in maps])
    with open_log(writer) as log:
        log.add_metadata("railride.source", record)
        for first in range(0, table.n_rows, BLOCK_ROWS):
            rows = slice(first, first + BLOCK_ROWS)
            values = np.column_stack([table.columns[m.column][rows] for m in maps]) * factors
            log.write_samples(first, values, None if times_ns is None else times_ns[rows])
    return Conversion(out, topic, table.n_rows, float(table.base[-1] - table.base[0]),
                      tuple(maps), tuple(warnings))
