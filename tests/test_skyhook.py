"""The Skyhook FMU alone against the closed-form response of its actuator, and its
frequency-domain transfer function against its own time-domain steps."""

import math

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from railride_model.parameters import ParameterError
from railride_model.skyhook import SkyhookController, SkyhookParameters

H = 0.002


@pytest.fixture
def controller(skyhook_fmu, tmp_path):
    md = read_model_description(str(skyhook_fmu))
    refs = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(skyhook_fmu), str(tmp_path / "x")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="skyhook")
    fmu.instantiate()

    def run(parameters, velocities):
        """Forces after each step with velocities[k] held over step k: (steps + 1, 2) [N]."""
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        for name, value in parameters.items():
            fmu.setReal([refs[name]], [value])
        fmu.exitInitializationMode()
        out_refs = [refs["actuator.force_front"], refs["actuator.force_rear"]]
        forces = [fmu.getReal(out_refs)]
        for k, v in enumerate(velocities):
            fmu.setReal([refs["carbody.vel_front"], refs["carbody.vel_rear"]], list(v))
            fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
            forces.append(fmu.getReal(out_refs))
        fmu.reset()
        return np.array(forces)

    yield run
    fmu.freeInstance()


def test_ideal_actuator_applies_minus_gain_times_the_velocity_held_over_the_step(controller):
    rng = np.random.default_rng(3)
    v = rng.standard_normal((50, 2)) * 0.05
    forces = controller({"skyhook.gain": 4.0e4}, v)
    assert forces[0].tolist() == [0.0, 0.0]  # the actuator starts at rest
    # F_{k+1} = -C v_k: the product is one rounding, so equal to the last bit
    assert np.array_equal(forces[1:], -4.0e4 * v)


def test_lag_follows_the_continuous_first_order_response_to_held_steps(controller):
    # the demand -C v is a step of +400 N (front) and -200 N (rear) from t = 0, reversed at
    # t = 40 h; the lag tau F' + F = D then has the closed form below at every t_k
    c, tau, n1, n2 = 2.0e4, 0.013, 40, 60
    v = np.array([[-0.02, 0.01]] * n1 + [[0.02, -0.01]] * n2)
    forces = controller({"skyhook.gain": c, "actuator.time_constant": tau}, v)
    t = H * np.arange(n1 + n2 + 1)
    d1, d2 = -c * v[0], -c * v[-1]
    f1 = d1 * (1 - math.exp(-n1 * H / tau))
    expected = np.where((t <= n1 * H + 1e-12)[:, None],
                        d1 * (1 - np.exp(-t / tau))[:, None],
                        d2 + (f1 - d2) * np.exp(-(t - n1 * H) / tau)[:, None])
    # the recursion accumulates a few roundings per step: 1e-12 of the 400 N step
    np.testing.assert_allclose(forces, expected, rtol=0, atol=400 * 1e-12)


def test_saturation_limits_the_demand_before_the_lag(controller):
    # demand -C v = 5000 N front, -50 N rear; a limit of 1000 N cuts the front only, and the
    # lag then approaches the limit from below, never passing it
    c, tau, limit = 1.0e5, 0.01, 1000.0
    v = np.array([[-0.05, 0.0005]] * 100)
    forces = controller({"skyhook.gain": c, "actuator.time_constant": tau,
                         "actuator.force_limit": limit}, v)
    t = H * np.arange(101)
    np.testing.assert_allclose(forces[:, 0], limit * (1 - np.exp(-t / tau)), rtol=0, atol=1e-9)
    np.testing.assert_allclose(forces[:, 1], -50.0 * (1 - np.exp(-t / tau)), rtol=0, atol=1e-12)
    assert forces[:, 0].max() <= limit
    # without the lag the limited demand is applied at once
    ideal = controller({"skyhook.gain": c, "actuator.force_limit": limit}, v[:3])
    assert ideal[1:].tolist() == [[limit, -50.0]] * 3


def test_a_bad_parameter_is_refused_with_its_name_and_unit():
    with pytest.raises(ParameterError, match=r"actuator.time_constant must be non-negative "
                                             r"and finite \[s\]; got -1.0"):
        SkyhookParameters(time_constant=-1.0)


@pytest.mark.parametrize("tau", [0.0, 0.02])
def test_transfer_function_is_that_of_the_discrete_steps(tau):
    # the controller stepped on a sampled cosine v_k = cos(omega t_k); the force held over step
    # k + 1 (the coupling's delay) is F_{k+1}; its fundamental, fitted over whole periods after
    # the lag's transient, is the discrete part of force_per_velocity (the hold's h/2 delay and
    # sinc are the vehicle's own zero-order hold of its input, not a sample of the controller)
    params = SkyhookParameters(gain=3.0e4, time_constant=tau)
    f, n = 5.0, 5000
    ctrl = SkyhookController(params)
    ctrl.initialise()
    t = H * np.arange(n)
    v = np.cos(2 * np.pi * f * t)
    force = np.array([ctrl.step([vk, vk], H)[0] for vk in v])  # force[k] = F_{k+1}
    # F held over step k+1 starts at t_{k+1}: fit F_{k+1} against exp(i omega t_{k+1})
    keep = slice(n // 2, n)
    basis = np.exp(2j * np.pi * f * (t[keep] + H))
    amplitude = 2 * np.mean(force[keep] * basis.conj())
    w = 2 * np.pi * f
    hold = (1 - np.exp(-1j * w * H)) / (1j * w * H)
    expected = params.force_per_velocity(f, H) / hold
    # whole periods (2500 steps = 25 periods at 5 Hz): the fit is exact to rounding
    assert abs(amplitude - expected) < 1e-9 * abs(expected)
    # against the continuous -C / (1 + i omega tau): the ideal actuator lags by the coupling's
    # step and the hold's half step, 1.5 omega h exactly; a lag slower than the step holds
    # half a step of it itself (its step-invariant form), so it lags by omega h to O((h/tau)^2)
    lag = -np.angle(params.force_per_velocity(f, H) / params.force_per_velocity(f, 0.0))
    if tau == 0:
        assert lag == pytest.approx(1.5 * w * H, rel=1e-9)
    else:
        assert lag == pytest.approx(w * H, rel=(H / tau) ** 2)
