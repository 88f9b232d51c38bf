"""The FMU's runtime: serves one host's FMI calls for one instance (see __init__.py).

``runtime.c`` starts Python and calls :func:`main`, which reads requests from the socket on
descriptor 3 until the host closes it, answers each with the call's status, the log messages
and the call's results, and keeps the shared memory on descriptor 4 current (bridge.h has the
layout): the instance's Reals with their valid flags, and the engine with which the host takes
steps itself. Only the standard library is imported before the first request, so that a missing
package is reported to the host by fmi2Instantiate instead of ending the process.
"""

from __future__ import annotations

import mmap
import os
import struct
import sys
import traceback
import warnings

SOCKET_FD, MEMORY_FD = 3, 4
PROTOCOL = 3
OK, WARNING, DISCARD, ERROR, FATAL = range(5)
(INSTANTIATE, SET_DEBUG_LOGGING, SETUP_EXPERIMENT, ENTER_INITIALIZATION_MODE,
 EXIT_INITIALIZATION_MODE, TERMINATE, RESET, DO_STEP, GET_REAL, GET_INTEGER, GET_BOOLEAN,
 GET_STRING, SET_REAL, SET_INTEGER, SET_BOOLEAN, SET_STRING, GET_STATE, SET_STATE, FREE_STATE,
 REAL_STATUS, BOOLEAN_STATUS, ENGINE) = range(1, 23)
#: the bridge's states by their code in a reply (bridge.h, enum bridge_state)
STATE_CODES = {"instantiated": 0, "initialization mode": 1, "step mode": 2, "terminated": 3,
               "error": 4}
LAYOUT = struct.Struct("<26I")            # bridge_layout
ENGINE_HEAD = struct.Struct("<QIIIIIIdd") # bridge_engine
ENGINE_OFFSET, DATA_OFFSET = 128, 256
#: after these the host's engine is void: they may change the slave's state (a set the host
#: took itself changes only the engine's held inputs, which the host has set already)
_VOID_ENGINE = (INSTANTIATE, EXIT_INITIALIZATION_MODE, TERMINATE, RESET, DO_STEP, SET_REAL,
                SET_INTEGER, SET_BOOLEAN, SET_STRING, SET_STATE)
_U32, _I32, _F64 = struct.Struct("<I"), struct.Struct("<i"), struct.Struct("<d")
_HEAD = struct.Struct("<IIdI")            # request: op, steps served, their time, inputs set
_REPLY = struct.Struct("<iIdI")           # reply: status, state, time, number of messages


class Reader:
    """The fields of a request, in order."""

    def __init__(self, data: bytes):
        self.data, self.at = memoryview(data), 0

    def _unpack(self, form: struct.Struct):
        value = form.unpack_from(self.data, self.at)[0]
        self.at += form.size
        return value

    def u32(self) -> int:
        return self._unpack(_U32)

    def i32(self) -> int:
        return self._unpack(_I32)

    def f64(self) -> float:
        return self._unpack(_F64)

    def text(self) -> str:
        n = self.u32()
        value = bytes(self.data[self.at:self.at + n]).decode("utf-8", "replace")
        self.at += n
        return value

    def array(self, form: str, n: int) -> memoryview:
        size = 4 if form in "Ii" else 8
        view = self.data[self.at:self.at + n * size].cast(form)
        self.at += n * size
        return view


class Writer:
    """A reply's payload."""

    def __init__(self):
        self.data = bytearray()

    def u32(self, value: int) -> None:
        self.data += _U32.pack(value)

    def f64(self, value: float) -> None:
        self.data += _F64.pack(value)

    def text(self, value: str) -> None:
        encoded = value.encode("utf-8", "replace")
        self.data += _U32.pack(len(encoded)) + encoded


class Server:
    """One instance's bridge, its saved states and the shared memory."""

    def __init__(self):
        self.bridge = None
        #: messages of a call when there is no bridge to hold them
        self.log: list[tuple[int, str, str]] = []
        self.states: dict[int, object] = {}
        self.next_state = 1
        self.memory = None
        self.reals = self.valid = None
        self.published = None
        self.generation = 0
        self.prefetch_due = False  # for the engine written last (idle)
        warnings.showwarning = self._warning

    # -- the shared memory ----------------------------------------------------------------

    def _map(self) -> None:
        import numpy as np

        bridge = self.bridge
        slave = bridge.slave
        n, m, capacity = getattr(slave, "fmi_engine_capacity", (0, 0, 0))
        outputs = list(getattr(slave, "fmi_mirrored_reals", ())) if capacity else []
        inputs = bridge.real_inputs()
        n_reals, q, p = len(bridge.valid), len(outputs), len(inputs)
        offsets, at = {}, DATA_OFFSET
        for name, count, size in (
                ("inputs_vr", p, 4), ("outputs_vr", q, 4), ("held_vr", p, 4), ("x", n, 8),
                ("previous", m, 8), ("held", p, 8), ("phi", n * n, 8), ("g_prev", n * m, 8),
                ("g_next", n * m, 8), ("g_held", n * p, 8), ("c", q * n, 8),
                ("d_next", q * m, 8), ("d_held", q * p, 8), ("ends", capacity, 8),
                ("signals", capacity * m, 8), ("reals", n_reals, 8), ("valid", n_reals, 1)):
            at = (at + 7) // 8 * 8
            offsets[name] = (at, count)
            at += count * size
        size = (at + 4095) // 4096 * 4096
        os.ftruncate(MEMORY_FD, size)
        self.memory = memory = mmap.mmap(MEMORY_FD, size)
        o = {name: offset for name, (offset, _) in offsets.items()}
        LAYOUT.pack_into(memory, 0, PROTOCOL, n_reals, o["reals"], o["valid"], p, o["inputs_vr"],
                         q, o["outputs_vr"], n, m, p, capacity, o["held_vr"], o["x"],
                         o["previous"], o["held"], o["phi"], o["g_prev"], o["g_next"],
                         o["g_held"], o["c"], o["d_next"], o["d_held"], o["ends"], o["signals"],
                         size)
        self.arrays = {name: np.frombuffer(memory, np.uint32 if name.endswith("_vr") else
                                           np.uint8 if name == "valid" else np.float64,
                                           count, offset)
                       for name, (offset, count) in offsets.items()}
        self.arrays["inputs_vr"][:] = inputs
        self.arrays["outputs_vr"][:] = outputs
        self.outputs = np.array(outputs, dtype=np.intp)
        self.capacity = (n, m, p, capacity)
        self.engine = None  # (n, m) of the engine written last

    def _publish(self, op: int) -> None:
        """Copy the Reals and their flags into the shared memory; void the engine after a call
        that may have changed the slave's state."""
        bridge = self.bridge
        if bridge is None or self.memory is None:
            return
        a = self.arrays
        a["reals"][:] = bridge.reals[:len(a["reals"])]
        a["valid"][:] = bridge.valid
        if op in _VOID_ENGINE:
            self._write_engine(None)

    def _write_engine(self, found) -> None:
        """The engine (``Bridge.engine``'s) into the shared memory, or none (None, or one
        larger than the memory holds: the runtime then takes the steps)."""
        a = self.arrays
        n_max, m_max, p_max, capacity = self.capacity
        if found is not None:
            engine, held_vrs, held = found
            n, m, p = len(engine.x), engine.G_next.shape[1], len(held)
            count = engine.count
            if n > n_max or m > m_max or p > p_max or count > capacity:
                found = None
        self.generation += 1
        if found is None:
            self.engine = None
            ENGINE_HEAD.pack_into(self.memory, ENGINE_OFFSET, self.generation, 0, 0, 0, 0, 0, 0,
                             0.0, self.bridge.time)
            return
        a["held_vr"][:p] = held_vrs
        a["held"][:p] = held
        a["x"][:n] = engine.x
        a["previous"][:m] = engine.previous
        for name, matrix in (("phi", engine.Phi), ("g_prev", engine.G_prev),
                             ("g_next", engine.G_next), ("g_held", engine.G_held),
                             ("c", engine.C), ("d_next", engine.D_next),
                             ("d_held", engine.D_held)):
            a[name][:matrix.size] = matrix.ravel()
        if count:
            a["ends"][:count] = engine.ends
            a["signals"][:count * m] = engine.signals.ravel()
        self.engine = (n, m)
        ENGINE_HEAD.pack_into(self.memory, ENGINE_OFFSET, self.generation, 1, n, m, p, count, 0,
                         engine.step_size, self.bridge.time)

    def _sync(self, served: int, time: float) -> None:
        """The host took ``served`` steps of the engine: hand its state to the slave."""
        n, m = self.engine
        a = self.arrays
        self.bridge.reals[self.outputs] = a["reals"][self.outputs]
        self.bridge.advance(served, time, a["x"][:n].copy(), a["previous"][:m].copy())

    # -- requests ---------------------------------------------------------------------------

    def _warning(self, message, category, filename, lineno, file=None, line=None) -> None:
        text = f"{category.__name__}: {message} ({os.path.basename(filename)}:{lineno})"
        (self.bridge.log if self.bridge is not None else self.log).append(
            (WARNING, "logStatusWarning", text))

    def handle(self, request: bytes) -> bytes:
        r = Reader(request)
        op, served, time, n_set = _HEAD.unpack_from(r.data, 0)
        r.at = _HEAD.size
        out = Writer()
        failure = None
        try:
            if served:
                self._sync(served, time)
            if n_set:  # inputs the host took in step mode: after the steps it served
                sets = [(r.u32(), r.f64()) for _ in range(n_set)]
                self.bridge.set_real([vr for vr, _ in sets], [v for _, v in sets])
            status = self.HANDLERS[op](self, r, out)
            self._publish(op)
        except Exception as exc:  # noqa: BLE001 - a bug of the bridge: fatal, with its traceback
            status, out = FATAL, Writer()
            failure = (FATAL, "logStatusFatal", f"operation {op}: the FMU's Python bridge failed: "
                       f"{''.join(traceback.format_exception(exc))}")
        bridge = self.bridge
        log, self.log = self.log, []
        if bridge is not None:
            log += bridge.log
            bridge.log.clear()
        if failure:
            log.append(failure)
        reply = Writer()
        reply.data += _REPLY.pack(status, STATE_CODES.get(getattr(bridge, "state", ""), 0),
                                  getattr(bridge, "time", 0.0), len(log))
        for level, category, message in log:
            reply.data += _I32.pack(level)
            reply.text(category)
            reply.text(message)
        reply.data += out.data
        return bytes(reply.data)

    def instantiate(self, r: Reader, out: Writer) -> int:
        module, cls, name, resources, interpreter = (r.text() for _ in range(5))
        visible, logging_on = r.i32(), r.i32()
        if resources not in sys.path:
            sys.path.insert(0, resources)
        try:
            from .bridge import Bridge

            self.bridge = Bridge(module, cls, name, resources, visible, logging_on, interpreter)
            self._map()
        except Exception as exc:  # noqa: BLE001 - reported to the host, which returns NULL
            self.bridge = None
            self.log.append((ERROR, "logStatusError", "fmi2Instantiate: cannot create the slave: "
                             f"{''.join(traceback.format_exception(exc))}"))
            return ERROR
        return OK

    def set_debug_logging(self, r: Reader, out: Writer) -> int:
        on, n = r.i32(), r.u32()
        return self.bridge.set_debug_logging(on, tuple(r.text() for _ in range(n)))

    def setup_experiment(self, r: Reader, out: Writer) -> int:
        return self.bridge.setup_experiment(r.i32(), r.f64(), r.f64(), r.i32(), r.f64())

    def _plain(method: str):
        def handler(self, r: Reader, out: Writer) -> int:
            return getattr(self.bridge, method)()
        return handler

    def do_step(self, r: Reader, out: Writer) -> int:
        return self.bridge.do_step(r.f64(), r.f64(), bool(r.i32()))

    def _get(method: str, form: str):
        def handler(self, r: Reader, out: Writer) -> int:
            n = r.u32()
            vrs = r.array("I", n)
            values = bytearray((4 if form == "i" else 8) * n)
            status = getattr(self.bridge, method)(vrs, memoryview(values).cast(form))
            out.data += values
            return status
        return handler

    def get_string(self, r: Reader, out: Writer) -> int:
        n = r.u32()
        status = self.bridge.get_string(r.array("I", n))
        if status <= WARNING:
            for s in self.bridge.strings:
                out.text(s)
        return status

    def _set(method: str, form: str):
        def handler(self, r: Reader, out: Writer) -> int:
            n = r.u32()
            vrs = r.array("I", n)
            return getattr(self.bridge, method)(vrs, r.array(form, n))
        return handler

    def set_string(self, r: Reader, out: Writer) -> int:
        n = r.u32()
        vrs = r.array("I", n)
        return self.bridge.set_string(vrs, tuple(r.text() for _ in range(n)))

    def get_state(self, r: Reader, out: Writer) -> int:
        self.states.pop(r.u32(), None)
        saved = self.bridge.get_state()
        if saved is None:
            return ERROR
        number = self.next_state
        self.next_state += 1
        self.states[number] = saved
        out.u32(number)
        return OK

    def set_state(self, r: Reader, out: Writer) -> int:
        saved = self.states.get(r.u32())
        if saved is None:
            self.bridge.log.append((ERROR, "logStatusError",
                                    "fmi2SetFMUstate: not a state of this instance"))
            return ERROR
        return self.bridge.set_state(saved)

    def free_state(self, r: Reader, out: Writer) -> int:
        self.states.pop(r.u32(), None)
        return OK

    def real_status(self, r: Reader, out: Writer) -> int:
        status, value = self.bridge.real_status(r.i32())
        out.f64(value)
        return status

    def engine(self, r: Reader, out: Writer) -> int:
        """The host asks for an engine for steps of h from t on (OK), or takes no more steps
        itself (DISCARD: the runtime will take the step)."""
        try:
            found = self.bridge.engine(r.f64(), r.f64()) if self.capacity[3] else None
        except Exception:  # noqa: BLE001 - the step the slave cannot take: the runtime takes
            found = None   # it and reports why (fmi2DoStep's status and message)
        self._write_engine(found)
        self.prefetch_due = self.engine is not None and found[0].count > 0
        return OK if self.engine is not None else DISCARD

    def idle(self) -> None:
        """After a reply, before the next request: while the host takes the steps of a new
        engine, the slave computes what the next one needs (Bridge.prefetch). A failure is
        the next engine's to report, so it is dropped here."""
        if self.prefetch_due:
            self.prefetch_due = False
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # the next engine's to say, if it is used
                    self.bridge.prefetch()
            except Exception:  # noqa: BLE001 - the next OP_ENGINE computes it again and says why
                pass

    def boolean_status(self, r: Reader, out: Writer) -> int:
        status, value = self.bridge.boolean_status(r.i32())
        out.u32(1 if value else 0)
        return status

    HANDLERS = {
        INSTANTIATE: instantiate, SET_DEBUG_LOGGING: set_debug_logging,
        SETUP_EXPERIMENT: setup_experiment,
        ENTER_INITIALIZATION_MODE: _plain("enter_initialization_mode"),
        EXIT_INITIALIZATION_MODE: _plain("exit_initialization_mode"),
        TERMINATE: _plain("terminate"), RESET: _plain("reset"), DO_STEP: do_step,
        GET_REAL: _get("get_real", "d"), GET_INTEGER: _get("get_integer", "i"),
        GET_BOOLEAN: _get("get_boolean", "i"), GET_STRING: get_string,
        SET_REAL: _set("set_real", "d"), SET_INTEGER: _set("set_integer", "i"),
        SET_BOOLEAN: _set("set_boolean", "i"), SET_STRING: set_string, GET_STATE: get_state,
        SET_STATE: set_state, FREE_STATE: free_state, REAL_STATUS: real_status,
        BOOLEAN_STATUS: boolean_status, ENGINE: engine,
    }


def _read(n: int) -> bytes | None:
    parts, left = [], n
    while left:
        part = os.read(SOCKET_FD, left)
        if not part:
            return None
        parts.append(part)
        left -= len(part)
    return b"".join(parts)


def _write(data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(SOCKET_FD, view):]


def main() -> None:
    """Serve the host until it closes the socket; never returns."""
    sys.stdout = sys.stderr  # the host's standard output is the host's
    server = Server()
    while True:
        head = _read(4)
        request = head and _read(_U32.unpack(head)[0])
        if request is None:
            os._exit(0)  # the host freed the instance or ended: nothing to finalise
        reply = server.handle(request)
        _write(_U32.pack(len(reply)) + reply)
        server.idle()
