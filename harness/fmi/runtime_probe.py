"""What runs inside the FMU, run once outside it: the probe of :mod:`railride.fmi.runtime`.

This file is a script for a subprocess of the building Python started with ``-I -S`` (no
site, no user or environment settings), and a module for the FMU's own interpreter in
``tests/test_runtime.py``. It imports nothing at module level but ``sys``, so that what it
reports is what the model and the bridge import, not what the probe does.

:func:`workload` drives the pythonfmu slave ``railride_model.fmi.RailVehicle`` through
``railride_bridge.bridge.Bridge`` (the Python half of the native bridge) over every code path the
FMU has: default parameters, every internal track spectrum, the external track, the flexible
carbody with Maxwell dampers, the engine the bridge's host steps with, a bad parameter (its ``ParameterError`` message) and an
unexpected exception (its formatted traceback), ``get_state``/``set_state``, ``reset``, and
steps of varying size with changing actuator forces. It returns the outputs of every step.

As a script::

    python -I -S -X utf8 runtime_probe.py REPORT PATH... -- MODULE...

puts each ``PATH`` on ``sys.path``, imports each ``MODULE`` (the server's modules), runs
:func:`workload`, and writes to ``REPORT`` the ``repr`` of a dict: ``modules`` (name -> the
``__file__`` of every module in ``sys.modules``, None for built-in and frozen ones without a
file), ``maps`` (the files mapped in the process, from ``/proc/self/maps``) and ``outputs``.
"""

import sys

#: (name, parameter changes) of the runs of :func:`workload`
SCENARIOS = (
    ("default", {}),
    ("fra", {"track.spectrum": 1}),
    ("tbt3352", {"track.spectrum": 2}),
    ("external", {"track.external": True}),
    ("flexible_maxwell", {"carbody.bending_frequency": 8.0,
                          "secondary.damper_series_stiffness": 1e7}),
)
#: steps per run, and the step sizes cycled through [s]
N_STEPS = 40
STEP_SIZES = (0.002, 0.002, 0.001, 0.005)


def _check(status, what):
    if status != 0:
        raise RuntimeError(f"{what} returned FMI status {status}, expected 0 (ok)")


class _Instance:
    """One Bridge with the value references of its variables by name."""

    def __init__(self, np, bridge_class, name):
        self.np = np
        self.bridge = bridge_class("railride_model.fmi", "RailVehicle", name, "", False, True,
                                   "the runtime probe")
        self.refs = {v.name: vr for vr, v in self.bridge.vars.items()}
        self.outputs = np.array(self.bridge.slave.fmi_mirrored_reals, dtype=np.uint32)

    def set(self, changes):
        np, bridge = self.np, self.bridge
        for name, value in changes.items():
            vrs = memoryview(np.array([self.refs[name]], dtype=np.uint32))
            if isinstance(value, bool):
                status = bridge.set_boolean(vrs, memoryview(np.array([value], dtype=np.intc)))
            elif isinstance(value, int):
                status = bridge.set_integer(vrs, memoryview(np.array([value], dtype=np.intc)))
            else:
                status = bridge.set_real(vrs, memoryview(np.array([value], dtype=np.float64)))
            _check(status, f"setting {name} = {value!r}")

    def initialise(self):
        bridge = self.bridge
        _check(bridge.setup_experiment(False, 0.0, 0.0, False, 0.0), "setup_experiment")
        _check(bridge.enter_initialization_mode(), "enter_initialization_mode")
        return bridge.exit_initialization_mode()

    def run(self, n_steps, external):
        """``n_steps`` steps from the current time; the outputs (read as C does) of each."""
        np, bridge = self.np, self.bridge
        forces = memoryview(np.array([self.refs["actuator.force_front"],
                                      self.refs["actuator.force_rear"]], dtype=np.uint32))
        track = memoryview(np.array([self.refs[f"track.{q}_axle{j}_in"] for q in "zv"
                                     for j in range(1, 5)], dtype=np.uint32))
        rows = []
        for k in range(n_steps):
            t = bridge.time
            _check(bridge.set_real(forces, memoryview(np.array(
                [300.0 * np.sin(7.0 * t), -250.0 * np.cos(5.0 * t)]))), "set_real forces")
            if external:
                phase = 2.0 * np.pi * 3.0 * t + np.arange(4)
                _check(bridge.set_real(track, memoryview(np.concatenate(
                    [1e-3 * np.sin(phase), 1e-3 * 2.0 * np.pi * 3.0 * np.cos(phase)]))),
                    "set_real track")
            _check(bridge.do_step(t, STEP_SIZES[k % len(STEP_SIZES)], True), f"do_step at {t}")
            if not bridge.valid[self.outputs].all():
                raise RuntimeError("outputs not valid after a step")
            rows.append([float(x) for x in bridge.reals[self.outputs]])
        return rows


def _messages(bridge):
    messages = [message for status, _, message in bridge.log if status >= 3]
    bridge.log.clear()
    return messages


def workload():
    """Run every code path of the FMU; ``{run name: [[output of each step]...]}``."""
    import numpy as np
    from railride_bridge.bridge import Bridge

    outputs = {}
    for name, changes in SCENARIOS:
        instance = _Instance(np, Bridge, name)
        instance.set(changes)
        _check(instance.initialise(), f"{name}: exit_initialization_mode")
        outputs[name] = instance.run(N_STEPS, changes.get("track.external", False))
        _check(instance.bridge.terminate(), "terminate")

    # the engine the host steps with, and its steps handed back
    instance = _Instance(np, Bridge, "engine")
    _check(instance.initialise(), "engine: exit_initialization_mode")
    outputs["engine"] = instance.run(2, False)
    step = STEP_SIZES[0]
    engine = instance.bridge.engine(instance.bridge.time, step)
    if engine is None:
        raise RuntimeError("the slave gave the bridge no engine")
    instance.bridge.advance(1, instance.bridge.time + step, engine[0].x, engine[0].previous)

    # a saved state restored gives the same steps again
    instance = _Instance(np, Bridge, "state")
    _check(instance.initialise(), "state: exit_initialization_mode")
    first = instance.run(N_STEPS // 2, False)
    saved = instance.bridge.get_state()
    if saved is None:
        raise RuntimeError(f"get_state failed: {_messages(instance.bridge)}")
    second = instance.run(N_STEPS // 2, False)
    _check(instance.bridge.set_state(saved), "set_state")
    if instance.run(N_STEPS // 2, False) != second:
        raise RuntimeError("the steps after set_state differ from those after get_state")
    outputs["state"] = first + second

    # a bad parameter: the ParameterError message; then reset and a valid run
    bridge = instance.bridge
    _check(bridge.reset(), "reset")
    instance.set({"carbody.mass": 0.0})
    if instance.initialise() != 3 or not any("carbody.mass" in m for m in _messages(bridge)):
        raise RuntimeError("carbody.mass = 0 was not refused with a message naming it")
    _check(bridge.reset(), "reset after the error")
    _check(instance.initialise(), "exit_initialization_mode after reset")
    outputs["reset"] = instance.run(N_STEPS // 2, False)

    # an unexpected exception (TypeError: a value that is no number) formats a traceback
    vrs = memoryview(np.array([instance.refs["actuator.force_front"]], dtype=np.uint32))
    if bridge.set_real(vrs, (None,)) != 3 or not any(
            "Traceback" in m for m in _messages(bridge)):
        raise RuntimeError("an unexpected exception was not reported with its traceback")
    return outputs


def _mapped_files():
    with open("/proc/self/maps") as maps:
        fields = (line.split(None, 5) for line in maps)
        return sorted({f[5].strip() for f in fields if len(f) == 6 and f[5].startswith("/")})


def main(argv):
    report, rest = argv[0], argv[1:]
    split = rest.index("--")
    sys.path.extend(rest[:split])
    for name in rest[split + 1:]:
        __import__(name)
    outputs = workload()
    modules = {name: getattr(module, "__file__", None)
               for name, module in sorted(sys.modules.items()) if module is not None}
    with open(report, "w", encoding="utf-8") as out:
        out.write(repr({"modules": modules, "maps": _mapped_files(), "outputs": outputs}))


if __name__ == "__main__":
    main(sys.argv[1:])
