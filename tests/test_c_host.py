"""The FMU driven by a C master (tests/c_host/rail_host.c) in a clean environment, as C tools
run it: no LD_PRELOAD, PYTHONHOME or PYTHONPATH; the FMU finds its Python itself."""

import shutil
import subprocess
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description

from test_fmu import H, Instance

HOST_SOURCE = Path(__file__).parent / "c_host" / "rail_host.c"
N = 200


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    exe = tmp_path_factory.mktemp("host") / "rail_host"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(["gcc", "-O1", "-Wall", "-o", str(exe), str(HOST_SOURCE), f"-I{headers}", "-ldl"],
                   check=True)
    return exe


@pytest.fixture(scope="module")
def fmu(built_fmu):
    md = read_model_description(str(built_fmu))
    return built_fmu, extract(str(built_fmu)), md, {v.name: v.valueReference for v in md.modelVariables}


def run_host(host, fmu, *commands):
    _, unzipped, md, _ = fmu
    # env={}: the environment of `env -i`, nothing for the FMU to lean on
    return subprocess.run([str(host), unzipped, md.guid, *commands], capture_output=True,
                          text=True, env={}, timeout=120)


def statuses(stdout: str) -> list[tuple[str, int]]:
    return [(name, int(status)) for name, status in
            (line.split() for line in stdout.splitlines() if line.startswith(("fmi2", "run")))]


def test_c_host_gives_the_fmpy_results(host, fmu):
    built_fmu, unzipped, md, vr = fmu
    names = ["carbody.acc_centre", "carbody.acc_front", "carbody.acc_rear", "track.z_axle4"]
    refs = ",".join(str(vr[n]) for n in names)
    proc = run_host(host, fmu, "init", f"run:{N}:{H!r}:{refs}", "terminate", "free")
    # the host exits with its own status: no abort at exit
    assert proc.returncode == 0, proc.stderr
    rows = np.array([[float(x) for x in line.split(",")] for line in proc.stdout.splitlines()
                     if "," in line])
    assert rows.shape == (N, 1 + len(names)), proc.stderr
    inst = Instance(built_fmu, unzipped, md)
    inst.initialise()
    expected = inst.run(N)
    inst.close()
    columns = [[v.name for v in inst.outputs].index(n) for n in names]
    np.testing.assert_allclose(rows[:, 0], (np.arange(N) + 1) * H, rtol=1e-15)
    # same FMU and times as fmpy, printed with 17 significant digits, but not the same
    # environment: the host runs under `env -i`, this process with whatever it was given, and
    # OpenBLAS picks its kernels by OPENBLAS_CORETYPE (and its threads by the environment),
    # which changes the order of the matrix products' sums: with OPENBLAS_CORETYPE set here,
    # 781 of 800 values differed by up to 7e-12 of themselves. The tolerance of every other
    # comparison of one computation done two ways (tests/test_recursion.py), 1e-12 of each
    # output's RMS, covers rounding; another model, step or time would be off by order one.
    want = expected[:, columns]
    rms = np.sqrt(np.mean(want**2, axis=0))
    assert np.all(np.abs(rows[:, 1:] - want) <= 1e-12 * rms)


@pytest.mark.parametrize("ending", [["terminate", "free"], []], ids=["free", "exit without free"])
def test_c_host_exits_cleanly_every_time(host, fmu, ending):
    refs = str(fmu[3]["carbody.acc_centre"])
    for _ in range(5):
        proc = run_host(host, fmu, "init", f"run:100:{H!r}:{refs}", *ending)
        assert proc.returncode == 0, proc.stderr
        assert statuses(proc.stdout)[-1][1] == 0


@pytest.fixture(params=[True, False], ids=["logging on", "logging off"])
def logging(request):
    return request.param


def case(host, fmu, logging, *commands):
    """(statuses, logger lines) of a host run; every logger line has a declared category."""
    proc = run_host(host, fmu, *(["logging=on"] if logging else []), *commands)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    categories = {c.name for c in fmu[2].logCategories}
    assert all(line.split(" ", 2)[1].rstrip("]") in categories for line in lines), lines
    debug = [line for line in lines if line.startswith("[0 ")]
    assert bool(debug) == logging  # the debug line says which Python the FMU found
    if logging:
        assert "Python 3." in debug[0] and "runtime process" in debug[0]
    return statuses(proc.stdout), [line for line in lines if not line.startswith("[0 ")]


@pytest.mark.parametrize("command, message", [
    ("set:speed:-10", "speed must be from 0.2778 to 138.9 m/s (1 to 500 km/h), the speeds the "
                           "model is meant for [m/s]; got -10.0"),
    ("set:carbody.mass:0", "carbody.mass must be positive and finite [kg]; got 0.0"),
    ("set:track.A:nan", "track.A must be finite [m.rad]; got nan"),
    ("seti:track.normalisation:3", "track.normalisation must be 1 (one-sided per rad/m) or 2 (the paper's eq. "
                 "47); got 3"),
    ("seti:track.seed:-1", "track.seed must be an integer from 0 to 2147483647; got -1"),
])
def test_bad_parameter(host, fmu, logging, command, message):
    kind, name, value = command.split(":")
    got, log = case(host, fmu, logging, "setup", "enter", f"{kind}:{fmu[3][name]}:{value}",
                    "exit-init", "step:0:0.002")
    assert got[-2:] == [("fmi2ExitInitializationMode", 3), ("fmi2DoStep", 3)]
    assert log[0] == f"[3 logStatusError] fmi2ExitInitializationMode: {message}"
    assert message in log[1]  # the refused step repeats why


@pytest.mark.parametrize("step", ["0", "-0.002", "nan"])
def test_bad_step_leaves_the_instance_usable(host, fmu, logging, step):
    got, log = case(host, fmu, logging, "init", f"step:0:{step}", "step:0:0.002")
    assert got[-2:] == [("fmi2DoStep", 3), ("fmi2DoStep", 0)]
    value = {"0": "0.0", "-0.002": "-0.002", "nan": "nan"}[step]
    assert log == [f"[3 logStatusError] fmi2DoStep: communicationStepSize must be positive and "
                   f"finite [s]; got {value}"]


def test_bad_references(host, fmu, logging):
    vr, last = fmu[3], len(fmu[3]) - 1
    got, log = case(host, fmu, logging, "init", "get:999", "set:999:1", f"get:{vr['track.seed']}",
                    f"set:{vr['carbody.acc_centre']}:1", "step:0:0.002")
    assert got[3:] == [("fmi2GetReal", 3), ("fmi2SetReal", 3), ("fmi2GetReal", 3),
                       ("fmi2SetReal", 3), ("fmi2DoStep", 0)]
    assert log == [
        f"[3 logStatusError] fmi2GetReal: unknown value reference 999 (the FMU has 0 to {last})",
        f"[3 logStatusError] fmi2SetReal: unknown value reference 999 (the FMU has 0 to {last})",
        f"[3 logStatusError] fmi2GetReal: value reference {vr['track.seed']} is track.seed, an "
        "Integer variable, not a Real",
        "[3 logStatusError] fmi2SetReal: carbody.acc_centre is an output; only parameters and "
        "inputs can be set"]


def test_late_set_and_time_going_back(host, fmu, logging):
    speed = fmu[3]["speed"]
    got, log = case(host, fmu, logging, "init", "step:0:0.002", f"set:{speed}:20", f"get:{speed}",
                    "step:0:0.002", "step:0.01:0.002", "step:0.002:0.002")
    assert got[3:] == [("fmi2DoStep", 0), ("fmi2SetReal", 3), ("fmi2GetReal", 0),
                       ("fmi2DoStep", 3), ("fmi2DoStep", 3), ("fmi2DoStep", 0)]
    assert log[0] == ("[3 logStatusError] fmi2SetReal: speed is a fixed parameter: it can be set "
                      "only in the instantiated and initialization mode states, not in the step "
                      "mode state")
    assert all("currentCommunicationPoint must equal the end of the last step, 0.002 [s]" in line
               for line in log[1:])
    assert len(log) == 3
