"""Sperling's Wz: weighting curves, harmonic form, the three random-vibration forms, ratings."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate, signal

from railride.comfort import ride_index as ri
from railride.errors import UserError
from railride.log.reader import RecordBuffer

# paper-notes §2: (peak amplitude [m/s^2], frequency [Hz], comfort-vertical Wz, quality Wz)
CHECK_VALUES = [(0.10, 1.0, 1.610, 1.771), (0.50, 2.0, 2.788, 2.691), (1.00, 5.0, 3.741, 3.053)]


@pytest.mark.parametrize("a, f, comfort, quality", CHECK_VALUES)
def test_published_harmonic_check_values(a, f, comfort, quality):
    # published to three decimals: half a unit of the last digit
    assert ri.wz_sine(a, f, "comfort", "vertical") == pytest.approx(comfort, abs=5e-4)
    assert ri.wz_sine(a, f, "quality") == pytest.approx(quality, abs=5e-4)


def test_check_values_recomputed_from_eq_5_by_hand():
    # eq. (5) at 1 Hz expanded by hand: 0.588 sqrt((1.911 + 0.0625) / (0.723^2 + 1.5262^2))
    b = 0.588 * np.sqrt((1.911 + 0.0625) / (0.723**2 + 1.5262**2))
    assert ri.weighting_comfort(1.0) == pytest.approx(b, rel=1e-12)  # same arithmetic
    assert ri.wz_sine(0.1, 1.0, "comfort") == pytest.approx((10.0 * b) ** 0.3, rel=1e-12)


def test_weightings_scalar_and_array_agree():
    f = np.array([[0.5, 1.0], [7.0, 30.0]])
    for fn in (ri.weighting_quality, lambda x: ri.weighting_comfort(x, "horizontal")):
        out = fn(f)
        assert out.shape == f.shape
        assert out[1, 0] == fn(7.0)  # elementwise, no batch coupling


def test_horizontal_comfort_gain_ratio():
    # eq. (5): only k differs between directions
    f = np.linspace(0.5, 30, 50)
    ratio = ri.weighting_comfort(f, "horizontal") / ri.weighting_comfort(f, "vertical")
    np.testing.assert_allclose(ratio, 0.737 / 0.588, rtol=1e-14)


@pytest.mark.parametrize("direction, breaks", [("vertical", (5.9, 20.0)),
                                               ("horizontal", (5.4, 26.0))])
def test_table_1_is_continuous_at_its_breaks(direction, breaks):
    # Table 1 with f^2 (the OCR lost the squares) is continuous to within 5 % at each break;
    # without the squares it would jump by a factor ~f
    for fb in breaks:
        lo, hi = ri.correction_factor([fb - 1e-9, fb + 1e-9], direction)
        assert hi == pytest.approx(lo, rel=0.05)


def test_table_1_undefined_below_band():
    assert np.isnan(ri.correction_factor(0.3))
    assert np.isnan(ri.wz_harmonic(1.0, 0.3, "comfort"))


@pytest.mark.parametrize("index, direction", [("quality", "vertical"), ("comfort", "vertical"),
                                              ("comfort", "horizontal")])
def test_harmonic_eqs_1_2_agree_with_the_smooth_fit(index, direction):
    # B(f) is a smooth fit of eqs. (1)-(2) with Table 1 (paper-notes §2); over 1-20 Hz the fit
    # stays within 6 % in Wz (measured worst case 5.2 %), while a wrong Table 1 is off by tens of %
    f = np.linspace(1.0, 20.0, 200)
    ratio = ri.wz_harmonic(0.3, f, index, direction) / ri.wz_sine(0.3, f, index, direction)
    assert np.all(np.abs(ratio - 1) < 0.06)


def test_energy_psd_of_a_sine_is_exact():
    # a sine of amplitude a at f0 has G1 = a^2/2 concentrated at f0: a narrow box of that area
    a, f0, width = 0.4, 3.3, 1e-4
    f = np.array([0.0, f0 - width / 2, f0 - width / 2 + 1e-9, f0 + width / 2 - 1e-9,
                  f0 + width / 2, 100.0])
    g = np.where((f > f0 - width / 2) & (f < f0 + width / 2), a**2 / 2 / width, 0.0)
    for index in ri.INDICES:
        # the trapezoid ramps (1e-9 Hz) of the 1e-4 Hz box lose 1e-5 of its area: 1.5e-6 in Wz
        assert ri.wz_from_psd(f, g, index) == pytest.approx(ri.wz_sine(a, f0, index), rel=5e-6)


def test_paper_form_against_quadrature():
    # eq. (3) with a(f) = sqrt(G1/2) (cm/s^2), flat G1, integrated independently by quad
    f = np.linspace(0.0, 60.0, 3001)
    g1 = 0.002
    for index in ri.INDICES:
        ref, _ = integrate.quad(lambda x: (100 * np.sqrt(g1 / 2) * ri.weighting(x, index)) ** 3,
                                0.5, 30.0)
        # trapezoid on a 0.02 Hz grid: measured 1.1e-6 relative after ^(1/10); 1e-5 allows it
        assert ri.wz_from_psd(f, np.full_like(f, g1), index, method="paper") == pytest.approx(
            ref**0.1, rel=1e-5)


def test_paper_table5_form_against_quadrature():
    # eq. (3) with a(f) = (1/pi) G1 / (2 pi) (cm/s^2 units): the paper's per-rad/s PSD of
    # eq. (42)/(46) under eq. (47)'s 1/pi, no square root; a PSD rising with f, integrated by quad
    f = np.linspace(0.0, 60.0, 3001)
    g = 1e-3 * (1.0 + f / 10.0)
    for index in ri.INDICES:
        def integrand(x):
            a = (1.0 / np.pi) * (1e4 * 1e-3 * (1.0 + x / 10.0)) / (2.0 * np.pi)
            return (a * ri.weighting(x, index)) ** 3
        ref, _ = integrate.quad(integrand, 0.5, 30.0, limit=200)
        # trapezoid on a 0.02 Hz grid of a smooth integrand: about 1e-6 after ^(1/10)
        assert ri.wz_from_psd(f, g, index, method="paper-table5") == pytest.approx(
            ref**0.1, rel=1e-5)


def test_weighting_curve_replaces_the_index_weighting():
    f = np.linspace(0.0, 40.0, 2001)
    g = 1e-3 / (1.0 + f)
    for method in ri.METHODS:
        comfort = ri.wz_from_psd(f, g, "comfort", method=method)
        given = ri.wz_from_psd(f, g, "quality", method=method,
                               weighting_curve=lambda x: ri.weighting(x, "comfort"))
        assert given == pytest.approx(comfort, rel=1e-12)
        # a weighting twice as large: Wz times 2^0.3 in every form (B^2 under ^0.15, B^3 under ^0.1)
        doubled = ri.wz_from_psd(f, g, "comfort", method=method,
                                 weighting_curve=lambda x: 2.0 * ri.weighting(x, "comfort"))
        assert doubled == pytest.approx(2.0**0.3 * comfort, rel=1e-12)


def test_psd_batch_axes():
    f = np.linspace(0, 50, 501)
    g = np.stack([np.full_like(f, 1e-3), np.full_like(f, 4e-3)])[:, None, :]
    for method in ri.METHODS:
        out = ri.wz_from_psd(f, g, "comfort", method=method)
        assert out.shape == (2, 1)
        assert out[0, 0] == pytest.approx(ri.wz_from_psd(f, g[0, 0], "comfort", method=method))


@pytest.mark.parametrize("f0", [0.8, 1.1, 2.05, 5.0, 13.37])
@pytest.mark.parametrize("index", ri.INDICES)
def test_energy_form_on_a_sine_does_not_depend_on_record_length(f0, index):
    fs = 200.0
    t = np.arange(0, 120.0, 1 / fs)
    x = 0.5 * np.sin(2 * np.pi * f0 * t + 0.3)
    expected = ri.wz_sine(0.5, f0, index)
    for record_s in (5.0, 10.0, 20.0):
        # the Hann main lobe (+-2 lines) sees the curvature of B^2 and, at 0.8 Hz and 5 s, the
        # 0.5 Hz band edge: worst case measured 0.2 %
        assert ri.wz_from_signal(x, fs, index, record_s=record_s) == pytest.approx(expected,
                                                                                  rel=3e-3)


def test_band_edge_lines_count_the_share_of_their_cell_in_the_band():
    """With 4 s records the lines lie every 0.25 Hz and each band edge (0.5, 30 Hz) on a line:
    half of that line's cell [f - 0.125, f + 0.125] Hz is in the band. A sine on an edge line
    has its Hann periodogram on that line and its two neighbours, in the shares 1/6, 2/3, 1/6
    (the window's spectrum -1/4, 1/2, -1/4, squared): the energy form weighs them 0.5 on the
    edge line, 1 inside and 0 outside, so the sine counts half on its line."""
    fs, record_s, a = 200.0, 4.0, 0.3
    f = ri.line_frequencies(int(record_s * fs), fs)
    expected_w = np.where((f > 0.5) & (f < 30.0), 1.0, 0.0)
    expected_w[np.isin(f, [0.5, 30.0])] = 0.5
    np.testing.assert_array_equal(ri.band_weights(f, record_s), expected_w)
    t = np.arange(0, 120.0, 1 / fs)
    for f0, (below, above) in ((0.5, (0.0, 1.0)), (30.0, (1.0, 0.0))):
        x = a * np.sin(2 * np.pi * f0 * t)
        lines = np.array([f0 - 0.25, f0, f0 + 0.25])
        w = np.array([below, 0.5, above])
        share = np.array([1 / 6, 2 / 3, 1 / 6])
        for index in ri.INDICES:
            b = ri.weighting(lines[w > 0], index)
            # paper-notes 3.1: Wz = (2 sum w B^2 G1 df)^0.15 in cm/s^2, G1 df = share a^2 / 2
            hand = (2 * 1e4 * a**2 / 2 * np.sum(w[w > 0] * share[w > 0] * b**2)) ** 0.15
            # the same sums in another order: rounding only
            assert ri.wz_from_signal(x, fs, index, record_s=record_s) == pytest.approx(
                hand, rel=1e-12), (f0, index)


def test_per_line_form_on_a_sine_on_a_line_is_exact():
    fs, f0 = 100.0, 4.0  # 4 Hz completes whole cycles in 2.5, 5 and 10 s records
    x = 0.2 * np.sin(2 * np.pi * f0 * np.arange(0, 60, 1 / fs))
    for record_s in (2.5, 5.0, 10.0):
        for index in ri.INDICES:
            assert ri.wz_from_signal(x, fs, index, method="per-line",
                                     record_s=record_s) == pytest.approx(
                ri.wz_sine(0.2, f0, index), rel=1e-10)  # one line, rounding only


def _resonant_noise(rng, fs, duration_s):
    """Gaussian noise through a 1.2 Hz, 8 %-damped resonance plus a white floor, and its PSD."""
    w0, zeta = 2 * np.pi * 1.2, 0.08
    b, a = signal.bilinear([2 * zeta * w0, 0.0], [1.0, 2 * zeta * w0, w0**2], fs)
    n = int(duration_s * fs)
    x = signal.lfilter(b, a, rng.standard_normal(n)) + 0.05 * rng.standard_normal(n)
    f = np.linspace(0.0, fs / 2, 40001)
    _, h = signal.freqz(b, a, worN=f, fs=fs)
    return x, f, 2.0 / fs * (np.abs(h) ** 2 + 0.05**2)


def test_per_line_expectation_monte_carlo(rng):
    """A long Gaussian signal's measured per-line Wz converges to wz_from_psd(per-line)."""
    fs = 100.0
    x, f, g = _resonant_noise(rng, fs, 8000.0)
    for record_s in (2.5, 5.0, 10.0):
        acc = ri.WzAccumulator(fs, record_s, "vertical", 1)
        acc.feed(RecordBuffer(acc.record_len).feed(x[None]))
        for index in ri.INDICES:
            measured = float(acc.wz("per-line")[index][0])
            s = acc.per_record("per-line")[index][0] ** 10
            # Wz = (mean S_r)^0.1: its relative standard error is 0.1 * std(S_r) / (mean sqrt n)
            sigma = 0.1 * s.std() / s.mean() / np.sqrt(s.size)
            expected = float(ri.wz_from_psd(f, g, index, method="per-line", record_s=record_s))
            # 4 sigma plus 0.2 % for the continuous-record kernel vs the sampled one
            assert abs(measured / expected - 1) < 4 * sigma + 2e-3
            if record_s == 2.5:
                # the test has the power to reject the naive E[A^3] = E[A^2]^1.5 at G1(f_k) df
                fl = np.arange(2, 76) / record_s
                naive = np.sum((100 * np.sqrt(2 * np.interp(fl, f, g) / record_s)
                                * ri.weighting(fl, index)) ** 3) ** 0.1
                assert abs(naive / measured - 1) > 4 * sigma + 2e-3


def test_energy_measurement_converges_to_psd_whatever_the_record_length(rng):
    fs = 100.0
    x, f, g = _resonant_noise(rng, fs, 8000.0)
    for index in ri.INDICES:
        expected = float(ri.wz_from_psd(f, g, index))
        for record_s in (5.0, 10.0, 20.0):
            # sampling error: the power of this 0.2 Hz-wide resonance over 8000 s scatters by
            # about 2 % (0.3 % in Wz, more for long Hann records that weight fewer samples);
            # 1.2 % is 4 sigma.  The resolution itself costs < 0.1 % (Hann smoothing of the peak)
            assert ri.wz_from_signal(x, fs, index, record_s=record_s) == pytest.approx(
                expected, rel=0.012)


def test_per_line_grows_as_records_shorten_for_a_smooth_psd():
    # flat PSD: E[A_k^2] = 2 G1 / T, lines per Hz = T  =>  Wz ~ T^(-1/20)
    f = np.linspace(0.0, 200.0, 4001)
    g = np.full_like(f, 1e-3)
    ratio = (ri.wz_from_psd(f, g, "comfort", method="per-line", record_s=2.5)
             / ri.wz_from_psd(f, g, "comfort", method="per-line", record_s=10.0))
    # band-edge lines differ by one in count between the two records: 0.3 %
    assert ratio == pytest.approx(4.0**0.05, rel=3e-3)
    energy = [ri.wz_from_psd(f, g, "comfort", record_s=r) for r in (2.5, 10.0)]
    assert energy[0] == energy[1]


@settings(max_examples=25, deadline=None)
@given(k=st.floats(1e-3, 1e3), method=st.sampled_from(ri.METHODS),
       index=st.sampled_from(ri.INDICES), seed=st.integers(0, 2**31))
def test_wz_is_homogeneous_in_the_amplitude(k, method, index, seed):
    x = np.random.default_rng(seed).standard_normal(6000)
    base = ri.wz_from_signal(x, 100.0, index, method=method)
    # every form is a power of a homogeneous sum: exact up to rounding; the amplitude k scales
    # the PSD by k^2 (0.3 for all but paper-table5, which raises the PSD itself to 0.3)
    power = 2 * ri.PSD_DEGREE[method]
    assert power == (0.6 if method == "paper-table5" else 0.3)
    assert ri.wz_from_signal(k * x, 100.0, index, method=method) == pytest.approx(
        k**power * base, rel=1e-9)
    f = np.linspace(0, 50, 201)
    g = 1e-3 / (1 + f)
    assert ri.wz_from_psd(f, k**2 * g, index, method=method) == pytest.approx(
        k**power * ri.wz_from_psd(f, g, index, method=method), rel=1e-9)


def test_accumulator_streams_like_one_call(rng):
    """Blocks of any size through RecordBuffer give wz_from_signal on the whole signal."""
    fs = 120.0
    x = rng.standard_normal((2, 12_345))
    acc = ri.WzAccumulator(fs, 5.0, "horizontal", 2, window_s=20.0)
    buf = RecordBuffer(acc.record_len)
    for piece in np.array_split(x, [7, 1000, 1001, 5000], axis=1):
        acc.feed(buf.feed(piece))
    for method in ri.METHODS:
        for index in ri.INDICES:
            np.testing.assert_allclose(acc.wz(method)[index],
                                       ri.wz_from_signal(x, fs, index, "horizontal", method),
                                       rtol=1e-12)
        (start, end, w0), *_ = acc.windows(method)
        assert (start, end) == (0.0, 20.0)
        np.testing.assert_allclose(w0["comfort"], ri.wz_from_signal(
            x[:, :2400], fs, "comfort", "horizontal", method), rtol=1e-12)


def test_window_must_be_whole_records():
    with pytest.raises(UserError, match="whole number of records"):
        ri.WzAccumulator(100.0, 5.0, "vertical", 1, window_s=7.0)


def test_measurement_errors_name_value_and_unit():
    with pytest.raises(UserError, match=r">= 60 Hz.*\[Hz\]; got 50"):
        ri.wz_from_signal(np.zeros(1000), 50.0, "quality")
    with pytest.raises(UserError, match=r"record of 5 s \[s\]"):
        ri.wz_from_signal(np.zeros(100), 100.0, "quality")


@pytest.mark.parametrize("wz, index, words", [
    (0.9, "quality", "very good"), (1.0, "quality", "very good"), (2.4, "quality", "satisfactory"),
    (4.2, "quality", "not acceptable for running"), (7.0, "quality", "dangerous"),
    (2.2, "comfort", "more pronounced but not unpleasant"), (3.2, "comfort", "very irregular"),
    (3.4, "comfort", "extremely irregular, unpleasant, annoying; prolonged exposure intolerable"),
    (3.9, "comfort", "extremely unpleasant; prolonged exposure harmful"),
])
def test_rating_words(wz, index, words):
    assert ri.rating(wz, index) == words


def test_rating_array_and_nan():
    out = ri.rating(np.array([0.5, np.nan, 4.6]), "quality")
    assert list(out) == ["very good", "undefined", "dangerous"]
