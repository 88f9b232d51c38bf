"""Frequency-domain reference: the Wz a long run would measure, from the model's transfer functions.

Carbody acceleration PSD from eq. (46) with the vehicle matrices of the FMU, the
geometric phases of the four axles and the track spectrum (--track-spectrum); Wz by the
post-processor's methods (railride wz), RMS by eq. (47). By default: all three
points, both indices, the energy method, good track, Table 4 damping, 160 km/h, the
paper's rigid carbody; --bending-frequency-hz gives the flexible carbody (one or several
bending frequencies), --damper-series-stiffness the secondary dampers' mounts;
--skyhook-gain-ns-m the closed loop of skyhook control (railride build-fmu --model skyhook),
with the co-simulation's one-step delay (--coupling-step-s).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from dataclasses import replace

from railride.carbody import with_carbody
from railride.cli.args import (
    add_carbody_arguments,
    add_profile_arguments,
    add_spectrum_arguments,
    add_track_arguments,
    bending_frequencies,
    carbody_values,
    parse_range,
    track_profile,
    track_spectrum,
)
from railride.comfort.ride_index import BAND_HZ, INDICES, METHODS, rating
from railride.errors import UserError
from railride.limits import check_memory
from railride.studies import reference
from railride.studies.reference import active_model
from railride_model.parameters import VehicleParameters
from railride_model.track import NORMALISATIONS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    speeds = parser.add_mutually_exclusive_group()
    speeds.add_argument("--speed-kmh", type=float, help="one speed (default 160) [km/h]")
    speeds.add_argument("--speeds", metavar="START:STOP:STEP",
                        help="speeds, STOP included, or a comma-separated list [km/h]")
    add_track_arguments(parser)
    add_spectrum_arguments(parser)
    add_profile_arguments(parser)
    parser.add_argument("--zeta-secondary", type=float, nargs="+", metavar="Z",
                        help="secondary damping ratios of eq. (48) (default Table 4: 0.121) [-]")
    parser.add_argument("--zeta-primary", type=float, nargs="+", metavar="Z",
                        help="primary damping ratios of eq. (48) (default Table 4: 0.220) [-]")
    add_carbody_arguments(parser, several=True)
    parser.add_argument("--skyhook-gain-ns-m", type=float, nargs="+", metavar="C",
                        help="skyhook control of the secondary suspension (railride build-fmu "
                             "--model skyhook): per bogie the force -C v on the carbody's "
                             "absolute velocity above the pivot; several gains give several "
                             "vehicles; 0 is the passive vehicle (default: passive) [N.s/m]")
    parser.add_argument("--actuator-time-constant-s", type=float, default=0.0, metavar="TAU",
                        help="the actuators' first-order lag (default 0, ideal) [s]")
    parser.add_argument("--coupling-step-s", type=float, default=0.002, metavar="H",
                        help="communication step of the co-simulation that runs the controller "
                             "(railride cosim --step-s): its one-step delay and hold; 0 for "
                             "continuous control (default 0.002) [s]")
    parser.add_argument("--point", nargs="+", metavar="centre|front|rear|x=METRES",
                        help="carbody points; x from the front end (default: the three points)")
    parser.add_argument("--method", choices=METHODS, default="energy",
                        help="Wz method of the post-processor (default energy)")
    parser.add_argument("--normalisation", choices=NORMALISATIONS, default="one-sided",
                        help="reading of the ORE B176 PSD (default one-sided per rad/m)")
    parser.add_argument("--record-s", type=float, default=5.0,
                        help="record length of the per-line method (default 5) [s]")
    parser.add_argument("--json", action="store_true", help="machine-readable output")


def parse_point(text: str):
    """"centre", "front", "rear" or "x=METRES" as the reference module takes it."""
    if text.startswith("x="):
        try:
            return float(text[2:])
        except ValueError:
            raise UserError(f"carbody point must be x=METRES [m]; got {text!r}") from None
    return text


def _spectrum(args: argparse.Namespace, speeds_kmh):
    """The standard spectrum asked for, or the Welch estimate of --track-profile's PSD."""
    profile = track_profile(args)
    if profile is None:
        return track_spectrum(args)
    given = [flag for flag, value in (("--track", args.track), ("--track-a", args.track_a),
                                      ("--track-spectrum", args.track_spectrum),
                                      ("--track-class", args.track_class)) if value is not None]
    if given:
        raise UserError(f"--track-profile gives the track; drop {', '.join(given)}")
    from railride.track.analysis import estimate_psd

    spectrum, _ = estimate_psd(profile)
    lo_m, hi_m = spectrum.wavelengths_m
    for v in speeds_kmh:
        band_lo, band_hi = v / 3.6 / BAND_HZ[1], v / 3.6 / BAND_HZ[0]
        if band_lo < lo_m or band_hi > hi_m:
            print(f"railride reference: note: at {v:g} km/h the Wz band needs wavelengths of "
                  f"{band_lo:.3g}-{band_hi:.3g} m; the profile's PSD covers {lo_m:.3g}-"
                  f"{hi_m:.3g} m, and counts as 0 outside", file=sys.stderr)
    return spectrum


#: memory of one result row of the table or the JSON document, as Python objects [bytes]
_ROW_BYTES = 1200


def run(args: argparse.Namespace) -> int:
    if args.speeds is not None:
        speeds_kmh = reference.check_speeds(parse_range(args.speeds, "--speeds", "km/h"),
                                            "--speeds")
    else:
        speeds_kmh = reference.check_speeds(160.0 if args.speed_kmh is None else args.speed_kmh,
                                            "--speed-kmh")
    if not (math.isfinite(args.record_s) and args.record_s > 0):
        raise UserError(f"--record-s must be positive and finite [s]; got {args.record_s:g}")
    carbody = carbody_values(args)
    cases = [(f_v, case) for f_v in bending_frequencies(args)
             for case in reference.damping_cases(
                 args.zeta_secondary, args.zeta_primary,
                 with_carbody(VehicleParameters(), {**carbody, "bending_frequency_hz": f_v}))]
    gains = _skyhook_gains(args)
    if gains is not None:
        cases = [(f_v, replace(case, model=active_model(case.model.params, gain,
                                                        args.actuator_time_constant_s,
                                                        args.coupling_step_s)))
                 for f_v, case in cases for gain in gains]
    base = cases[0][1].model.params
    points = [parse_point(p) for p in (args.point or reference.POINT_NAMES)]
    for p in points:
        reference.point_abscissa(cases[0][1].model, p)
    a = _spectrum(args, speeds_kmh)
    rows = len(cases) * speeds_kmh.size * len(points) * len(INDICES)
    check_memory(reference.study_memory_bytes(len(cases), speeds_kmh.size, len(points),
                                              args.method, args.record_s) + rows * _ROW_BYTES,
                 f"a reference of {len(cases)} vehicles x {speeds_kmh.size} speeds x "
                 f"{len(points)} points" + (f" with {args.record_s:g} s records"
                                           if args.method == "per-line" else ""),
                 "use fewer speeds, damping ratios, bending frequencies or points"
                 + (", or shorter records" if args.method == "per-line" else ""))
    models = [c.model for _, c in cases]
    speeds = speeds_kmh / 3.6
    rms = reference.acceleration_rms(models, speeds, points, a, args.normalisation)
    study = reference.wz_study(models, speeds, points, a, INDICES, (args.method,),
                               args.normalisation, record_s=args.record_s)
    results = []
    for index in INDICES:
        values = study[index, args.method]
        for (c, (_, case)), (s, speed), (p, point) in itertools.product(
                enumerate(cases), enumerate(speeds_kmh), enumerate(points)):
            results.append({
                "speed_kmh": float(speed), "point": reference.point_label(point),
                "zeta_secondary": round(case.zeta_secondary, 6), "zeta_primary": round(case.zeta_primary, 6),
                "bending_frequency_hz": case.model.params.carbody_bending_frequency,
                **({} if gains is None else {"skyhook_gain_ns_m": case.model.skyhook.gain}),
                "index": index, "method": args.method, "wz": float(values[c, s, p]),
                "rating": rating(float(values[c, s, p]), index),
                "rms_m_s2": float(rms[c, s, p]),
            })
    if args.json:
        print(json.dumps({"track": a.label, "track_a": getattr(a, "track_a", None),
                          "normalisation": args.normalisation,
                          "bending_damping_ratio": base.carbody_bending_damping_ratio,
                          "damper_series_stiffness_n_m": base.secondary_damper_series_stiffness,
                          "results": results}, indent=2))
        return 0
    print(f"frequency-domain reference: {a.label} ({args.normalisation}), "
          f"method {args.method}; {_carbody_text(base, args.bending_frequency_hz is not None)}"
          + ("" if gains is None else
             f"; skyhook, actuator lag {args.actuator_time_constant_s:g} s, coupling step "
             f"{args.coupling_step_s:g} s"))
    sky = "" if gains is None else f" {'C [N.s/m]':>10s}"
    header = f"{'speed [km/h]':>12s} {'point':>8s} {'zeta_s':>7s} {'zeta_p':>7s} {'f_v [Hz]':>8s}" \
             f"{sky} {'index':>8s} {'Wz':>6s}  {'rating':40s} {'RMS [m/s2]':>10s}"
    print(header)
    for r in results:
        f_v = f"{r['bending_frequency_hz']:8g}" if r["bending_frequency_hz"] else f"{'rigid':>8s}"
        c = "" if gains is None else f" {r['skyhook_gain_ns_m']:10g}"
        print(f"{r['speed_kmh']:12g} {r['point']:>8s} {r['zeta_secondary']:7.3f} {r['zeta_primary']:7.3f} "
              f"{f_v}{c} {r['index']:>8s} {r['wz']:6.3f}  {r['rating']:40s} {r['rms_m_s2']:10.4f}")
    return 0


def _skyhook_gains(args: argparse.Namespace):
    """The skyhook gains asked for [N.s/m], or None for the passive vehicle; the actuator and
    coupling options checked."""
    for flag, value in (("--actuator-time-constant-s", args.actuator_time_constant_s),
                        ("--coupling-step-s", args.coupling_step_s)):
        if not (math.isfinite(value) and value >= 0):
            raise UserError(f"{flag} must be non-negative and finite [s]; got {value:g}")
    if args.skyhook_gain_ns_m is None:
        if args.actuator_time_constant_s:
            raise UserError("--actuator-time-constant-s needs --skyhook-gain-ns-m")
        return None
    for gain in args.skyhook_gain_ns_m:
        if not (math.isfinite(gain) and gain >= 0):
            raise UserError(f"--skyhook-gain-ns-m must be non-negative and finite [N.s/m]; "
                            f"got {gain:g}")
    return args.skyhook_gain_ns_m


def _carbody_text(params: VehicleParameters, flexible: bool) -> str:
    """The carbody and secondary-damper model in words, for the table's heading."""
    words = (f"flexible carbody, bending damping ratio {params.carbody_bending_damping_ratio:g}"
             if flexible else "rigid carbody")
    k_s = params.secondary_damper_series_stiffness
    return words + (f", secondary dampers in series with {k_s:g} N/m" if k_s else "")
