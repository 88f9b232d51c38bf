"""Command-line arguments shared by several subcommands, with their units in their names."""

from __future__ import annotations

import argparse
import datetime
import math
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

import numpy as np

from railride.carbody import CARBODY_OPTIONS, check_carbody_value
from railride.errors import UserError
from railride.interrupts import SignalStop, stop_on_signals
from railride.track import PROFILE_TOPIC, check_spectrum_flags
from railride_model.parameters import MAX_BENDING_FREQUENCY_HZ, as_typed
from railride_model.simulation import MAX_TRACK_A
from railride_model.track import SPECTRA, TRACK_QUALITY_A, Spectrum, make_spectrum

if TYPE_CHECKING:
    from railride.log.live import LiveServer

#: most values a range may give: more is a typo (a step of 1e-9), not a grid [-]
MAX_RANGE_VALUES = 1_000_000


def parse_range(text: str, name: str, unit: str) -> np.ndarray:
    """``START:STOP:STEP`` (STOP included) or a comma-separated list, as an array [unit].

    Every value must be finite, and a range give at most :data:`MAX_RANGE_VALUES` values.
    """
    try:
        if ":" in text:
            start, stop, step = (float(x) for x in text.split(":"))
            if not (math.isfinite(start) and math.isfinite(stop) and math.isfinite(step)
                    and step > 0 and stop >= start):
                raise ValueError
            # STOP is included when it lies on the grid (within rounding)
            count = math.floor((stop - start) / step + 1e-9) + 1
            if count > MAX_RANGE_VALUES:
                raise UserError(f"{name} {text} gives {count} values; at most "
                                f"{MAX_RANGE_VALUES} [{unit}]")
            return start + step * np.arange(count)
        values = np.array([float(x) for x in text.split(",")])
        if not np.all(np.isfinite(values)):
            raise ValueError
        return values
    except ValueError:
        raise UserError(f"{name} must be START:STOP:STEP with STEP > 0 and STOP >= START, or a "
                        f"comma-separated list, of finite numbers [{unit}]; got {text!r}") from None


def add_track_arguments(parser: argparse.ArgumentParser) -> None:
    """``--track good|poor`` or ``--track-a A`` (default: good track)."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--track", choices=sorted(TRACK_QUALITY_A),
                       help="track quality of the paper: good (A = 4.032e-7) or poor "
                            "(A = 1.080e-6); default good")
    group.add_argument("--track-a", type=float, metavar="A",
                       help="ORE B176 coefficient A of eq. (39) [m.rad]")


def track_a(args: argparse.Namespace) -> float:
    """The ORE B176 coefficient the arguments ask for [m rad]."""
    if args.track_a is not None:
        if not (math.isfinite(args.track_a) and 0 <= args.track_a <= MAX_TRACK_A):
            raise UserError(f"--track-a must be from 0 to {MAX_TRACK_A:g} m.rad, about 900 times "
                            f"the paper's poor track [m.rad]; got {args.track_a!r}")
        return args.track_a
    return TRACK_QUALITY_A[args.track or "good"]


def add_spectrum_arguments(parser: argparse.ArgumentParser, several: bool = False) -> None:
    """``--track-spectrum ore|fra|tbt3352`` and ``--track-class N`` (lists when ``several``)."""
    names = "|".join(SPECTRA)
    if several:
        parser.add_argument("--track-spectrum", default=None, metavar="LIST",
                            help=f"track spectra, a comma-separated list of {names} (default ore)")
        parser.add_argument("--track-class", default=None, metavar="LIST",
                            help="FRA track classes 1-6 for the fra spectrum, a list (default 6)")
        return
    parser.add_argument("--track-spectrum", choices=SPECTRA, default=None,
                        help="track spectrum: ore (ORE B176, default), fra (FRA class, vertical "
                             "profile) or tbt3352 (TB/T 3352-2014, Chinese high-speed ballastless)")
    parser.add_argument("--track-class", type=int, default=None, metavar="N",
                        help="FRA track class 1-6 (with --track-spectrum fra; default 6)")


def track_spectrum(args: argparse.Namespace) -> Spectrum:
    """The track spectrum the arguments ask for (ORE B176 good track by default)."""
    check_spectrum_flags(args.track_spectrum, args.track_class,
                         args.track is not None or args.track_a is not None)
    return make_spectrum(args.track_spectrum or "ore", track_a=track_a(args),
                         track_class=args.track_class)


def add_profile_arguments(parser: argparse.ArgumentParser) -> None:
    """``--track-profile FILE`` and how to read it."""
    parser.add_argument("--track-profile", type=Path, metavar="FILE",
                        help="measured or synthetic profile (CSV/TSV/Parquet/.mat with a position "
                             "column [m] and a level column, or MCAP with a /track/profile topic) "
                             "replayed through the FMU's external-track inputs")
    parser.add_argument("--level-column", metavar="NAME",
                        help="level column of --track-profile (default: level, z, ... or the "
                             "only one)")
    parser.add_argument("--position-column", metavar="NAME",
                        help="position column of --track-profile (default: position, x, s, ...)")
    parser.add_argument("--profile-unit", metavar="m|mm|cm",
                        help="unit of profile columns whose header states none")
    parser.add_argument("--profile-topic", default=PROFILE_TOPIC, metavar="TOPIC",
                        help=f"MCAP topic of --track-profile (default {PROFILE_TOPIC})")


def track_profile(args: argparse.Namespace):
    """The profile of ``--track-profile``, read and checked; None without one."""
    if args.track_profile is None:
        return None
    from railride.track.analysis import level_unit_warning
    from railride.track.profile import read_profile

    profile = read_profile(args.track_profile, position=args.position_column,
                           level=args.level_column, unit=args.profile_unit,
                           topic=args.profile_topic, what="--track-profile")
    warning = level_unit_warning(profile)
    if warning:
        print(f"railride {args.command}: warning: {warning}", file=sys.stderr)
    return profile


def parse_settings(items: list[str], form: str = "NAME=VALUE") -> dict[str, str]:
    """The values of repeated ``--set FORM`` flags by name; a malformed or repeated one is a
    UserError that names it."""
    settings: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not name or not value:
            raise UserError(f"--set expects {form}; got {item!r}")
        if name in settings:
            raise UserError(f"--set {name} given twice")
        settings[name] = value
    return settings


def parse_start_time(text: str) -> int:
    """``--start-time``: "now" or an ISO 8601 instant with its UTC offset, as ns since the Unix
    epoch."""
    if text.strip().lower() == "now":
        return time.time_ns()
    try:
        instant = datetime.datetime.fromisoformat(text.strip())
    except ValueError:
        raise UserError(f"--start-time must be now or an ISO 8601 instant such as "
                        f"2024-05-03T10:00:00Z; got {text!r}") from None
    if instant.tzinfo is None:
        raise UserError(f"--start-time {text!r} has no UTC offset; add one (Z for UTC, e.g. "
                        f"{text.strip()}Z or {text.strip()}+02:00)")
    epoch = datetime.datetime(1970, 1, 1, tzinfo=datetime.timezone.utc)
    delta = instant - epoch
    ns = (delta.days * 86_400 + delta.seconds) * 10**9 + delta.microseconds * 1000
    if ns < 0:
        raise UserError(f"--start-time must not lie before 1970-01-01T00:00:00Z (log times are "
                        f"ns since the Unix epoch); got {text!r}")
    return ns


def add_carbody_arguments(parser: argparse.ArgumentParser, several: bool = False) -> None:
    """``--bending-frequency-hz``, ``--bending-damping-ratio``, ``--damper-series-stiffness``.

    With ``several`` the bending frequency is a range or list (a grid axis).
    """
    if several:
        parser.add_argument("--bending-frequency-hz", metavar="RANGE",
                            help="first vertical bending frequencies of the free carbody, "
                                 "START:STOP:STEP or a list; 0 = rigid (default: rigid), at most "
                                 f"{MAX_BENDING_FREQUENCY_HZ:g} [Hz]")
    else:
        parser.add_argument("--bending-frequency-hz", type=float, metavar="F",
                            help="first vertical bending frequency of the free carbody, a uniform "
                                 "free-free beam; 0 = rigid (default: rigid), at most "
                                 f"{MAX_BENDING_FREQUENCY_HZ:g} [Hz]")
    parser.add_argument("--bending-damping-ratio", type=float, metavar="Z",
                        help="modal damping ratio of the bending mode (default 0.02) [-]")
    parser.add_argument("--damper-series-stiffness", type=float, metavar="K",
                        help="stiffness in series with each bogie's secondary damper (its "
                             "mounts); 0 = Kelvin-Voigt damper (default) [N/m]")


def carbody_values(args: argparse.Namespace) -> dict[str, float]:
    """The carbody flags given, checked, by :data:`~railride.carbody.CARBODY_OPTIONS` key (the
    frequencies of a grid aside: :func:`bending_frequencies`)."""
    out = {}
    for key, (flag, *_) in CARBODY_OPTIONS.items():
        value = getattr(args, flag.lstrip("-").replace("-", "_"), None)
        if value is not None and not isinstance(value, str):
            out[key] = check_carbody_value(key, value)
    return out


def bending_frequencies(args: argparse.Namespace) -> tuple[float | None, ...]:
    """The bending frequencies of ``--bending-frequency-hz RANGE``, checked; ``(None,)`` without it."""
    if args.bending_frequency_hz is None:
        return (None,)
    values = parse_range(args.bending_frequency_hz, "--bending-frequency-hz", "Hz")
    return tuple(check_carbody_value("bending_frequency_hz", as_typed(v)) for v in values)


# -- watching a run live: --live and its options (simulate, cosim) ----------------------------

LIVE_OPTIONS = ("--live-port", "--live-host", "--realtime-factor")


def add_live_arguments(parser: argparse.ArgumentParser) -> None:
    """``--live`` and its options (railride.log.live)."""
    from railride.log.live import DEFAULT_HOST, DEFAULT_PORT

    group = parser.add_argument_group("watching the run live")
    group.add_argument("--live", action="store_true",
                       help="serve the run over the Foxglove WebSocket protocol while it logs, "
                            "paced at --realtime-factor (connect Foxglove or Lichtblick to "
                            f"ws://{DEFAULT_HOST}:{DEFAULT_PORT})")
    group.add_argument("--live-port", type=int, metavar="PORT",
                       help=f"TCP port of --live (default {DEFAULT_PORT}; 0: any free port)")
    group.add_argument("--live-host", metavar="HOST",
                       help=f"address --live listens on (default {DEFAULT_HOST}, this machine "
                            "only; the stream is unauthenticated)")
    group.add_argument("--realtime-factor", type=float, metavar="X",
                       help="pace of --live: simulated seconds per wall second (default 1, real "
                            "time; inf: as fast as the run goes) [s/s]")


@contextmanager
def live_run(args: argparse.Namespace,
             prog: str) -> Iterator[tuple[SignalStop | None, "LiveServer | None"]]:
    """``(stop, tap)`` for the run: without ``--live`` ``(None, None)``; with it, SIGINT and
    SIGTERM set ``stop`` (which also ends the pacing) and ``tap`` is the started
    :class:`~railride.log.live.LiveServer`, stopped when the block ends. A port in use is a
    UserError naming host:port, raised before the run (and its log) starts."""
    if not args.live:
        given = [flag for flag in LIVE_OPTIONS
                 if getattr(args, flag[2:].replace("-", "_")) is not None]
        if given:
            raise UserError(f"{', '.join(given)} only apply with --live")
        yield None, None
        return
    from railride.log.live import (DEFAULT_HOST, DEFAULT_PORT, LiveServer, check_port,
                                   check_realtime_factor, is_loopback)

    host = DEFAULT_HOST if args.live_host is None else args.live_host
    port = check_port(DEFAULT_PORT if args.live_port is None else args.live_port)
    factor = check_realtime_factor(1.0 if args.realtime_factor is None else args.realtime_factor)
    with stop_on_signals() as stop, LiveServer(host, port, factor, stop=stop) as server:
        if not is_loopback(host):
            print(f"{prog}: warning: --live-host {host} serves the run to every machine that "
                  f"reaches it; the stream is unauthenticated", file=sys.stderr)
        print(f"{prog}: serving the run live on {server.url} at {factor:g} x real time",
              file=sys.stderr, flush=True)
        yield stop, server
