"""Track tools: profile replay through the external inputs, refusals, synth/analyse, reference, axes."""

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from railride.cli import main
from railride.comfort.ride_index import wz_from_signal
from railride.errors import UserError
from railride.studies import reference
from railride.track.analysis import analyse_profile, estimate_psd, synthesise
from railride.track.profile import AxleInputs, Profile, check_spacing_for_speed, read_profile
from railride_model.parameters import VehicleParameters
from railride_model.simulation import VehicleSimulator, make_track
from railride_model.track import FraClass, OreB176, Tbt3352, TrackGenerator
from railride_model.vehicle import VehicleModel

V = 160 / 3.6
H = 1 / 500
POINTS = ("centre", "front", "rear")


@pytest.mark.parametrize("code, spectrum", [(0, OreB176(4.032e-7)), (1, FraClass(6)),
                                            (2, Tbt3352())], ids=["ore", "fra", "tbt3352"])
def test_replayed_profile_gives_the_internal_generators_wz(code, spectrum):
    """The same realisation through the external inputs (zero-order hold) and the internal track
    (Hermite hold): Wz agrees to the hold's stated error.

    discretise.py bounds the held response by a delay, the factor sinc(omega h / 2) (off by at
    most (omega h)^2 / 24) and a rest of 0.1 (omega h)^2 + 110 h^2: at 30 Hz and 500 Hz steps
    2.1 % in amplitude at most, so 4.2 % in PSD and 0.15 x 4.2 = 0.63 % in the energy Wz.
    """
    n = int(30 / H)
    internal = VehicleSimulator(VehicleParameters(), V, track=make_track(4.032e-7, 3, 1, V, code, 6))
    external = VehicleSimulator(VehicleParameters(), V)
    profile = synthesise(spectrum, 3, V * 30 + 30, 0.025)     # the generator's own grid samples
    inputs = AxleInputs(profile, V, external.model.axle_offsets).values(np.arange(n + 1) * H)
    # the level met by the axles is the generator's: spline through its exact samples against
    # its Hermite interpolant with exact slopes, 1e-4 of the largest level at most (measured 1e-4)
    eta, _ = internal.track(V * np.arange(n + 1)[:, None] * H + internal._axle_s0)
    assert np.abs(inputs[:, :4] - eta).max() < 3e-4 * np.abs(eta).max()
    names = [o.name for o in internal.outputs]
    cols = [names.index(f"carbody.acc_{p}") for p in POINTS]
    internal.initialise(0.0)
    external.set_track_inputs(inputs[0, :4], inputs[0, 4:])
    external.initialise(0.0)
    y_int, y_ext = [internal.output_values()[cols]], [external.output_values()[cols]]
    for k in range(n):
        internal.step(k * H, H)
        external.set_track_inputs(inputs[k, :4], inputs[k, 4:])
        external.step(k * H, H)
        y_int.append(internal.output_values()[cols])
        y_ext.append(external.output_values()[cols])
    y_int, y_ext = np.array(y_int).T[:, 2500:], np.array(y_ext).T[:, 2500:]
    for index in ("quality", "comfort"):
        ratio = wz_from_signal(y_ext, 500.0, index) / wz_from_signal(y_int, 500.0, index)
        np.testing.assert_allclose(ratio, 1.0, atol=0.0063)


def test_axle_inputs_are_the_spline_and_its_derivative():
    """Velocity is V times the derivative of the displacement's interpolant, and each axle sees
    the profile at its own position."""
    x = np.arange(0, 400.0, 0.25)
    profile = Profile(x, 1e-3 * np.sin(2 * np.pi * x / 7.0), "sine")
    model = VehicleModel(VehicleParameters())
    axles = AxleInputs(profile, 30.0, model.axle_offsets)
    t = np.linspace(0, 5, 1001)
    u = axles.values(t)
    s = 30.0 * t[:, None] + axles.ahead_m
    # a cubic spline of a 7 m sine sampled every 0.25 m: error ~ (2 pi 0.25 / 7)^4 / 384 = 7e-5
    np.testing.assert_allclose(u[:, :4], 1e-3 * np.sin(2 * np.pi * s / 7.0), atol=1e-7)
    np.testing.assert_allclose(u[:, 4:], 30.0 * 1e-3 * 2 * np.pi / 7 * np.cos(2 * np.pi * s / 7.0),
                               atol=30.0 * 1e-3 * 2 * np.pi / 7 * 1e-3)
    assert axles.max_duration_s == pytest.approx((x[-1] - axles.ahead_m.max()) / 30.0)
    assert axles.ahead_m[0] == pytest.approx(2 * (model.params.a_c + model.params.a_b))


@pytest.mark.parametrize("position, level, message", [
    (np.r_[0:10:0.25, 10.75:20:0.25], None, "uniformly sampled .* 1 interval off it, the first a gap of 1 m at position 9.75 m"),
    (np.r_[0:5:0.25, 4.5, 5:10:0.25], None, "must increase strictly; from sample 20 to 21 it goes "
                                            "from 4.75 m to 4.5 m"),
    (np.r_[0:10:0.25], "nan", "missing or non-finite value at position 2.5 m"),
])
def test_bad_profiles_are_refused(position, level, message):
    z = np.zeros_like(position)
    if level == "nan":
        z[10] = np.nan
    with pytest.raises(UserError, match=message):
        Profile(position, z, "p.csv")


def test_too_coarse_for_30_hz_is_refused():
    profile = Profile(np.arange(0, 100.0, 0.5), np.zeros(200), "p.csv")
    check_spacing_for_speed(profile, 160 / 3.6)                     # V / 60 Hz = 0.74 m
    with pytest.raises(UserError, match=r"spacing 0.5 m is too coarse for 30 Hz at 80 km/h: it "
                                        r"must be at most V / \(2 x 30 Hz\) = 0.37037 m \[m\]"):
        check_spacing_for_speed(profile, 80 / 3.6)


def test_synth_writes_the_generators_realisation(tmp_path):
    out = tmp_path / "p.csv"
    assert main(["track", "synth", "--out", str(out), "--track-spectrum", "fra", "--track-class",
                 "3", "--length-m", "500", "--seed", "4"]) == 0
    frame = pd.read_csv(out, comment="#")
    assert list(frame.columns) == ["position [m]", "level [m]"]
    expected = TrackGenerator(FraClass(3), 4)(frame["position [m]"].to_numpy())[0]
    # 10 significant digits in the file
    np.testing.assert_allclose(frame["level [m]"], expected, rtol=1e-9, atol=1e-15)
    # and read back as a profile, from CSV and from MCAP alike
    mcap = tmp_path / "p.mcap"
    assert main(["track", "synth", "--out", str(mcap), "--track-spectrum", "fra", "--track-class",
                 "3", "--length-m", "500", "--seed", "4"]) == 0
    from_mcap = read_profile(mcap)
    np.testing.assert_array_equal(from_mcap.position_m, frame["position [m]"])
    np.testing.assert_allclose(from_mcap.level_m, expected, rtol=1e-12)


@pytest.mark.parametrize("spectrum", [OreB176(1.080e-6), FraClass(3), Tbt3352()],
                         ids=["ore-poor", "fra3", "tbt3352"])
def test_analyse_finds_the_spectrum_of_a_synthetic_profile(spectrum):
    profile = synthesise(spectrum, 11, 20_000.0, 0.25)
    result = analyse_profile(profile)
    assert result.closest.spectrum == spectrum
    # the band SDs against the spectrum's closed form: 20 km hold 800 wavelengths of 25 m and
    # 290 of 70 m; 10 % is beyond 4 sigma of the D2 estimate (relative sd ~ 1 / sqrt(290 / 2))
    for band, (lo, hi) in (("D1", (3, 25)), ("D2", (25, 70))):
        expected = math.sqrt(spectrum.variance(2 * np.pi / hi, 2 * np.pi / lo))
        assert result.band_sd_m[band] == pytest.approx(expected, rel=0.1)


def test_d1_holds_wavelengths_from_3_to_25_m_only():
    """Two sines of 1 mm, at 2 m (below D1) and 10 m (inside it): D1 is the 10 m sine's alone,
    1 mm / sqrt 2, and D2 (25-70 m) holds neither. Both sines lie far (60 and more Welch bins of
    1/1024 1/m) from the band edges, so the Hann window leaks nothing measurable across them
    (measured: 7e-12 off, D2 2e-9 m); 1e-6 leaves room (a D1 band reaching down to 2 m would
    give sqrt 2 times as much)."""
    x = np.arange(80_000) * 0.25
    profile = Profile(x, 1e-3 * (np.sin(2 * np.pi * x / 2.0) + np.sin(2 * np.pi * x / 10.0)),
                      "two sines")
    result = analyse_profile(profile)
    assert result.band_sd_m["D1"] == pytest.approx(1e-3 / math.sqrt(2), rel=1e-6)
    assert result.band_sd_m["D2"] < 1e-4 * result.band_sd_m["D1"]


def test_ore_fit_of_a_good_track():
    result = analyse_profile(synthesise(OreB176(4.032e-7), 2, 20_000.0, 0.25))
    # geometric mean over 14 third octaves of Welch estimates: within 10 %
    assert result.ore_fit_a == pytest.approx(4.032e-7, rel=0.1)


def test_reference_from_the_estimated_psd():
    """The reference of a long synthetic profile's Welch PSD approaches that of its spectrum."""
    profile = synthesise(OreB176(4.032e-7), 5, 30_000.0, 0.25)
    estimate, _ = estimate_psd(profile)
    model = [VehicleModel(VehicleParameters())]
    measured = reference.wz(model, [V], list(POINTS), estimate, "comfort")
    formula = reference.wz(model, [V], list(POINTS), OreB176(4.032e-7), "comfort")
    # the estimate of 30 km scatters as a run of 30 km / V would (reference's relative SD of the
    # energy Wz for that duration, 0.5-0.9 % here); 4 sigma
    sd = reference.relative_sd_of_energy_wz(model, [V], list(POINTS), OreB176(4.032e-7),
                                            30_000.0 / V, "comfort")
    assert np.all(np.abs(measured / formula - 1) < 4 * sd)


def test_simulate_replays_a_profile_bounded_by_its_length(tmp_path, built_fmu, capsys):
    from railride.log.reader import SignalReader

    profile = tmp_path / "p.csv"
    assert main(["track", "synth", "--out", str(profile), "--length-m", "300"]) == 0
    log = tmp_path / "run.mcap"
    assert main(["simulate", "--fmu", str(built_fmu), "--out", str(log), "--track-profile",
                 str(profile), "--quiet"]) == 0
    err = capsys.readouterr().err
    # 300 m less the 21.56 m between the outer axles at 160 km/h: 6.265 s, whole 2 ms steps
    assert "the profile bounds the run: 6.264 s" in err
    reader = SignalReader(log, "/track", ["axle1", "axle2", "axle3", "axle4"])
    z = np.concatenate([x for _, x in reader.blocks()], axis=1)
    t = np.arange(z.shape[1]) * H
    model = VehicleModel(VehicleParameters())
    expected = AxleInputs(read_profile(profile), V, model.axle_offsets).values(t)[:, :4].T
    # the FMU shows the input it holds: sample 0 and sample k + 1 carry the axle levels at t_k
    np.testing.assert_allclose(z[:, 0], expected[:, 0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(z[:, 1:], expected[:, :-1], rtol=0, atol=1e-15)
    assert main(["simulate", "--fmu", str(built_fmu), "--out", str(log), "--track-profile",
                 str(profile), "--seed", "3"]) == 2
    assert "--track-profile replaces the FMU's own track; drop --seed" in capsys.readouterr().err


def test_spectrum_flags_that_do_not_fit_are_refused(capsys):
    assert main(["reference", "--track-class", "3"]) == 2
    assert "--track-class applies to --track-spectrum fra; got ore" in capsys.readouterr().err
    assert main(["reference", "--track-spectrum", "tbt3352", "--track", "poor"]) == 2
    assert "the tbt3352 spectrum has none" in capsys.readouterr().err
    assert main(["reference", "--track-spectrum", "fra", "--track-class", "7"]) == 2
    assert "--track-class must be an FRA track class 1 to 6; got 7" in capsys.readouterr().err


def test_sweep_and_validate_track_axes():
    from railride.studies.sweep import Sweep
    from railride.studies.validate import track_labels, track_settings

    sweep = Sweep(speeds_kmh=(100.0,), track_spectra=("ore", "fra", "tbt3352"),
                  track_classes=(4.0, 6.0))
    points = sweep.points()
    assert [p.track for p in points] == ["ore", "fra4", "fra6", "tbt3352"]
    configs = [p.simulation(Path("x.mcap")) for p in points]
    assert [(c.track_a, c.track_spectrum, c.track_class) for c in configs] == [
        (4.032e-7, None, None), (None, "fra", 4), (None, "fra", 6), (None, "tbt3352", None)]
    assert track_labels("fra", classes=(4, 6)) == ["fra4", "fra6"]
    assert [track_settings(t) for t in ("good", "fra4", "tbt3352")] == [
        {"track": "good"}, {"track_spectrum": "fra", "track_class": 4},
        {"track_spectrum": "tbt3352"}]
