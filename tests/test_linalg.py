"""The FMU's numpy linear algebra (railride_model.linalg) against closed forms and scipy.

Issue 19: the FMU carries its own runtime, so its model code must not need scipy. scipy stays
a harness dependency, so these tests keep it as the oracle.
"""

import math

import numpy as np
import pytest
import scipy.linalg

from railride_model.linalg import expm, solve_continuous_lyapunov
from railride_model.parameters import VehicleParameters
from railride_model.track import FraClass, OreB176
from railride_model.vehicle import VehicleModel

U = 2.0**-53   # unit roundoff of IEEE double precision


# -- the matrix exponential against closed forms -------------------------------------------------

@pytest.mark.parametrize("angle", [1e-3, 0.1, 1.0, 10.0, 100.0])
def test_expm_of_a_rotation_generator(angle):
    """exp([[0, -t], [t, 0]]) = [[cos t, -sin t], [sin t, cos t]].

    The generator is normal and its exponential orthogonal (condition 1). The Pade approximant
    of A / 2^s is exact to about u; each of the s ~ log2(t / 4.25) squarings doubles the angle
    error and adds a rounding of order 2u, so the error grows like (t + 1) u. 8 (t + 1) u
    bounds it (measured at most 0.7 (t + 1) u), while a wrong Pade coefficient or squaring count
    is off by far more.
    """
    a = np.array([[0.0, -angle], [angle, 0.0]])
    exact = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    assert np.abs(expm(a) - exact).max() <= 8 * (angle + 1) * U


@pytest.mark.parametrize("scale", [1e-3, 1.0, 30.0])
def test_expm_of_a_nilpotent_matrix_is_its_finite_series(scale):
    """A strictly upper triangular N (N^5 = 0): exp(N) = I + N + N^2/2 + N^3/6 + N^4/24.

    r_m(N) - exp(N) is a series in N^(2m+1) and higher powers, all 0 here, so the approximant is
    exact but for rounding; with the scaling chosen for large entries the squarings are exact
    for the finite series too. Rounding of a few products and one solve with V - U (unit upper
    triangular times b_0, well conditioned): 1e-14 of the largest entry, measured 2e-15.
    """
    rng = np.random.default_rng(7)
    n = np.triu(rng.uniform(-1, 1, (5, 5)), k=1) * scale
    series, term = np.eye(5), np.eye(5)
    for k in range(1, 5):
        term = term @ n / k
        series = series + term
    assert np.abs(expm(n) - series).max() <= 1e-14 * np.abs(series).max()


@pytest.mark.parametrize("rates", [(-50.0, -3.0, 0.5, 2.0), (-0.01, -0.02, 0.03, 0.04),
                                   (-800.0, -1.0, -2.0, 5.0)])
def test_expm_of_a_diagonalizable_matrix(rates):
    """A = S diag(lambda) S^-1 with a non-orthogonal S: exp(A) = S diag(exp(lambda)) S^-1.

    cond(S) = 6.7; forming A and the closed form each round by about cond(S) u of the largest
    term, the exponential of the rounded A is off by cond(exp, A) times that (large for the
    rates -800 and 5 side by side), and the squarings (up to 9 here) add theirs. 200 cond(S) u
    of the largest entry bounds it (measured at most 22 cond(S) u): a non-normal case of the
    kind the model's matrices are.
    """
    s = np.array([[1.0, 0.5, 0.0, 0.2], [0.0, 1.0, 0.3, 0.0], [0.4, 0.0, 1.0, 0.1],
                  [0.0, 0.2, 0.0, 1.0]]) @ np.diag([1.0, 2.0, 0.5, 3.0])
    lam = np.array(rates)
    a = s @ np.diag(lam) @ np.linalg.inv(s)
    exact = s @ np.diag(np.exp(lam)) @ np.linalg.inv(s)
    cond = np.linalg.cond(s)
    assert cond < 7
    assert np.abs(expm(a) - exact).max() <= 200 * cond * U * np.abs(exact).max()


def test_expm_of_a_diagonal_matrix_and_zero():
    np.testing.assert_array_equal(expm(np.diag([0.0, -1.0, 2.0])), np.diag(np.exp([0.0, -1.0, 2.0])))
    np.testing.assert_array_equal(expm(np.zeros((3, 3))), np.eye(3))


# -- the matrix exponential against scipy on the model's own matrices ----------------------------

#: the vehicles of the FMU's cases: rigid, flexible carbody, Maxwell dampers, both
VEHICLES = {
    "rigid": VehicleParameters(),
    "flexible-8Hz": VehicleParameters(carbody_bending_frequency=8.0),
    "maxwell": VehicleParameters(secondary_damper_series_stiffness=2e6),
    "flexible-maxwell": VehicleParameters(carbody_bending_frequency=8.0,
                                          secondary_damper_series_stiffness=2e6),
}


def van_loan(params, h):
    """The matrix discretise() exponentiates for step h [s] (its Van Loan block matrix) [-]."""
    a = VehicleModel(params).state_space().A
    n = a.shape[0]
    big = np.zeros((5 * n, 5 * n))
    big[:n, :n] = a
    for p in range(4):
        big[n * p:n * (p + 1), n * (p + 1):n * (p + 2)] = np.eye(n)
    return big * h


@pytest.mark.parametrize("h", [5e-4, 1e-3, 2e-3, 1e-2])
@pytest.mark.parametrize("vehicle", VEHICLES)
def test_expm_equals_scipy_on_the_vehicles_discretisation(vehicle, h):
    """Both are the same backward-stable algorithm in another order of operations: measured
    within 1.2e-15 of the largest entry; 1e-14 leaves room (the outputs, below, test the small
    entries). Steps of 0.1 s are not tested: there the Maxwell states' mixed units (forces [N]
    next to displacements [m]) make exp(A h) so ill-conditioned that scipy and any other
    order of the same operations are 2e-12 of the largest entry off a 32-digit mpmath
    exponential."""
    m = van_loan(VEHICLES[vehicle], h)
    ref = scipy.linalg.expm(m)
    assert np.abs(expm(m) - ref).max() <= 1e-14 * np.abs(ref).max()


@pytest.mark.parametrize("spectrum", [OreB176(4.032e-7), OreB176(1.08e-6), FraClass(6), FraClass(1)])
@pytest.mark.parametrize("spacing", [0.025, 0.004])
def test_expm_equals_scipy_on_the_tracks_van_loan_matrix(spectrum, spacing):
    """The shaping filter's Van Loan matrix (4 x 4), through what the generator takes from it:
    Phi and the noise covariance Q = Phi (upper right block), whose entries (1e-14 to 1e-10
    m^2) are far below the matrix's largest. Measured within 5.2e-16 of each entry; 1e-14
    leaves room."""
    f, g = spectrum.shaping_filter()
    m = np.block([[-f, g @ g.T], [np.zeros((2, 2)), f.T]]) * spacing
    (phi, q), (phi_ref, q_ref) = ((e[2:, 2:].T, e[2:, 2:].T @ e[:2, 2:])
                                  for e in (expm(m), scipy.linalg.expm(m)))
    assert np.all(np.abs(phi - phi_ref) <= 1e-14 * np.abs(phi_ref))
    assert np.all(np.abs(q - q_ref) <= 1e-14 * np.abs(q_ref))


# -- the Lyapunov equation -----------------------------------------------------------------------

@pytest.mark.parametrize("track_a", [4.032e-7, 1.08e-6])
def test_lyapunov_gives_the_ore_tracks_stationary_covariance(track_a):
    """For x'' + b x' + a x = g w (unit white noise), the stationary covariance is
    diag(g^2 / (2 a b), g^2 / (2 b)), and the level's variance is then the spectrum's closed
    form 74.39 A (partial fractions, OreB176.variance). A 4 x 4 solve of O(1) conditioning:
    measured 2e-16 (and 3e-15 from scipy's Bartels-Stewart solver); 1e-13 leaves room."""
    spectrum = OreB176(track_a)
    f, g = spectrum.shaping_filter()
    b, a, gain = -f[1, 1], -f[1, 0], g[1, 0]
    p = solve_continuous_lyapunov(f, -g @ g.T)
    exact = np.diag([gain**2 / (2 * a * b), gain**2 / (2 * b)])
    scale = np.abs(exact).max(axis=1)[:, None]   # each row in its own unit (m^2, m^2/m)
    assert np.all(np.abs(p - exact) <= 1e-13 * scale)
    assert p[0, 0] == pytest.approx(spectrum.variance(), rel=1e-13)
    ref = scipy.linalg.solve_continuous_lyapunov(f, -g @ g.T)
    assert np.all(np.abs(p - ref) <= 1e-13 * scale)


def test_lyapunov_of_a_non_symmetric_right_hand_side():
    """A X + X A^T = Q for a general stable 3 x 3 A and Q: against scipy, 1e-13 of the largest
    entry (a solve of order 9 with the Kronecker matrix's condition near 10 here; measured
    3e-16)."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=(3, 3)) - 3 * np.eye(3)
    q = rng.normal(size=(3, 3))
    ref = scipy.linalg.solve_continuous_lyapunov(a, q)
    assert np.abs(solve_continuous_lyapunov(a, q) - ref).max() <= 1e-13 * np.abs(ref).max()
