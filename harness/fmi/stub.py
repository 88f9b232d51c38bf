"""Stub FMUs with the RailVehicle interface and no physics, for harness tests and benchmarks.

``scripted``: output i at the communication point t is ``sin((i + 1) t) + i`` (initialisation
included), so every value is known and distinct; parameters ``fail_at`` (the FMU logs an error
and discards the step that starts at or after it [s]) and ``step_delay`` (wall time slept per step
[s]) drive the failure and signal tests, and track seed 13 makes a step from t = 0.1 s on
raise IndexError (a fault in the model's code, which the bridge reports with its Python
traceback: the sweep's fault tests pick it per point by its seed). ``noop``: the same Real
outputs and a ``do_step`` that does nothing; built with pythonfmu's own binary
(``native=False``) and its default ``get_real``, it is the floor that ``railride bench``
measures the real FMU against.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from pathlib import Path

OUTPUTS = (
    ("carbody.acc_centre", "m/s2"), ("carbody.acc_front", "m/s2"),
    ("carbody.acc_rear", "m/s2"), ("carbody.acc_point", "m/s2"),
    ("carbody.bounce", "m"), ("carbody.pitch", "rad"), ("carbody.bending", "m"),
    ("carbody.vel_front", "m/s"), ("carbody.vel_rear", "m/s"),
    ("bogie_front.bounce", "m"), ("bogie_front.pitch", "rad"),
    ("bogie_rear.bounce", "m"), ("bogie_rear.pitch", "rad"),
    ("secondary.deflection_front", "m"), ("secondary.deflection_rear", "m"),
    *((f"primary.deflection_axle{i}", "m") for i in range(1, 5)),
    *((f"track.z_axle{i}", "m") for i in range(1, 5)),
)

_SOURCE = '''
import math
import time
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

OUTPUTS = {outputs!r}
UNITS = {{"m": {{"m": 1}}, "rad": {{"rad": 1}}, "m/s": {{"m": 1, "s": -1}},
          "m/s2": {{"m": 1, "s": -2}}, "s": {{"s": 1}}, "m.rad": {{"m": 1, "rad": 1}},
          "N.s/m": {{"kg": 1, "s": -1}}, "N": {{"kg": 1, "m": 1, "s": -2}}}}
SCRIPTED = {scripted!r}
# pythonfmu 0.7 drops a reference to this module's globals per instantiation (see fmu_build)
_PYTHONFMU_REFCOUNT_GUARD = [globals()] * 10_000


class UnitReal(Real):
    def __init__(self, name, unit, **kwargs):
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self):
        node = super().to_xml()
        node.find("Real").set("unit", self.unit)
        return node


class {class_name}(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y = [0.0] * len(OUTPUTS)
        for i, (name, unit) in enumerate(OUTPUTS):
            self.register_variable(UnitReal(name, unit, causality=Fmi2Causality.output,
                                            getter=lambda i=i: self.y[i]), nested=False)
        self.p = {{"speed": 160 / 3.6, "track.A": 4.032e-7, "track.seed": 1,
                  "secondary.damping": 34440.0, "fail_at": -1.0, "step_delay": 0.0}}
        for name, unit in (("speed", "m/s"), ("track.A", "m.rad"), ("secondary.damping", "N.s/m"),
                           ("fail_at", "s"), ("step_delay", "s")):
            self._parameter(UnitReal(name, unit, **self._access(name)))
        self._parameter(Integer("track.seed", **self._access("track.seed")))

    def _access(self, name):
        def setter(value):
            self.p[name] = value
        return dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                    getter=lambda: self.p[name], setter=setter)

    def _parameter(self, variable):
        self.register_variable(variable, nested=False)

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        units = Element("UnitDefinitions")
        for name, exponents in UNITS.items():
            SubElement(SubElement(units, "Unit", name=name), "BaseUnit",
                       {{k: str(v) for k, v in exponents.items()}})
        root.insert(list(root).index(root.find("CoSimulation")) + 1, units)
        return root

    def exit_initialization_mode(self):
        if SCRIPTED:
            self._outputs_at(0.0)

    def _outputs_at(self, t):
        self.y = [math.sin((i + 1) * t) + i for i in range(len(OUTPUTS))]

    def do_step(self, current_time, step_size):
        if not SCRIPTED:
            return True
        if self.p["track.seed"] == 13 and current_time >= 0.1:
            return OUTPUTS[len(OUTPUTS)]
        if 0 <= self.p["fail_at"] <= current_time:
            self.log(f"stub failure at t = {{current_time!r}} s", Fmi2Status.error)
            return False
        if self.p["step_delay"] > 0:
            time.sleep(self.p["step_delay"])
        self._outputs_at(current_time + step_size)
        return True
'''


def expected_outputs(n_steps: int, step_size_s: float):
    """Samples of the scripted stub at t = k*h, k = 0 .. n_steps: (n_steps + 1, 23).

    Evaluated with the FMU's own arithmetic (t = k*h + h after step k) and ``math.sin``
    (numpy's sin may differ in the last bit), so a lossless log reproduces it exactly.
    """
    import numpy as np

    times = [0.0] + [k * step_size_s + step_size_s for k in range(n_steps)]
    return np.array([[math.sin((i + 1) * t) + i for i in range(len(OUTPUTS))] for t in times])


def build_stub_fmu(out_dir: str | Path, kind: str = "scripted", native: bool = True,
                   outputs: Sequence[tuple[str, str]] = OUTPUTS) -> Path:
    """Build the ``scripted`` or ``noop`` stub FMU into ``out_dir`` and return its path.

    Like railride's own FMU, with the native bridge (``native=False``: pythonfmu's binary),
    machine-bound: stubs are for this machine's tests and benchmarks.

    Parameters
    ----------
    outputs
        (name, unit) of each Real output, by default the RailVehicle FMU's; units from ``m``,
        ``rad``, ``m/s``, ``m/s2``, ``s``, ``m.rad``, ``N``, ``N.s/m``.
    """
    from railride.fmi.bridge import bridge_hash, build_with_bridge

    class_name = {"scripted": "ScriptedStub", "noop": "NoOpStub"}[kind]
    out_dir = Path(out_dir)
    source_dir = out_dir / f"{kind}_source"
    source_dir.mkdir(parents=True, exist_ok=True)
    # a distinct module name per kind: pythonfmu finds the slave through sys.modules
    script = source_dir / f"railride_stub_{kind}.py"
    source = _SOURCE.format(outputs=tuple(outputs), scripted=kind == "scripted", class_name=class_name)
    script.write_text(source)
    tag = hashlib.sha256((source + bridge_hash()).encode()).hexdigest()[:12]
    return build_with_bridge(script, out_dir / f"{class_name}.fmu", tag=tag, native=native)
