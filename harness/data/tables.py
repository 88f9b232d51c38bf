"""Tables of measured data: named float64 columns with units over a time or position base.

This module owns reading what a data acquisition or a track recording car writes, so that the
rest of railride sees one thing: a :class:`Table` of named float64 columns, each with the unit it
was recorded in, over a base column (time [s] for accelerations, position [m] for track
profiles) converted to SI, with a report of how regular that base is.

Formats, by extension (a file that starts with the MCAP magic is not a table):

* ``.csv``, ``.txt`` (delimiter sniffed from the header: tab, semicolon, comma or blanks; a
  semicolon file with decimal commas is read as such) and ``.tsv``/``.tab``; ``#`` lines before
  the header are skipped;
* ``.parquet``/``.pq`` (pyarrow);
* ``.mat``: MATLAB v5/v7 through :func:`scipy.io.loadmat`, v7.3 (HDF5) through h5py when it is
  installed (otherwise refused with a clear message).  Columns are the numeric vector variables,
  or the vector fields of a struct, or the columns of a matrix (named by a companion cell array
  ``<matrix>_names`` or ``names``, else ``<matrix>_1 ..``).

Units: a header ``name [unit]`` or ``name (unit)``; a second header row of units (CSV/TSV: a row
with no number in it); Parquet field metadata ``unit``; MATLAB char variables ``<name>_unit`` or a
struct ``units``.  :func:`unit_factor` knows the units of acceleration (m/s2, g, cm/s2, mm/s2),
length (m, mm, cm, km) and time (s, ms, min).  A column without a unit gets the caller's default
(e.g. ``--unit``); a default that contradicts a stated unit is refused, never applied.

The base is never resampled here: :attr:`Table.spacing` reports irregular intervals and gaps,
and the caller decides (``railride convert`` keeps the times as they are; ``railride wz`` says so
when it must resample).  Missing values stay NaN and are reported per column.
"""

from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from railride.errors import UserError

#: unit -> (quantity, factor to SI)
UNITS = {
    "m/s2": ("acceleration", 1.0),
    "g": ("acceleration", 9.80665),
    "cm/s2": ("acceleration", 0.01),
    "mm/s2": ("acceleration", 1e-3),
    "m": ("length", 1.0),
    "mm": ("length", 1e-3),
    "cm": ("length", 0.01),
    "km": ("length", 1e3),
    "s": ("time", 1.0),
    "ms": ("time", 1e-3),
    "min": ("time", 60.0),
}
_ALIASES = {
    "m/s^2": "m/s2", "m/s²": "m/s2", "ms-2": "m/s2", "ms^-2": "m/s2", "m/s/s": "m/s2",
    "m*s^-2": "m/s2", "m.s-2": "m/s2", "g0": "g", "gn": "g", "g_n": "g", "cm/s^2": "cm/s2",
    "cm/s²": "cm/s2", "gal": "cm/s2", "mm/s^2": "mm/s2", "mm/s²": "mm/s2", "sec": "s",
    "second": "s", "seconds": "s", "meter": "m", "metre": "m", "meters": "m", "metres": "m",
}
#: the SI unit of each base quantity
BASE_UNITS = {"time": "s", "position": "m"}
#: base column names looked for by default, compared without case and unit
TIME_NAMES = ("time", "t", "time_s", "timestamp", "zeit")
POSITION_NAMES = ("position", "x", "s", "distance", "chainage", "pos")
#: interval deviation from the median that counts as irregular [-]
SPACING_TOLERANCE = 0.01
#: an interval longer than this many median intervals is a gap [-]
GAP_FACTOR = 1.5

_FORMATS = {".csv": "csv", ".txt": "csv", ".tsv": "tsv", ".tab": "tsv", ".parquet": "parquet",
            ".pq": "parquet", ".mat": "mat"}
_HEADER_UNIT = re.compile(r"^(.*?)\s*[\[(]([^\])]*)[\])]\s*$")
_MCAP_MAGIC = b"\x89MCAP0\r\n"


def normalise_unit(text: str) -> str:
    """The canonical spelling of a unit ("m/s^2" -> "m/s2"); unknown units come back stripped."""
    key = text.strip().replace(" ", "")
    low = key.lower()
    if low in UNITS:
        return low
    return _ALIASES.get(low, key)


def parse_unit(unit: str, quantity: str | None = None) -> tuple[str, str, float]:
    """``(canonical spelling, quantity, factor to SI)`` of ``unit``, the one parser of units
    (``wz``, ``convert``, profiles); UserError for a unit :data:`UNITS` does not know, or one
    not of ``quantity`` ("acceleration", "length", "time") when given."""
    canonical = normalise_unit(unit)
    kind, factor = UNITS.get(canonical, (None, None))
    if kind is None or (quantity is not None and kind != quantity):
        known = ", ".join(u for u, (q, _) in UNITS.items() if quantity in (None, q))
        what = f"a unit of {quantity}" if quantity else "a unit railride knows"
        raise UserError(f"unit {unit!r} is not {what}; known: {known}")
    return canonical, kind, factor


def unit_factor(unit: str, quantity: str) -> float:
    """Factor from ``unit`` to SI for a quantity ("acceleration", "length", "time") [-]."""
    return parse_unit(unit, quantity)[2]


def is_table(path: str | Path) -> bool:
    """Whether ``path`` is read as a table (by extension, unless it holds an MCAP file)."""
    path = Path(path)
    if path.suffix.lower() not in _FORMATS:
        return False
    try:
        with open(path, "rb") as fh:
            return fh.read(len(_MCAP_MAGIC)) != _MCAP_MAGIC
    except OSError:
        return True  # read_table says what is wrong with it


@dataclass(frozen=True)
class Spacing:
    """How regular a base is: median interval, irregular intervals and gaps (SI units)."""

    n: int
    step: float
    min_step: float
    max_step: float
    irregular: int
    gaps: tuple[tuple[float, float], ...]

    @property
    def uniform(self) -> bool:
        """Every interval within SPACING_TOLERANCE of the median."""
        return self.irregular == 0 and not self.gaps

    def summary(self, name: str, unit: str) -> str | None:
        """One line for the user when the base is not uniform, else None."""
        if self.uniform:
            return None
        parts = []
        if self.irregular:
            parts.append(f"{self.irregular} irregular intervals ({self.min_step:.6g} to "
                         f"{self.max_step:.6g} {unit}, nominal {self.step:.6g} {unit})")
        if self.gaps:
            start, length = max(self.gaps, key=lambda g: g[1])
            parts.append(f"{len(self.gaps)} gaps, the longest {length:.6g} {unit} at "
                         f"{start:.6g} {unit}, {sum(g[1] for g in self.gaps):.6g} {unit} in all")
        return f"{name} is not uniform: " + "; ".join(parts)


def analyse_spacing(base: np.ndarray, name: str, unit: str,
                    tolerance: float = SPACING_TOLERANCE) -> Spacing:
    """The :class:`Spacing` of a base that must increase strictly; raises UserError if not."""
    if base.size < 2:
        raise UserError(f"{name} has {base.size} value(s); a table needs at least 2 rows")
    if not np.all(np.isfinite(base)):
        row = int(np.flatnonzero(~np.isfinite(base))[0])
        raise UserError(f"{name} has a missing or non-finite value at data row {row + 1}")
    d = np.diff(base)
    if np.any(d <= 0):
        i = int(np.flatnonzero(d <= 0)[0])
        raise UserError(f"{name} must increase strictly; at data row {i + 2} it goes from "
                        f"{base[i]:.9g} to {base[i + 1]:.9g} {unit}")
    step = float(np.median(d))
    gap = d > GAP_FACTOR * step
    irregular = (np.abs(d - step) > tolerance * step) & ~gap
    gaps = tuple((float(base[i]), float(d[i])) for i in np.flatnonzero(gap))
    return Spacing(base.size, step, float(d.min()), float(d.max()), int(irregular.sum()), gaps)


@dataclass(frozen=True)
class Table:
    """Named float64 columns over a base, as read from one file.

    Attributes
    ----------
    path : Path
        The file read.
    format : str
        "csv", "tsv", "parquet" or "mat".
    columns : dict of str to ndarray
        Data columns (the base is not among them), float64 in the unit they were recorded in;
        NaN where a value is missing.
    units : dict of str to str
        Unit of each column as the file states it (canonical spelling), "" when it states none.
    base : ndarray
        Base values in SI (s for time, m for position).
    base_name : str or None
        Column the base came from; None when it came from a given step.
    base_quantity : str
        "time" or "position".
    spacing : Spacing
        Regularity of the base.
    source : dict of str to str
        What to record about the file (path, format, size, SHA-256, columns, base, notes).
    """

    path: Path
    format: str
    columns: dict[str, np.ndarray]
    units: dict[str, str]
    base: np.ndarray
    base_name: str | None
    base_quantity: str
    spacing: Spacing
    source: dict[str, str] = field(default_factory=dict)

    @property
    def base_unit(self) -> str:
        """SI unit of the base ("s" or "m")."""
        return BASE_UNITS[self.base_quantity]

    @property
    def n_rows(self) -> int:
        return self.base.size

    def times_ns(self, start_ns: int = 0, negative: bool = False) -> np.ndarray:
        """The time base as int64 nanoseconds after ``start_ns`` (rounded to the nearest ns);
        UserError for a time an int64 of nanoseconds cannot hold, or a negative one (a log
        time, which starts at 0) unless ``negative``."""
        low = (-2.0**63 if negative else 0.0) - start_ns
        high = 2.0**63 - start_ns
        ns = self.base * 1e9
        outside = np.flatnonzero(~((ns >= low) & (ns < high)))
        if outside.size:
            i = int(outside[0])
            after = f" after the start, {start_ns} ns since the Unix epoch," if start_ns else ""
            raise UserError(f"{self.path}: times must be from {low * 1e-9:.4g} to "
                            f"{high * 1e-9:.4g} s{after} (log times are int64 nanoseconds) "
                            f"[s]; got {self.base[i]:.9g} s at data row {i + 1}")
        return np.rint(ns).astype(np.int64)

    def column(self, name: str) -> np.ndarray:
        """The column ``name`` as recorded; UserError naming the columns if there is none."""
        if name not in self.columns:
            raise UserError(f"{self.path} has no column {name!r}; columns: "
                            f"{', '.join(self.columns) or 'none'}")
        return self.columns[name]

    def unit_of(self, name: str, default: str | None = None) -> str:
        """The unit of column ``name``: the stated one, else ``default``; a default that
        contradicts the stated unit is refused."""
        self.column(name)
        stated = self.units.get(name, "")
        if stated and default and normalise_unit(default) != stated:
            raise UserError(f"{self.path}: column {name!r} is in {stated}, not "
                            f"{normalise_unit(default)} as given")
        return stated or (normalise_unit(default) if default else "")

    def si(self, name: str, quantity: str, default_unit: str | None = None,
           allow_missing: bool = False) -> np.ndarray:
        """Column ``name`` converted to SI for ``quantity``; refuses missing values unless
        ``allow_missing``.

        The unit is the stated one or ``default_unit`` (:meth:`unit_of`); with neither, a
        UserError asks for one.
        """
        values = self.column(name)
        unit = self.unit_of(name, default_unit)
        if not unit:
            known = "|".join(u for u, (q, _) in UNITS.items() if q == quantity)
            raise UserError(f"{self.path}: column {name!r} states no unit; give it in the header "
                            f"('{name} [unit]') or with --unit {known}")
        factor = unit_factor(unit, quantity)
        if not allow_missing and np.isnan(values).any():
            rows = np.flatnonzero(np.isnan(values))
            raise UserError(f"{self.path}: column {name!r} has {rows.size} missing values, the "
                            f"first at data row {rows[0] + 1} ({self.base_quantity} "
                            f"{self.base[rows[0]]:.9g} {self.base_unit}); they are not filled in")
        return values * factor


# ----------------------------------------------------------------------------- reading

@dataclass
class _Raw:
    """Columns as a format reader found them, before the base is chosen."""

    numeric: dict[str, np.ndarray]
    units: dict[str, str]
    times: dict[str, np.ndarray] = field(default_factory=dict)  # datetime64[ns], UTC
    notes: list[str] = field(default_factory=list)


def _split_header(name: str) -> tuple[str, str]:
    m = _HEADER_UNIT.match(name)
    if m and m.group(1):
        return m.group(1).strip(), normalise_unit(m.group(2))
    return name.strip(), ""


def _is_number(text: str, decimal: str) -> bool:
    text = text.strip()
    if decimal == ",":
        text = text.replace(",", ".")
    try:
        float(text)
        return True
    except ValueError:
        return False


def _read_delimited(path: Path, fmt: str) -> _Raw:
    import pandas as pd

    with open(path, "r", encoding="utf-8-sig", errors="replace") as fh:
        skip = 0
        header = fh.readline()
        while header.lstrip().startswith("#"):
            skip += 1
            header = fh.readline()
        second = fh.readline()
        third = fh.readline()
    if not header.strip():
        raise UserError(f"{path} has no header row with column names")
    if fmt == "tsv":
        sep = "\t"
    else:
        counts = {s: header.count(s) for s in ("\t", ";", ",")}
        sep = max(counts, key=counts.get) if max(counts.values()) else r"\s+"
    split = (lambda line: re.split(sep, line.strip())) if sep == r"\s+" else (
        lambda line: line.rstrip("\r\n").split(sep))
    names_raw = [n.strip().strip('"') for n in split(header)]
    def cells_of(line):
        return [c.strip().strip('"') for c in split(line)] if line.strip() else []

    cells = cells_of(second)
    units_row = bool(cells) and not any(_is_number(c, ",") for c in cells if c)
    first_data = cells_of(third if units_row else second)
    decimal = ("," if sep == ";" and any(re.fullmatch(r"-?\d+,\d+", c) for c in first_data)
               else ".")
    names, units = [], {}
    for i, raw in enumerate(names_raw):
        name, unit = _split_header(raw or f"column_{i + 1}")
        if units_row and i < len(cells) and cells[i]:
            unit = unit or normalise_unit(cells[i].strip("[]()"))
        names.append(name)
        units[name] = unit
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise UserError(f"{path}: column name {dup!r} appears twice")
    try:
        frame = pd.read_csv(path, sep=sep, skiprows=skip + 1 + int(units_row), header=None,
                            names=names, decimal=decimal, skipinitialspace=True,
                            engine="python" if sep == r"\s+" else "c", encoding="utf-8-sig")
    except (ValueError, pd.errors.ParserError) as exc:
        raise UserError(f"{path} cannot be read as {fmt.upper()}: {exc}") from None
    return _from_frame(frame, units)


def _from_frame(frame, units: dict[str, str]) -> _Raw:
    """Numeric columns as float64, text columns tried as timestamps, the rest noted."""
    import pandas as pd

    raw = _Raw({}, {})
    for name in frame.columns:
        col = frame[name]
        if pd.api.types.is_datetime64_any_dtype(col):
            raw.times[name] = _epoch_ns(col)
            continue
        if pd.api.types.is_bool_dtype(col):
            raw.notes.append(f"column {name!r} is boolean, not used")
            continue
        if pd.api.types.is_numeric_dtype(col):
            raw.numeric[name] = col.to_numpy(dtype=float, na_value=np.nan)
            raw.units[name] = units.get(name, "")
            continue
        numbers = pd.to_numeric(col, errors="coerce")
        text = col.notna() & numbers.isna()
        if not text.any():
            raw.numeric[name] = numbers.to_numpy(dtype=float, na_value=np.nan)
            raw.units[name] = units.get(name, "")
            continue
        stamps = pd.to_datetime(col, errors="coerce", utc=True, format="ISO8601")
        if stamps.notna().sum() == col.notna().sum():
            raw.times[name] = _epoch_ns(stamps)
        else:
            raw.notes.append(f"column {name!r} holds text, not used")
    return raw


def _epoch_ns(stamps) -> np.ndarray:
    import pandas as pd

    stamps = pd.Series(stamps)
    if stamps.dt.tz is not None:
        stamps = stamps.dt.tz_convert("UTC").dt.tz_localize(None)
    return stamps.to_numpy().astype("datetime64[ns]")


def _read_parquet(path: Path) -> _Raw:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        raise UserError(f"{path} cannot be read as Parquet: {exc}") from None
    raw = _Raw({}, {})
    for fld, column in zip(table.schema, table.columns):
        name, unit = _split_header(fld.name)
        meta = {k.decode(errors="replace").lower(): v.decode(errors="replace")
                for k, v in (fld.metadata or {}).items()}
        unit = unit or normalise_unit(meta.get("unit", meta.get("units", "")))
        kind = fld.type
        if pa.types.is_timestamp(kind) or pa.types.is_date(kind):
            raw.times[name] = _epoch_ns(column.to_pandas())
        elif pa.types.is_integer(kind) or pa.types.is_floating(kind) or pa.types.is_decimal(kind):
            raw.numeric[name] = column.to_numpy(zero_copy_only=False).astype(float)
            raw.units[name] = unit
        elif pa.types.is_duration(kind):
            raw.numeric[name] = column.cast(pa.int64()).to_numpy(zero_copy_only=False) * {
                "s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}[kind.unit]
            raw.units[name] = "s"
        else:
            raw.notes.append(f"column {name!r} is {kind}, not used")
    return raw


def _mat_columns(variables: dict[str, object], strings: dict[str, str], path: Path) -> _Raw:
    """Columns from MATLAB variables: vectors, struct fields, matrix columns; units from
    ``<name>_unit(s)`` strings or a struct ``units``."""
    raw = _Raw({}, {})
    vectors: dict[str, np.ndarray] = {}
    alone = len([k for k in variables if k.lower() != "units"]) == 1
    for name, value in variables.items():
        if isinstance(value, dict):
            if name.lower() == "units":
                continue
            for sub, sub_value in value.items():
                if isinstance(sub_value, np.ndarray) and sub_value.ndim == 1:
                    vectors[sub if alone else f"{name}.{sub}"] = sub_value
            continue
        if value.ndim == 1:
            vectors[name] = value
        elif value.ndim == 2:
            names = strings.get(f"{name}_names") or strings.get("names")
            labels = (names if isinstance(names, list) and len(names) == value.shape[1]
                      else [f"{name}_{j + 1}" for j in range(value.shape[1])])
            for j, label in enumerate(labels):
                vectors[label] = value[:, j]
        else:
            raw.notes.append(f"variable {name!r} has {value.ndim} dimensions, not used")
    if not vectors:
        raise UserError(f"{path} holds no numeric vectors (variables: "
                        f"{', '.join(variables) or 'none'}); save the channels as vectors, a "
                        f"struct of vectors, or a matrix with one column per channel")
    lengths = [v.size for v in vectors.values()]
    n = max(set(lengths), key=lambda k: (lengths.count(k), k))
    unit_struct = next((v for k, v in variables.items() if k.lower() == "units"
                        and isinstance(v, dict)), {})
    for name, values in vectors.items():
        if values.size != n:
            raw.notes.append(f"variable {name!r} has {values.size} values, not {n}; not used")
            continue
        raw.numeric[name] = values.astype(float)
        short = name.split(".")[-1]
        unit = (strings.get(f"{short}_unit") or strings.get(f"{short}_units")
                or unit_struct.get(short, ""))
        raw.units[name] = normalise_unit(unit) if isinstance(unit, str) else ""
    return raw


def _read_mat(path: Path) -> _Raw:
    with open(path, "rb") as fh:
        head = fh.read(128)
    if b"MATLAB 7.3 MAT-file" in head:
        return _read_mat73(path)
    import scipy.io
    from scipy.io.matlab import MatlabOpaque, mat_struct

    try:
        content = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False,
                                   chars_as_strings=True)
    except (ValueError, TypeError, OSError, IndexError, NotImplementedError) as exc:
        # scipy's MatReadError is a ValueError; a file shorter than a MAT header is an IndexError
        raise UserError(f"{path} cannot be read as a MATLAB file: {exc or 'too short'}") from None
    variables, strings = {}, {}
    for name, value in content.items():
        if name.startswith("__"):
            continue
        if isinstance(value, MatlabOpaque):
            raise UserError(f"{path}: variable {name!r} is a MATLAB object (table or "
                            f"timetable), which only MATLAB can read; save its columns as "
                            f"vectors or a struct (e.g. s = table2struct(T, 'ToScalar', true))")
        if isinstance(value, str):
            strings[name] = value
        elif isinstance(value, mat_struct):
            fields = {f: getattr(value, f) for f in value._fieldnames}
            variables[name] = {f: np.atleast_1d(np.asarray(v, dtype=float))
                               for f, v in fields.items() if _numeric(v)}
            if name.lower() == "units":
                variables[name] = {f: v for f, v in fields.items() if isinstance(v, str)}
        elif isinstance(value, np.ndarray) and value.dtype == object:
            if all(isinstance(v, str) for v in value.ravel()):
                strings[name] = [str(v) for v in value.ravel()]
        elif _numeric(value):
            variables[name] = np.asarray(value, dtype=float)
    return _mat_columns(variables, strings, path)


def _numeric(value) -> bool:
    arr = np.asarray(value)
    return arr.dtype.kind in "fiu" and arr.size > 1


def _read_mat73(path: Path) -> _Raw:
    try:
        import h5py
    except ImportError:
        raise UserError(f"{path} is a MATLAB v7.3 (HDF5) file, which needs h5py (pip install "
                        f"h5py); or save it from MATLAB with save(..., '-v7')") from None

    def decode(dataset):
        cls = dataset.attrs.get("MATLAB_class", b"")
        cls = cls.decode() if isinstance(cls, bytes) else str(cls)
        data = dataset[()]
        if cls == "char":
            return "".join(chr(c) for c in np.asarray(data).ravel(order="F"))
        if cls == "cell":
            return [decode(dataset.file[ref]) for ref in np.asarray(data).ravel(order="F")]
        arr = np.asarray(data)
        if arr.dtype.kind not in "fiu":
            return None
        # MATLAB writes its column-major arrays transposed: an n x 1 vector is (1, n) here
        return arr.T.squeeze() if arr.ndim == 2 else arr.squeeze()

    variables, strings = {}, {}
    try:
        with h5py.File(path, "r") as f:
            for name, item in f.items():
                if name.startswith("#"):
                    continue
                if isinstance(item, h5py.Group):
                    fields = {k: decode(v) for k, v in item.items() if isinstance(v, h5py.Dataset)}
                    if name.lower() == "units":
                        variables[name] = {k: v for k, v in fields.items() if isinstance(v, str)}
                    else:
                        variables[name] = {k: np.atleast_1d(v.astype(float)) for k, v in
                                           fields.items() if isinstance(v, np.ndarray)
                                           and v.size > 1}
                    continue
                value = decode(item)
                if isinstance(value, (str, list)):
                    strings[name] = value
                elif isinstance(value, np.ndarray) and value.size > 1:
                    variables[name] = value.astype(float)
    except OSError as exc:
        raise UserError(f"{path} cannot be read as a MATLAB v7.3 (HDF5) file: {exc}") from None
    return _mat_columns(variables, strings, path)


def _file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _match(names: Sequence[str], wanted: Sequence[str]) -> str | None:
    lowered = {n.lower(): n for n in names}
    for w in wanted:
        if w.lower() in lowered:
            return lowered[w.lower()]
    return None


def read_table(path: str | Path, *, base: str | Sequence[str] | None = None,
               base_quantity: str = "time", step: float | None = None,
               columns: Sequence[str] | None = None, step_hint: str = "") -> Table:
    """Read a CSV/TSV, Parquet or MATLAB file into a :class:`Table`.

    Parameters
    ----------
    path : str or Path
        The file; its format follows from the extension.
    base : str or sequence of str, optional
        Name of the base column, or candidates (compared without case and unit); default
        :data:`TIME_NAMES` for time, :data:`POSITION_NAMES` for position.
    base_quantity : {"time", "position"}
        What the base measures; its values are converted to s or m.
    step : float, optional
        Base interval when the file has no base column (1/fs for time) [s or m]; a base column
        found as well is then left out of the data columns, with a note.
    columns : sequence of str, optional
        Data columns to keep (checked); default every numeric column but the base.
    step_hint : str
        How the caller's user gives ``step`` (e.g. "--sample-rate-hz"), for the error message
        when the file has no base column.

    Raises
    ------
    UserError
        Missing or unreadable file, unknown format, no base, a base that does not increase
        strictly, an unknown column.
    """
    path = Path(path)
    if base_quantity not in BASE_UNITS:
        raise UserError(f"base quantity must be time or position; got {base_quantity!r}")
    fmt = _FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise UserError(f"{path}: unknown table format {path.suffix or '(no extension)'!r}; "
                        f"known: {', '.join(sorted(_FORMATS))}")
    if step is not None and not (math.isfinite(step) and step > 0):
        raise UserError(f"{base_quantity} step must be positive and finite "
                        f"[{BASE_UNITS[base_quantity]}]; got {step!r}")
    if not path.is_file():
        raise UserError(f"cannot read {path}: " + ("it is a folder" if path.is_dir()
                                                   else "no such file"))
    try:
        raw = (_read_delimited(path, fmt) if fmt in ("csv", "tsv")
               else _read_parquet(path) if fmt == "parquet" else _read_mat(path))
    except (OSError, UnicodeError) as exc:
        raise UserError(f"cannot read {path}: {exc}") from None
    candidates = ([base] if isinstance(base, str) else list(base) if base is not None
                  else list(TIME_NAMES if base_quantity == "time" else POSITION_NAMES))
    base_name = _match(list(raw.numeric) + list(raw.times), candidates)
    if isinstance(base, str) and base_name is None and step is None:
        raise UserError(f"{path} has no column {base!r} for the {base_quantity}; columns: "
                        f"{', '.join(list(raw.numeric) + list(raw.times)) or 'none'}")
    notes = list(raw.notes)
    unit = BASE_UNITS[base_quantity]
    source = {"path": str(path.resolve()), "format": fmt, "bytes": str(path.stat().st_size),
              "sha256": _file_digest(path)}
    if step is not None:
        if base_name is not None:
            notes.append(f"column {base_name!r} not used as the {base_quantity}: the step "
                         f"{step:.9g} {unit} was given")
            raw.numeric.pop(base_name, None)
            raw.times.pop(base_name, None)
        n = len(next(iter(raw.numeric.values()))) if raw.numeric else 0
        base_values = np.arange(n) * step
        source["base"] = f"{base_quantity} = k x {step:.9g} {unit} (given)"
        base_name = None
    elif base_name is None:
        hint = f"give {step_hint}" if step_hint else "give the step"
        raise UserError(f"{path} has no {base_quantity} column (looked for "
                        f"{', '.join(candidates)}); columns: "
                        f"{', '.join(raw.numeric) or 'none'}; name it, or {hint}")
    elif base_name in raw.times:
        absolute = raw.times.pop(base_name)
        if base_quantity != "time":
            raise UserError(f"{path}: column {base_name!r} holds timestamps, not a "
                            f"{base_quantity}")
        if np.isnat(absolute).any():
            row = int(np.flatnonzero(np.isnat(absolute))[0])
            raise UserError(f"{path}: column {base_name!r} has a missing timestamp at data row "
                            f"{row + 1}")
        ns = absolute.astype(np.int64)
        base_values = (ns - ns[0]) * 1e-9  # differences in integer ns: no loss of precision
        source["base"] = f"{base_name} (timestamps; 0 s = {absolute[0]} UTC)"
        source["start_time_ns"] = str(int(ns[0]))
    else:
        stated = raw.units.pop(base_name, "")
        values = raw.numeric.pop(base_name)
        quantity = "time" if base_quantity == "time" else "length"
        if stated:
            base_values = values * unit_factor(stated, quantity)
        else:
            base_values = values
            notes.append(f"column {base_name!r} states no unit; taken as {unit}")
        source["base"] = f"{base_name} [{stated or unit}]"
    data = dict(raw.numeric)
    if columns:
        missing = [c for c in columns if c not in data]
        if missing:
            raise UserError(f"{path} has no column {missing[0]!r}; columns: "
                            f"{', '.join(data) or 'none'}")
        data = {c: data[c] for c in columns}
    if not data:
        raise UserError(f"{path} has no numeric data columns besides the {base_quantity}")
    label = f"{path.name}: {base_quantity}" + (f" column {base_name!r}" if base_name else "")
    spacing = analyse_spacing(np.asarray(base_values, dtype=float), label, unit)
    for name, values in data.items():
        missing = int(np.isnan(values).sum())
        if missing:
            notes.append(f"column {name!r} has {missing} missing values")
    units = {name: raw.units.get(name, "") for name in data}
    source["rows"] = str(spacing.n)
    source["columns"] = ", ".join(f"{n} [{u}]" if u else n for n, u in units.items())
    if notes:
        source["notes"] = "; ".join(notes)
    return Table(path, fmt, data, units, np.asarray(base_values, dtype=float), base_name,
                 base_quantity, spacing, source)
