"""The FMU's runtime: serves one host's FMI calls for one instance (see __init__.py).

``runtime.c`` starts Python and calls :func:`main`, which reads requests from the socket on
descriptor 3 until the host closes it, answers each with the call's status, the log messages
and the call's results, and keeps the shared memory on descriptor 4 current: the instance's
Reals with their valid flags, and the steps the slave has computed ahead (bridge.h has the
layout). Only the standard library is imported before the first request, so that a missing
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
PROTOCOL = 2
OK, WARNING, DISCARD, ERROR, FATAL = range(5)
(INSTANTIATE, SET_DEBUG_LOGGING, SETUP_EXPERIMENT, ENTER_INITIALIZATION_MODE,
 EXIT_INITIALIZATION_MODE, TERMINATE, RESET, DO_STEP, GET_REAL, GET_INTEGER, GET_BOOLEAN,
 GET_STRING, SET_REAL, SET_INTEGER, SET_BOOLEAN, SET_STRING, GET_STATE, SET_STATE, FREE_STATE,
 REAL_STATUS, BOOLEAN_STATUS) = range(1, 22)
#: the bridge's states by their code in a reply (bridge.h, enum bridge_state)
STATE_CODES = {"instantiated": 0, "initialization mode": 1, "step mode": 2, "terminated": 3,
               "error": 4}
LAYOUT = struct.Struct("<12I")            # bridge_layout
AHEAD = struct.Struct("<QIIddII")         # bridge_ahead
AHEAD_OFFSET = 64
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
        warnings.showwarning = self._warning

    # -- the shared memory ----------------------------------------------------------------

    def _map(self) -> None:
        import numpy as np

        bridge = self.bridge
        slave = bridge.slave
        capacity = int(getattr(slave, "fmi_ahead_capacity", 0))
        outputs = list(getattr(slave, "fmi_mirrored_reals", ())) if capacity else []
        inputs = bridge.real_inputs()
        n_reals = len(bridge.valid)
        vrs_at = AHEAD_OFFSET + AHEAD.size
        inputs_at = vrs_at + 4 * len(outputs)
        ends_at = (inputs_at + 4 * len(inputs) + 7) // 8 * 8
        rows_at = ends_at + 8 * capacity
        reals_at = rows_at + 8 * capacity * len(outputs)
        valid_at = reals_at + 8 * n_reals
        size = (valid_at + n_reals + 4095) // 4096 * 4096
        os.ftruncate(MEMORY_FD, size)
        self.memory = memory = mmap.mmap(MEMORY_FD, size)
        LAYOUT.pack_into(memory, 0, PROTOCOL, n_reals, reals_at, valid_at, len(outputs), capacity,
                         vrs_at, ends_at, rows_at, len(inputs), inputs_at, size)
        np.frombuffer(memory, np.uint32, len(outputs), vrs_at)[:] = outputs
        np.frombuffer(memory, np.uint32, len(inputs), inputs_at)[:] = inputs
        self.reals = np.frombuffer(memory, np.float64, n_reals, reals_at)
        self.valid = np.frombuffer(memory, np.uint8, n_reals, valid_at)
        self.ends = np.frombuffer(memory, np.float64, capacity, ends_at)
        self.rows = np.frombuffer(memory, np.float64, capacity * len(outputs),
                                  rows_at).reshape(capacity, len(outputs))
        self.capacity = capacity

    def _publish(self) -> None:
        """Copy the Reals, their flags and the steps computed ahead into the shared memory."""
        bridge = self.bridge
        if bridge is None or self.memory is None:
            return
        self.reals[:] = bridge.reals[:len(self.reals)]
        self.valid[:] = bridge.valid
        ahead = bridge.ahead() if self.capacity else None
        if ahead is None or ahead.count > self.capacity:
            self.published = None
            AHEAD.pack_into(self.memory, AHEAD_OFFSET, self.generation, 0, 0, 0.0, 0.0, 0, 0)
            return
        if ahead is not self.published:
            self.published = ahead
            self.generation += 1
            self.ends[:ahead.count] = ahead.ends
            self.rows[:ahead.count] = ahead.outputs
        AHEAD.pack_into(self.memory, AHEAD_OFFSET, self.generation, ahead.count, ahead.served,
                        ahead.step_size, ahead.tolerance, int(ahead.finite), 0)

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
                self.bridge.advance(served, time)
            if n_set:  # inputs the host took in step mode: after the steps it served
                sets = [(r.u32(), r.f64()) for _ in range(n_set)]
                self.bridge.set_real([vr for vr, _ in sets], [v for _, v in sets])
            status = self.HANDLERS[op](self, r, out)
            self._publish()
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
        BOOLEAN_STATUS: boolean_status,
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
