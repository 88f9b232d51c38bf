"""The FMU's numpy linear algebra (railride_model.linalg) and the scipy-free model against scipy.

Issue 19: the FMU carries its own runtime, so its model code must not need scipy. scipy stays
a harness dependency, so these tests keep it as the oracle: ``today`` below is the model as it
was with scipy (scipy.linalg.expm, cholesky and solve_continuous_lyapunov, and the track's
recursion as one scipy.signal.lfilter per pole in Phi's eigenvectors), patched back into the
same model code. ``python tests/test_linalg.py`` prints the measured differences per case.
"""

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import scipy.linalg
from scipy.signal import lfilter

import railride_model.discretise as discretise_module
import railride_model.track as track_module
from railride_model.linalg import expm, solve_continuous_lyapunov
from railride_model.parameters import VehicleParameters
from railride_model.simulation import VehicleSimulator, make_track
from railride_model.track import FraClass, OreB176, TrackGenerator
from railride_model.vehicle import VehicleModel

U = 2.0**-53   # unit roundoff of IEEE double precision
SPEED = 44.4   # [m/s], 160 km/h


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


# -- today's model: scipy and lfilter patched back in --------------------------------------------

def lfilter_next_block(self, rng):
    """The shaping filter's block as it was computed with scipy: one first-order recursion
    z_{i+1} = p z_i + u_i per pole, by scipy.signal.lfilter, in Phi's eigenvectors."""
    poles, modes = np.linalg.eig(self._phi)
    to_modes = np.linalg.inv(modes)
    noise = rng.standard_normal((track_module._BLOCK, 2)) @ self._chol_q.T
    forcing = noise @ to_modes.T
    start = to_modes @ self._state
    after = np.column_stack([lfilter([1.0], [1.0, -p], forcing[:, m], zi=[p * start[m]])[0]
                             for m, p in enumerate(poles)])
    self._state = modes @ after[-1]
    return np.vstack([start, after[:-1]]) @ modes.T


def patch_today(monkeypatch):
    """Patch the scipy code path the model had before issue 19 back into the model."""
    monkeypatch.setattr(discretise_module, "expm", scipy.linalg.expm)
    monkeypatch.setattr(track_module, "expm", scipy.linalg.expm)
    monkeypatch.setattr(track_module, "solve_continuous_lyapunov",
                        scipy.linalg.solve_continuous_lyapunov)
    monkeypatch.setattr(track_module, "cholesky", lambda m: scipy.linalg.cholesky(m, lower=True))
    monkeypatch.setattr(track_module._GaussMarkov, "next_block", lfilter_next_block)


@pytest.mark.parametrize("spectrum", [OreB176(4.032e-7), FraClass(6), FraClass(1)])
def test_track_samples_equal_todays_lfilter_ones(spectrum, monkeypatch):
    """[level, slope] over 40 blocks (4.1 km): the 2-state BlockRecursion against one lfilter
    per pole in the eigenbasis, with scipy's expm, Lyapunov solve and Cholesky factor. Both
    are the exact recursion up to rounding: measured 1.4e-14 of the level's RMS for ORE B176
    (pole 0.9995, a memory of 2000 samples) and 2.4e-14 and 3.8e-14 for FRA classes 6 and 1,
    whose level is a random walk (pole at 1) in which either method's rounding accumulates
    as the step-by-step recursion's does; 5e-15 for the slopes. 1e-12 leaves room, while a wrong
    transition, covariance or block boundary would be off by order one."""
    with monkeypatch.context() as m:
        patch_today(m)
        today = TrackGenerator(spectrum, 5)._source
        rng = np.random.Generator(np.random.PCG64(5))
        today.start(rng)
        expected = np.vstack([today.next_block(rng) for _ in range(40)])
    source = TrackGenerator(spectrum, 5)._source
    rng = np.random.Generator(np.random.PCG64(5))
    source.start(rng)
    got = np.vstack([source.next_block(rng) for _ in range(40)])
    rms = np.sqrt(np.mean(expected**2, axis=0))
    assert np.all(np.abs(got - expected) <= 1e-12 * rms)


#: case -> (vehicle, track: a spectrum code of make_track or None for external inputs, bound
#: of the largest |scipy-free - today| / RMS of any output; see the test)
CASES = {
    "ore": (VEHICLES["rigid"], 0, 1e-12),
    "fra": (VEHICLES["rigid"], 1, 1e-12),
    "tbt3352": (VEHICLES["rigid"], 2, 1e-12),
    "external": (VEHICLES["rigid"], None, 1e-12),
    "flexible-8Hz": (VEHICLES["flexible-8Hz"], 0, 1e-12),
    "maxwell": (VEHICLES["maxwell"], 0, 1e-12),
    "flexible-maxwell-fra": (VEHICLES["flexible-maxwell"], 1, 3e-12),
}


def schedule(external: bool):
    """(current_time, step_size, force, track_inputs) for 9100 steps (about 15 s): actuator
    forces (and external track inputs) changing every step, then held, so that steps come
    from blocks computed ahead; steps of 2 ms, 1 ms, 1 and 2 ms in turn, and 0.5 ms."""
    rng = np.random.default_rng(19)
    rows, t = [], 0.0

    def run(sizes, changing):
        nonlocal t
        for h in sizes:
            force = list(rng.normal(size=2) * 1e3) if changing else None
            track_in = list(rng.normal(size=8) * 1e-3) if external and changing else None
            rows.append((t, h, force, track_in))
            t += h

    run([2e-3] * 600, changing=True)
    run([2e-3] * 3000, changing=False)
    run([1e-3, 2e-3] * 500, changing=True)
    run([1e-3] * 1500, changing=False)
    run([5e-4] * 2000, changing=False)
    run([2e-3] * 1000, changing=False)
    return rows


def run_case(case):
    """Outputs after every step of :func:`schedule`, then of its last 2000 steps again from a
    snapshot taken before them (restored after the first pass), (11100, outputs)."""
    params, spectrum, _ = CASES[case]
    track = None if spectrum is None else make_track(4.032e-7, 5, 1, SPEED, spectrum, 6)
    sim = VehicleSimulator(params, SPEED, track=track)
    if track is None:
        sim.set_track_inputs([1e-3, -1e-3, 2e-3, 0.0], [0.0] * 4)
    sim.initialise(0.0)
    rows, sched = [], schedule(track is None)
    split = len(sched) - 2000

    def take(part):
        for t, h, force, track_in in part:
            if force is not None:
                sim.set_force(force)
            if track_in is not None:
                sim.set_track_inputs(track_in[:4], track_in[4:])
            sim.step(t, h)
            rows.append(sim.output_values())

    take(sched[:split])
    snap = sim.snapshot()
    take(sched[split:])
    sim.restore(snap)
    take(sched[split:])
    return np.array(rows), [o.name for o in sim.outputs]


def differences(case, monkeypatch):
    """Largest |scipy-free - today| per output over the run, over that output's RMS today."""
    with monkeypatch.context() as m:
        patch_today(m)
        today, names = run_case(case)
    new, _ = run_case(case)
    rms = np.sqrt(np.mean(today**2, axis=0))
    diff = np.abs(new - today).max(axis=0)
    return dict(zip(names, np.where(rms > 0, diff / np.where(rms > 0, rms, 1), diff)))


@pytest.mark.parametrize("case", CASES)
def test_outputs_equal_todays_with_scipy(case, monkeypatch):
    """Every output of VehicleSimulator (the FMU's arithmetic) equals today's within 1e-12 of
    its RMS over the run (the issue's bound): ORE B176, FRA and TB/T 3352 internal track,
    external inputs, the flexible carbody at 8 Hz, Maxwell dampers, forces and inputs
    changing every step, variable steps, a snapshot restored. Only rounding differs, and the
    quasi-static response amplifies that of Phi - I. Measured (``python tests/test_linalg.py``):
    9e-15 (external) to 2e-13 (FRA) for the rigid car and 7e-14 for the flexible one, 6.6e-13
    with Maxwell dampers, where today's outputs are themselves 6.1e-13 off those of a
    34-digit exponential (the scipy-free ones 5.7e-14). The flexible car with Maxwell dampers
    on FRA track, beyond the issue's cases, differs by 1.4e-12 because today's is 1.5e-12
    off the 34-digit one there (the scipy-free one 2e-13): 3e-12 for it. An output that is 0
    in both (the rigid carbody's bending) must be 0 in both."""
    worst = differences(case, monkeypatch)
    bound = CASES[case][2]
    assert all(value <= bound for value in worst.values()), worst


# -- no scipy on any of the FMU's code paths -----------------------------------------------------

def test_the_fmu_runs_without_scipy():
    """In a process where importing scipy fails, the FMU's slave class imports, instantiates
    and runs every spectrum, the flexible carbody, Maxwell dampers and external track, with
    its state got and set; scipy is never imported."""
    script = textwrap.dedent("""
        import sys

        class NoScipy:
            def find_spec(self, name, path=None, target=None):
                if name == "scipy" or name.startswith("scipy."):
                    raise ImportError("scipy is not in the FMU")

        sys.meta_path.insert(0, NoScipy())
        from railride_model.fmi import RailVehicle

        cases = [{"track.spectrum": 0}, {"track.spectrum": 1}, {"track.spectrum": 2},
                 {"track.external": True},
                 {"carbody.bending_frequency": 8.0, "secondary.damper_series_stiffness": 2e6}]
        for values in cases:
            slave = RailVehicle(instance_name="no-scipy")
            slave._values.update(values)
            slave.setup_experiment(0.0)
            slave.exit_initialization_mode()
            for k in range(300):
                slave._force[:] = [100.0 * (k % 3), -50.0]
                slave.do_step(k * 2e-3, 2e-3)
            state = slave._get_fmu_state()
            slave.do_step(0.6, 2e-3)
            slave._set_fmu_state(state)
            slave.do_step(0.6, 2e-3)
            assert slave.get_real(slave._output_refs)
        assert not [m for m in sys.modules if m == "scipy" or m.startswith("scipy.")]
        print("ok")
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr


if __name__ == "__main__":
    # the measured differences per case: python tests/test_linalg.py
    mp = pytest.MonkeyPatch()
    for name in CASES:
        worst = differences(name, mp)
        top = sorted(worst.items(), key=lambda item: -item[1])
        print(f"{name:22s} largest |difference| / RMS: {top[0][1]:.1e} ({top[0][0]}); "
              + ", ".join(f"{k} {v:.1e}" for k, v in top[1:4]))
