"""The bridge's runtime process: the model runs beside the host, never in it.

What the protocol carries (statuses, messages, values, states) is tested through the FMI calls
in test_fmu.py, test_fmi_status.py and test_c_host.py; here the process itself: where the model
runs, what a crash of it does to the host, and that the runtime ends with its instance.
"""

import os
import signal
import sys
import time
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from railride.fmi.runner import FmuRunner

FMI_FATAL = 4


def _children() -> set[int]:
    """The process ids of this process's children (from each process's stat: its parent)."""
    pids = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # the process ended meanwhile
            continue
        if fields[0] != "Z" and int(fields[1]) == os.getpid():
            pids.add(int(stat.parent.name))
    return pids


def _command(pid: int) -> str:
    return Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0].decode()


@pytest.fixture
def slave(built_fmu, tmp_path):
    md = read_model_description(str(built_fmu))
    unzipped = extract(str(built_fmu), unzipdir=str(tmp_path / "fmu"))
    messages = []
    imported = set(sys.modules)
    before = _children()
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="car")
    # the harness's logger callbacks, collecting into a list
    collector = FmuRunner.__new__(FmuRunner)
    collector.messages, collector.on_log = messages, None
    s.callbacks = FmuRunner._make_callbacks(collector)
    s.instantiate(callbacks=s.callbacks)
    runtime = _children() - before
    yield s, md, runtime, messages, imported
    if s.component is not None:
        s.freeInstance()


def test_the_model_runs_in_a_runtime_process_of_its_own(slave):
    s, md, runtime, _, imported = slave
    assert len(runtime) == 1
    (pid,) = runtime
    assert _command(pid).endswith("/binaries/linux64/RailVehicle_runtime")
    # a process group of its own: a Ctrl-C at the host's terminal is the host's alone
    assert os.getpgid(pid) == pid != os.getpgid(0)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    for k in range(100):
        s.doStep(k * 0.002, 0.002)
    # nothing is imported into the host's interpreter
    assert set(sys.modules) == imported


def test_a_crash_of_the_model_is_fatal_to_the_instance_not_to_the_host(slave):
    """SIGKILL to the runtime, as a segfault of the model would end it: the next call that
    needs it returns fmi2Fatal with one message saying so, and the host frees the instance."""
    s, md, runtime, messages, _ = slave
    (pid,) = runtime
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    os.kill(pid, signal.SIGKILL)
    with pytest.raises(FMICallException, match=r"status 4 \(fatal\)"):
        s.doStep(0.0, 0.002)
    fatal = [m for m in messages if m.status == FMI_FATAL]
    assert len(fatal) == 1
    assert "the FMU's runtime process ended (killed by signal 9" in fatal[0].message
    # the instance stays fatal (FMI 2.0: only fmi2FreeInstance is left)
    with pytest.raises(FMICallException, match=r"status 4 \(fatal\)"):
        s.doStep(0.0, 0.002)
    s.freeInstance()
    s.component = None
    assert pid not in _children()  # reaped, no zombie


def test_the_runtime_ends_with_its_instance(slave):
    s, md, runtime, _, _ = slave
    (pid,) = runtime
    s.freeInstance()
    s.component = None
    deadline = time.monotonic() + 10  # generous: the runtime exits at once on a closed socket
    while pid in _children() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert pid not in _children()
    assert not Path(f"/proc/{pid}").exists()
