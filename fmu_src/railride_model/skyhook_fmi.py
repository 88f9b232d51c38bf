"""The pythonfmu adapter of the Skyhook FMU: FMI 2.0 co-simulation variables on top of
:class:`~.skyhook.SkyhookController`.

Like :mod:`.fmi` for the vehicle, the adapter owns no physics: parameters ``skyhook.gain``
[N.s/m], ``actuator.time_constant`` [s] and ``actuator.force_limit`` [N] (checked when
initialisation ends; a bad one is fmi2Error with a message naming it), inputs
``carbody.vel_front``/``_rear`` [m/s], outputs ``actuator.force_front``/``_rear`` [N], the
vehicle FMU's inputs of the same names. The outputs are the actuators' forces at the end of
the last step (0 at initialisation), so they do not depend on the inputs of the same instant:
the controller has no direct feedthrough and any master's order of evaluation gives the same
numbers.
"""

from __future__ import annotations

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.default_experiment import DefaultExperiment

from .fmi import UnitReal, complete_model_description
from .parameters import as_typed
from .skyhook import (SKYHOOK_INPUTS, SKYHOOK_OUTPUTS, SKYHOOK_PARAMETERS, SkyhookController,
                      SkyhookParameters)


class Skyhook(Fmi2Slave):
    """Skyhook control of a railway vehicle's secondary suspension, one actuator per bogie."""

    author = "railride developers"
    description = ("Skyhook controller of the secondary suspension: per bogie the actuator "
                   "force -C v on the carbody's absolute vertical velocity above the pivot, "
                   "through a saturation and a first-order actuator lag")
    license = "MIT"
    version = "0.1.0"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=60.0, step_size=0.002)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._values = {name: 0.0 for name in SKYHOOK_PARAMETERS}
        self._velocity = [0.0, 0.0]
        self._force = [0.0, 0.0]
        self._controller: SkyhookController | None = None
        for name, (_, unit, description) in SKYHOOK_PARAMETERS.items():
            def setter(value, name=name):
                self._values[name] = value

            self.register_variable(UnitReal(
                name, unit, (0.0, None), causality=Fmi2Causality.parameter,
                variability=Fmi2Variability.fixed, description=description,
                getter=lambda name=name: self._values[name], setter=setter), nested=False)
        for i, name in enumerate(SKYHOOK_INPUTS):
            def set_velocity(value, i=i):
                self._velocity[i] = value

            self.register_variable(UnitReal(
                name, "m/s", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                description=f"Carbody absolute vertical velocity above the {name[12:]} bogie "
                            "pivot, positive up", getter=lambda i=i: self._velocity[i],
                setter=set_velocity), nested=False)
        for i, name in enumerate(SKYHOOK_OUTPUTS):
            self.register_variable(UnitReal(
                name, "N", causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                description=f"Actuator force, {name[15:]} bogie: lifts the carbody, pushes the "
                            "bogie down", getter=lambda i=i: self._force[i]), nested=False)

    def to_xml(self, model_options=dict()):
        return complete_model_description(super().to_xml(model_options))

    def exit_initialization_mode(self):
        # a bad parameter raises ParameterError, which names it, its value, unit and constraint
        self._controller = SkyhookController(SkyhookParameters(**{
            field: self._values[name] for name, (field, _, _) in SKYHOOK_PARAMETERS.items()}))
        self._controller.initialise()
        self._force[:] = self._controller.force.tolist()

    def do_step(self, current_time, step_size):
        if not all(math.isfinite(v) for v in self._velocity):
            raise FloatingPointError(f"non-finite input carbody.vel_front/_rear = "
                                     f"{self._velocity} m/s at t = {as_typed(current_time)!r} s")
        self._force[:] = self._controller.step(self._velocity, step_size).tolist()
        return True
