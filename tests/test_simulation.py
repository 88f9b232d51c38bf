"""VehicleSimulator: variable steps, bounded caches, snapshots, the quasi-static start, blocks
computed ahead against single steps."""

import numpy as np
import pytest

from railride_model.parameters import VehicleParameters
from railride_model.simulation import VehicleSimulator, make_track

SPEED = 44.4


def simulator():
    sim = VehicleSimulator(VehicleParameters(), SPEED, track=make_track(4.032e-7, 5, 1, SPEED))
    sim.initialise(0.0)
    return sim


def output(sim, name):
    return sim.output_values()[[o.name for o in sim.outputs].index(name)]


@pytest.mark.parametrize("name", ["carbody.bounce", "carbody.pitch"])
def test_variable_steps_follow_the_fixed_step_run(name):
    """Steps of 1 ms and 2 ms in turn meet the 1 ms run every 3 ms.

    Each run is exact for its own Hermite-interpolated axle inputs. For a harmonic input the
    interpolations differ by (omega h)^4 / 384 (test_discretise); the ORE track, though, is only
    once differentiable (its curvature is the shaping filter's white noise), so 1 ms and 2 ms
    steps see its roughness below a step differently. Two suspension stages away the carbody
    bounce and pitch differ by 2e-5 and 4e-5 of their RMS (measured); 2e-4 bounds it, while a
    step integrated with the wrong step size's matrices would be off by order one.
    """
    fixed, variable = simulator(), simulator()
    reference = []
    for k in range(6000):
        fixed.step(k * 1e-3, 1e-3)
        reference.append(output(fixed, name))
    meet, k = [], 0
    while k + 3 <= 6000:
        variable.step(k * 1e-3, 1e-3)
        variable.step((k + 1) * 1e-3, 2e-3)
        k += 3
        meet.append(output(variable, name))
    common = np.array(reference)[2::3][:len(meet)]
    assert np.max(np.abs(np.array(meet) - common)) < 2e-4 * np.sqrt(np.mean(common**2))


def test_discretisation_cache_is_bounded():
    sim = simulator()
    t = 0.0
    for h in np.linspace(1e-3, 2e-3, 40):
        sim.step(t, h)
        t += h
    assert len(sim._steps) <= 16


def test_snapshot_restore_round_trips():
    sim = simulator()
    for k in range(300):
        sim.step(k * 2e-3, 2e-3)
    snap = sim.snapshot()
    first = []
    for k in range(300, 900):
        sim.step(k * 2e-3, 2e-3)
        first.append(sim.output_values())
    sim.restore(snap)
    second = []
    for k in range(300, 900):
        sim.step(k * 2e-3, 2e-3)
        second.append(sim.output_values())
    np.testing.assert_array_equal(first, second)


@pytest.mark.parametrize("start", [0.0, 12.5])
def test_start_is_the_static_deflection_under_the_initial_track(start):
    """K q0 = K_u eta(t0): the suspension forces balance the track displacement exactly."""
    sim = VehicleSimulator(VehicleParameters(), SPEED, track=make_track(4.032e-7, 5, 1, SPEED))
    sim.initialise(start)
    model = sim.model
    q0 = sim.x[:6]
    eta = make_track(4.032e-7, 5, 1, SPEED)(SPEED * start + model.axle_offsets - model.axle_offsets.min())[0]
    # the carbody rows balance to zero: sums of spring forces of |K| |q0| ~ 1e4 N, each
    # rounded to about 1e-16 of that
    scale = np.abs(model.K) @ np.abs(q0)
    np.testing.assert_allclose(model.K @ q0, model.K_u @ eta, rtol=1e-10, atol=1e-14 * scale.max())


# -- steps computed ahead in blocks against single steps ---------------------------------------

#: Block and single steps compute the same exact discretisation; they differ by rounding only
#: (the same sums in another order, measured 5e-14 of an output's RMS over 40 s). The issue
#: allows 1e-12 of each output's RMS at every step; a wrong matrix, input or time in a block
#: would be off by order one.
AHEAD_TOLERANCE = 1e-12


def steps(sim, schedule):
    """Outputs after each step of ``schedule``: (current_time, step_size, force, track_inputs);
    and how many of the steps were served from a block computed ahead."""
    rows, ahead = [], 0
    for t, h, force, track_in in schedule:
        if force is not None:
            sim.set_force(force)
        if track_in is not None:
            sim.set_track_inputs(track_in[:4], track_in[4:])
        ahead += sim.steps_ahead > 0
        sim.step(t, h)
        rows.append(sim.output_values())
    return np.array(rows), ahead


def assert_ahead_equals_single(block, single):
    rms = np.sqrt(np.mean(single**2, axis=0))
    assert np.all(np.abs(block - single) <= AHEAD_TOLERANCE * rms), \
        (np.abs(block - single).max(axis=0) / rms).max()


def pair(track=True, params=None):
    """A simulator with blocks and one that takes every step on its own, both initialised."""
    def one(ahead):
        sim = VehicleSimulator(params or VehicleParameters(), SPEED, point_x=3.0, ahead_steps=ahead,
                               track=make_track(4.032e-7, 5, 1, SPEED) if track else None)
        sim.initialise(0.0)
        return sim
    return one(1024), one(0)


def fixed(n, h=2e-3, start=0, force=None, track_in=None):
    return [(k * h, h, force, track_in) for k in range(start, start + n)]


#: the flexible carbody with Maxwell secondary dampers: 16 states instead of 12
FLEXIBLE = VehicleParameters(carbody_bending_frequency=9.0, secondary_damper_series_stiffness=2e6)


@pytest.mark.parametrize("params", [None, FLEXIBLE], ids=["rigid", "flexible-maxwell"])
def test_blocks_equal_single_steps_on_the_internal_track(params):
    block, single = pair(params=params)
    schedule = fixed(20_000)
    got, ahead = steps(block, schedule)
    assert ahead > 19_000   # nearly every step came from a block
    assert_ahead_equals_single(got, steps(single, schedule)[0])


def test_blocks_equal_single_steps_with_external_track_inputs(rng):
    """Inputs that change every step, then held for stretches of 1 to 3000 steps."""
    block, single = pair(track=False)
    schedule, k = [], 0
    for _ in range(200):   # a new input every step: no block can start
        schedule.append((k * 2e-3, 2e-3, None, list(rng.normal(size=8) * 1e-3)))
        k += 1
    for hold in (1, 2, 40, 3000, 5, 700):
        inputs = list(rng.normal(size=8) * 1e-3)
        schedule += [(j * 2e-3, 2e-3, None, inputs) for j in range(k, k + hold)]
        k += hold
    got, ahead = steps(block, schedule)
    assert ahead > 3000
    reference, _ = steps(single, schedule)
    # inputs changing every step take single steps: the same arithmetic to the bit
    np.testing.assert_array_equal(got[:200], reference[:200])
    assert_ahead_equals_single(got, reference)


def test_blocks_equal_single_steps_with_actuator_forces(rng):
    """Forces that change every step, held ones, and the same value set again every step."""
    block, single = pair()
    schedule = [(k * 2e-3, 2e-3, list(rng.normal(size=2) * 1e3), None) for k in range(300)]
    held = [500.0, -250.0]
    schedule += fixed(2000, start=300, force=held)
    schedule += [(k * 2e-3, 2e-3, list(rng.normal(size=2) * 1e3) if k % 7 == 0 else None, None)
                 for k in range(2300, 4000)]
    got, ahead = steps(block, schedule)
    assert ahead > 2000
    reference, _ = steps(single, schedule)
    np.testing.assert_array_equal(got[:300], reference[:300])
    assert_ahead_equals_single(got, reference)


def test_blocks_equal_single_steps_with_variable_step_sizes():
    """Runs of 2 ms, 1 ms, alternating 1 and 2 ms, and a run of 0.5 ms, one after the other."""
    block, single = pair()
    schedule, t = [], 0.0
    for sizes in ([2e-3] * 3000, [1e-3] * 1500, [1e-3, 2e-3] * 200, [5e-4] * 2000, [2e-3] * 10):
        for h in sizes:
            schedule.append((t, h, None, None))
            t += h   # as an importer that accumulates time would: a block must follow it
    got, ahead = steps(block, schedule)
    assert ahead > 5000
    assert_ahead_equals_single(got, steps(single, schedule)[0])


def test_snapshot_within_a_block_restores_to_the_bit():
    """A snapshot taken while steps are served from a block: the run continued from it, the
    run restored to it and a run that took no snapshot agree to the last bit, and all with
    single steps."""
    block, single = pair()
    untouched, _ = steps(pair()[0], fixed(4500))
    steps(block, fixed(1500))
    assert block.steps_ahead > 0
    snap = block.snapshot()
    first, _ = steps(block, fixed(3000, start=1500))
    block.restore(snap)
    second, ahead = steps(block, fixed(3000, start=1500))
    assert ahead > 2900
    np.testing.assert_array_equal(first, second)
    np.testing.assert_array_equal(first, untouched[1500:])
    reference, _ = steps(single, fixed(4500))
    assert_ahead_equals_single(second, reference[1500:])


def test_setting_the_state_leaves_the_block():
    block, single = pair()
    steps(block, fixed(500))
    steps(single, fixed(500))
    assert block.steps_ahead > 0
    block.x = single.x * 1.5
    single.x = single.x * 1.5
    assert block.steps_ahead == 0
    assert_ahead_equals_single(steps(block, fixed(1000, start=500))[0],
                               steps(single, fixed(1000, start=500))[0])


def test_state_and_force_cannot_be_changed_in_place():
    sim = simulator()
    with pytest.raises(ValueError, match="read-only"):
        sim.x[0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        sim.force[:] = 1.0


def test_blocks_meet_the_track_at_the_times_single_steps_always_used():
    """For an importer that computes time as k h: the end of step 0, then chunks of 256 steps
    whose first ends at its start plus h and the rest j h later, to the bit (the oracle below
    is the single steps' evaluation from before blocks were computed ahead)."""
    block, _ = pair()
    got, ahead = steps(block, fixed(3000))
    assert ahead > 2900
    h, track = 2e-3, make_track(4.032e-7, 5, 1, SPEED)
    times = []
    for k in range(3000):
        if k == 0 or (k - 1) % 256 == 0:
            first = k * h + h
        times.append(first + h * ((k - 1) % 256 if k else 0))
    model = block.model
    s0 = model.axle_offsets - model.axle_offsets.min()
    expected = track(SPEED * np.array(times)[:, None] + s0)[0]
    names = [o.name for o in block.outputs]
    columns = [names.index(f"track.z_axle{j}") for j in range(1, 5)]
    np.testing.assert_array_equal(got[:, columns], expected)


def _host(sim, schedule, prefetch):
    """Engines as a bridge's host asks for them: per (step size [s], steps taken of the
    engine), the engine's end times and track signals; the runtime's ``prefetch`` after each.
    The host hands back the engine's state as it got it: the track does not depend on it."""
    got, t = [], 0.0
    for h, taken in schedule:
        if h == "snapshot":
            saved = sim.snapshot()
            continue
        if h == "restore":
            sim.restore(saved)
            t = sim.time
            continue
        e = sim.engine(t, h)
        if prefetch:
            sim.prefetch()
        taken = min(taken, e.count)
        got.append((e.ends[:taken].copy(), e.signals[:taken].copy()))
        t = float(e.ends[taken - 1])
        sim.take_steps(taken, t, e.x, e.signals[taken - 1])
    return got


def test_prefetched_track_equals_the_track_computed_on_request():
    """The runtime computes the next block of track while its host steps: the engines then
    carry the very bits they carry without it, also where the host leaves a block early
    (a large step size change at 500 km/h, far behind what was prefetched), restores a
    snapshot taken before the prefetch, or starts again."""
    speed = 500 / 3.6

    def sim():
        s = VehicleSimulator(VehicleParameters(), speed, track=make_track(4.032e-7, 5, 1, speed))
        s.initialise(0.0)
        return s
    full = [(2e-3, 4096)] * 8
    schedule = (full + [(2e-3, 10), (0.05, 3), ("snapshot", 0), (2e-3, 4096), (2e-3, 4096),
                        ("restore", 0), (2e-3, 4096), (2e-3, 7), (2e-3, 4096)] + full)
    a, b = sim(), sim()
    with_prefetch, without = _host(a, schedule, True), _host(b, schedule, False)
    # the track kept stays bounded: more by the samples of the engine prefetched last (1024
    # steps of 2 ms), to whole blocks of the generator, than without the prefetch
    ahead = speed * 1024 * 2e-3 / a.track.grid_spacing
    assert a.track.kept <= b.track.kept + ahead + a.track._block
    assert len(with_prefetch) == len(without)
    for (ends_a, signals_a), (ends_b, signals_b) in zip(with_prefetch, without):
        np.testing.assert_array_equal(ends_a, ends_b)
        np.testing.assert_array_equal(signals_a, signals_b)
    a, b = sim(), sim()
    _host(a, full, True), _host(b, full, False)
    a.initialise(0.0), b.initialise(0.0)
    for (_, signals_a), (_, signals_b) in zip(_host(a, full, True), _host(b, full, False)):
        np.testing.assert_array_equal(signals_a, signals_b)
