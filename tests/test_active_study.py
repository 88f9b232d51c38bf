"""The active study's actuator statistics against an independent closure of the loop, and the
validate and study commands' active parts end to end on short runs."""

import numpy as np
import pytest

from railride.cli import main
from railride.studies import active, reference
from railride_model.parameters import VehicleParameters
from railride_model.track import temporal_psd
from railride_model.vehicle import N_AXLES, VehicleModel, geometric_phases


def test_actuator_force_and_power_match_the_state_space_closed_loop():
    # continuous ideal skyhook: the state-space loop of test_active_reference, driven by the
    # track through the geometric phases; F = -C P q', d' = g q' for each bogie
    params, gain, v = VehicleParameters(), 5.0e4, 160 / 3.6
    model = VehicleModel(params)
    ss = model.state_space()
    n = model.n_dof
    pv = np.zeros((2, model.n_states))
    pv[:, n:2 * n] = [model.carbody_point_row(model.point_front),
                      model.carbody_point_row(model.point_rear)]
    gv = np.zeros((2, model.n_states))
    gv[:, n:2 * n] = [model.elements[0].g_q, model.elements[1].g_q]
    a_cl = ss.A - gain * ss.B[:, 2 * N_AXLES:] @ pv
    f = np.linspace(0.01, 60.0, 6000)
    force, stroke = [], []
    for fk in f:
        iw = 2j * np.pi * fk
        phases = geometric_phases(model.axle_offsets, fk, v)
        b = (ss.B[:, :N_AXLES] + iw * ss.B[:, N_AXLES:2 * N_AXLES]) @ phases
        x = np.linalg.solve(iw * np.eye(len(a_cl)) - a_cl, b)
        force.append(-gain * pv @ x)
        stroke.append(gv @ x)
    force, stroke = np.array(force), np.array(stroke)
    g1 = temporal_psd(f, v, 4.032e-7)[:, None]
    expected_rms = np.sqrt(np.trapezoid(np.abs(force)**2 * g1, f, axis=0))
    expected_power = np.trapezoid((force.conj() * stroke).real * g1, f, axis=0)
    sky = reference.active_model(params, gain, 0.0, 0.0)
    stats = active.actuator_statistics([sky, model], [v], 4.032e-7, f_hz=f)
    # the same integrals of two independent closures of the loop: rounding only
    np.testing.assert_allclose(stats["force_rms_n"][0, 0], expected_rms, rtol=1e-9)
    np.testing.assert_allclose(stats["mean_power_w"][0, 0], expected_power, rtol=1e-9)
    # the passive vehicle has no actuator
    assert not stats["force_rms_n"][1].any() and not stats["mean_power_w"][1].any()


def test_validate_runs_the_active_cases_through_cosim(built_fmu, skyhook_fmu, tmp_path):
    out = tmp_path / "validation"
    assert main(["validate", "--out", str(out), "--speeds", "160", "--tracks", "good",
                 "--bending-frequency-hz", "none", "--duration-s", "10", "--warm-up-s", "2",
                 "--skyhook-gains", "40000", "--skyhook-speeds", "250", "--fmu", str(built_fmu),
                 "--skyhook-fmu", str(skyhook_fmu)]) == 0
    import pandas as pd

    frame = pd.read_csv(out / "validation_active.csv")
    assert set(frame["speed_kmh"]) == {250} and set(frame["skyhook_gain_ns_m"]) == {40000}
    assert set(frame["seed"]) == {2}  # after the one passive run's seed 1
    # a 10 s run: sigma_rec is 3-5 %; 5 sigma bounds a correct loop (a wrong one is off by more)
    assert (frame["deviation_in_sd_records"].abs() < 5).all()
    text = (out / "validation.md").read_text()
    assert "## Active suspension: skyhook control through railride cosim" in text
    assert (out / "validation_active.png").stat().st_size > 0


def test_validate_refuses_a_negative_gain(tmp_path, capsys):
    assert main(["validate", "--out", str(tmp_path / "v"), "--skyhook-gains", "-1"]) == 2
    assert "--skyhook-gains must be non-negative [N.s/m]" in capsys.readouterr().err


def test_study_active_writes_its_files_from_the_numbers(built_fmu, skyhook_fmu, tmp_path):
    out = tmp_path / "active"
    assert main(["study", "active", "--out", str(out), "--fmu", str(built_fmu),
                 "--skyhook-fmu", str(skyhook_fmu), "--saturation-duration-s", "5"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(active.output_names())
    import pandas as pd

    grid = pd.read_csv(out / "active_grid.csv")
    row = grid[(grid["skyhook_gain_ns_m"] == 0) & (grid["speed_kmh"] == 160)
               & (grid["point"] == "front")]
    passive = reference.wz([VehicleModel(VehicleParameters())], [160 / 3.6], ["front"],
                           4.032e-7, "comfort")[0, 0, 0]
    assert row["wz_comfort"].iloc[0] == pytest.approx(passive, rel=1e-5)  # 6 digits in the CSV
    assert (grid[grid["skyhook_gain_ns_m"] == 0]["force_rms_front_n"] == 0).all()
    saturation = pd.read_csv(out / "active_saturation.csv")
    # a tighter limit never raises the RMS force
    forces = saturation.groupby("actuator_force_limit_n", sort=False)["force_rms_front_n"].first()
    assert list(forces) == sorted(forces, reverse=True)
    text = (out / "summary.md").read_text()
    assert text.startswith("# Active secondary suspension: skyhook control")
    assert f"| 160 | passive | " in text


def test_validate_runs_active_cases_on_ore_track_only(tmp_path, capsys):
    assert main(["validate", "--out", str(tmp_path / "v"), "--track-spectrum", "fra",
                 "--skyhook-gains", "20000"]) == 2
    assert "--skyhook-gains: the active cases run on ORE B176 track" in capsys.readouterr().err
