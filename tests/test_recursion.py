"""BlockRecursion: a block of x_{k+1} = Phi x_k + u_k equals the step-by-step recursion."""

import numpy as np
import pytest

from railride_model.discretise import discretise
from railride_model.recursion import BlockRecursion


def step_by_step(phi, x0, forcing):
    x, out = np.asarray(x0, dtype=float), []
    for u in forcing:
        x = phi @ x + u
        out.append(x)
    return np.array(out)


@pytest.mark.parametrize("count", [1, 2, 3, 7, 63, 64, 65, 1000, 1024, 1025, 4097])
def test_block_equals_step_by_step_for_the_vehicle(model, rng, count):
    """Any block length, whole sub-blocks or not, start states one by one or nested (above
    1024 steps). The two differ by rounding only: the same sums in another order, the errors
    of Phi's powers damped by Phi's stability (measured below 1e-13 of each state's RMS);
    1e-12 leaves room, a wrong power or sub-block start would be off by order one."""
    phi = discretise(model.state_space(), 0.002).Phi
    forcing = np.cumsum(rng.standard_normal((count, 12)), axis=0) * 1e-4
    x0 = rng.standard_normal(12) * 1e-2
    expected = step_by_step(phi, x0, forcing)
    got = BlockRecursion(phi)(x0, forcing)
    assert got.shape == expected.shape
    rms = np.sqrt(np.mean(expected**2, axis=0))
    assert np.all(np.abs(got - expected) <= 1e-12 * rms)


def test_marginally_stable_and_oscillating_recursions(rng):
    """A random walk (eigenvalue 1) and an undamped rotation: rounding is not damped there,
    yet over 4000 steps it stays at the 1e-13 level of the state."""
    angle = 0.01
    for phi in (np.array([[1.0, 0.025], [0.0, 0.98]]),
                np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])):
        forcing = rng.standard_normal((4000, 2))
        expected = step_by_step(phi, [1.0, -2.0], forcing)
        got = BlockRecursion(phi)(np.array([1.0, -2.0]), forcing)
        rms = np.sqrt(np.mean(expected**2, axis=0))
        assert np.all(np.abs(got - expected) <= 1e-12 * rms)
