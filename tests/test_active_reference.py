"""The closed-loop frequency-domain reference of the skyhook-controlled vehicle: gain 0 is the
passive vehicle exactly, and the feedback algebra of axle_receptance against an independent
state-space closure of the loop."""

import numpy as np
import pytest

from railride.studies import reference
from railride_model.parameters import VehicleParameters
from railride_model.skyhook import SkyhookParameters
from railride_model.vehicle import N_AXLES, VehicleModel, axle_receptance

F = np.array([0.3, 1.0, 1.2, 3.7, 7.0, 9.4, 15.0])


def skyhook_model(params, gain, tau=0.0, step=0.0):
    sky = SkyhookParameters(gain=gain, time_constant=tau)
    return VehicleModel(params, lambda f: sky.force_per_velocity(f, step))


def test_gain_zero_is_the_passive_vehicle_exactly(params):
    passive, active = VehicleModel(params), skyhook_model(params, 0.0, 0.02, 0.002)
    assert np.array_equal(axle_receptance([active], F), axle_receptance([passive], F))
    speeds, points = [160 / 3.6, 250 / 3.6], ["centre", "front", "rear"]
    assert np.array_equal(reference.wz([active], speeds, points, 4.032e-7, "quality"),
                          reference.wz([passive], speeds, points, 4.032e-7, "quality"))


@pytest.mark.parametrize("vehicle", [
    {}, {"carbody_bending_frequency": 8.0, "secondary_damper_series_stiffness": 5e6}])
@pytest.mark.parametrize("tau", [0.0, 0.03])
def test_feedback_matches_the_state_space_with_the_loop_closed(vehicle, tau):
    # the loop closed in the first-order form instead: the actuator force of each bogie is a
    # state, tau F' = -F - C v (tau = 0: F = -C v substituted), v = P q' the pivots' velocity;
    # the receptance then is the q part of (i omega - A_cl)^-1 (B_eta + i omega B_eta')
    params = VehicleParameters(**vehicle)
    gain = 6.0e4
    model = VehicleModel(params)
    ss = model.state_space()
    n, ns = model.n_dof, model.n_states
    pv = np.zeros((2, ns))
    pv[:, n:2 * n] = [model.carbody_point_row(model.point_front),
                      model.carbody_point_row(model.point_rear)]
    b_track, b_force = ss.B[:, :2 * N_AXLES], ss.B[:, 2 * N_AXLES:]
    if tau == 0:
        a_cl, b_cl = ss.A - gain * b_force @ pv, b_track
    else:
        a_cl = np.block([[ss.A, b_force], [-gain / tau * pv, -np.eye(2) / tau]])
        b_cl = np.vstack([b_track, np.zeros((2, 2 * N_AXLES))])
    expected = []
    for f in F:
        iw = 2j * np.pi * f
        x = np.linalg.solve(iw * np.eye(len(a_cl)) - a_cl,
                            b_cl[:, :N_AXLES] + iw * b_cl[:, N_AXLES:])
        expected.append(x[:n])
    got = axle_receptance([skyhook_model(params, gain, tau)], F)[0]
    # two solves of the same well-conditioned system: rounding only
    np.testing.assert_allclose(got, np.array(expected), rtol=1e-9,
                               atol=1e-9 * np.abs(expected).max())


def test_skyhook_lowers_the_carbody_response_above_the_bogies_more_than_at_the_centre(params):
    # the classic result the active study builds on: at the carbody's resonances the skyhook
    # force damps the absolute motion; above the bogies (bounce and pitch) Wz falls markedly,
    # at the centre (bounce only) less
    passive, active = VehicleModel(params), skyhook_model(params, 4.0e4, 0.0, 0.002)
    wz = reference.wz([passive, active], [160 / 3.6], ["centre", "front", "rear"], 4.032e-7,
                      "comfort")[:, 0]
    drop = 1 - wz[1] / wz[0]
    assert (drop > 0).all()
    assert drop[1] > drop[0] and drop[2] > drop[0]


def test_reference_command_gives_the_closed_loop_and_gain_zero_is_passive(capsys):
    import json

    from railride.cli import main

    assert main(["reference", "--speed-kmh", "160", "--json"]) == 0
    passive = json.loads(capsys.readouterr().out)["results"]
    assert main(["reference", "--speed-kmh", "160", "--skyhook-gain-ns-m", "0", "40000",
                 "--json"]) == 0
    active = json.loads(capsys.readouterr().out)["results"]
    by_gain = {g: [r for r in active if r["skyhook_gain_ns_m"] == g] for g in (0, 40000)}
    # batched with another vehicle the solves round differently in the last bits
    assert [r["wz"] for r in by_gain[0]] == pytest.approx([r["wz"] for r in passive], rel=1e-13)
    expected = reference.wz([skyhook_model(VehicleParameters(), 4.0e4, 0.0, 0.002)],
                            [160 / 3.6], ["centre", "front", "rear"], 4.032e-7, "quality")
    assert [r["wz"] for r in by_gain[40000] if r["index"] == "quality"] == \
        pytest.approx(expected.ravel().tolist(), rel=1e-12)


def test_reference_refuses_a_lag_without_a_gain(capsys):
    from railride.cli import main

    assert main(["reference", "--actuator-time-constant-s", "0.01"]) == 2
    assert capsys.readouterr().err.strip() == (
        "railride reference: error: --actuator-time-constant-s needs --skyhook-gain-ns-m")
