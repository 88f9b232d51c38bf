"""Track profiles: vertical level [m] over position [m], read, checked and replayed on the axles.

A profile comes from a table (CSV/TSV/Parquet/.mat through :func:`railride.data.tables.read_table`,
position as the base column, the level as a data column) or from an MCAP topic whose messages carry
``position`` and ``level`` fields (what ``railride track synth --out FILE.mcap`` writes). It must
be uniformly sampled, without gaps, with a strictly increasing position; a profile that is not is
refused, never repaired, since a measured profile with a hole or a jump in its chainage is
something the user must know about.

Replay (:class:`AxleInputs`). Each axle meets the profile at its own position: the rear axle
starts at the profile's first position and axle j is ``d_j - d_4`` ahead of it (the FMU's own
geometry, :attr:`~railride_model.vehicle.VehicleModel.axle_offsets`), all moving at the speed V.
Between samples the level is the not-a-knot cubic spline through them (scipy's
:class:`~scipy.interpolate.CubicSpline`), and the axle velocity is V times that spline's own
derivative, so displacement and velocity are one consistent C2 interpolant. The run can last at
most until the front axle reaches the profile's last position. The FMU holds its external inputs
over each communication step (zero-order hold, :mod:`railride_model.discretise`): against the
internal track's Hermite hold that is a delay of h/2 and a relative error of at most
``0.1 (omega h)^2 + 110 h^2`` on the carbody response (1.1 % at 30 Hz, 5e-4 at 1 Hz, 500 Hz steps).

To resolve the Wz band the spacing must be at most ``V / (2 x 30 Hz)`` (two samples per
wavelength of 30 Hz at the run's speed); a coarser profile is refused naming both.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from railride.errors import UserError
from railride.track import PROFILE_FIELDS, PROFILE_TOPIC

#: level column names looked for in a table, compared without case and unit
LEVEL_NAMES = ("level", "z", "longitudinal_level", "vertical", "profile", "height")
#: units a track level may be stated in (a level in km is a unit slip, not a track)
LEVEL_UNITS = ("m", "mm", "cm")
#: largest level a profile may hold [m]: railways run between about -400 m (the Dead Sea) and
#: 5100 m (the Tanggula pass) above sea level, so a level beyond 10 km from its reference is no
#: track's (a unit slip, or garbage); the model itself would take it, being linear
MAX_LEVEL_M = 1e4
#: top of the Wz band: the spacing must give two samples per wavelength at this frequency [Hz]
BAND_TOP_HZ = 30.0
#: FMU inputs of the external track, in the order of :meth:`AxleInputs.values` columns
INPUT_NAMES = tuple(f"track.z_axle{j}_in" for j in range(1, 5)) + tuple(
    f"track.v_axle{j}_in" for j in range(1, 5))


@dataclass(frozen=True)
class Profile:
    """A uniformly sampled vertical level along the track.

    Attributes
    ----------
    position_m
        Positions, strictly increasing with a uniform spacing [m].
    level_m
        Vertical level at those positions [m].
    source
        Where it came from (a path, a topic), for messages and metadata.
    path
        The file it was read from, if any: an input no output may overwrite.
    """

    position_m: np.ndarray
    level_m: np.ndarray
    source: str
    path: Path | None = None

    def __post_init__(self):
        p = np.asarray(self.position_m, dtype=float)
        z = np.asarray(self.level_m, dtype=float)
        object.__setattr__(self, "position_m", p)
        object.__setattr__(self, "level_m", z)
        if p.shape != z.shape or p.ndim != 1:
            raise UserError(f"{self.source}: position and level must be two columns of equal "
                            f"length; got {p.shape} and {z.shape}")
        check_positions(p, self.source)
        if not np.isfinite(z).all():
            i = int(np.flatnonzero(~np.isfinite(z))[0])
            raise UserError(f"{self.source}: the level has a missing or non-finite value at "
                            f"position {p[i]:.9g} m (sample {i + 1}); a profile with gaps is "
                            "not filled in")
        if not np.abs(z).max() <= MAX_LEVEL_M:
            i = int(np.argmax(np.abs(z)))
            raise UserError(f"{self.source}: the level must stay within +-{MAX_LEVEL_M:g} m of its "
                            f"reference (no railway climbs or falls further) [m]; got "
                            f"{z[i]:.6g} m at position {p[i]:.9g} m")

    @property
    def spacing_m(self) -> float:
        """Sample spacing [m]."""
        return float(np.median(np.diff(self.position_m)))

    @property
    def length_m(self) -> float:
        """From the first to the last position [m]."""
        return float(self.position_m[-1] - self.position_m[0])


def check_positions(position: np.ndarray, source: str, tolerance: float = 0.01) -> None:
    """Refuse positions that are not finite, not strictly increasing, or not uniform.

    ``tolerance`` is the relative deviation of an interval from the median that is accepted
    (rounding of recorded chainages) [-]; a longer interval is a gap.
    """
    if position.size < 4:
        raise UserError(f"{source}: a profile needs at least 4 samples; got {position.size}")
    if not np.isfinite(position).all():
        i = int(np.flatnonzero(~np.isfinite(position))[0])
        raise UserError(f"{source}: the position has a missing or non-finite value at sample "
                        f"{i + 1}")
    d = np.diff(position)
    if np.any(d <= 0):
        i = int(np.flatnonzero(d <= 0)[0])
        raise UserError(f"{source}: the position must increase strictly; from sample {i + 1} to "
                        f"{i + 2} it goes from {position[i]:.9g} m to {position[i + 1]:.9g} m")
    step = float(np.median(d))
    off = np.abs(d - step) > tolerance * step
    if off.any():
        i = int(np.flatnonzero(off)[0])
        kind = "a gap" if d[i] > step else "an irregular interval"
        raise UserError(f"{source}: the profile must be uniformly sampled (spacing {step:.6g} m, "
                        f"within {100 * tolerance:g} %), with {int(off.sum())} interval"
                        f"{'s' if off.sum() > 1 else ''} off it, the first {kind} of {d[i]:.6g} m "
                        f"at position {position[i]:.9g} m")


def check_spacing_for_speed(profile: Profile, speed_m_s: float) -> None:
    """Refuse a profile too coarse for the Wz band at this speed [UserError]."""
    limit = speed_m_s / (2 * BAND_TOP_HZ)
    if profile.spacing_m > limit * (1 + 1e-9):
        raise UserError(f"{profile.source}: spacing {profile.spacing_m:.6g} m is too coarse for "
                        f"{BAND_TOP_HZ:g} Hz at {3.6 * speed_m_s:g} km/h: it must be at most "
                        f"V / (2 x {BAND_TOP_HZ:g} Hz) = {limit:.6g} m [m]")


def read_profile(path: str | Path, *, position: str | None = None, level: str | None = None,
                 unit: str | None = None, topic: str = PROFILE_TOPIC,
                 what: str = "profile") -> Profile:
    """The profile in a table (CSV/TSV/Parquet/.mat) or in an MCAP topic.

    Parameters
    ----------
    path
        The file (a readable regular file: :func:`~railride.files.check_input_file`); an MCAP
        file is recognised by its magic.
    position, level
        Column (table) or field (MCAP) names; default: position as :func:`read_table` looks for
        it, level among :data:`LEVEL_NAMES` (or the only data column); MCAP: "position", "level".
    unit
        Unit of columns that state none: m, mm, cm (the level) [-].
    topic
        MCAP topic of the profile.
    what
        How the user gave the file, for the messages (e.g. ``"--track-profile"``).
    """
    from railride.data.tables import is_table, normalise_unit, read_table, unit_factor
    from railride.files import check_input_file

    path = check_input_file(path, what)
    if not is_table(path):
        return _read_mcap_profile(path, topic, position or PROFILE_FIELDS[0],
                                  level or PROFILE_FIELDS[1])
    table = read_table(path, base=position, base_quantity="position",
                       step_hint="a position column")
    name = level or _level_column(table)
    source = f"{path} (column {name!r})"
    stated = normalise_unit(table.unit_of(name, unit) or "")
    if stated:
        unit_factor(stated, "length")  # a unit of length, or a UserError naming the known ones
    if stated and stated not in LEVEL_UNITS:
        raise UserError(f"{source}: a track level must be in {', '.join(LEVEL_UNITS)}; got "
                        f"{stated!r}")
    return Profile(table.base, table.si(name, "length", unit), source, path)


def _level_column(table) -> str:
    names = list(table.columns)
    for name in names:
        if name.lower().split("[")[0].strip() in LEVEL_NAMES:
            return name
    if len(names) == 1:
        return names[0]
    raise UserError(f"{table.path}: which column is the level? columns: {', '.join(names)}; "
                    f"name it with --level-column")


def _read_mcap_profile(path: Path, topic: str, position: str, level: str) -> Profile:
    from railride.log.reader import SignalReader

    reader = SignalReader(path, topic, [position, level])
    blocks = [x for _, x in reader.blocks()]
    if not blocks:
        topics = ", ".join(sorted(reader.topics)) or "none"
        raise UserError(f"{path}: no messages on topic {topic}; topics: {topics}")
    values = np.concatenate(blocks, axis=1)
    if not reader.recovery.complete:
        raise UserError(f"{path}: the file is damaged or truncated; a profile is not replayed "
                        f"from part of a recording")
    return Profile(values[0], values[1], f"{path} (topic {topic})", path)


class AxleInputs:
    """The FMU's external-track inputs for a profile at speed V: each axle at its own position.

    Parameters
    ----------
    profile
        The profile.
    speed_m_s
        Vehicle speed V [m/s].
    axle_offsets_m
        Axle positions ahead of the carbody centre, front to rear (the FMU's d_j) [m].
    """

    def __init__(self, profile: Profile, speed_m_s: float, axle_offsets_m):
        check_spacing_for_speed(profile, speed_m_s)
        self.profile, self.speed = profile, float(speed_m_s)
        offsets = np.asarray(axle_offsets_m, dtype=float)
        self.ahead_m = offsets - offsets.min()          # ahead of the rear axle
        self._spline = CubicSpline(profile.position_m, profile.level_m)
        self._slope = self._spline.derivative()

    @property
    def max_duration_s(self) -> float:
        """Until the front axle reaches the profile's end [s]."""
        return max(0.0, (self.profile.length_m - self.ahead_m.max()) / self.speed)

    def values(self, t_s) -> np.ndarray:
        """Axle displacements [m] and velocities [m/s] at times t [s]: (len(t), 8), the columns
        of :data:`INPUT_NAMES`."""
        t = np.asarray(t_s, dtype=float)
        s = self.profile.position_m[0] + self.speed * t[:, None] + self.ahead_m[None, :]
        return np.hstack([self._spline(s), self.speed * self._slope(s)])


#: formats :func:`write_profile` writes, by suffix
WRITE_SUFFIXES = (".csv", ".parquet", ".mcap")


def write_profile(profile: Profile, path: str | Path, metadata: dict[str, str]) -> Path:
    """Write a profile as CSV ("position [m]", "level [m]"), Parquet (field metadata ``unit``)
    or MCAP (topic :data:`PROFILE_TOPIC`, fields position and level [m], one message per sample).

    In MCAP the log time of sample k is k times the spacing read as seconds: the profile as met
    at 1 m/s, so that a time axis (Foxglove's) reads as position in metres; ``metadata`` goes to
    a "railride.track" record there, and to ``#`` comment lines before the CSV header.
    """
    from railride.files import atomic_output, check_output_file

    path = check_output_file(path, "--out", kind="mcap" if str(path).lower().endswith(".mcap")
                             else None, suffixes=WRITE_SUFFIXES)
    suffix = path.suffix.lower()
    if suffix == ".mcap":
        from railride.log.writer import LogField, LogTopic, RideLogWriter, open_log

        topic = LogTopic(PROFILE_TOPIC, "railride_msgs/msg/TrackProfile",
                         tuple(LogField(name, name, "m") for name in PROFILE_FIELDS))
        # open_log: a full disk or an interrupt leaves the log finished, saying why it ends
        path.parent.mkdir(parents=True, exist_ok=True)
        with open_log(RideLogWriter(path, profile.spacing_m, topics=[topic])) as log:
            log.add_metadata("railride.track", dict(metadata))
            columns = np.column_stack([profile.position_m, profile.level_m])
            block = 1 << 16
            for first in range(0, len(columns), block):
                log.write_samples(first, columns[first:first + block])
        return path
    with atomic_output(path) as temporary:
        if suffix == ".csv":
            with open(temporary, "w", encoding="utf-8") as stream:
                for key, value in metadata.items():
                    stream.write(f"# {key}: {value}\n")
                stream.write("position [m],level [m]\n")
                np.savetxt(stream, np.column_stack([profile.position_m, profile.level_m]),
                           delimiter=",", fmt="%.10g")
        else:
            import pyarrow as pa
            import pyarrow.parquet as pq

            schema = pa.schema([pa.field("position", pa.float64(), metadata={"unit": "m"}),
                                pa.field("level", pa.float64(), metadata={"unit": "m"})],
                               metadata={f"railride.{k}": str(v) for k, v in metadata.items()})
            pq.write_table(pa.table([profile.position_m, profile.level_m], schema=schema),
                           temporary)
    return path
