"""The time-domain vehicle on its track: what the FMU runs, step by step.

:class:`VehicleSimulator` owns the state, the track and the outputs; the FMU
adapter only maps FMI variables onto it, so that tests can run exactly the FMU's
arithmetic without an importer.

While nothing from outside can change the next steps (the same step size again, the held
inputs unchanged), the simulator computes a block of steps ahead in a few vectorised calls
(:class:`~.recursion.BlockRecursion` on the track ahead) and serves the following steps
from it; a step of another size or at another time, a changed input or a new state falls
back to single steps at once (a snapshot keeps the block: restored, it goes on from it).
Blocks start at 32 steps and double up to :data:`AHEAD_STEPS` while they are used up. Both paths compute the same exact
discretisation; they differ by rounding only (a few 1e-14 of each output's RMS).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from .discretise import DiscreteStep, discretise
from .parameters import ParameterError, VehicleParameters
from .recursion import BlockRecursion, unthreaded_matmul
from .track import (FRA_CLASSES, FRA_DEFAULT_CLASS, NORMALISATIONS, SPECTRA, TrackGenerator,
                    grid_spacing_for, make_spectrum)
from .vehicle import BENDING_DOF_NAME, N_AXLES, N_INPUTS, VehicleModel

#: steps of track evaluated at once when the step size stays the same
_TRACK_BLOCK = 256
#: discretisations kept, one per step size [-]
_MAX_STEP_SIZES = 16
#: most steps computed ahead in one block [-]
AHEAD_STEPS = 1024
#: steps of the first block after single steps [-]
_AHEAD_FIRST = 32
#: speeds the model is meant for [km/h]: the paper studies 20-300 km/h; below 1 km/h the track
#: grid (7 points per 30 Hz wavelength) gets so fine that starting a run takes minutes, above
#: 500 km/h no passenger train runs in service and one step covers more track than the
#: generator is built for
SPEED_RANGE_KMH = (1.0, 500.0)
#: largest track seed: track.seed is an FMI Integer (a C int); seeds are never wrapped [-]
MAX_SEED = 2**31 - 1
#: largest ORE B176 coefficient A, about 900 times the paper's poor track (a standard deviation
#: of 0.27 m): far beyond any track, and far below where the generator's covariance overflows
#: (A = 1e300 makes it infinite) [m rad]
MAX_TRACK_A = 1e-3


def check_speed(speed) -> float:
    """``speed`` [m/s] as a float if it lies in :data:`SPEED_RANGE_KMH`; ParameterError if not."""
    low, high = (v / 3.6 for v in SPEED_RANGE_KMH)
    if not (isinstance(speed, (int, float)) and not isinstance(speed, bool)
            and math.isfinite(speed) and low <= speed <= high):
        raise ParameterError("speed", speed, "m/s", f"from {low:.4g} to {high:.4g} m/s "
                             f"({SPEED_RANGE_KMH[0]:g} to {SPEED_RANGE_KMH[1]:g} km/h), the "
                             f"speeds the model is meant for")
    return float(speed)


@dataclass(frozen=True)
class Output:
    """One output: ``value = row_x @ x + row_u @ u`` for state x and input u."""

    name: str
    unit: str
    description: str


def output_table(model: VehicleModel, point_x: float) -> tuple[tuple[Output, ...], np.ndarray, np.ndarray]:
    """The outputs and their matrices ``(outputs, Cx, Du)``: ``y = Cx @ x + Du @ u``.

    ``x`` is the state ``[q, q', F]`` and ``u`` the 10 inputs of :meth:`VehicleModel.state_space`.
    The outputs are the same for every model; ``carbody.bending`` is 0 for the rigid carbody.
    ``carbody.vel_front`` and ``carbody.vel_rear`` [m/s] are the rates of the displacements
    ``carbody_point_row(x) @ q`` above the pivots (eq. 35 differentiated; the bending term
    included), rows of the state's velocity part ``q'``.

    Parameters
    ----------
    point_x
        Abscissa of the configurable carbody point, from the front end [m].
    """
    acc_x, acc_u = model.acceleration_matrices()
    rows_x, rows_u, outputs = [], [], []

    def add(name, unit, description, rx, ru=None):
        outputs.append(Output(name, unit, description))
        rows_x.append(rx)
        rows_u.append(np.zeros(N_INPUTS) if ru is None else ru)

    def displacement(row_q):
        return np.concatenate([row_q, np.zeros(model.n_states - model.n_dof)])

    points = (("centre", model.point_centre, "at the carbody centre"),
              ("front", model.point_front, "above the front (leading) bogie pivot"),
              ("rear", model.point_rear, "above the rear bogie pivot"),
              ("point", point_x, "at carbody.point_x from the front end"))
    for label, x, where in points:
        row = model.carbody_point_row(x)
        add(f"carbody.acc_{label}", "m/s2", f"Carbody vertical acceleration {where}",
            row @ acc_x, row @ acc_u)
    dof_outputs = (("carbody.bounce", "m", "Carbody bounce z_c, positive up", 0),
                   ("carbody.pitch", "rad", "Carbody pitch theta_c, positive front end up", 1),
                   ("bogie_front.bounce", "m", "Front bogie bounce z_b1, positive up", 2),
                   ("bogie_front.pitch", "rad", "Front bogie pitch theta_b1, positive front axle up", 3),
                   ("bogie_rear.bounce", "m", "Rear bogie bounce z_b2, positive up", 4),
                   ("bogie_rear.pitch", "rad", "Rear bogie pitch theta_b2, positive front axle up", 5))
    for name, unit, description, i in dof_outputs:
        add(name, unit, description, displacement(np.eye(model.n_dof)[i]))
    bending = np.zeros(model.n_dof)
    if BENDING_DOF_NAME in model.dof_names:
        bending[model.dof_names.index(BENDING_DOF_NAME)] = 1.0
    add("carbody.bending", "m", "Carbody first vertical bending: deflection at the centre "
        "relative to the carbody's rigid motion, positive up (0 for the rigid carbody)",
        displacement(bending))
    for element in model.elements:
        where = element.name.split("_")[1]
        if element.name.startswith("secondary"):
            add(f"secondary.deflection_{where}", "m",
                f"Secondary suspension elongation, {where} bogie: carbody above the pivot minus bogie",
                displacement(element.g_q))
        else:
            ru = np.zeros(N_INPUTS)
            ru[:N_AXLES] = element.g_u
            add(f"primary.deflection_{where}", "m",
                f"Primary suspension elongation at {where}: bogie above the axle minus track",
                displacement(element.g_q), ru)
    for j in range(N_AXLES):
        ru = np.zeros(N_INPUTS)
        ru[j] = 1.0
        add(f"track.z_axle{j + 1}", "m", f"Track vertical irregularity at axle {j + 1}",
            np.zeros(model.n_states), ru)
    # absolute vertical velocities above the pivots, what a skyhook controller measures; last,
    # so that the value references of the outputs before them stay those of earlier FMUs
    for label, x, where in points[1:3]:
        row = np.zeros(model.n_states)
        row[model.n_dof:2 * model.n_dof] = model.carbody_point_row(x)
        add(f"carbody.vel_{label}", "m/s", f"Carbody absolute vertical velocity {where}, "
            "positive up", row)
    return tuple(outputs), np.array(rows_x), np.array(rows_u)


class VehicleSimulator:
    """The vehicle on its track, advanced by exact discrete steps.

    Parameters
    ----------
    params
        Vehicle parameters.
    speed
        Vehicle speed [m/s].
    point_x
        Abscissa of the configurable carbody point, from the front end [m].
    track
        The internal track generator, or ``None`` for external axle inputs
        (:meth:`set_track_inputs`), which are held over each step.
    ahead_steps
        Most steps computed ahead in one block; 0 takes every step on its own (the
        reference the block stepping is tested against) [-].
    """

    def __init__(self, params: VehicleParameters, speed: float, point_x: float | None = None,
                 track: TrackGenerator | None = None, ahead_steps: int = AHEAD_STEPS):
        self.model = VehicleModel(params)
        self.speed = check_speed(speed)
        self.point_x = params.check_point(
            "carbody.point_x", self.model.point_centre if point_x is None else point_x)
        self.track = track
        self.outputs, self._cx, self._du = output_table(self.model, self.point_x)
        self._ss = self.model.state_space()
        self._steps: dict[float, DiscreteStep] = {}
        self._k_static = np.linalg.solve(self.model.K, self.model.K_u)
        # the rear axle starts at s = 0
        self._axle_s0 = self.model.axle_offsets - self.model.axle_offsets.min()
        self.ahead_steps = int(ahead_steps)
        self._recursions: dict[float, BlockRecursion] = {}
        self.time = 0.0
        self._x = np.zeros(self.model.n_states)
        self._eta = np.zeros(N_AXLES)
        self._v = np.zeros(N_AXLES)
        # the held inputs as lists, which compare in tens of nanoseconds
        self._held_force = [0.0, 0.0]
        self._held_track = [0.0] * (2 * N_AXLES)
        self._force = _frozen(np.zeros(2))
        self._grid: _Grid | None = None
        # track after single steps, a chunk at a time: (grid, first step, eta, v)
        self._chunk: tuple | None = None
        self._ahead: _Ahead | None = None
        self._ahead_next = _AHEAD_FIRST
        # no input has changed since the last step started
        self._steady = False
        self._engine: Engine | None = None
        # the track signals of the engine after the current one, computed ahead of the host's
        # request (:meth:`prefetch`): (track, grid, first step, ends, eta, v)
        self._prefetched: tuple | None = None

    # -- state and held inputs -------------------------------------------------------------
    @property
    def x(self) -> np.ndarray:
        """The state at :attr:`time` (read-only; assign a new one to set it)."""
        a = self._ahead
        return _frozen((a.states[a.served - 1] if a is not None else self._x).view())

    @x.setter
    def x(self, value) -> None:
        self._leave_ahead()
        self._steady = False
        self._x = np.array(value, dtype=float)

    @property
    def steps_ahead(self) -> int:
        """Steps computed ahead and not yet taken; 0 while stepping one at a time [-]."""
        a = self._ahead
        return 0 if a is None else a.count - a.served

    @property
    def force(self) -> np.ndarray:
        """Actuator forces held over the next step, front and rear [N] (read-only; see
        :meth:`set_force`)."""
        return self._force

    def set_force(self, force) -> None:
        """Hold the actuator forces, front and rear [N], from the next step on."""
        if type(force) is not list:
            force = np.asarray(force, dtype=float).ravel().tolist()
        if force == self._held_force:
            return
        if len(force) != 2:
            raise ValueError(f"need 2 actuator forces (front, rear) [N]; got {len(force)}")
        self._leave_ahead()
        self._steady = False
        self._held_force = [float(f) for f in force]
        self._force = _frozen(np.array(self._held_force))

    def _track_at(self, t, keep: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Axle displacements [m] and velocities [m/s] at time(s) t [s], shape t.shape + (4,);
        ``keep``: the generator forgets nothing (:meth:`TrackGenerator.__call__`)."""
        positions = self.speed * np.asarray(t, dtype=float)[..., None] + self._axle_s0
        eta, slope = self.track(positions, keep)
        return eta, slope * self.speed

    def _on_grid(self, current_time: float, step_size: float) -> int:
        """Index of this step on the current run of equal steps; a new run if it does not continue.

        The track is met at :meth:`_Grid.end` of each step, computed from the step's index,
        whichever path takes it: single steps and blocks meet it at the same times to the bit.
        """
        g = self._grid
        end = current_time + step_size
        if g is not None and step_size == g.step_size \
                and abs(g.end(g.steps) - end) <= 1e-9 * max(1.0, abs(end)):
            return g.steps
        self._grid = _Grid(step_size, current_time)
        return 0

    def _track_after(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The track at the end of step k of the run, evaluated for a chunk of steps at a time.

        Evaluating the generator for one step costs tens of microseconds of numpy overhead;
        once the step size repeats, the next _TRACK_BLOCK steps are evaluated in one call.
        """
        g, chunk = self._grid, self._chunk
        if chunk is not None and chunk[0] is g and chunk[1] <= k < chunk[1] + len(chunk[2]):
            j = k - chunk[1]
            return chunk[2][j], chunk[3][j]
        # a variable-step importer gets one point per step
        count = _TRACK_BLOCK if k > 0 else 1
        eta, v = self._track_at(g.end(k + np.arange(count)))
        self._chunk = (g, k, eta, v)
        return eta[0], v[0]

    def set_track_inputs(self, displacement, velocity) -> None:
        """External axle displacements [m] and velocities [m/s], held over the next step."""
        if self.track is not None:
            raise RuntimeError("the internal track is on; external axle inputs are ignored")
        held = [*displacement, *velocity]
        if held == self._held_track:
            return
        self._leave_ahead()
        self._steady = False
        self._held_track = [float(v) for v in held]
        self._eta = np.asarray(displacement, dtype=float).copy()
        self._v = np.asarray(velocity, dtype=float).copy()

    def initialise(self, start_time: float = 0.0) -> None:
        """Reset to the quasi-static response to the track at ``start_time`` [s].

        Starting from the static deflection under the initial axle displacements (and
        the corresponding quasi-static velocities) keeps the start-up transient to the
        dynamic part of the response.
        """
        self.time = float(start_time)
        self._grid = self._chunk = self._ahead = self._prefetched = None
        self._ahead_next, self._steady = _AHEAD_FIRST, False
        if self.track is not None:
            self.track.reset()
            self._eta, self._v = self._track_at(self.time)
        q = self._k_static @ self._eta
        dq = self._k_static @ self._v
        self._x = self.model.quasi_static_state(q, dq, self._v)

    def _discrete(self, h: float) -> DiscreteStep:
        step = self._steps.get(h)
        if step is None:
            if len(self._steps) >= _MAX_STEP_SIZES:
                # a variable-step importer must not grow the cache without bound
                self._steps.pop(next(iter(self._steps)))
            step = discretise(self._ss, h, "hermite" if self.track is not None else "zoh")
            self._steps[h] = step
        return step

    def step(self, current_time: float, step_size: float) -> None:
        """Advance from ``current_time`` [s] by ``step_size`` [s]."""
        a = self._ahead
        if a is not None and step_size == a.grid.step_size and a.served < a.count:
            # the next step computed ahead, in as few operations as it takes
            end = current_time + step_size
            if abs(a.ends[a.served] - end) <= a.tolerance:
                a.served += 1
                a.grid.steps += 1
                self.time = end
                return
        k = self._on_grid(current_time, step_size)
        if a is not None:
            if a.grid is self._grid and k == a.first + a.served:
                if a.served < a.count:
                    a.served += 1
                    a.grid.steps = k + 1
                    self.time = current_time + step_size
                    return
                self._leave_ahead(used_up=True)
            else:
                self._leave_ahead()
        if self.ahead_steps > 0 and k > 0 and self._steady:
            self._compute_ahead(k)
        else:
            self._single_step(k)
        self._grid.steps = k + 1
        self._steady = True
        self.time = current_time + step_size

    # -- a host that takes the steps itself (the FMU's bridge) -------------------------------
    def engine(self, current_time: float, step_size: float) -> Engine:
        """What a host needs to take the steps of this run from ``current_time`` [s] on itself,
        each of ``step_size`` [s] (see :class:`Engine`): the exact discretisation for that
        step size, the state now, and for the internal track its signals at the ends of the
        next steps (32 at first, twice as many as the last engine's when the host took all of
        those, up to :data:`AHEAD_STEPS`). The steps continue the current run of equal steps
        or start a new one, as :meth:`step` would."""
        self._leave_ahead()
        k = self._on_grid(current_time, step_size)
        g = self._grid
        d = self._discrete(step_size)
        n, q = len(self._x), len(self._cx)
        if self.track is not None:
            last = self._engine
            count = min(AHEAD_STEPS, 2 * last.count if last is not None and last.count
                        and last.taken == last.count else _AHEAD_FIRST)
            ends, eta, v = self._block_signals(k, count)
            m = 2 * N_AXLES
            engine = Engine(step_size, d.Phi, d.Psi[:, :m], d.Psi[:, m:], d.Gamma_f, self._cx,
                            self._du[:, :m], self._du[:, m:], self._x.copy(),
                            np.concatenate([self._eta, self._v]), ends, np.hstack([eta, v]))
        else:
            engine = Engine(step_size, d.Phi, np.zeros((n, 0)), np.zeros((n, 0)),
                            np.hstack([d.Psi, d.Gamma_f]), self._cx, np.zeros((q, 0)), self._du,
                            self._x.copy(), np.zeros(0), None, np.zeros((0, 0)))
        self._engine = engine
        return engine

    def _block_signals(self, k: int, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """End times [s] of steps k .. k+count-1 of the current run and the axle displacements
        [m] and velocities [m/s] there: :meth:`prefetch`'s if it computed these, else now."""
        found, self._prefetched = self._prefetched, None
        if found is not None:
            track, grid, first, ends, eta, v = found
            if track is self.track and grid is self._grid and first == k and len(ends) == count:
                # what the generator would have forgotten, had this been asked now
                track.forget_before(float((self.speed * ends[0] + self._axle_s0).min()))
                return ends, eta, v
        ends = self._grid.end(k + np.arange(count))
        return (ends, *self._track_at(ends))

    def prefetch(self) -> None:
        """Compute the track signals of the engine that follows the last :meth:`engine`, as
        if the host takes all of its steps and goes on with the same step size, so that the
        next :meth:`engine` finds them ready (a runtime process calls this while its host
        steps). The track generator is only extended, never cut, so every other request
        afterwards meets the very samples it would have met without it; :meth:`engine`
        uses the signals only for exactly that next block of the same run and track."""
        e, g = self._engine, self._grid
        if self.track is None or e is None or e.taken or not e.count or g is None:
            return
        first, count = g.steps + e.count, min(AHEAD_STEPS, 2 * e.count)
        ends = g.end(first + np.arange(count))
        self._prefetched = (self.track, g, first, ends, *self._track_at(ends, keep=True))

    def take_steps(self, steps: int, time: float, x, previous) -> None:
        """The host took the next ``steps`` steps of :meth:`engine` itself, reaching the state
        ``x`` and the track signals ``previous`` at ``time`` [s]: go on from there."""
        e = self._engine
        if e is None or (e.ends is not None and not 0 < steps <= len(e.ends) - e.taken):
            raise ValueError(f"the host cannot have taken {steps} steps of this engine")
        e.taken += steps
        self._x = np.array(x, dtype=float)
        if self.track is not None:
            self._eta, self._v = (np.array(previous[:N_AXLES], dtype=float),
                                  np.array(previous[N_AXLES:], dtype=float))
        self._grid.steps += steps
        self.time = time
        self._steady = False

    def _single_step(self, k: int) -> None:
        d = self._discrete(self._grid.step_size)
        if self.track is not None:
            eta1, v1 = self._track_after(k)
            w = np.concatenate([self._eta, self._v, eta1, v1])
            self._eta, self._v = eta1, v1
        else:
            w = np.concatenate([self._eta, self._v])
        self._x = d.Phi @ self._x + d.Psi @ w + d.Gamma_f @ self._force

    def _compute_ahead(self, k: int) -> None:
        """Compute steps k, k+1, ... of the run as a block; serve step k."""
        g = self._grid
        step_size, count = g.step_size, min(self._ahead_next, self.ahead_steps)
        d = self._discrete(step_size)
        recursion = self._recursions.get(step_size)
        if recursion is None:
            if len(self._recursions) >= _MAX_STEP_SIZES:
                self._recursions.pop(next(iter(self._recursions)))
            recursion = self._recursions[step_size] = BlockRecursion(d.Phi)
        ends = g.end(k + np.arange(count))
        if self.track is not None:
            eta, v = self._track_at(ends)  # after each step
            w = np.hstack([np.vstack([self._eta, eta[:-1]]), np.vstack([self._v, v[:-1]]),
                           eta, v])
            forcing = unthreaded_matmul(w, d.Psi.T) + d.Gamma_f @ self._force
            inputs = np.hstack([eta, v, np.broadcast_to(self._force, (count, 2))])
            track = (eta, v)
        else:
            held = np.concatenate([self._eta, self._v])
            forcing = np.broadcast_to(d.Psi @ held + d.Gamma_f @ self._force,
                                      (count, len(self._x)))
            inputs = np.concatenate([held, self._force])[None, :]
            track = None
        states = recursion(self._x, forcing)
        outputs = unthreaded_matmul(states, self._cx.T) + unthreaded_matmul(inputs, self._du.T)
        self._ahead = _Ahead(g, k, count, ends.tolist(), 1e-9 * max(1.0, abs(ends[-1])),
                             states, outputs, bool(np.isfinite(outputs).all()), track)

    def _leave_ahead(self, used_up: bool = False) -> None:
        """Back to single steps from the state the block has reached.

        A block used up to its end is followed by one twice as long; an interrupted one by
        the shortest.
        """
        a = self._ahead
        if a is None:
            return
        self._ahead = None
        i = a.served - 1
        self._x = a.states[i].copy()
        if a.track is not None:
            self._eta, self._v = a.track[0][i].copy(), a.track[1][i].copy()
        self._ahead_next = min(2 * a.count, self.ahead_steps) if used_up else _AHEAD_FIRST

    def output_values(self) -> np.ndarray:
        """Current values of :attr:`outputs`, in their units."""
        a = self._ahead
        if a is not None:
            return a.outputs[a.served - 1].copy()
        return self._cx @ self._x + self._du @ np.concatenate([self._eta, self._v, self._force])

    def write_outputs(self, out: np.ndarray) -> bool:
        """Write :meth:`output_values` into ``out`` in place; whether they are all finite.

        The FMU adapter's output buffer is read by the native bridge without a call into
        Python; within a block computed ahead this is one copy of a row, and the finiteness
        was checked once for the whole block.
        """
        a = self._ahead
        if a is None:
            out[:] = self.output_values()
            return bool(np.isfinite(out).all())
        out[:] = a.outputs[a.served - 1]
        return a.finite or bool(np.isfinite(out).all())

    def snapshot(self):
        """A copy of everything that evolves: state, time, inputs, the track generator and
        the steps computed ahead, so that a run restored to it takes the very steps the
        run continued from it takes, to the last bit."""
        return copy.deepcopy((self._x, self.time, self._eta, self._v, self._held_force,
                              self._held_track, self.track, self._grid, self._chunk,
                              self._ahead, self._ahead_next, self._steady))

    def restore(self, snapshot) -> None:
        """Return to a :meth:`snapshot`."""
        (self._x, self.time, self._eta, self._v, self._held_force, self._held_track,
         self.track, self._grid, self._chunk, self._ahead, self._ahead_next,
         self._steady) = copy.deepcopy(snapshot)
        self._force = _frozen(np.array(self._held_force))


@dataclass
class _Grid:
    """A run of steps of one size, each starting where the last ended."""

    step_size: float
    start: float       # start time of step 0 [s]
    steps: int = 0     # steps taken so far

    def end(self, k):
        """End time of step(s) k [s], as single steps have always met the track.

        Chunk by chunk (step 0 alone, then _TRACK_BLOCK steps at a time): a chunk's first
        step ends at its start time plus h, the start taken as ``start + k0 h`` like an
        importer that computes time from the step index; the chunk's other steps j h later.
        For such an importer these are, to the bit, the times of the single steps before
        blocks were computed ahead; for any other, they differ from its own by rounding.
        """
        h = self.step_size
        if type(k) is int:  # one step (a step's check): the same arithmetic on Python floats
            k0 = 0 if k == 0 else 1 + _TRACK_BLOCK * ((k - 1) // _TRACK_BLOCK)
            return ((self.start + k0 * h) + h) + h * (k - k0)
        k = np.asarray(k)
        k0 = np.where(k == 0, 0, 1 + _TRACK_BLOCK * ((k - 1) // _TRACK_BLOCK))
        return ((self.start + k0 * h) + h) + h * (k - k0)


@dataclass
class _Ahead:
    """Steps computed ahead: steps ``first + i`` of ``grid`` end in ``states[i]`` with
    ``outputs[i]``; ``served`` of them have been taken."""

    grid: _Grid
    first: int
    count: int
    ends: list[float]    # end time of each step [s]
    tolerance: float     # of a step's end time, to be taken as the next one [s]
    states: np.ndarray
    outputs: np.ndarray
    finite: bool         # every output of the block is finite
    track: tuple[np.ndarray, np.ndarray] | None  # axle displacements, velocities after each step
    served: int = 1


@dataclass
class Engine:
    """The next steps of a run as a host takes them itself, with ``s`` the track signals (the
    axle displacements and velocities [m, m/s], 8) and ``u`` the held inputs (the actuator
    forces [N]; with an external track first its 8 axle inputs, and then no ``s``)::

        x_(k+1) = Phi x_k + G_prev s_k + G_next s_(k+1) + G_held u,
        y_(k+1) = C x_(k+1) + D_next s_(k+1) + D_held u

    (y: :attr:`VehicleSimulator.outputs`), the same exact discretisation as the simulator's
    own steps. Step k of the engine ends at ``ends[k]`` [s] with the signals ``signals[k]``;
    the state now is ``x`` with the signals ``previous``. With an external track ``ends`` is
    None: any number of steps of ``step_size`` [s]."""

    step_size: float
    Phi: np.ndarray
    G_prev: np.ndarray
    G_next: np.ndarray
    G_held: np.ndarray
    C: np.ndarray
    D_next: np.ndarray
    D_held: np.ndarray
    x: np.ndarray
    previous: np.ndarray
    ends: np.ndarray | None
    signals: np.ndarray
    taken: int = 0       # steps the host has taken of it

    @property
    def count(self) -> int:
        """Steps of track signals (0 with an external track) [-]."""
        return 0 if self.ends is None else len(self.ends)


def _frozen(array: np.ndarray) -> np.ndarray:
    """``array`` made read-only: a caller cannot change the simulator's state in place."""
    array.flags.writeable = False
    return array



def make_track(track_a: float, seed: int, normalisation: int | str, speed: float,
               spectrum: int | str = 0, track_class: int = FRA_DEFAULT_CLASS) -> TrackGenerator:
    """The internal track for FMU-style parameters (each integer code, or its name).

    Parameters
    ----------
    track_a
        ORE B176 coefficient A, used by the ORE spectrum [m rad].
    seed
        Seed of the realisation.
    normalisation
        1 or "one-sided", 2 or "paper".
    speed
        Vehicle speed, which sets the grid below 18.9 km/h [m/s].
    spectrum
        0 or "ore" (ORE B176), 1 or "fra" (FRA class), 2 or "tbt3352" (TB/T 3352-2014).
    track_class
        FRA track class 1-6, used by the FRA spectrum.
    """
    if isinstance(normalisation, (int, np.integer)) and not isinstance(normalisation, bool):
        if normalisation not in (1, 2):
            raise ParameterError("track.normalisation", normalisation, "",
                                 "1 (one-sided per rad/m) or 2 (the paper's eq. 47)")
        normalisation = NORMALISATIONS[normalisation - 1]
    if isinstance(spectrum, (int, np.integer)) and not isinstance(spectrum, bool):
        if not 0 <= spectrum < len(SPECTRA):
            raise ParameterError("track.spectrum", spectrum, "",
                                 "0 (ORE B176), 1 (FRA class) or 2 (TB/T 3352-2014)")
        spectrum = SPECTRA[spectrum]
    if not (isinstance(track_a, (int, float)) and math.isfinite(track_a)
            and 0 <= track_a <= MAX_TRACK_A):
        raise ParameterError("track.A", track_a, "m.rad", f"from 0 to {MAX_TRACK_A:g} m.rad")
    if not (isinstance(seed, (int, np.integer)) and 0 <= seed <= MAX_SEED):
        raise ParameterError("track.seed", seed, "", f"an integer from 0 to {MAX_SEED}")
    speed = check_speed(speed)
    if spectrum == "fra" and track_class not in FRA_CLASSES:
        raise ParameterError("track.class", track_class, "", "an FRA track class 1 to 6")
    return TrackGenerator(make_spectrum(spectrum, track_a=track_a, track_class=track_class),
                          seed, normalisation, grid_spacing_for(speed))
