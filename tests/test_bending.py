"""The flexible carbody and the Maxwell secondary damper against closed forms and the paper's model."""

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.linalg import eigh

from railride_model.parameters import ParameterError, VehicleParameters
from railride_model.simulation import VehicleSimulator, make_track, output_table
from railride_model.vehicle import BETA_L, VehicleModel, bending_mode_shape, bending_shape_at
from test_discretise import harmonic_steady_state
from test_simulation import assert_ahead_equals_single

FS = 500.0
FREQS = np.geomspace(0.5, 30, 25)
#: the issue's constant: the closed forms below use it, independently of the model's BETA_L
BETA_L_ISSUE = 4.730040745


def flexible(f_v=10.0, zeta_v=0.02, k_s=0.0, **kw) -> VehicleModel:
    return VehicleModel(VehicleParameters(carbody_bending_frequency=f_v,
                                          carbody_bending_damping_ratio=zeta_v,
                                          secondary_damper_series_stiffness=k_s, **kw))


def shape(x, L):
    """The mode shape X(x) written out afresh, with the issue's beta L [-]."""
    b = BETA_L_ISSUE / L
    s = (math.cosh(BETA_L_ISSUE) - math.cos(BETA_L_ISSUE)) / (math.sinh(BETA_L_ISSUE) - math.sin(BETA_L_ISSUE))
    x = np.asarray(x, dtype=float)
    return np.cosh(b * x) + np.cos(b * x) - s * (np.sinh(b * x) + np.sin(b * x))


def secondary_stiffness(p, w):
    """Complex stiffness of one bogie's secondary suspension [N/m]: spring, and the damper in
    series with its mounts, ``i w c k_s / (k_s + i w c)`` (plain ``i w c`` for k_s = 0)."""
    c = 2 * p.c_zc
    k_s = p.secondary_damper_series_stiffness
    damper = 1j * w * c if k_s == 0 else 1j * w * c * k_s / (k_s + 1j * w * c)
    return 2 * p.k_zc + damper


def closed_form_points(p, f, speed, xs, secondary=None):
    """Carbody displacement per unit track amplitude at abscissae xs [m/m], (len(xs), len(f)).

    The seven equations split as eqs. (14)-(17) do: the symmetric bending mode couples with the
    bounce only. Per bogie the secondary suspension is alpha_s (complex), per axle the primary
    alpha_p; phi_p is the mode shape at the pivots over its value at the centre; the bending
    coordinate W is the deflection at the centre:

        -w^2 m_c Z + 2 alpha_s (Z + phi_p W - Zb+) = 0
        -w^2 m_v W + (k_v + i w c_v) W + 2 phi_p alpha_s (Z + phi_p W - Zb+) = 0
        -w^2 m_b Zb+ - alpha_s (Z + phi_p W - Zb+) + 2 alpha_p Zb+ = 2 alpha_p eta+
        -w^2 J_c T + 2 a_c alpha_s (a_c T - Zb-) = 0
        -w^2 m_b Zb- - alpha_s (a_c T - Zb-) + 2 alpha_p Zb- = 2 alpha_p eta-

    with eta+- of eqs. (26)-(29); the displacement at x is Z + (L/2 - x) T + phi(x) W.
    """
    w = 2 * np.pi * np.asarray(f, dtype=float)
    a_s = secondary_stiffness(p, w) if secondary is None else secondary(w)
    a_p = 2 * p.k_zb + 1j * w * 2 * p.c_zb
    ac, ab, L = p.a_c, p.a_b, p.carbody_length
    mc, mb, Jc = p.carbody_mass, p.bogie_mass, p.carbody_pitch_inertia
    eta_plus = np.cos(w * ac / speed) * np.cos(w * ab / speed)          # H+ / 4, eq. (28)
    eta_minus = 1j * np.sin(w * ac / speed) * np.cos(w * ab / speed)    # H- / 4, eq. (29)
    centre = shape(L / 2, L)
    phi_p = shape(L / 2 - ac, L) / centre
    m_v = mc / L * quad(lambda x: (shape(x, L) / centre) ** 2, 0, L, epsabs=0, epsrel=1e-12)[0]
    w_v = 2 * np.pi * p.carbody_bending_frequency
    out = np.empty((len(xs), w.size), complex)
    for i in range(w.size):
        s = a_s[i]
        if w_v > 0:
            k_v = m_v * w_v**2 + 1j * w[i] * 2 * p.carbody_bending_damping_ratio * m_v * w_v
            sym = np.array([[-w[i]**2 * mc + 2 * s, 2 * s * phi_p, -2 * s],
                            [2 * phi_p * s, -w[i]**2 * m_v + k_v + 2 * phi_p**2 * s, -2 * phi_p * s],
                            [-s, -s * phi_p, -w[i]**2 * mb + s + 2 * a_p[i]]])
            z, bend, _ = np.linalg.solve(sym, [0, 0, 2 * a_p[i] * eta_plus[i]])
        else:  # the rigid carbody: eqs. (30) and (32)
            sym = np.array([[-w[i]**2 * mc + 2 * s, -2 * s], [-s, -w[i]**2 * mb + s + 2 * a_p[i]]])
            (z, _), bend = np.linalg.solve(sym, [0, 2 * a_p[i] * eta_plus[i]]), 0.0
        anti = np.array([[-w[i]**2 * Jc + 2 * ac**2 * s, -2 * ac * s],
                         [-ac * s, -w[i]**2 * mb + s + 2 * a_p[i]]])
        theta, _ = np.linalg.solve(anti, [0, 2 * a_p[i] * eta_minus[i]])
        out[:, i] = [z + (L / 2 - x) * theta + shape(x, L) / centre * bend for x in xs]
    return out


def model_points(model, f, speed, xs):
    """The model's carbody displacement per unit track amplitude at abscissae xs [m/m]."""
    rows = np.array([model.carbody_point_row(x) for x in xs])
    return rows @ model.track_receptance(f, speed).T


# -- the rigid carbody stays the paper's, bit for bit -----------------------------------------

def paper_matrices(p):
    """The six-degree-of-freedom assembly as it was before the flexible carbody (frozen copy)."""
    a_c, a_b = p.a_c, p.a_b
    names = ("carbody_bounce", "carbody_pitch", "front_bogie_bounce", "front_bogie_pitch",
             "rear_bogie_bounce", "rear_bogie_pitch")

    def row(**coeffs):
        g = np.zeros(6)
        for name, value in coeffs.items():
            g[names.index(name)] = value
        return g

    def axle(j):
        g = np.zeros(4)
        g[j] = -1.0
        return g

    none = np.zeros(4)
    elements = [
        (2 * p.k_zc, 2 * p.c_zc, row(carbody_bounce=1, carbody_pitch=a_c, front_bogie_bounce=-1), none),
        (2 * p.k_zc, 2 * p.c_zc, row(carbody_bounce=1, carbody_pitch=-a_c, rear_bogie_bounce=-1), none),
        (2 * p.k_zb, 2 * p.c_zb, row(front_bogie_bounce=1, front_bogie_pitch=a_b), axle(0)),
        (2 * p.k_zb, 2 * p.c_zb, row(front_bogie_bounce=1, front_bogie_pitch=-a_b), axle(1)),
        (2 * p.k_zb, 2 * p.c_zb, row(rear_bogie_bounce=1, rear_bogie_pitch=a_b), axle(2)),
        (2 * p.k_zb, 2 * p.c_zb, row(rear_bogie_bounce=1, rear_bogie_pitch=-a_b), axle(3)),
    ]
    M = np.diag([p.carbody_mass, p.carbody_pitch_inertia, p.bogie_mass, p.bogie_pitch_inertia,
                 p.bogie_mass, p.bogie_pitch_inertia])
    K = sum(k * np.outer(g, g) for k, _, g, _ in elements)
    C = sum(c * np.outer(g, g) for _, c, g, _ in elements)
    K_u = -sum(k * np.outer(g, u) for k, _, g, u in elements)
    C_u = -sum(c * np.outer(g, u) for _, c, g, u in elements)
    G_f = np.column_stack([elements[0][2], elements[1][2]])
    m_inv = np.diag(1 / np.diag(M))
    A = np.block([[np.zeros((6, 6)), np.eye(6)], [-m_inv @ K, -m_inv @ C]])
    B = np.vstack([np.zeros((6, 10)), m_inv @ np.hstack([K_u, C_u, G_f])])
    return dict(M=M, K=K, C=C, K_u=K_u, C_u=C_u, G_f=G_f, A=A, B=B)


@pytest.mark.parametrize("changes", [{}, {"carbody_bending_damping_ratio": 0.05},
                                     {"carbody_mass": 28000.0, "carbody_length": 27.5}])
def test_zero_bending_frequency_and_series_stiffness_is_the_papers_model_bit_for_bit(changes):
    p = VehicleParameters(**changes)
    model = VehicleModel(p)
    frozen = paper_matrices(p)
    ss = model.state_space()
    assert model.n_dof == 6 and model.n_states == 12 and not model.maxwell
    for name in ("M", "K", "C", "K_u", "C_u", "G_f"):
        np.testing.assert_array_equal(getattr(model, name), frozen[name], err_msg=name)
    np.testing.assert_array_equal(ss.A, frozen["A"])
    np.testing.assert_array_equal(ss.B, frozen["B"])
    for x in (0.0, model.point_front, model.point_centre, 21.0):
        np.testing.assert_array_equal(model.carbody_point_row(x), [1, p.carbody_length / 2 - x, 0, 0, 0, 0])
    outputs, cx, du = output_table(model, 3.0)
    bending = [o.name for o in outputs].index("carbody.bending")
    assert not cx[bending].any() and not du[bending].any()


# -- the mode shape, its modal mass and stiffness ---------------------------------------------

def test_beta_l_is_the_first_free_free_root():
    # cos(x) cosh(x) = 1 at beta L, to the rounding of cosh(beta L) = 56.7
    assert math.cos(BETA_L) * math.cosh(BETA_L) == pytest.approx(1.0, abs=1e-13)
    assert BETA_L == pytest.approx(BETA_L_ISSUE, abs=5e-10)


@pytest.mark.parametrize("L", [26.33, 18.0, 30.0])
def test_mode_is_orthogonal_to_bounce_and_pitch(L):
    """The uniform beam's mass matrix stays diagonal: integral X = integral (x - L/2) X = 0."""
    def integral(g, scale):
        # the terms of X reach cosh(beta L) / 2 = 28 and cancel: quadrature to 1e-13 of the scale
        return quad(g, 0, L, epsabs=1e-13 * scale, epsrel=1e-12, limit=200)[0]

    # integral X^2 = L for the free-free normalisation X(0) = X(L) = 2
    assert integral(lambda x: bending_mode_shape(x, L) ** 2, L) == pytest.approx(L, rel=1e-12)
    assert abs(integral(lambda x: bending_mode_shape(x, L), L)) < 1e-12 * L
    assert abs(integral(lambda x: (x - L / 2) * bending_mode_shape(x, L), L**2)) < 1e-12 * L**2
    np.testing.assert_allclose(bending_mode_shape([0.0, L], L), 2.0, rtol=1e-12)
    assert bending_shape_at(L / 2, L) == 1.0


@pytest.mark.parametrize("mass, L", [(34000.0, 26.33), (24000.0, 28.0)])
def test_modal_mass_is_the_integral_of_the_mass_distribution(mass, L):
    model = flexible(carbody_mass=mass, carbody_length=L, carbody_pitch_inertia=mass * L**2 / 12)
    density = mass / L                                                       # rho A [kg/m]
    expected = quad(lambda x: density * bending_shape_at(x, L) ** 2, 0, L, epsabs=0, epsrel=1e-12)[0]
    assert model.bending_modal_mass == pytest.approx(expected, rel=1e-12)
    assert model.M[-1, -1] == model.bending_modal_mass
    assert model.bending_modal_mass / mass == pytest.approx(0.6767, abs=1e-4)


def free_carbody(model):
    """Mass and stiffness of the carbody alone: the suspension elements taken away."""
    K = model.K - sum(e.stiffness * np.outer(e.g_q, e.g_q) for e in model.elements)
    idx = np.ix_(model.carbody_dofs, model.carbody_dofs)
    return model.M[idx], K[idx]


@pytest.mark.parametrize("f_v", [6.0, 10.0, 17.5])
def test_free_carbody_bends_at_the_bending_frequency(f_v):
    M, K = free_carbody(flexible(f_v))
    w2 = eigh(K, M, eigvals_only=True)
    # bounce and pitch are free; the bending mode is at f_v: exact eigenvalues, rounding only
    np.testing.assert_allclose(w2[:2], 0.0, atol=1e-12 * w2[-1])
    assert np.sqrt(w2[-1]) / (2 * np.pi) == pytest.approx(f_v, rel=1e-12)
    assert not (M - np.diag(np.diag(M))).any() and not (K - np.diag(np.diag(K))).any()


def beam_elements(L, n, rho_a, ei):
    """Free-free Euler-Bernoulli beam of n Hermite-cubic elements: (M, K), dofs (w, w') per node."""
    h = L / n
    ke = ei / h**3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h**2, -6 * h, 2 * h**2],
                               [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h**2, -6 * h, 4 * h**2]])
    me = rho_a * h / 420 * np.array([[156, 22 * h, 54, -13 * h], [22 * h, 4 * h**2, 13 * h, -3 * h**2],
                                     [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h**2, -22 * h, 4 * h**2]])
    M, K = np.zeros((2 * n + 2, 2 * n + 2)), np.zeros((2 * n + 2, 2 * n + 2))
    for e in range(n):
        sl = slice(2 * e, 2 * e + 4)
        M[sl, sl] += me
        K[sl, sl] += ke
    return M, K


def test_bending_mode_matches_a_finite_element_beam():
    """An independent oracle: the free-free beam of EI = rho A L^4 (2 pi f_v)^2 / (beta L)^4.

    40 cubic elements put the first elastic frequency within 5e-7 of the continuum (measured
    1.4e-7; the error falls as h^4) and its shape within 1e-6; the model's modal stiffness is the
    Rayleigh quotient EI integral phi''^2 dx of that beam.
    """
    p = VehicleParameters(carbody_bending_frequency=9.0)
    model = VehicleModel(p)
    L, rho_a = p.carbody_length, p.carbody_mass / p.carbody_length
    w_v = 2 * np.pi * p.carbody_bending_frequency
    ei = rho_a * L**4 * w_v**2 / BETA_L_ISSUE**4
    n = 40
    M, K = beam_elements(L, n, rho_a, ei)
    w2, modes = eigh(K, M)
    assert np.all(np.abs(w2[:2]) < 1e-8 * w2[2])                  # the two rigid modes
    assert np.sqrt(w2[2]) / (2 * np.pi) == pytest.approx(p.carbody_bending_frequency, rel=5e-7)
    w = modes[::2, 2] / modes[2 * (n // 2), 2]                    # displacements, 1 at the centre
    np.testing.assert_allclose(w, bending_shape_at(np.linspace(0, L, n + 1), L), atol=1e-6)
    b = BETA_L_ISSUE / L
    s = (math.cosh(BETA_L_ISSUE) - math.cos(BETA_L_ISSUE)) / (math.sinh(BETA_L_ISSUE) - math.sin(BETA_L_ISSUE))

    def curvature(x):
        return b**2 * (np.cosh(b * x) - np.cos(b * x) - s * (np.sinh(b * x) - np.sin(b * x))) / shape(L / 2, L)

    rayleigh = ei * quad(lambda x: curvature(x) ** 2, 0, L, epsabs=0, epsrel=1e-12)[0]
    _, K_free = free_carbody(model)
    # the issue's 10-digit beta L enters EI as its 4th power: 1e-9 relative
    assert K_free[-1, -1] == pytest.approx(rayleigh, rel=1e-9)


# -- closed-form transfer functions -----------------------------------------------------------

@pytest.mark.parametrize("f_v, zeta_v, k_s", [(8.0, 0.02, 0.0), (12.0, 0.05, 0.0), (10.0, 0.02, 5e6)])
@pytest.mark.parametrize("speed_kmh", [40, 160, 250])
def test_receptance_matches_the_seven_dof_closed_form(f_v, zeta_v, k_s, speed_kmh):
    model = flexible(f_v, zeta_v, k_s)
    f = np.linspace(0.1, 40, 600)
    xs = [model.point_centre, model.point_front, model.point_rear, 0.0, 5.0]
    mine = model_points(model, f, speed_kmh / 3.6, xs)
    oracle = closed_form_points(model.params, f, speed_kmh / 3.6, xs)
    # the same physics solved two ways (7 x 7 with condensed Maxwell forces, and 3 x 3 + 2 x 2);
    # the oracle's 10-digit beta L moves phi by 1e-9
    np.testing.assert_allclose(mine, oracle, rtol=0, atol=1e-8 * np.abs(oracle).max())


@pytest.mark.parametrize("k_s", [0.0, 4e6])
@pytest.mark.parametrize("speed_kmh", [80, 250])
def test_discretised_steady_state_matches_the_closed_form_at_three_points(k_s, speed_kmh):
    """The exact discretisation of the 7-DOF model (and of the Maxwell forces) in steady state."""
    model = flexible(9.0, 0.02, k_s)
    p = model.params
    speed, h = speed_kmh / 3.6, 1 / FS
    measured = harmonic_steady_state(model, speed, FREQS, h, "hermite")   # (3 carbody dofs, nf)
    xs = [model.point_centre, model.point_front, model.point_rear]
    rows = np.array([model.carbody_point_row(x)[model.carbody_dofs] for x in xs])
    exact = -(2 * np.pi * FREQS) ** 2 * closed_form_points(p, FREQS, speed, xs)
    w = 2 * np.pi * FREQS
    receptance = model.axle_receptance(FREQS)[..., model.carbody_dofs, :]   # (nf, dofs, axle)
    per_axle = np.array([w**2 * np.abs(r @ receptance).sum(axis=-1) for r in rows])
    # cubic Hermite remainder (w h)^4 / 384 per unit input, times the per-axle response, x4 for
    # the fit and the hold's images (x2 in test_discretise; at the centre's anti-resonance near
    # 25 Hz, where bending and rigid motion cancel, the in-band response is small and the images
    # are not: 3.3 measured at 250 km/h); 1e-9 of the largest for the fit of the decayed transient
    error = np.abs(rows @ measured - exact)
    bound = 4 * (w * h) ** 4 / 384 * per_axle + 1e-9 * per_axle.max(axis=1, keepdims=True)
    assert np.all(error <= bound)
    assert np.median(error / np.abs(exact)) < 3e-4
    # only the input interpolation errs: halving the step divides the error by 2^4 (5 % for the
    # fit), where it is well above the fit's floor
    top = slice(-6, None)
    finer = harmonic_steady_state(model, speed, FREQS[top], h / 2, "hermite")
    np.testing.assert_allclose(error[:, top] / np.abs(rows @ finer - exact[:, top]), 16.0, rtol=0.05)


def test_very_stiff_carbody_tends_to_the_rigid_one(model):
    """f_v = 200 Hz: the bending follows the secondary forces quasi-statically.

    To first order in (f/f_v)^2 it adds (f/f_v)^2 phi(x) phi_p m_c / m_v of the bounce
    acceleration (0.87 (f/f_v)^2 at the centre, phi_p = -0.59, m_v = 0.68 m_c) and changes the
    bounce by the same order through the pivots. Measured: at most 3.0 (f/f_v)^2 of the per-axle
    response at any point, 0.874 (f/f_v)^2 of the response at the centre (median).
    """
    stiff = flexible(200.0)
    f = np.geomspace(0.5, 30, 200)
    ratio = (f / 200.0) ** 2
    for speed in np.array([80.0, 160.0, 250.0]) / 3.6:
        for x in (model.point_centre, model.point_front, model.point_rear):
            rigid = model_points(model, f, speed, [x])[0]
            bent = model_points(stiff, f, speed, [x])[0]
            per_axle = np.abs(model.carbody_point_row(x) @ model.axle_receptance(f)).sum(-1)
            assert np.all(np.abs(bent - rigid) <= 4.0 * ratio * per_axle)
        centre = model.point_centre
        rel = np.abs(model_points(stiff, f, speed, [centre])[0] / model_points(model, f, speed, [centre])[0] - 1)
        assert np.median(rel / ratio) == pytest.approx(0.875, abs=0.01)


# -- the damper's series stiffness ------------------------------------------------------------

def test_series_stiffness_damper_is_a_maxwell_branch():
    """Its state equation has the closed-form complex stiffness i w c k_s / (k_s + i w c)."""
    model = flexible(0.0, k_s=3e6)
    assert model.n_dof == 6 and model.n_states == 14 and len(model.maxwell) == 2
    c, k_s = 2 * model.params.c_zc, 3e6
    w = 2 * np.pi * np.array([0.3, 1.2, 7.0, 30.0, 300.0])
    # a harmonic elongation d = exp(i w t) of the front secondary element alone: F from
    # F' = A_mv q' + A_mm F, with q' = i w q and g_q q = d
    g = model.elements[0].g_q
    q = g / (g @ g)
    force = np.array([np.linalg.solve(1j * wi * np.eye(2) - model.A_mm, model.A_mv @ (1j * wi * q))[0]
                      for wi in w])
    np.testing.assert_allclose(force, 1j * w * c * k_s / (k_s + 1j * w * c), rtol=1e-13)


@pytest.mark.parametrize("f_v", [0.0, 10.0])
def test_series_stiffness_damper_tends_to_kelvin_voigt_and_to_no_damper(f_v):
    """k_s -> inf: the Kelvin-Voigt damper, off by w c / k_s; k_s -> 0: no damper, off by k_s.

    The branch's stiffness i w c k_s / (k_s + i w c) differs from i w c by a factor
    1 / (1 + i w c / k_s) and from 0 by k_s / (1 + k_s / (i w c)); the response follows to first
    order, so the relative change shrinks in proportion: checked at two k_s a decade apart.
    """
    f = np.linspace(0.3, 30, 300)
    speed = 160 / 3.6
    xs = [VehicleModel().point_centre, VehicleModel().point_front]
    kv = model_points(flexible(f_v, k_s=0.0), f, speed, xs)
    p = flexible(f_v).params
    undamped = closed_form_points(p, f, speed, xs, secondary=lambda w: 2 * p.k_zc + 0 * w)
    stiff = [np.abs(model_points(flexible(f_v, k_s=k), f, speed, xs) - kv).max() / np.abs(kv).max()
             for k in (1e9, 1e10)]
    soft = [np.abs(model_points(flexible(f_v, k_s=k), f, speed, xs) - undamped).max()
            / np.abs(undamped).max() for k in (1e2, 1e1)]
    assert stiff[0] < 0.02 and soft[0] < 0.02
    assert stiff[1] / stiff[0] == pytest.approx(0.1, rel=0.05)
    assert soft[1] / soft[0] == pytest.approx(0.1, rel=0.05)


def test_quasi_static_start_with_maxwell_dampers():
    """K q0 = K_u eta0; each Maxwell force starts at c d', the plain damper's for a slow motion."""
    speed = 44.4
    sim = VehicleSimulator(flexible(8.0, k_s=2e6).params, speed,
                           track=make_track(4.032e-7, 5, 1, speed))
    sim.initialise(3.0)
    model = sim.model
    n = model.n_dof
    q0, dq0, forces = sim.x[:n], sim.x[n:2 * n], sim.x[2 * n:]
    eta, slope = sim.track(speed * 3.0 + model.axle_offsets - model.axle_offsets.min())
    balance = model.K_u @ eta
    np.testing.assert_allclose(model.K @ q0, balance, rtol=1e-10, atol=1e-12 * np.abs(balance).max())
    rates = np.array([e.g_q @ dq0 for e in model.maxwell])
    np.testing.assert_array_equal(forces, [e.damping * r for e, r in zip(model.maxwell, rates)])
    # the carbody floats on the secondary suspension: statically its forces balance only at
    # zero elongation, so the quasi-static elongation rate, and the damper force, vanish
    assert np.all(np.abs(rates) < 1e-12 * np.abs(dq0).max())


# -- parameters and the FMU -------------------------------------------------------------------

@pytest.mark.parametrize("field, value, unit", [
    ("carbody_bending_frequency", -1.0, "[Hz]"),
    ("carbody_bending_damping_ratio", math.nan, "[1]"),
    ("secondary_damper_series_stiffness", -5.0, "[N/m]"),
])
def test_bad_values_name_parameter_value_unit_constraint(field, value, unit):
    with pytest.raises(ParameterError) as info:
        VehicleParameters(**{field: value})
    message = str(info.value)
    assert field in message and unit in message and "non-negative and finite" in message
    assert repr(value) in message


def test_fmu_runs_the_flexible_model_with_its_maxwell_dampers(built_fmu):
    from railride.fmi.runner import FmuRunner, OutputRecorder

    values = {"carbody.bending_frequency": 8.5, "carbody.bending_damping_ratio": 0.03,
              "secondary.damper_series_stiffness": 4e6, "speed": 50.0, "track.seed": 3}
    params = VehicleParameters(carbody_bending_frequency=8.5, carbody_bending_damping_ratio=0.03,
                               secondary_damper_series_stiffness=4e6)
    sim = VehicleSimulator(params, 50.0, 0.0, make_track(4.032e-7, 3, 1, 50.0))
    names = [o.name for o in sim.outputs]
    n, h = 400, 1 / 500
    with FmuRunner(built_fmu, names) as runner:
        units = {name: runner.variables[name].unit for name in values}
        recorder = OutputRecorder(n, len(names))
        runner.run(n, h, recorder, parameters=values)
    assert units == {"carbody.bending_frequency": "Hz", "carbody.bending_damping_ratio": "1",
                     "secondary.damper_series_stiffness": "N/m", "speed": "m/s",
                     "track.seed": None}
    sim.initialise(0.0)
    rows = [sim.output_values()]
    for k in range(n):
        sim.step(k * h, h)
        rows.append(sim.output_values())
    # the FMU's host steps the model's own discretisation and track in C: the same numbers
    # but for the order of the sums in each product (test_simulation's tolerance)
    assert_ahead_equals_single(recorder.recorded, np.array(rows))
    bending = recorder.recorded[:, names.index("carbody.bending")]
    assert np.abs(bending).max() > 0


def test_bending_output_is_the_deflection_at_the_centre():
    model = flexible(7.0)
    outputs, cx, du = output_table(model, 0.0)
    names = [o.name for o in outputs]
    x = np.random.default_rng(1).normal(size=model.n_states)
    bending = cx[names.index("carbody.bending")] @ x
    centre = model.carbody_point_row(model.point_centre) @ x[:model.n_dof]
    rigid = x[0]
    assert bending == pytest.approx(centre - rigid, rel=1e-12)


# -- the frequency-domain reference -----------------------------------------------------------

POINTS = ["centre", "front", "rear"]
SPEEDS = np.arange(20.0, 301.0, 10.0) / 3.6


def test_reference_mixes_rigid_and_flexible_vehicles_bit_for_bit():
    from railride.studies import reference

    models = [VehicleModel(), flexible(8.0), flexible(9.0, k_s=5e6), VehicleModel(), flexible(12.0)]
    f = reference.WZ_GRID_HZ
    mixed = reference.acceleration_psd(models, SPEEDS[::7], POINTS + [4.0], f, 4.032e-7)
    for i, m in enumerate(models):
        alone = reference.acceleration_psd([m], SPEEDS[::7], POINTS + [4.0], f, 4.032e-7)[0]
        np.testing.assert_array_equal(mixed[i], alone)
    bogies = reference.bogie_receptance(models, POINTS, f[:50])
    np.testing.assert_array_equal(bogies[1], reference.bogie_receptance([models[1]], POINTS, f[:50])[0])


def test_reference_of_a_very_stiff_carbody_is_the_rigid_one():
    """f_v = 200 Hz: Wz within 2e-4, N_MV within 2.5e-3 of the rigid carbody's, 20-300 km/h.

    The PSD at the centre changes by 2 x 0.87 (f/f_v)^2 (test_very_stiff_carbody_tends_to_the_
    rigid_one); Wz is the weighted power to the 0.15, whose weight lies below 5 Hz (B peaks at
    4-5 Hz, the carbody modes at 1.2-1.5 Hz): 0.15 x 1.1e-3 = 1.6e-4; N_MV is its square root
    with Wb, flat from 4 to 16 Hz, whose power lies below 10 Hz: 0.5 x 4.4e-3 = 2.2e-3.
    Measured: 5.6e-5 and 2.7e-4.
    """
    from railride.studies import reference

    models = [VehicleModel(), flexible(200.0)]
    wz = reference.wz_study(models, SPEEDS, POINTS, 4.032e-7)
    for values in wz.values():
        np.testing.assert_allclose(values[1], values[0], rtol=2e-4)
    n_mv = reference.mean_comfort_vertical(models, SPEEDS, POINTS, 4.032e-7)[0]
    np.testing.assert_allclose(n_mv[1], n_mv[0], rtol=2.5e-3)


@pytest.mark.parametrize("f_v, speed_kmh, point", [(8.0, 250.0, "centre"), (0.0, 160.0, "front")])
def test_mean_comfort_reference_against_the_standards_time_domain_n_mv(f_v, speed_kmh, point):
    """The frequency-domain N_MV against EN 12299's own procedure on a synthetic Gaussian record.

    A 10 000 s record with the model's acceleration PSD (random phases, Gaussian amplitudes;
    the PSD interpolated linearly from the reference's grid, whose 20 mHz resolve the bending
    peak's 0.3 Hz half-width to 5e-4) goes through the library's Wb weighting, its 5 s RMS
    values and their 95th percentile (railride.comfort.standards). Its 2000 values estimate the
    percentile to about 0.7 % (one sigma); the chi-square reading of the 5 s mean square adds
    about 1 %: 3 % (measured +1.5 % and +0.7 % here, +0.1 % and -0.7 % on 20 000 s records).
    """
    from railride.comfort import standards
    from railride.studies import reference

    fs, duration = 100.0, 10_000.0
    n = int(fs * duration)
    model = [flexible(f_v) if f_v else VehicleModel()]
    speed = speed_kmh / 3.6
    f = np.fft.rfftfreq(n, 1 / fs)[1:]
    grid = reference.N_MV_GRID_HZ
    psd = np.interp(f, grid, reference.acceleration_psd(model, [speed], [point], grid, 4.032e-7)[0, 0, 0])
    rng = np.random.default_rng(11)
    # one-sided G: x = (2/n) Re sum X_k e^{...}, so E|X_k|^2 = n^2 G df / 2
    spectrum = np.concatenate([[0], (rng.normal(size=f.size) + 1j * rng.normal(size=f.size))
                               * np.sqrt(psd * (f[1] - f[0])) * n / 2])
    x = np.fft.irfft(spectrum, n)
    measured = 6 * np.percentile(standards.five_second_rms(x, fs, "z"), 95.0)
    expected = reference.mean_comfort_vertical(model, [speed], [point], 4.032e-7)[0][0, 0, 0]
    assert measured == pytest.approx(expected, rel=0.03)


# -- the commands -----------------------------------------------------------------------------

def cli(capsys, *argv):
    from railride.cli import main

    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_reference_command_takes_the_carbody_flags(capsys):
    import json

    from railride.studies import reference

    code, out, err = cli(capsys, "reference", "--bending-frequency-hz", "0,10",
                         "--bending-damping-ratio", "0.03", "--damper-series-stiffness", "5e6",
                         "--speeds", "160,250", "--json")
    assert code == 0, err
    report = json.loads(out)
    assert report["bending_damping_ratio"] == 0.03 and report["damper_series_stiffness_n_m"] == 5e6
    models = [VehicleModel(VehicleParameters(carbody_bending_frequency=f_v,
                                             carbody_bending_damping_ratio=0.03,
                                             secondary_damper_series_stiffness=5e6))
              for f_v in (0.0, 10.0)]
    expected = reference.wz(models, np.array([160.0, 250.0]) / 3.6, POINTS, 4.032e-7, "comfort")
    rows = [r for r in report["results"] if r["index"] == "comfort"]
    assert len(rows) == 2 * 2 * 3
    for r in rows:
        m = [0.0, 10.0].index(r["bending_frequency_hz"])
        # the command evaluates in other blocks of speeds and vehicles: rounding only
        assert r["wz"] == pytest.approx(
            expected[m, [160.0, 250.0].index(r["speed_kmh"]), POINTS.index(r["point"])], rel=1e-12)


@pytest.mark.parametrize("argv, message", [
    (["reference", "--bending-frequency-hz", "8,-1"],
     "--bending-frequency-hz must be non-negative and finite (0 = rigid carbody) [Hz]; got -1.0"),
    (["reference", "--bending-damping-ratio", "nan"],
     "--bending-damping-ratio must be non-negative and finite (0 = undamped bending) [-]; got nan"),
    (["sweep", "--out", "unused", "--damper-series-stiffness", "-2"],
     "--damper-series-stiffness must be non-negative and finite (0 = Kelvin-Voigt damper) [N/m]; "
     "got -2.0"),
    (["validate", "--bending-frequency-hz", "0,8"], "--bending-frequency-hz lists 0, the rigid carbody"),
])
def test_carbody_flags_refuse_bad_values_in_one_line(capsys, argv, message):
    code, _, err = cli(capsys, *argv)
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1


def test_simulate_flag_and_set_of_the_same_parameter_clash(capsys, built_fmu, tmp_path):
    code, _, err = cli(capsys, "simulate", "--fmu", built_fmu, "--out", tmp_path / "x.mcap",
                       "--duration-s", "1", "--damper-series-stiffness", "1e6",
                       "--set", "secondary.damper_series_stiffness=2e6")
    assert code == 2
    assert ("--damper-series-stiffness and --set secondary.damper_series_stiffness both set "
            "secondary.damper_series_stiffness; give one") in err
    assert not (tmp_path / "x.mcap").exists()
