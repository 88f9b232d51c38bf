"""The paper study: minimum finding, agreement with the reference, and the physics it reports."""

import dataclasses
import math

import numpy as np
import pytest

from railride.studies import paper
from railride.studies import reference
from railride.cli import build_parser
from railride_model.track import TRACK_QUALITY_A

A = TRACK_QUALITY_A["good"]


@pytest.fixture(scope="module")
def small_grid():
    # the speeds bracket the n = 0 bounce notch (161 km/h) and the rear cancellation (~118 km/h)
    return paper.StudyGrid(speeds_kmh=np.arange(100.0, 200.5, 1.0),
                           map_speeds_kmh=np.array([100.0, 160.0, 200.0]),
                           curve_speeds_kmh=(100.0, 160.0, 200.0), n_abscissae=5)


@pytest.fixture(scope="module")
def study(small_grid):
    return paper.compute_study(A, small_grid)


@pytest.fixture(scope="module")
def filtering(study):
    return paper.geometric_filtering(study.model, (20.0, 300.0))


def test_grid_minimum_recovers_a_parabola_exactly():
    zetas = np.round(np.arange(0.03, 0.425, 0.01), 3)
    centres = np.array([0.2137, 0.0712, 0.3994])
    y = 1.0 + (zetas[:, None] - centres) ** 2 * np.array([1.0, 3.0, 0.5])
    x_min, y_min, at_end = paper.grid_minimum(zetas, y)
    # three samples determine a parabola: only rounding remains
    np.testing.assert_allclose(x_min, centres, atol=1e-12)
    np.testing.assert_allclose(y_min, 1.0, atol=1e-12)
    assert not at_end.any()


def test_a_minimum_at_or_beyond_a_limit_is_reported_as_beyond_it():
    zetas = np.round(np.arange(0.03, 0.425, 0.01), 3)
    falling, rising = 2.0 - zetas, 1.0 + zetas
    best = paper.optimum(zetas, np.stack([falling, rising], axis=1))
    assert list(best.labels) == ["> 0.4", "< 0.05"]
    # beyond a limit the table gives Wz at that limit
    np.testing.assert_allclose(best.wz, [2.0 - 0.4, 1.0 + 0.05], rtol=1e-12)
    assert paper.optimum_label(0.4) == "> 0.4"        # at the limit counts, as in the paper
    assert paper.optimum_label(0.2341) == "0.234"


def test_local_minima_of_a_cosine():
    x = np.arange(0.0, 10.0, 0.01)
    v, w = paper.local_minima(x, np.cos(x))
    # the parabola through three samples errs by O(h^3 y'''/y'') ~ 1e-6 at h = 0.01
    np.testing.assert_allclose(v, [math.pi, 3 * math.pi], atol=1e-5)
    np.testing.assert_allclose(w, -1.0, atol=1e-8)


def test_grid_minimum_refuses_a_non_uniform_grid():
    with pytest.raises(ValueError, match="uniform"):
        paper.grid_minimum(np.array([0.0, 0.1, 0.3]), np.array([1.0, 0.0, 1.0]))


def test_normalisation_factor_is_pi_to_the_minus_degree():
    assert paper.normalisation_factor("one-sided") == 1.0
    assert paper.normalisation_factor("paper") == pytest.approx(math.pi ** -0.15, rel=1e-14)
    # paper-table5 raises the PSD itself to 0.3
    assert paper.normalisation_factor("paper", "paper-table5") == pytest.approx(math.pi ** -0.3,
                                                                                rel=1e-14)


@pytest.mark.parametrize("method,normalisation", paper.READINGS)
def test_study_equals_the_reference_in_either_reading(study, small_grid, method, normalisation):
    """Spot values against railride.reference.wz, which evaluates each reading itself."""
    cases = reference.damping_cases([float(small_grid.zetas[7])], None)
    speeds = small_grid.map_speeds_kmh / 3.6
    for index in ("quality", "comfort"):
        expected = reference.wz([cases[0].model], speeds, paper.POINTS, A, index, method,
                                normalisation)[0]
        got = study.values("secondary", index, method, normalisation)[7]
        # same arithmetic, scaled by pi^-d for the eq. (47) reading: rounding only
        np.testing.assert_allclose(got, expected, rtol=1e-12)
        nominal = reference.wz([study.model], [160 / 3.6], paper.POINTS, A, index, method,
                               normalisation)[0, 0]
        s = list(small_grid.speeds_kmh).index(160.0)
        np.testing.assert_allclose(study.values("speed", index, method, normalisation)[s],
                                   nominal, rtol=1e-12)


def test_the_centre_minimum_sits_on_the_bounce_notch(study, small_grid, filtering):
    """The centre moves with the bounce only: H+ = 0 at the bounce frequency, V = 4 a_c f_b."""
    notch = dict(filtering.bounce_notches_kmh)[0]
    assert notch == pytest.approx(3.6 * 4 * study.model.params.a_c * filtering.f_bounce_hz)
    for index in ("quality", "comfort"):
        v, _ = paper.local_minima(small_grid.speeds_kmh, study.speed[index, "energy"][:, 0])
        # the track PSD falls with frequency, so the weighted resonance peak, and with it the
        # speed of the minimum, sits a fraction of the half-power width (zeta ~ 9 %) off f_b
        assert len(v) == 1 and v[0] == pytest.approx(notch, rel=0.05)


def test_the_rear_minimum_is_where_the_two_bogies_cancel(study, small_grid, filtering):
    (m, lo, hi), = [r for r in filtering.cancellation_kmh["rear"] if r[0] == 0]
    v_rear, _ = paper.local_minima(small_grid.speeds_kmh, study.speed["quality", "energy"][:, 2])
    v_front, _ = paper.local_minima(small_grid.speeds_kmh, study.speed["quality", "energy"][:, 1])
    assert len(v_rear) == 1 and lo <= v_rear[0] <= hi
    # above the front bogie the phase enters with the other sign: no minimum there
    assert not np.any((v_front > lo - 10) & (v_front < hi + 10))


def test_the_two_bogie_points_see_the_same_ratio_of_other_to_own(model):
    """Fore-aft symmetry of the vehicle: only the direction of travel tells front from rear."""
    f = np.linspace(0.8, 2.0, 50)
    t = reference.bogie_receptance([model], ["front", "rear"], f)[0]
    np.testing.assert_allclose(t[0, :, 1] / t[0, :, 0], t[1, :, 0] / t[1, :, 1], rtol=1e-10)


def test_secondary_optimum_drops_where_the_bounce_resonance_is_filtered(study, small_grid):
    best = paper.optimum(small_grid.zetas, study.secondary["quality", "energy"])
    s100, s160, s200 = (list(small_grid.map_speeds_kmh).index(v) for v in (100, 160, 200))
    # at 161 km/h H+ vanishes at the bounce frequency: damping has no resonance to fight
    assert best.zeta[s160, 0] < best.zeta[s200, 0] < paper.ZETA_LIMITS[1]
    assert best.labels[s100, 0] == "> 0.4"      # near the filter's maximum (|H+|/4 = 0.82)


def test_primary_damping_lowers_wz_a_little_and_monotonically(study, small_grid):
    wz = study.primary["quality", "energy"]
    assert np.all(np.diff(wz, axis=0) < 0)
    best = paper.optimum(small_grid.zetas, wz)
    reduction = 1 - best.wz_upper / best.wz_lower
    secondary = paper.optimum(small_grid.zetas, study.secondary["quality", "energy"])
    spread = np.abs(1 - secondary.wz_upper / secondary.wz_lower)
    # the paper's finding: the primary damping matters much less than the secondary
    assert np.all(reduction < 0.1) and reduction.max() < spread.max()


def test_write_paper_writes_every_figure_table_and_a_summary_from_the_numbers(tmp_path, small_grid,
                                                                            capsys, monkeypatch):
    """``railride paper`` itself (its command body, on the small grid), then its files."""
    from railride import cli

    written = {}

    def write_paper(out, track_a):
        written["study"], written["files"] = paper.write_paper(out, track_a, small_grid,
                                                               compare=False)
        return written["study"], written["files"]

    monkeypatch.setattr("railride.cli.paper.write_paper", write_paper)
    assert cli.main(["paper", "--out", str(tmp_path), "--track", "good"]) == 0
    out, err = capsys.readouterr()
    lines = out.splitlines()
    assert err == "" and lines[0].startswith("railride paper: good track (A = 4.032e-07 m.rad)")
    study, files = written["study"], written["files"]
    assert lines[1] == (f"wrote {len(files)} files to {tmp_path}: "
                        f"{sum(f.suffix == '.png' for f in files)} figures, "
                        f"{sum(f.suffix == '.csv' for f in files)} tables, summary.md")
    assert lines[2].startswith("no comparison.md")  # the small grid's study skips it
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f.name for f in files)
    names = {f.name for f in files}
    # the names the command checks before it starts are the figures it writes
    assert {name for name in names if name.endswith(".png")} == set(paper.figure_names())
    for index, fig_speed in (("quality", 5), ("comfort", 6)):
        for method, norm in paper.FIGURE_READINGS:
            suffix = f"{index}_{method}_{norm}.png"
            assert f"fig4_wz_along_carbody_{suffix}" in names
            assert f"fig{fig_speed}_wz_vs_speed_{suffix}" in names
    assert {f"fig{n}_wz_vs_zeta_secondary_quality_energy_one-sided.png" for n in (7,)} <= names
    assert "fig10_wz_vs_zeta_primary_comfort_paper_paper.png" in names
    assert "fig5_wz_vs_speed_quality_paper-table5_one-sided.png" in names
    assert not any("per-line" in name for name in names if name.endswith(".png"))
    assert all(f.stat().st_size > 0 for f in files)
    assert not (tmp_path / "comparison.md").exists()
    import pandas as pd

    table5 = pd.read_csv(tmp_path / "table5_optimal_zeta_secondary.csv")
    assert set(zip(table5["method"], table5["normalisation"])) == set(paper.READINGS)
    assert len(table5) == 2 * len(paper.READINGS) * len(small_grid.map_speeds_kmh) * 3
    # the optimum does not depend on the reading; its Wz scales by pi^-d
    for method in ("energy", "per-line", "paper"):
        one, other = (table5[(table5["normalisation"] == n) & (table5["method"] == method)]
                      .reset_index() for n in ("one-sided", "paper"))
        assert (one["zeta_secondary_optimal"] == other["zeta_secondary_optimal"]).all()
        np.testing.assert_allclose(other["wz_optimal"] / one["wz_optimal"], math.pi ** -0.15,
                                   rtol=1e-5)
    summary = (tmp_path / "summary.md").read_text()
    # nothing machine-dependent in the committed markdown: the wall time does not enter it
    filtering = paper.geometric_filtering(study.model, (20.0, 300.0))
    slow = dataclasses.replace(study, elapsed_s=study.elapsed_s + 1000.0)
    assert paper.summary_text(slow, filtering, files) == paper.summary_text(study, filtering, files)
    # nothing that depends on the machine: the committed summary changes only with the numbers
    assert " took " not in summary and "wall" not in summary
    quality = study.speed["quality", "energy"]
    assert f"ride quality {quality[-1, 0]:.2f} at the centre" in summary
    v, _ = paper.local_minima(small_grid.speeds_kmh, quality[:, 0])
    assert f"| quality | centre | {v[0]:.1f} |" in summary


def test_paper_is_a_subcommand():
    args = build_parser().parse_args(["paper", "--out", "x", "--track", "poor"])
    assert args.command == "paper" and args.track == "poor"
