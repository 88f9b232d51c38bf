"""Exact discretisation: closed-form steady state, exactness for cubic inputs, stability."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from railride_model.discretise import discretise
from test_vehicle import closed_form_carbody

FS = 500.0
FREQS = np.geomspace(0.5, 30, 25)


def harmonic_steady_state(model, speed, f, h, hold, duration=50.0):
    """Drive the discretised model with the harmonic track of eq. (24) at every frequency of f.

    Returns the complex amplitudes of the accelerations of the carbody's degrees of freedom
    (bounce and pitch, and bending for the flexible carbody), fitted by least squares over the
    last 5 s (after the slowest mode, damped at 0.68 1/s, has decayed by e^-30).
    """
    ss = model.state_space()
    step = discretise(ss, h, hold)
    acc_x, acc_u = model.acceleration_matrices()
    w = 2 * np.pi * f
    n = int(round(duration / h))
    x = np.zeros((model.n_states, f.size))
    carbody = model.carbody_dofs
    keep = int(round(5.0 / h))
    rows = []
    phase = w[None, :] * model.axle_offsets[:, None] / speed     # (4, nf)

    def track(t):
        arg = w * t + phase
        return np.cos(arg), -w * np.sin(arg)

    eta0, v0 = track(0.0)
    for k in range(n):
        t1 = (k + 1) * h
        eta1, v1 = track(t1)
        inputs = np.vstack([eta0, v0, eta1, v1]) if hold == "hermite" else np.vstack([eta0, v0])
        x = step.Phi @ x + step.Psi @ inputs
        eta0, v0 = eta1, v1
        if k >= n - keep:
            u = np.vstack([eta1, v1, np.zeros((2, f.size))])
            rows.append((t1, (acc_x @ x + acc_u @ u)[carbody]))
    t = np.array([r[0] for r in rows])
    y = np.array([r[1] for r in rows])                  # (nt, carbody dofs, nf)
    amp = np.empty((len(carbody), f.size), complex)
    for i in range(f.size):
        basis = np.column_stack([np.cos(w[i] * t), -np.sin(w[i] * t)])
        coef, *_ = np.linalg.lstsq(basis, y[:, :, i], rcond=None)
        amp[:, i] = coef[0] + 1j * coef[1]              # y = Re(amp exp(i w t))
    return amp


def per_axle_scale(model, f):
    """Sum over axles of |carbody acceleration per unit displacement of that axle alone|.

    The interpolation error of each axle's input adds at most this much, so it scales the
    tolerance (it stays finite where the geometric filter makes the total response vanish).
    """
    w = 2 * np.pi * f
    r = model.axle_receptance(f)[..., model.carbody_dofs, :]   # (nf, carbody dofs, 4)
    return (w[:, None] ** 2 * np.abs(r).sum(axis=-1)).T        # (carbody dofs, nf)


@pytest.mark.parametrize("speed_kmh", [80, 250])
def test_hermite_steady_state_matches_closed_form(model, params, speed_kmh):
    speed, h = speed_kmh / 3.6, 1 / FS
    measured = harmonic_steady_state(model, speed, FREQS, h, "hermite")
    z_plus, z_minus = closed_form_carbody(params, FREQS, speed)
    exact = -(2 * np.pi * FREQS) ** 2 * np.array([z_plus, z_minus])
    scale = per_axle_scale(model, FREQS)
    # cubic Hermite remainder: |input error| <= (w h)^4 / 384 per unit amplitude; the response
    # error is bounded by that times the per-axle response; x2 margin for the fit and the
    # dynamics between samples; 1e-9 for the least-squares fit of a decayed transient
    bound = 2 * (2 * np.pi * FREQS * h) ** 4 / 384 * scale + 1e-9 * scale.max(axis=1, keepdims=True)
    assert np.all(np.abs(measured - exact) <= bound)
    for L_over in (model.point_centre, model.point_front, model.point_rear):
        row = model.carbody_point_row(L_over)[:2]
        rel = np.abs(row @ (measured - exact)) / np.abs(row @ exact)
        # away from geometric-filter zeros the three carbody points agree within 3e-4 at 500 Hz
        assert np.median(rel) < 3e-4


def test_zero_order_hold_error_is_second_order(model, params):
    """External inputs held over the step: a delay of h/2, a sinc, and an O(h^2) rest.

    The rest comes from the hold's spectral images at multiples of fs: carbody acceleration
    per unit track displacement tends to a constant at high frequency (two dampers in series),
    so the images are not filtered away. Measured at 160 km/h with a 500 Hz step: 2.4e-4
    relative at 0.5 Hz, 1.1e-2 at 30 Hz; it is second order in h.
    """
    speed = 160 / 3.6
    z_plus, z_minus = closed_form_carbody(params, FREQS, speed)
    exact = -(2 * np.pi * FREQS) ** 2 * np.array([z_plus, z_minus])
    errors = []
    for h in (1 / FS, 0.5 / FS):
        wh = 2 * np.pi * FREQS * h
        held = exact * np.exp(-0.5j * wh) * np.sinc(wh / (2 * np.pi))
        errors.append(np.abs(harmonic_steady_state(model, speed, FREQS, h, "zoh") - held) / np.abs(held))
    # stated bound at 500 Hz: 0.1 (w h)^2 + 110 h^2 [h in s] covers the measured 1.13e-2 at
    # 30 Hz (0.1 (w h)^2 = 1.42e-2) and the 4.1e-4 at 0.5 Hz (110 h^2 = 4.4e-4)
    h = 1 / FS
    assert np.all(errors[0] <= 0.1 * (2 * np.pi * FREQS * h) ** 2 + 110 * h**2)
    # halving the step quarters the error (10 % allowance for the fit and the higher orders)
    np.testing.assert_allclose(errors[0] / errors[1], 4.0, rtol=0.1)


def test_exact_for_cubic_input_against_ode_solver(model, rng):
    """A cubic axle input over one long step is integrated exactly: compare with solve_ivp."""
    ss = model.state_space()
    h = 0.37
    coeffs = rng.normal(size=(4, 4)) * [1e-3, 1e-2, 1e-1, 1.0]    # per axle: c0..c3 Taylor
    x0 = rng.normal(size=12) * 1e-3

    def eta(t):
        return coeffs[:, 0] + coeffs[:, 1] * t + coeffs[:, 2] * t**2 / 2 + coeffs[:, 3] * t**3 / 6

    def deta(t):
        return coeffs[:, 1] + coeffs[:, 2] * t + coeffs[:, 3] * t**2 / 2

    force = np.array([1e3, -2e3])
    sol = solve_ivp(lambda t, x: ss.A @ x + ss.B @ np.concatenate([eta(t), deta(t), force]),
                    (0, h), x0, method="DOP853", rtol=1e-12, atol=1e-15)
    step = discretise(ss, h, "hermite")
    x1 = step.Phi @ x0 + step.Psi @ np.concatenate([eta(0), deta(0), eta(h), deta(h)]) + step.Gamma_f @ force
    # the Hermite cubic through (eta, eta') at both ends is the cubic itself; the ODE solver's
    # tolerance 1e-12 bounds the difference
    np.testing.assert_allclose(x1, sol.y[:, -1], rtol=1e-8, atol=1e-12 * np.abs(x0).max())


@pytest.mark.parametrize("h", [1e-4, 2e-3, 0.1, 1.0, 10.0])
def test_stable_for_any_step(model, h):
    step = discretise(model.state_space(), h)
    assert np.abs(np.linalg.eigvals(step.Phi)).max() < 1


@pytest.mark.parametrize("h", [-0.1, 0.0, 1e-300, 9.9e-10, math.nan])
def test_rejects_bad_step(model, h):
    # 1e-300 s passes a check for positive steps, but its h^2 underflows to 0 in the Hermite
    # coefficients (a ZeroDivisionError before)
    with pytest.raises(ValueError, match=r"step size must be at least 1e-09 s and finite \[s\]; "
                                         rf"got {h!r}"):
        discretise(model.state_space(), h)
