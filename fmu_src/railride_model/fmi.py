"""The pythonfmu adapter: FMI 2.0 co-simulation variables on top of VehicleSimulator.

The adapter owns no physics. It maps the FMI variables onto
:class:`~.parameters.VehicleParameters`, the track generator and
:class:`~.simulation.VehicleSimulator`, and it patches gaps of pythonfmu 0.7:
units (every Real declares one, listed in ``UnitDefinitions``), ``min``/``max`` of the
parameters whose constraint is a range, and ``ModelStructure/InitialUnknowns``.

The FMU's native bridge (``fmu_src/railride_bridge``) drives this class and checks every
FMI call; the slave only raises: a bad parameter raises
:class:`~.parameters.ParameterError` (naming the parameter, its value, its unit and the
constraint) when initialisation ends, which the bridge returns as fmi2Error with that
message. The Real variables live in one array, :attr:`RailVehicle.fmi_reals`, so that the
bridge reads the outputs without calling Python (its protocol's ``fmi_mirrored_reals``).
"""

from __future__ import annotations

from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment

from .interface import OTHER_REAL_UNITS, VEHICLE_VARIABLES, simulator_from_values
from .parameters import MAX_BENDING_FREQUENCY_HZ, UNITS, VehicleParameters, as_typed
from .simulation import (AHEAD_STEPS, MAX_SEED, MAX_TRACK_A, SPEED_RANGE_KMH, VehicleSimulator,
                         output_table)
from .track import FRA_CLASSES, FRA_DEFAULT_CLASS, SPECTRA, TRACK_QUALITY_A
from .vehicle import VehicleModel

#: FMI unit name -> exponents of the SI base units (kg, m, s, rad)
UNIT_DEFINITIONS = {
    "m": {"m": 1},
    "rad": {"rad": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "s": {"s": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "m.rad": {"m": 1, "rad": 1},
    "Hz": {"s": -1},
    "1": {},
}


def complete_model_description(root: Element) -> Element:
    """pythonfmu's model description with ``UnitDefinitions`` and ``InitialUnknowns`` added."""
    position = list(root).index(root.find("CoSimulation")) + 1
    units = Element("UnitDefinitions")
    for name, exponents in UNIT_DEFINITIONS.items():
        SubElement(SubElement(units, "Unit", name=name), "BaseUnit",
                   {k: str(v) for k, v in exponents.items()})
    root.insert(position, units)
    structure = root.find("ModelStructure")
    outputs = structure.find("Outputs")
    initial = SubElement(structure, "InitialUnknowns")
    for unknown in outputs:
        SubElement(initial, "Unknown", index=unknown.get("index"))
    return root


def _set_bounds(node: Element, kind: str, bounds: tuple) -> Element:
    for attribute, bound in zip(("min", "max"), bounds):
        if bound is not None:
            node.find(kind).set(attribute, repr(bound))
    return node


class UnitReal(Real):
    """A pythonfmu Real that declares its unit and, optionally, its (inclusive) min and max."""

    def __init__(self, name: str, unit: str, bounds: tuple = (None, None), **kwargs):
        super().__init__(name, **kwargs)
        if unit not in UNIT_DEFINITIONS:
            raise KeyError(f"unit {unit!r} of {name} has no UnitDefinition")
        self.unit, self.bounds = unit, bounds

    def to_xml(self) -> Element:
        node = super().to_xml()
        node.find("Real").set("unit", self.unit)
        return _set_bounds(node, "Real", self.bounds)


class BoundedInteger(Integer):
    """A pythonfmu Integer with an (inclusive) min and max."""

    def __init__(self, name: str, bounds: tuple = (None, None), **kwargs):
        super().__init__(name, **kwargs)
        self.bounds = bounds

    def to_xml(self) -> Element:
        return _set_bounds(super().to_xml(), "Integer", self.bounds)


#: declared (min, max) of the parameters whose constraint is a range; a positive quantity
#: declares min 0 (FMI bounds are inclusive; the FMU also refuses 0 itself)
PARAMETER_BOUNDS = {"speed": tuple(v / 3.6 for v in SPEED_RANGE_KMH), "track.A": (0.0, MAX_TRACK_A),
                    "track.seed": (0, MAX_SEED), "track.normalisation": (1, 2),
                    "track.spectrum": (0, len(SPECTRA) - 1),
                    "track.class": (min(FRA_CLASSES), max(FRA_CLASSES)),
                    "carbody.point_x": (0.0, None),
                    **{name: (0.0, None) for name in VEHICLE_VARIABLES},
                    "carbody.bending_frequency": (0.0, MAX_BENDING_FREQUENCY_HZ)}


class RailVehicle(Fmi2Slave):
    """Four-axle railway vehicle, vertical plane, on ORE B176 track irregularities."""

    author = "railride developers"
    description = ("Four-axle passenger car (carbody and two bogies, bounce and pitch) on "
                   "Kelvin-Voigt primary and secondary suspensions, excited by ORE B176 vertical "
                   "track irregularities (Dumitriu & Ghe\u0163i 2015)")
    license = "MIT"
    version = "0.1.0"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=60.0, step_size=0.002)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        defaults = VehicleParameters()
        model = VehicleModel(defaults)
        self._values: dict[str, float | int | bool] = {
            "speed": 160 / 3.6,
            "track.A": TRACK_QUALITY_A["good"],
            "track.seed": 1,
            "track.external": False,
            "track.normalisation": 1,
            "track.spectrum": 0,
            "track.class": FRA_DEFAULT_CLASS,
            "carbody.point_x": 0.0,
        }
        for name, (field, _) in VEHICLE_VARIABLES.items():
            self._values[name] = getattr(defaults, field)
        self._sim: VehicleSimulator | None = None
        self._start_time = 0.0
        self._force = [0.0, 0.0]
        self._track_in = [0.0] * 8
        self._register_parameters()
        self._register_inputs()
        outputs = output_table(model, model.point_centre)[0]
        first = len(self.vars)
        for i, out in enumerate(outputs):
            self.register_variable(UnitReal(
                out.name, out.unit, causality=Fmi2Causality.output,
                variability=Fmi2Variability.continuous, description=out.description,
                getter=lambda i=i: float(self._y[i])), nested=False)
        #: the bridge protocol: Reals by value reference; the outputs are always current there
        self.fmi_reals = np.zeros(len(self.vars))
        self.fmi_mirrored_reals = tuple(range(first, first + len(outputs)))
        self._y = self.fmi_reals[first:first + len(outputs)]
        self._output_refs = list(self.fmi_mirrored_reals)
        refs = {v.name: vr for vr, v in self.vars.items()}
        self._force_refs = [refs["actuator.force_front"], refs["actuator.force_rear"]]
        self._track_refs = [refs[f"track.{k}_axle{j + 1}_in"] for k in "zv" for j in range(4)]

    # -- variables --------------------------------------------------------
    def _parameter(self, var_type, name, description, unit=None):
        def setter(value, name=name):
            self._values[name] = value

        kwargs = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                      description=description, getter=lambda name=name: self._values[name],
                      setter=setter)
        bounds = PARAMETER_BOUNDS.get(name, (None, None))
        if var_type is UnitReal:
            var = UnitReal(name, unit, bounds, **kwargs)
        elif var_type is Integer:
            var = BoundedInteger(name, bounds, **kwargs)
        else:
            var = var_type(name, **kwargs)
        self.register_variable(var, nested=False)

    def _register_parameters(self):
        self._parameter(UnitReal, "speed", "Vehicle speed V", OTHER_REAL_UNITS["speed"])
        self._parameter(UnitReal, "track.A", "ORE B176 track quality coefficient A of eq. (39): "
                        "4.032e-7 good, 1.080e-6 poor", OTHER_REAL_UNITS["track.A"])
        self._parameter(Integer, "track.seed", "Seed of the track realisation")
        self._parameter(Boolean, "track.external", "false: internal ORE B176 track; true: the axle "
                        "inputs track.z_axle*_in, track.v_axle*_in drive the vehicle (held over a step)")
        self._parameter(Integer, "track.normalisation", "Reading of the ORE B176 PSD: 1 one-sided "
                        "per rad/m; 2 the paper's eq. (47), variance smaller by pi")
        self._parameter(Integer, "track.spectrum", "Track spectrum of the internal track: 0 ORE "
                        "B176 (track.A), 1 FRA class (track.class), 2 TB/T 3352-2014 (Chinese "
                        "high-speed ballastless track), all vertical profile")
        self._parameter(Integer, "track.class", "FRA track class 1-6 (track.spectrum = 1); "
                        "default 6")
        self._parameter(UnitReal, "carbody.point_x", "Abscissa of the point of carbody.acc_point, "
                        "from the carbody's front end (paper eq. 35); default 0, the front end",
                        OTHER_REAL_UNITS["carbody.point_x"])
        for name, (field, description) in VEHICLE_VARIABLES.items():
            self._parameter(UnitReal, name, description, UNITS[field])

    def _register_inputs(self):
        def real_input(name, unit, description, store, i):
            def setter(value):
                store[i] = value

            self.register_variable(UnitReal(
                name, unit, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                description=description, getter=lambda: store[i], setter=setter), nested=False)

        real_input("actuator.force_front", "N", "Secondary actuator force, front bogie: lifts "
                   "the carbody, pushes the bogie down", self._force, 0)
        real_input("actuator.force_rear", "N", "Secondary actuator force, rear bogie: lifts "
                   "the carbody, pushes the bogie down", self._force, 1)
        for j in range(4):
            real_input(f"track.z_axle{j + 1}_in", "m", f"External track displacement at axle "
                       f"{j + 1} (track.external = true)", self._track_in, j)
        for j in range(4):
            real_input(f"track.v_axle{j + 1}_in", "m/s", f"External track vertical velocity at "
                       f"axle {j + 1} (track.external = true)", self._track_in, 4 + j)

    # -- model description --------------------------------------------------
    def to_xml(self, model_options=dict()) -> Element:
        return complete_model_description(super().to_xml(model_options))

    # -- life cycle ---------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._start_time = float(start_time)

    def exit_initialization_mode(self):
        # a bad parameter raises ParameterError, which names it, its value, unit and constraint
        self._sim = simulator_from_values(self._values)
        if self._sim.track is None:  # external track: start from the inputs set by now
            self._sim.set_track_inputs(self._track_in[:4], self._track_in[4:])
        self._sim.initialise(self._start_time)
        self._refresh_outputs()

    def _refresh_outputs(self):
        self._sim.write_outputs(self._y)

    def do_step(self, current_time, step_size):
        sim = self._sim
        sim.set_force(self._force)
        if sim.track is None:
            sim.set_track_inputs(self._track_in[:4], self._track_in[4:])
        sim.step(current_time, step_size)
        if not sim.write_outputs(self._y):
            raise FloatingPointError(f"non-finite output at t = "
                                     f"{as_typed(current_time + step_size)!r} s")
        return True

    # -- the steps the bridge's host takes itself (railride_bridge: the engine) -------------
    #: the engine's largest sizes: states (flexible carbody with Maxwell dampers: 16), track
    #: signals, steps of a block
    fmi_engine_capacity = (16, 8, AHEAD_STEPS)

    def fmi_engine(self, current_time, step_size):
        """(the simulator's :class:`~.simulation.Engine` for steps of ``step_size`` [s] from
        ``current_time`` [s] on, the value references of its held inputs, their values)."""
        engine = self._sim.engine(current_time, step_size)
        if self._sim.track is None:
            return engine, self._track_refs + self._force_refs, self._track_in + self._force
        return engine, self._force_refs, list(self._force)

    def fmi_prefetch(self):
        """While the bridge's host steps: the track of the engine after the last one
        (:meth:`~.simulation.VehicleSimulator.prefetch`)."""
        self._sim.prefetch()

    def fmi_advance(self, steps, time, x, previous):
        """The bridge's host took ``steps`` steps of :meth:`fmi_engine` itself, reaching the
        state ``x`` and the track signals ``previous`` at ``time`` [s] (the outputs it wrote
        into :attr:`fmi_reals`)."""
        self._sim.take_steps(steps, time, x, previous)

    def get_real(self, vrs):
        # under pythonfmu's binary, one batched call of every output per step: one conversion
        if vrs == self._output_refs:
            return self._y.tolist()
        # any other request: no per-variable type checks
        return [self.vars[vr].getter() for vr in vrs]

    # -- FMU state ------------------------------------------------------------
    def _get_fmu_state(self):
        return {"values": dict(self._values), "force": list(self._force),
                "track_in": list(self._track_in), "start_time": self._start_time,
                "y": self._y.copy(),
                "sim": None if self._sim is None else self._sim.snapshot()}

    def _set_fmu_state(self, state):
        self._values = dict(state["values"])
        self._force[:] = state["force"]
        self._track_in[:] = state["track_in"]
        self._start_time = state["start_time"]
        self._y[:] = state["y"]
        if state["sim"] is not None:
            if self._sim is None:
                self._sim = simulator_from_values(self._values)
            self._sim.restore(state["sim"])
