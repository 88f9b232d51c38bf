"""ISO 2631-1 / ISO 8041 weightings and evaluation, EN 12299 comfort, streaming equals arrays."""

import numpy as np
import pytest
from scipy import signal

from railride.comfort import standards as c
from railride.errors import UserError

# ISO 2631-1:1997 Table 3, weighting factors x 1000 at the nominal one-third-octave frequencies
# (reproduced in two independent public codes).  Wd at 10 Hz is printed as 212 in the table; the
# formula and its neighbours give 202 (a known misprint), so that entry is checked at 202.
NOMINAL_HZ = [0.5, 0.63, 0.8, 1, 1.25, 1.6, 2, 2.5, 3.15, 4, 5, 6.3, 8, 10, 12.5, 16, 20, 25,
              31.5, 40, 50, 63, 80]
TABLE_WK = [418, 459, 477, 482, 484, 494, 531, 631, 804, 967, 1039, 1054, 1036, 988, 902, 768,
            636, 513, 405, 314, 246, 186, 132]
TABLE_WD = [853, 944, 992, 1011, 1008, 968, 890, 776, 642, 512, 409, 323, 253, 202, 161, 125,
            100, 80.0, 63.2, 49.4, 38.8, 29.5, 21.1]


@pytest.mark.parametrize("name, table", [("Wk", TABLE_WK), ("Wd", TABLE_WD)])
def test_weightings_match_iso_2631_1_table_3(name, table):
    # three significant figures: rounding is at most 0.5 in the last digit, < 0.5 % of every entry
    got = 1000.0 * c.weighting_magnitude(NOMINAL_HZ, name)
    np.testing.assert_allclose(got, table, rtol=5e-3)


# ISO 8041-1:2017 Annex B, design-goal weighting factors at the exact one-third-octave band
# centres 10^(n/10) Hz, four significant figures: Table B.1 (Wb), Table B.3 (Wd), Table B.8 (Wk);
# bands n = -3 (0.5 Hz) to 19 (79.4 Hz), as transcribed by the phonometry project's reference data.
ANNEX_B_BANDS = list(range(-3, 20))
ANNEX_B = {
    "Wb": [0.3347, 0.3666, 0.3808, 0.3853, 0.3864, 0.3916, 0.4168, 0.496, 0.6653, 0.885, 1.026,
           1.054, 1.026, 0.9745, 0.9042, 0.8144, 0.7088, 0.5973, 0.4906, 0.395, 0.3118, 0.2389,
           0.1734],
    "Wd": [0.854, 0.9443, 0.9914, 1.011, 1.007, 0.9707, 0.8913, 0.7733, 0.6398, 0.5143, 0.4081,
           0.3226, 0.255, 0.2017, 0.1597, 0.1266, 0.1004, 0.07958, 0.06299, 0.04965, 0.03872,
           0.02946, 0.0213],
    "Wk": [0.4188, 0.4588, 0.4767, 0.4825, 0.4846, 0.4935, 0.5308, 0.6335, 0.8071, 0.9648, 1.039,
           1.054, 1.037, 0.9884, 0.8989, 0.7743, 0.6373, 0.5103, 0.4031, 0.316, 0.2451, 0.1857,
           0.1339],
}


@pytest.mark.parametrize("name", ["Wb", "Wd", "Wk"])
def test_iso_8041_weightings_match_the_annex_b_tables(name):
    f = 10.0 ** (np.array(ANNEX_B_BANDS) / 10.0)
    # four significant figures: half a unit in the fourth digit is < 5e-4 of every entry
    np.testing.assert_allclose(c.weighting_magnitude(f, name), ANNEX_B[name], rtol=5e-4)


def _en12299_table_a1(f_hz, f1, f2, f3, f4, q4, f5=None, q5=None, f6=None, q6=None, k=1.0):
    """EN 12299 Table A.1 weighting written out as polynomials in s, the upward step with unit
    gain at low frequency, evaluated by scipy.signal.freqs: an independent realisation."""
    w = {i: 2 * np.pi * f for i, f in enumerate((f1, f2, f3, f4, f5, f6), start=1) if f}
    q1 = 1 / np.sqrt(2)
    num = np.polymul([1.0, 0.0, 0.0], [w[2] ** 2])                  # high-pass s^2, low-pass w2^2
    den = np.polymul([1.0, w[1] / q1, w[1] ** 2], [1.0, w[2] / q1, w[2] ** 2])
    num = np.polymul(num, [w[4] ** 2 / w[3], w[4] ** 2])          # transition (1 + s/w3) w4^2
    den = np.polymul(den, [1.0, w[4] / q4, w[4] ** 2])
    if f5:
        num = np.polymul(num, np.array([1 / w[5] ** 2, 1 / (q5 * w[5]), 1.0]))
        den = np.polymul(den, np.array([1 / w[6] ** 2, 1 / (q6 * w[6]), 1.0]))
    f = np.asarray(f_hz, dtype=float)
    return k * signal.freqs(num, den, 2 * np.pi * np.atleast_1d(f))[1].reshape(f.shape)


def test_en12299_weightings_are_table_a1():
    f = np.logspace(-1, 2, 300)
    wb = _en12299_table_a1(f, 0.4, 100, 16, 16, 0.63, 2.5, 0.8, 4.0, 0.8, k=0.4)
    wd = _en12299_table_a1(f, 0.4, 100, 2, 2, 0.63)
    # the same rational function in two forms: rounding only
    np.testing.assert_allclose(c.get_weighting("EN12299:Wb").response(f), wb, rtol=1e-9)
    np.testing.assert_allclose(c.get_weighting("EN12299:Wd").response(f), wd, rtol=1e-9)
    np.testing.assert_allclose(c.weighting_magnitude(f, "EN12299:Wd"),
                               c.weighting_magnitude(f, "Wd"), rtol=1e-12)
    # the difference the issue measured between the EN 12299 implementations and ISO 8041 Wb:
    # -7.6 % at 4 Hz, +13 % at 16 Hz (to the 0.1 % of the rounding)
    ratio = c.weighting_magnitude([4.0, 16.0], "EN12299:Wb") / c.weighting_magnitude(
        [4.0, 16.0], "Wb")
    np.testing.assert_allclose(ratio - 1, [-0.0758, 0.1333], atol=1e-3)
    # same plateaux as ISO 8041's Wb: 0.4 x the transition at low frequency
    assert c.weighting_magnitude(0.8, "EN12299:Wb") == pytest.approx(
        c.weighting_magnitude(0.8, "Wb"), rel=0.02)


def test_wb_iso_8041_form_equals_bs_6841_form():
    """BS 6841 writes Wb with K = 0.4 and a step of unit low-frequency gain; ISO 8041 with
    K = 1.024 and a step of unit high-frequency gain.  Same curve; mixing them is off by 2.56."""
    f = np.logspace(-1, 2, 200)
    p = 2j * np.pi * f
    w3, w4, w5, w6 = (2 * np.pi * x for x in (16.0, 16.0, 2.5, 4.0))
    hp = 1 / (1 + np.sqrt(2) * 2 * np.pi * 0.4 / p + (2 * np.pi * 0.4 / p) ** 2)
    lp = 1 / (1 + np.sqrt(2) * p / (2 * np.pi * 100) + (p / (2 * np.pi * 100)) ** 2)
    bs = (0.4 * (1 + p / w3) / (1 + p / (0.55 * w4) + (p / w4) ** 2)
          * (1 + p / (0.9 * w5) + (p / w5) ** 2) / (1 + p / (0.95 * w6) + (p / w6) ** 2))
    np.testing.assert_allclose(c.get_weighting("Wb").response(f), hp * lp * bs, rtol=1e-12)
    # plateaux: 0.4 near 1 Hz (within the transition shoulders, measured 0.385-0.392)
    assert 0.38 < c.weighting_magnitude(1.0, "Wb") < 0.40


@pytest.mark.parametrize("fs", [60.0, 200.0, 1000.0])
@pytest.mark.parametrize("name", ["Wb", "Wd", "Wk"])
def test_digital_weighting_follows_the_analogue_curve(fs, name):
    taps = c.fir_taps(name, fs)
    n = 1 << 18
    f = np.fft.rfftfreq(n, 1 / fs)
    h = np.fft.rfft(taps, n) * np.exp(2j * np.pi * f * c.FIR_DELAY_SAMPLES / fs)
    band = (f >= 0.5) & (f <= 0.7 * fs / 2)
    # design error measured 1.2e-4 up to 3/4 of Nyquist at every rate; 1e-3 leaves margin
    np.testing.assert_allclose(h[band], c.get_weighting(name).response(f[band]), rtol=1e-3)


def _sine(a, f, fs, duration):
    t = np.arange(int(duration * fs)) / fs
    return a * np.sin(2 * np.pi * f * t)


def test_weighted_rms_mtvv_vdv_of_a_sine_by_hand():
    fs, a, f = 200.0, 0.8, 4.0
    x = _sine(a, f, fs, 100.0)
    w = c.weighting_magnitude(f, "Wk")
    aw = c.weight(x, fs, "Wk")
    steady = aw[int(10 * fs):]  # the 0.4 Hz high-pass settles within ~5 s
    # 90 s of whole cycles: exact up to the 1e-4 design error
    assert np.sqrt(np.mean(steady**2)) == pytest.approx(a * w / np.sqrt(2), rel=1e-3)
    # VDV of a sine over T: (a_w^4 * 3T/8)^(1/4); over the steady part
    assert (np.sum(steady**4) / fs) ** 0.25 == pytest.approx((a * w) * (3 * 90.0 / 8) ** 0.25,
                                                              rel=1e-3)
    # whole-signal functions include the start, which only adds a transient of ~1 s
    assert c.weighted_rms(x, fs, "Wk") == pytest.approx(a * w / np.sqrt(2), rel=0.02)


def test_mtvv_catches_a_burst():
    fs = 100.0
    t = np.arange(int(60 * fs)) / fs
    # amplitude 0.1, rising over 1 s (raised cosine) to 2.0 for 3 s from t = 31 s, falling over 1 s:
    # a slow envelope, so the weighting adds no switching transient
    rise = np.clip(t - 30.0, 0, 1) - np.clip(t - 34.0, 0, 1)
    envelope = 0.1 + 1.9 * (0.5 - 0.5 * np.cos(np.pi * rise))
    x = envelope * np.sin(2 * np.pi * 5.0 * t)
    w = c.weighting_magnitude(5.0, "Wd")
    # a 1 s window inside the flat 3 s holds five whole cycles of amplitude 2 |Wd(5)|;
    # the envelope's sidebands (< 1 Hz wide) are weighted within 1 % of |Wd(5)|
    assert c.mtvv(x, fs, "Wd") == pytest.approx(2.0 * w / np.sqrt(2), rel=0.01)


@pytest.mark.parametrize("f", [0.7, 1.3, 2.25, 4.0, 9.7])
@pytest.mark.parametrize("name", ["Wb", "Wd", "Wk"])
def test_mtvv_of_a_stationary_sine_is_exact(name, f):
    """The 1 s running RMS of A sin(theta k + phi) over n samples has mean square
    A^2/2 (1 - sin(n theta) cos(...) / (n sin theta)): its maximum over the window position is
    A^2/2 (1 + |sin n theta| / (n |sin theta|)), exactly, for the sampled sine."""
    fs, a = 200.0, 0.6
    x = _sine(a, f, fs, 30.0)
    n, theta = int(fs * c.ISO2631_RUNNING_S), 2 * np.pi * f / fs
    amplitude = a * c.weighting_magnitude(f, name)
    exact = amplitude / np.sqrt(2) * np.sqrt(1 + abs(np.sin(n * theta)) / (n * np.sin(theta)))
    # FIR design error 1.2e-4 (measured 5e-5 at most over 0.5-25 Hz); the transient left after
    # the settling time is 1e-3 of a start-up excess that is itself at most 6 %: 2e-4
    assert c.mtvv(x, fs, name) == pytest.approx(exact, rel=2e-4)
    assert c.settling_time_s(name) == pytest.approx(np.log(1e3) / (np.pi * 0.4 * np.sqrt(2)))
    assert c.mtvv(x, fs, name, settle_s=0.0) >= c.mtvv(x, fs, name)


def test_mtvv_with_the_start_is_measurably_high():
    """What the issue measured: including the filters' start-up transient, MTVV is up to 6 %
    high (6.3 % here, a 1 Hz sine through Wb)."""
    fs, f = 200.0, 1.0
    x = _sine(1.0, f, fs, 30.0)
    exact = c.weighting_magnitude(f, "Wb") / np.sqrt(2)  # whole cycles in 1 s
    assert c.mtvv(x, fs, "Wb", settle_s=0.0) > 1.05 * exact
    assert c.mtvv(x, fs, "Wb") == pytest.approx(exact, rel=2e-4)
    assert np.isnan(c.mtvv(x[:int(4 * fs)], fs, "Wb"))  # no 1 s window after 3.9 s


def test_running_rms_is_linear_integration():
    fs = 10.0
    a = np.zeros(50)
    a[20] = 1.0
    r = c.running_rms(a, fs, tau_s=1.0)
    # one unit sample inside the last 10 samples: sqrt(1/10)
    np.testing.assert_allclose(r[20:30], np.sqrt(0.1))
    np.testing.assert_allclose(r[:20], 0.0)
    np.testing.assert_allclose(r[30:], 0.0, atol=1e-12)


def test_en12299_on_three_axis_sines_by_hand():
    """N_MV = 6 sqrt(sum a_P95^2); for steady sines every 5 s RMS is a|W|/sqrt 2, with EN 12299's
    own weightings (Wd for x and y, Wb for z)."""
    fs, duration = 100.0, 300.0
    ax, ay, az = _sine(0.3, 1.0, fs, duration), _sine(0.2, 2.0, fs, duration), \
        _sine(0.5, 6.0, fs, duration)
    result = c.en12299_comfort(fs, ax, ay, az)
    # the weightings from Table A.1 written out (independent of the module):
    # |Wd(1 Hz)| = 1.0110 (ISO 8041-1 Table B.3 prints 1.011), |Wd(2 Hz)| = 0.8902,
    # |Wb(6 Hz)| = 1.0203 with EN 12299's Wb (ISO 8041's gives 1.0546)
    w = {"x": abs(_en12299_table_a1(1.0, 0.4, 100, 2, 2, 0.63)),
         "y": abs(_en12299_table_a1(2.0, 0.4, 100, 2, 2, 0.63)),
         "z": abs(_en12299_table_a1(6.0, 0.4, 100, 16, 16, 0.63, 2.5, 0.8, 4.0, 0.8, k=0.4))}
    np.testing.assert_allclose([w["x"], w["y"], w["z"]], [1.0110, 0.8902, 1.0203], atol=1e-4)
    a_p95 = {"x": 0.3 * w["x"] / np.sqrt(2), "y": 0.2 * w["y"] / np.sqrt(2),
             "z": 0.5 * w["z"] / np.sqrt(2)}
    # 6 sqrt(0.045996 + 0.015851 + 0.130131) = 6 x 0.438153 = 2.6289
    hand = 6.0 * np.sqrt(sum(v ** 2 for v in a_p95.values()))
    assert hand == pytest.approx(2.6289, abs=1e-4)
    # only the first 5 s block holds the start transient, and P95 of 60 values interpolates
    # between the 57th and 58th: steady values, equal to the hand value to the 1e-4 design error
    assert result["n_mv"] == pytest.approx(hand, rel=1e-3)
    assert result["n_mv_partial"] is False
    assert result["n_mv_rating"] == "medium"
    for axis in "xyz":
        assert result["a_p95_m_s2"][axis] == pytest.approx(a_p95[axis], rel=1e-3)
        # Cc of a steady sine over 5 s (whole cycles): a|W|/sqrt 2
        assert result["cc_max_m_s2"][axis] == pytest.approx(a_p95[axis], rel=1e-3)
    assert result["weightings"] == {"x": "Wd (EN 12299:2009 Table A.1)",
                                    "y": "Wd (EN 12299:2009 Table A.1)",
                                    "z": "Wb (EN 12299:2009 Table A.1)"}
    five = {k: c.five_second_rms(s, fs, k) for k, s in (("x", ax), ("y", ay), ("z", az))}
    assert five["z"].size == 60
    n_z, partial_z = c.mean_comfort(a_z_5s=five["z"])
    assert partial_z is True and n_z < result["n_mv"]
    assert c.mean_comfort_periods(five["x"], five["y"], five["z"]) == [
        pytest.approx(result["n_mv"], rel=1e-12)]


def test_n_mv_takes_the_95th_percentile_of_5s_values_that_change():
    """A sine whose amplitude steps up every 5 s: its 5 s RMS values differ, so the percentile
    counts (for a steady sine, the 5 s values are equal and every percentile is the same). 20
    values k a (k = 1..20): numpy's linear interpolation between order statistics puts P95 at
    0.95 x 19 = 18.05, i.e. 19.05 a (the 90th percentile would be 18.1 a, 5 % lower)."""
    values = 0.01 * np.arange(1.0, 21.0)
    n_mv, partial = c.mean_comfort(a_z_5s=values)
    assert n_mv == pytest.approx(6 * 0.1905, rel=1e-12) and partial is True
    n_mv, partial = c.mean_comfort(values, values[::-1], 2 * values)
    assert n_mv == pytest.approx(6 * 0.1905 * np.sqrt(6), rel=1e-12) and partial is False
    # the same through the signal: 6 Hz, 0.05 k m/s^2 in the k-th 5 s block, phase continuous
    fs, f = 100.0, 6.0
    t = np.arange(int(100 * fs)) / fs
    z = 0.05 * (1 + np.floor(t / 5.0)) * np.sin(2 * np.pi * f * t)
    w = abs(_en12299_table_a1(f, 0.4, 100, 16, 16, 0.63, 2.5, 0.8, 4.0, 0.8, k=0.4))
    a_p95 = 19.05 * 0.05 * w / np.sqrt(2)
    result = c.en12299_comfort(fs, z_m_s2=z)
    # each step rings the weighting filter for a fraction of its block: 1e-2 (measured 3e-4),
    # a fifth of what the 90th percentile would change
    assert result["a_p95_m_s2"]["z"] == pytest.approx(a_p95, rel=1e-2)
    assert result["n_mv"] == pytest.approx(6 * a_p95, rel=1e-2)
    acc = c.ComfortAccumulator(fs, "vertical", 1)
    acc.feed(z[None, :])
    en = acc.result()[0]["en12299"]
    assert en["a_p95_m_s2"] == pytest.approx(a_p95, rel=1e-2)
    assert en["n_mv"] == pytest.approx(6 * a_p95, rel=1e-2)


def test_comfort_scales_follow_en_12299():
    """EN 12299 6.7: N_MV < 1 very comfortable, 1 <= N_MV < 2 comfortable, 2 <= N_MV < 4 medium,
    4 <= N_MV < 5 uncomfortable, N_MV >= 5 very uncomfortable; Cc < 0.20 very comfortable,
    0.20 <= Cc < 0.30 comfortable, 0.30 <= Cc < 0.40 medium, Cc >= 0.40 less comfortable."""
    n_mv = {0.99: "very comfortable", 1.0: "comfortable", 1.99: "comfortable", 2.0: "medium",
            3.99: "medium", 4.0: "uncomfortable", 4.99: "uncomfortable",
            5.0: "very uncomfortable", 12.0: "very uncomfortable"}
    for value, words in n_mv.items():
        assert c.scale_words(value, c.N_MV_SCALE) == words, value
    cc = {0.19: "very comfortable", 0.2: "comfortable", 0.29: "comfortable", 0.3: "medium",
          0.39: "medium", 0.4: "less comfortable", 1.5: "less comfortable"}
    for value, words in cc.items():
        assert c.scale_words(value, c.CC_SCALE) == words, value
    assert c.scale_words(float("nan"), c.CC_SCALE) == "undefined"


def assert_equals_array_functions(result, x, fs, iso_names, axis):
    """``result`` (one signal's {"iso2631": ..., "en12299": ...}, streamed) against the
    whole-array functions on its samples ``x``: the ISO 2631-1 quantities of each of
    ``iso_names`` and the EN 12299 ones of vehicle axis ``axis``."""
    for name in iso_names:
        aw = c.weight(x, fs, name)
        iso = result["iso2631"][name]
        # same arithmetic in a different order (FFT sizes, cumulative sums): 1e-9
        assert iso["rms_m_s2"] == pytest.approx(np.sqrt(np.mean(aw**2)), rel=1e-9)
        assert iso["mtvv_m_s2"] == pytest.approx(c.settled_maximum(
            c.running_rms(aw, fs), fs, 1.0, c.settling_time_s(name)), rel=1e-9)
        assert iso["mtvv_m_s2"] == pytest.approx(c.mtvv(x, fs, name), rel=1e-9)
        assert iso["vdv_m_s1_75"] == pytest.approx((np.sum(aw**4) / fs) ** 0.25, rel=1e-9)
    en = result["en12299"]
    assert en["weighting"] == c.get_weighting(c.en12299_weighting(axis)).label
    assert en["cc_max_m_s2"] == pytest.approx(c.settled_maximum(
        c.continuous_comfort(x, fs, axis), fs, 5.0, en["cc_settling_s"]), rel=1e-9)
    assert en["cc_max_m_s2"] == pytest.approx(
        c.en12299_comfort(fs, **{f"{axis}_m_s2": x})["cc_max_m_s2"][axis], rel=1e-9)
    n_mv, _ = c.mean_comfort(*[c.five_second_rms(x, fs, axis) if a == axis else None
                               for a in "xyz"])
    assert en["n_mv"] == pytest.approx(n_mv, rel=1e-9)
    assert en["n_mv_partial"] is True
    assert len(en["n_mv_5min"]) == x.size // int(300 * fs)


def test_streaming_accumulator_equals_array_functions(rng):
    fs = 100.0
    x = rng.standard_normal((2, 40_000)) * [[0.1], [0.3]]
    acc = c.ComfortAccumulator(fs, "vertical", 2)
    for piece in np.array_split(x, [3, 100, 7000, 20_000], axis=1):
        acc.feed(piece)
    result = acc.result()
    assert result[0]["en12299"]["weighting"] == "Wb (EN 12299:2009 Table A.1)"
    for i in range(2):
        assert_equals_array_functions(result[i], x[i], fs, ("Wb", "Wk"), "z")


class _Series:
    """A listener of an IndexStream that keeps the running RMS series it is given."""

    def begin(self, fs_hz, t0_ns, names, weightings, record_len, records_per_value):
        self.rows = weightings
        self.parts = {w: [] for w in weightings}

    def feed(self, samples):
        pass

    def series(self, values):
        for w, v in values.items():
            self.parts[w].append(v)

    def gap(self, t0_ns):
        pass

    def wz(self, values):
        pass


@pytest.mark.parametrize("channels", [False, True], ids=["report", "with-channels"])
def test_the_report_and_the_channels_equal_the_array_functions(rng, channels):
    """The report of an IndexStream (what `railride wz` and a run's record give: the stream
    weights each signal once and its accumulators share the weighted samples and running sums
    with the channels) against the whole-array ISO 2631-1 / EN 12299 functions, for x, y and z
    signals of one topic fed in ragged blocks, batched (no listener) or block by block; and the
    channels' series, ISO 2631-1 running RMS and EN 12299 Cc(t), against running_rms of the
    weighted signal and continuous_comfort."""
    from railride.comfort.analysis import IndexStream

    fs = 100.0
    x = rng.standard_normal((3, 31_000)) * [[0.1], [0.2], [0.3]]
    fields = ["ax", "ay", "az"]
    listener = _Series() if channels else None
    stream = IndexStream(axes=dict(zip(fields, "xyz")), listener=listener)
    t_ns = np.arange(x.shape[1]) * 10_000_000
    cuts = [0, 3, 700, 7000, 7001, 20_000, x.shape[1]]
    for a, b in zip(cuts[:-1], cuts[1:]):
        stream.feed(fields, t_ns[a:b], x[:, a:b])
    signals = stream.analysis("t.", "t", x.shape[1]).signals
    for i, axis in enumerate("xyz"):
        iso = ("Wb", "Wk") if axis == "z" else ("Wd",)
        assert set(signals[i]["iso2631"]) == set(iso)
        assert_equals_array_functions(signals[i], x[i], fs, iso, axis)
    if listener is None:
        return
    for w, rows in listener.rows.items():
        series = np.concatenate(listener.parts[w], axis=-1)
        for j, i in enumerate(rows):
            if w.startswith("EN12299:"):
                expected = c.continuous_comfort(x[i], fs, "xyz"[i])
            else:
                expected = c.running_rms(c.weight(x[i], fs, w), fs)
            # the same sums in another order (block FFTs, cumulative sums per block): 1e-9 of
            # the series' scale
            np.testing.assert_allclose(series[j], expected, rtol=0,
                                       atol=1e-9 * expected.max())


def test_unknown_weighting_is_a_user_error():
    with pytest.raises(UserError, match="weighting must be one of"):
        c.weighting_magnitude(1.0, "Wz")
