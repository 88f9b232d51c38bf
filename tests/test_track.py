"""Track spectra and synthesis: ORE B176, FRA, TB/T 3352; variance, PSD, determinism, memory."""

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import welch

from railride_model.parameters import VehicleParameters
from railride_model.simulation import VehicleSimulator, make_track
from railride_model.track import (FRA_WAVELENGTHS_M, GRID_SPACING, TBT_A, TBT_BREAKS, TBT_N,
                                  TRACK_QUALITY_A, FraClass, Tbt3352, TrackGenerator,
                                  grid_spacing_for, ore_b176_psd, ore_b176_variance, temporal_psd)

A_GOOD = TRACK_QUALITY_A["good"]
LENGTH_M = 50_000.0


@pytest.fixture(scope="module")
def profile():
    """50 km of good track sampled on the generator's grid (exact samples, no interpolation)."""
    gen = TrackGenerator(A_GOOD, seed=7)
    s = np.arange(int(LENGTH_M / GRID_SPACING)) * GRID_SPACING
    return np.concatenate([gen(chunk)[0] for chunk in np.array_split(s, 50)])


def test_closed_form_variance(tmp_path):
    # paper-notes §4: 74.39 A over all wavelengths, i.e. sigma = 5.48 mm (good), 8.96 mm (poor)
    assert ore_b176_variance(1.0) == pytest.approx(74.39, abs=0.005)
    assert math.sqrt(ore_b176_variance(A_GOOD)) == pytest.approx(5.48e-3, abs=0.005e-3)
    assert math.sqrt(ore_b176_variance(TRACK_QUALITY_A["poor"])) == pytest.approx(8.96e-3, abs=0.005e-3)
    # the band formula against quadrature of eq. (39)
    numeric, _ = quad(ore_b176_psd, 0.07, 4.2, args=(A_GOOD,))
    assert ore_b176_variance(A_GOOD, omega_lo=0.07, omega_hi=4.2) == pytest.approx(numeric, rel=1e-10)
    assert ore_b176_variance(A_GOOD, "paper") == pytest.approx(ore_b176_variance(A_GOOD) / math.pi)


def test_temporal_psd_is_spatial_psd_seen_at_speed():
    # G1(f) df = S(Omega) dOmega with Omega = 2 pi f / V: the variance is the same in both domains
    v = 44.4
    in_time, _ = quad(temporal_psd, 0.5, 30, args=(v, A_GOOD))
    assert in_time == pytest.approx(ore_b176_variance(A_GOOD, omega_lo=2 * np.pi * 0.5 / v,
                                                      omega_hi=2 * np.pi * 30 / v), rel=1e-9)


@pytest.mark.parametrize("speed_kmh", [80, 160, 300])
def test_band_variance_matches_integral_of_psd(profile, speed_kmh):
    """Variance in the 0.5-30 Hz band at a given speed, from the periodogram of 50 km."""
    v = speed_kmh / 3.6
    lo, hi = 2 * np.pi * 0.5 / v, 2 * np.pi * 30 / v
    spectrum = np.fft.rfft(profile - profile.mean())
    omega = 2 * np.pi * np.fft.rfftfreq(profile.size, GRID_SPACING)
    band = (omega >= lo) & (omega <= hi)
    measured = 2 * np.sum(np.abs(spectrum[band]) ** 2) / profile.size**2
    expected = ore_b176_variance(A_GOOD, omega_lo=lo, omega_hi=hi)
    # each periodogram line is S x (chi^2_2 / 2): the band sum has relative standard deviation
    # sqrt((2 pi / X) integral S^2) / integral S; 4 sigma keeps a false alarm below 1e-4
    s2, _ = quad(lambda w: ore_b176_psd(w, A_GOOD) ** 2, lo, hi)
    rel_sigma = math.sqrt(2 * np.pi / LENGTH_M * s2) / expected
    assert measured == pytest.approx(expected, rel=4 * rel_sigma)


def test_welch_psd_follows_eq_39(profile):
    """Welch PSD against eq. (39) in octave bands from 0.1 to 25 rad/m."""
    nperseg = 2**14
    f_cyc, p = welch(profile, fs=1 / GRID_SPACING, nperseg=nperseg)   # one-sided per cycle/m
    omega, s_meas = 2 * np.pi * f_cyc, p / (2 * np.pi)                 # per rad/m
    s_theory = ore_b176_psd(omega, A_GOOD)
    segments = 2 * profile.size // nperseg - 1                         # 50 % overlap
    edges = 0.1 * 2.0 ** np.arange(0, 8.1)
    for lo, hi in zip(edges[:-1], edges[1:]):
        band = (omega >= lo) & (omega < hi)
        ratio = s_meas[band].mean() / s_theory[band].mean()
        # Hann-windowed Welch bins: relative sd ~ 1 / sqrt(0.5 x segments x bins) for 50 %
        # overlap (adjacent bins correlated, hence the 0.5); 5 sigma, plus 1 % for the window's
        # leakage where the spectrum is steep
        sigma = 1 / math.sqrt(0.5 * segments * band.sum())
        assert ratio == pytest.approx(1.0, abs=5 * sigma + 0.01), (lo, hi, ratio)


def test_interpolation_between_grid_points(profile):
    """Between grid points the profile is the Hermite cubic; on them, the exact samples."""
    gen = TrackGenerator(A_GOOD, seed=7)
    s = np.linspace(100.0, 200.0, 4001) + GRID_SPACING / 3     # never on a grid point
    _, slope = gen(s)
    delta = 1e-5
    central = (gen(s + delta)[0] - gen(s - delta)[0]) / (2 * delta)
    # central difference of a cubic: error delta^2 |third derivative| / 6, about 1e-9 for
    # third derivatives of 60 m^-2, next to slopes of order 1e-3
    np.testing.assert_allclose(central, slope, rtol=1e-6, atol=1e-9)
    on_grid = gen(np.arange(4000, 8000) * GRID_SPACING)[0]
    np.testing.assert_array_equal(on_grid, profile[4000:8000])


def test_same_seed_same_track_different_seed_differs():
    s = np.linspace(0, 500, 3000)
    a, b, c = (TrackGenerator(A_GOOD, seed)(s)[0] for seed in (3, 3, 4))
    np.testing.assert_array_equal(a, b)
    assert np.corrcoef(a, c)[0, 1] < 0.5


@pytest.mark.parametrize("spectrum", [A_GOOD, FraClass(6), FraClass(1)])
def test_shaping_filter_samples_equal_the_step_by_step_recursion(spectrum):
    """The filter runs as a block recursion (BlockRecursion on the 2-state filter); the samples
    are those of x_{i+1} = Phi x_i + w_i taken one at a time on the same noise (the oracle
    below) over 4 km. Rounding differs (the same sums in another order): measured 1.9e-14 of
    the level's RMS for ORE B176 (pole 0.9995) and 3.9e-14 for FRA, whose level is a random
    walk that keeps rounding, 4.5e-15 for the slopes; 1e-12 bounds it, while a wrong
    transition or block boundary would be off by order one."""
    import railride_model.track as track

    source = TrackGenerator(spectrum, 5)._source
    rng = np.random.Generator(np.random.PCG64(5))
    source.start(rng)
    x0, x1 = source._state
    p00, p01, p10, p11 = source._phi.ravel()
    expected = []
    for _ in range(40):
        noise = rng.standard_normal((track._BLOCK, 2)) @ source._chol_q.T
        for w0, w1 in noise:
            expected.append((x0, x1))
            x0, x1 = p00 * x0 + p01 * x1 + w0, p10 * x0 + p11 * x1 + w1
    expected = np.array(expected)
    rng = np.random.Generator(np.random.PCG64(5))
    source.start(rng)
    got = np.vstack([source.next_block(rng) for _ in range(40)])
    rms = np.sqrt(np.mean(expected**2, axis=0))
    assert np.all(np.abs(got - expected) <= 1e-12 * rms)


def test_realisation_does_not_depend_on_the_query_pattern():
    """A first query far ahead gives the profile a swept generator gives there."""
    swept = TrackGenerator(A_GOOD, 9)
    for s in np.arange(0.0, 444.0, 0.5):
        swept(np.array([s]))
    jumped = TrackGenerator(A_GOOD, 9)
    probe = np.array([444.0, 450.3, 1234.5])
    np.testing.assert_array_equal(jumped(probe)[0], swept(probe)[0])


def test_same_realisation_at_every_speed_above_19_kmh():
    s = np.linspace(0, 300, 2000)
    np.testing.assert_array_equal(make_track(A_GOOD, 3, 1, 19 / 3.6)(s)[0],
                                  make_track(A_GOOD, 3, 1, 300 / 3.6)(s)[0])
    assert grid_spacing_for(18.9 / 3.6) == pytest.approx(GRID_SPACING, rel=1e-12)


def test_slow_runs_still_cover_the_band_up_to_30_hz():
    """At 5 km/h, 30 Hz is a 46 mm wavelength: the grid refines and eq. (39) holds up to it."""
    v = 5 / 3.6
    gen = make_track(A_GOOD, 11, 1, v)
    assert gen.grid_spacing <= v / (7 * 30)
    x = gen(np.arange(int(2000.0 / gen.grid_spacing)) * gen.grid_spacing)[0]
    nperseg = 2**14
    f_cyc, p = welch(x, fs=1 / gen.grid_spacing, nperseg=nperseg)
    omega, s_meas = 2 * np.pi * f_cyc, p / (2 * np.pi)
    s_theory = ore_b176_psd(omega, A_GOOD)
    segments = 2 * x.size // nperseg - 1
    hi = 2 * np.pi * 30 / v                      # 30 Hz at 5 km/h [rad/m]
    for lo_band in hi / 2.0 ** np.arange(1, 6):  # the five octaves below 30 Hz
        band = (omega >= lo_band) & (omega < 2 * lo_band)
        ratio = s_meas[band].mean() / s_theory[band].mean()
        # as in test_welch_psd_follows_eq_39: 5 sigma of the band mean plus 1 % for leakage
        sigma = 1 / math.sqrt(0.5 * segments * band.sum())
        assert ratio == pytest.approx(1.0, abs=5 * sigma + 0.01), (lo_band, ratio)


def test_paper_normalisation_scales_amplitude_by_one_over_sqrt_pi():
    s = np.linspace(0, 500, 3000)
    one_sided = TrackGenerator(A_GOOD, 5, "one-sided")(s)[0]
    paper = TrackGenerator(A_GOOD, 5, "paper")(s)[0]
    # the factor enters through the Cholesky factors of the noise: rounding only
    np.testing.assert_allclose(paper, one_sided / math.sqrt(math.pi), rtol=1e-9, atol=1e-15)


def test_axles_meet_the_same_profile_at_their_offsets():
    params = VehicleParameters()
    v, h = 30.0, 1 / 400
    sim = VehicleSimulator(params, v, track=make_track(A_GOOD, 2, 1, v))
    sim.initialise(0.0)
    names = [o.name for o in sim.outputs]
    cols = [names.index(f"track.z_axle{j}") for j in range(1, 5)]
    rows = []
    for k in range(4000):
        sim.step(k * h, h)
        rows.append(sim.output_values()[cols])
    z = np.array(rows)
    # axle j meets the track at s = V t + d_j - d_4: axle 1 is 2 (a_c + a_b) ahead of axle 4
    t = (np.arange(4000) + 1) * h
    expected_front = make_track(A_GOOD, 2, 1, v)(v * t + 2 * (params.a_c + params.a_b))[0]
    expected_rear = make_track(A_GOOD, 2, 1, v)(v * t)[0]
    # same profile; positions equal up to the rounding of V t (1e-14 m x slope 1e-2)
    np.testing.assert_allclose(z[:, 0], expected_front, rtol=0, atol=1e-15)
    np.testing.assert_allclose(z[:, 3], expected_rear, rtol=0, atol=1e-15)


def test_memory_stays_bounded_on_a_long_run():
    """A long run keeps only the stretch under the vehicle, not the track behind it."""
    gen = TrackGenerator(A_GOOD, 1)
    span = 21.56
    kept = held = 0
    for s in np.arange(0.0, 30_000.0, 0.83):      # 30 km at 300 km/h, 100 Hz steps
        gen(np.array([s, s + span]))
        kept = max(kept, gen.kept)
        held = max(held, gen._buffer.shape[1])
    # a few generator blocks of 4096 samples (100 m each), whatever the distance; the buffer
    # that holds them is twice as long as they need at most (it doubles when they fill half)
    assert kept <= 3 * 4096
    assert held <= 6 * 4096


# -- FRA and TB/T 3352 (issue 14) ---------------------------------------------------------------

def test_fra_constants_and_unit_conversion_by_hand():
    """Class 6 by hand: A_v = 0.0339 cm^2 rad/m = 3.39e-6 m^2 rad/m; 5-1000 ft = 1.524-304.8 m."""
    spectrum = FraClass(6)
    assert spectrum.a_v == pytest.approx(3.39e-6, rel=1e-12)
    assert FRA_WAVELENGTHS_M == pytest.approx((1.524, 304.8), rel=1e-12)
    # S(1 rad/m) = 0.25 * 3.39e-6 * 0.8245^2 / (1 * (1 + 0.8245^2)); 0.8245^2 = 0.67980025
    by_hand = 0.25 * 3.39e-6 * 0.67980025 / 1.67980025
    assert spectrum.psd(1.0) == pytest.approx(by_hand, rel=1e-12)
    assert by_hand == pytest.approx(3.4297e-7, rel=1e-4)
    # the classes scale with A_v only, class 1 the roughest
    ratios = [FraClass(c).psd(0.3) / FraClass(6).psd(0.3) for c in range(1, 7)]
    np.testing.assert_allclose(ratios, np.array([1.2107, 1.0181, 0.6816, 0.5376, 0.2095, 0.0339])
                               / 0.0339, rtol=1e-12)
    with pytest.raises(ValueError, match="FRA track class must be one of 1, 2, 3, 4, 5, 6; got 7"):
        FraClass(7)


def test_tbt3352_formula_against_its_table():
    """S(f) = A_i / f^n_i in mm^2/(1/m): values by hand, and the segments meet at the breaks."""
    # lambda = 10 m, f = 0.1 1/m, third segment: 1.9784e-2 * 10^1.3643 = 1.9784e-2 * 23.1366
    assert Tbt3352.per_cycle(0.1) == pytest.approx(1.9784e-2 * 23.1366, rel=1e-5)
    # lambda = 100 m, first segment: 1.0544e-5 * 100^3.3891 = 1.0544e-5 * 10^6.7782 = 1.0544e-5 * 6.0007e6
    assert Tbt3352.per_cycle(0.01) == pytest.approx(1.0544e-5 * 6.0007e6, rel=1e-4)
    # a published fit: adjacent segments agree at the breaks within 0.4 % (0.0187: 7.584 vs 7.614)
    for k, f in enumerate(TBT_BREAKS):
        left = TBT_A[k] / f ** TBT_N[k]
        right = TBT_A[k + 1] / f ** TBT_N[k + 1]
        assert left == pytest.approx(right, rel=4e-3)
    # per rad/m in m^2: S(Omega) = 1e-6 S(f) / (2 pi) at Omega = 2 pi f, inside 2-200 m
    assert Tbt3352().psd(2 * np.pi * 0.1) == pytest.approx(1e-6 * Tbt3352.per_cycle(0.1) / (2 * np.pi))
    # the extension above 200 m holds the 200 m level
    assert Tbt3352().psd(2 * np.pi / 1000) == Tbt3352().psd(2 * np.pi / 200)


@pytest.mark.parametrize("spectrum", [FraClass(3), Tbt3352()], ids=["fra", "tbt3352"])
def test_band_variance_closed_form_against_quadrature(spectrum):
    for lo, hi in ((0.03, 0.3), (0.25, 2.1), (0.5, 40.0)):
        numeric, _ = quad(spectrum.psd, lo, hi, limit=200,
                          points=[2 * np.pi * b for b in (0.005,) + TBT_BREAKS if lo < 2 * np.pi * b < hi])
        assert spectrum.variance(lo, hi) == pytest.approx(numeric, rel=1e-9)
    assert spectrum.variance(0.1, 1.0, "paper") == pytest.approx(spectrum.variance(0.1, 1.0) / math.pi)


def test_tbt3352_kernel_matches_the_formula_within_one_percent():
    """The FIR synthesis' own PSD, 2 ds |H(f)|^2 (zero-padded 8x), against S: the stated 1 %."""
    gen = TrackGenerator(Tbt3352(), seed=1)
    h = gen._source.kernel
    n = 8 * h.size
    f = np.fft.rfftfreq(n, GRID_SPACING)
    realised = 2 * GRID_SPACING * np.abs(np.fft.rfft(h, n)) ** 2 / (2 * np.pi)   # per rad/m
    band = (f >= 1 / 200) & (f <= 1 / 0.1)
    ratio = realised[band] / Tbt3352().psd(2 * np.pi * f[band])
    assert np.abs(ratio - 1).max() < 0.01


def _welch_octaves(x, spacing, spectrum, edges, nperseg):
    """Welch PSD over octave bands against ``spectrum``: (ratio, 5 sigma + 1 % leakage) pairs."""
    f_cyc, p = welch(x, fs=1 / spacing, nperseg=nperseg)
    omega, s_meas = 2 * np.pi * f_cyc, p / (2 * np.pi)
    segments = 2 * x.size // nperseg - 1
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        band = (omega >= lo) & (omega < hi)
        ratio = s_meas[band].mean() / spectrum.psd(omega[band]).mean()
        # as test_welch_psd_follows_eq_39: Hann/50 % overlap band mean, 5 sigma plus 1 % leakage
        out.append((lo, ratio, 5 / math.sqrt(0.5 * segments * band.sum()) + 0.01))
    return out


def test_fra_realisation_follows_its_formula():
    """50 km of class 4: Welch PSD in octave bands from 0.1 to 25 rad/m (63 m to 0.25 m)."""
    gen = TrackGenerator(FraClass(4), seed=3)
    s = np.arange(int(LENGTH_M / GRID_SPACING)) * GRID_SPACING
    x = np.concatenate([gen(chunk)[0] for chunk in np.array_split(s, 50)])
    # the level is a random walk at long wavelengths: Welch's per-segment mean removal and Hann
    # window (sidelobes falling as f^-6 in power) keep the Omega^-2 spectrum's leakage small
    for lo, ratio, tol in _welch_octaves(x, GRID_SPACING, FraClass(4), 0.1 * 2.0 ** np.arange(0, 8.1),
                                         2**14):
        assert ratio == pytest.approx(1.0, abs=tol), (lo, ratio)


def test_tbt3352_realisation_follows_its_formula():
    """100 km of TB/T 3352 track: octave bands from 200 m to 0.2 m wavelength."""
    gen = TrackGenerator(Tbt3352(), seed=5)
    s = np.arange(int(100_000.0 / GRID_SPACING)) * GRID_SPACING
    x = np.concatenate([gen(chunk)[0] for chunk in np.array_split(s, 100)])
    edges = 2 * np.pi / 200 * 2.0 ** np.arange(0, 10.1)
    # the FIR's own 1 % is within the tolerance's leakage allowance
    for lo, ratio, tol in _welch_octaves(x, GRID_SPACING, Tbt3352(), edges, 2**16):
        assert ratio == pytest.approx(1.0, abs=tol), (lo, ratio)
    # the variance between 2 and 200 m against the closed form: 100 km hold 500 independent
    # 200 m wavelengths; a 10 % allowance is beyond 4 sigma of that estimate
    f_cyc, p = welch(x, fs=1 / GRID_SPACING, nperseg=2**16)
    band = (f_cyc >= 1 / 200) & (f_cyc <= 1 / 2)
    measured = np.sum(p[band]) * (f_cyc[1] - f_cyc[0])
    assert measured == pytest.approx(Tbt3352().variance(2 * np.pi / 200, 2 * np.pi / 2), rel=0.1)


def test_level_and_slope_of_the_fir_track_are_consistent():
    """The slope is the derivative of the level: on 6.5 km, the Hann-windowed spectrum of the
    slope equals i Omega times the level's, up to the window's own derivative (relative
    ~ 1 / (Omega L), below 1e-3 from 0.1 1/m up)."""
    gen = TrackGenerator(Tbt3352(), seed=2)
    n = 2**18
    level, slope = gen(np.arange(n) * GRID_SPACING)
    window = np.hanning(n)
    f = np.fft.rfftfreq(n, GRID_SPACING)
    derivative = 2j * np.pi * f * np.fft.rfft(window * level)
    band = (f >= 0.1) & (f <= 5.0)
    difference = np.abs(np.fft.rfft(window * slope) - derivative)[band]
    assert np.sqrt(np.mean(difference**2) / np.mean(np.abs(derivative[band]) ** 2)) < 1e-2


def test_make_track_spectrum_codes():
    v = 40.0
    assert isinstance(make_track(A_GOOD, 1, 1, v, 1, 2).spectrum, FraClass)
    assert make_track(A_GOOD, 1, 1, v, 1, 2).spectrum.track_class == 2
    assert isinstance(make_track(A_GOOD, 1, 1, v, 2).spectrum, Tbt3352)
    from railride_model.parameters import ParameterError
    with pytest.raises(ParameterError, match=r"track.spectrum must be 0 \(ORE B176\), 1 \(FRA "):
        make_track(A_GOOD, 1, 1, v, 3)
    with pytest.raises(ParameterError, match="track.class must be an FRA track class 1 to 6; got 0"):
        make_track(A_GOOD, 1, 1, v, 1, 0)
