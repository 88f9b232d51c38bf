"""Time domain against frequency domain: short FMU runs through MCAP and the post-processor."""

import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from matplotlib import image

from railride.studies import reference
from railride.studies import validate
from railride.cli import main
from railride.comfort.ride_index import INDICES, METHODS
from railride_model.parameters import VehicleParameters
from railride_model.track import TRACK_QUALITY_A
from railride_model.vehicle import VehicleModel

#: 60 s runs at 250 Hz: 12 records of 5 s, about a second of wall time each
SETTINGS = validate.RunSettings(duration_s=60.0, warm_up_s=10.0, sample_rate_hz=250.0,
                                record_s=5.0)
#: allowance for the bias of the time-domain estimate, on top of its statistical spread. The
#: Hann smoothing of 5 s records changes the weighted energy integral by less than 0.06 % at
#: 80-250 km/h (the window's kernel applied to eq. 46); the exact step with a cubic Hermite track
#: input errs by 5e-5 at 30 Hz and 500 Hz, 1e-3 at 250 Hz; Wz = E^0.15 biases E[Wz] by
#: -0.064 relvar(E), below 0.05 % for 60 s. 0.5 % covers these with margin.
ALLOWANCE = 0.005


@pytest.fixture(scope="module")
def results(built_fmu, tmp_path_factory):
    cases = [validate.Case("good", 160.0, 1), validate.Case("poor", 250.0, 2),
             validate.Case("good", 200.0, 3, bending_frequency_hz=9.0)]
    return validate.run_validation(cases, SETTINGS, built_fmu, tmp_path_factory.mktemp("logs"))


def test_energy_wz_agrees_with_the_frequency_domain_within_four_sigma(results):
    for r in results:
        for index in INDICES:
            tolerance = 4 * r.sd_records[index] + ALLOWANCE
            # tight enough to catch the pi^0.15 = 1.19 of a wrong PSD reading, or a unit slip
            assert np.all(tolerance < math.pi ** 0.15 - 1)
            # the deviation from the two Wz, not validate's own (which then must agree with it)
            deviation = r.measured[index, "energy"] / r.expected[index, "energy"] - 1
            np.testing.assert_array_less(np.abs(deviation), tolerance)
            np.testing.assert_allclose(r.deviation(index, "energy"), deviation, rtol=1e-15,
                                       atol=0)


def test_the_table_gives_each_runs_two_wz_and_their_deviation(results):
    frame = validate.table(results)
    assert len(frame) == len(results) * len(INDICES) * len(METHODS) * len(validate.POINTS)
    for row in frame.itertuples():
        r = next(x for x in results if (x.case.seed, x.case.speed_kmh) == (row.seed, row.speed_kmh))
        p = validate.POINTS.index(row.point)
        measured = r.measured[row.index, row.method][p]
        expected = r.expected[row.index, row.method][p]
        assert (row.wz_time_domain, row.wz_frequency_domain) == (measured, expected)
        # a run's measured and expected Wz differ (the spread of a 60 s estimate, 1e-3 or more)
        assert row.deviation == pytest.approx(measured / expected - 1, rel=1e-12)
        assert row.deviation != 0


def test_sd_of_the_recorded_estimate_is_the_ideal_one_times_the_taper_penalty(results):
    for r in results:
        for index in INDICES:
            ratio = r.sd_records[index] / r.sd_ideal[index]
            # between no penalty and the Hann window's full sqrt(35/18) for a white spectrum
            assert np.all((ratio > 1.0) & (ratio < math.sqrt(35 / 18)))


def test_start_up_transient_dies_out_within_the_warm_up(results):
    for r in results:
        tr = r.transient
        assert np.all(tr.settle_s < SETTINGS.warm_up_s)
        # the slowest carbody mode decays as exp(-zeta omega t), 4e-8 after 25 s; a simulator
        # meeting another track or doing other arithmetic would stay at order 1
        assert tr.residual < 1e-6
        for index in INDICES:
            # a 7 s transient inside 60 s changes Wz well within the statistical spread
            assert np.all(np.abs(tr.wz_change[index]) < r.sd_records[index])


def test_each_run_has_its_own_track_realisation(results):
    assert [r.case.seed for r in results] == [1, 2, 3]
    assert [r.values["track.seed"] for r in results] == [1, 2, 3]
    assert results[1].track_a == TRACK_QUALITY_A["poor"]


def test_the_flexible_run_is_the_flexible_fmu(results):
    flexible = results[2]
    assert flexible.values["carbody.bending_frequency"] == 9.0
    assert [r.values["carbody.bending_frequency"] for r in results[:2]] == [0.0, 0.0]
    # its expectation is the flexible model's, which differs from the rigid one at the centre
    rigid = reference.wz([reference.damping_cases(None, None)[0].model], [200 / 3.6], ["centre"],
                         TRACK_QUALITY_A["good"], "comfort")[0, 0, 0]
    assert flexible.expected["comfort", "energy"][0] / rigid - 1 > 0.02


def test_cases_take_seed_plus_run_number():
    cases = validate.cases_from(["good", "poor"], [80.0, 160.0], 7, [8.0, 12.0], [250.0])
    assert [(c.track, c.speed_kmh, c.seed, c.bending_frequency_hz) for c in cases] == [
        ("good", 80.0, 7, 0.0), ("good", 160.0, 8, 0.0), ("poor", 80.0, 9, 0.0),
        ("poor", 160.0, 10, 0.0), ("good", 250.0, 11, 8.0), ("good", 250.0, 12, 12.0)]


def test_command_writes_table_plots_and_summary(built_fmu, tmp_path):
    code = main(["validate", "--speeds", "120", "--tracks", "good", "--duration-s", "10",
                 "--warm-up-s", "5", "--sample-rate-hz", "200", "--fmu", str(built_fmu),
                 "--bending-frequency-hz", "10", "--bending-speeds", "120",
                 "--out", str(tmp_path)])
    assert code == 0
    frame = pd.read_csv(tmp_path / "validation.csv")
    assert len(frame) == 2 * 3 * len(INDICES) * len(METHODS)   # runs x points x indices x methods
    energy = frame[(frame["method"] == "energy") & (frame["index"] == "comfort")]
    rigid = reference.damping_cases(None, None)[0].model
    flexible = VehicleModel(VehicleParameters(carbody_bending_frequency=10.0))
    expected = reference.wz([rigid, flexible], [120 / 3.6], reference.POINT_NAMES,
                            TRACK_QUALITY_A["good"], "comfort")[:, 0]
    # the CSV keeps 6 significant digits
    for f_v, wz in zip((0.0, 10.0), expected):
        np.testing.assert_allclose(
            energy[energy["bending_frequency_hz"] == f_v]["wz_frequency_domain"], wz, rtol=1e-5)
    for name in ("validation_wz.png", "validation_deviation.png", "validation_transient.png"):
        assert (tmp_path / name).stat().st_size > 0
    summary = (tmp_path / "validation.md").read_text()
    assert "of 12 energy-method values agree within 3 %" in summary
    assert "Flexible carbody (f_v 10 Hz): " in summary
    assert not (tmp_path / "logs").exists()


def test_command_refuses_a_run_shorter_than_one_record(capsys):
    assert main(["validate", "--duration-s", "2"]) == 2
    assert ("--duration-s must hold at least one record of 5 s [s]; got 2.0"
            in capsys.readouterr().err)


def test_the_transient_figure_does_not_draw_the_arithmetics_rounding(results, tmp_path):
    """Two renders of the figure are the same bytes, and a render of differences moved by a few
    units of rounding (4e-16 of the RMS: what another BLAS kernel, summation order or machine
    gives the two simulations) the same picture: the figure shows the transient, not the last
    bits of its zero crossings (drawn sample by sample, those dips moved whole lines)."""
    first = validate.write_transient_plot(results, tmp_path / "a.png").read_bytes()
    assert validate.write_transient_plot(results, tmp_path / "b.png").read_bytes() == first
    rng = np.random.default_rng(0)

    def rounded(tr):
        noise = rng.standard_normal(tr.difference_m_s2.shape) * 4e-16 * tr.rms_m_s2[:, None]
        return replace(tr, difference_m_s2=tr.difference_m_s2 + noise)

    moved = [replace(r, transient=rounded(r.transient)) for r in results]
    a = image.imread(tmp_path / "a.png")
    c = image.imread(validate.write_transient_plot(moved, tmp_path / "c.png"))
    # a peak moved by 4e-16 of the RMS moves its point by some 1e-6 of a pixel, which can still
    # tip the antialiasing of a pixel it crosses by one level (1/255; 6 of 588 000 pixels here);
    # a drawn dip of rounding would change whole columns of pixels by many levels
    differ = np.abs(a - c).max(axis=-1)
    assert differ.max() <= 1.5 / 255
    assert np.count_nonzero(differ) <= 1e-4 * differ.size
