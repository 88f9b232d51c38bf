"""The FMU away from the Python that built it (issue 19: the FMU that runs anywhere).

The FMU is what ``railride build-fmu`` writes, with no flags. The oracle is fmpy in the suite's
own process on the build machine (``reference``). The other places:

* ``namespace``: a private mount namespace with a tmpfs over the building Python (its prefix,
  base prefix, library and site folders) and over this repository (the editable install);
* ``bookworm``: a Debian 12 minbase root without any Python (tests/roots.py);
* ``trixie``: a Debian 13 root with python3.13 and a venv with fmpy and numpy from PyPI;
* ``bullseye``: a Debian 11 root, glibc 2.31, older than the build machine's.

The C master (tests/c_host/rail_host.c) runs there with ``env -i``, the FMU extracted inside.
It is compiled on this machine and dynamically linked: ``-static`` does not do, a static
program's dlopen loads the root's libc.so.6 next to its own copy of glibc. Built here it needs
glibc >= 2.34 (dlopen@GLIBC_2.34), so bookworm and trixie run it as it is and bullseye compiles
its own with its gcc, against its glibc.

Tests marked ``self_contained`` need the FMU that carries its own Python runtime; against the
FMU that records the building Python (resources/bridge.txt) they fail, and
test_an_fmu_recording_the_building_python_fails_there shows why: the places do hide it.
"""

from __future__ import annotations

import ctypes
import gc
import json
import os
import re
import shlex
import shutil
import site
import subprocess
import sys
import sysconfig
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description

import fmpy_steps
import roots

HERE = Path(__file__).parent
REPOSITORY = HERE.parent
MASTER_SOURCE = HERE / "c_host" / "rail_host.c"
N, H = 500, 1 / 500
RUNS = 20
GCC = ["-O1", "-Wall"]
HEADERS = Path(fmpy.__file__).parent / "c-code"       # fmi2Functions.h
# a line of the C master's FMI logger: "[STATUS CATEGORY] MESSAGE"
LOGGER = re.compile(r"\[(\d) ([^\]]*)\] (.*)")
#: what a machine-bound FMU says where its libpython is hidden: the runtime's dlopen fails
NOT_BUILT = "the FMU's runtime cannot start: "


def assert_close(rows, expected, rtol_rms: float) -> None:
    """|rows - expected| <= rtol_rms * (RMS of the expected output), output by output."""
    rows, expected = np.asarray(rows), np.asarray(expected)
    assert rows.shape == expected.shape
    rms = np.sqrt(np.mean(expected ** 2, axis=0))
    error = np.max(np.abs(rows - expected), axis=0)
    assert np.all(error <= rtol_rms * rms), (
        f"worst output: error {np.max(error / np.where(rms > 0, rms, 1)):.3g} of its RMS")


# Across environments (another root, another Python host) the FMU may compute with another BLAS
# kernel (OpenBLAS picks one per CPU and library build; a host's own numpy may bring its own):
# the sums in the matrix-vector products are ordered differently, a few ulps per step. The model
# is linear and stable, so those errors do not grow: over 500 steps they stay near 1e-13 of an
# output's RMS. 1e-9 keeps four orders of margin and is still a million times finer than any
# real difference (a parameter, the track seed, the step), which changes outputs by their RMS.
ACROSS = 1e-9
# In one process with one FMU binary and its runtime, the same arithmetic: equal but for
# alignment-dependent BLAS paths (last bits). Cross-talk between instances changes an output at
# the scale of its RMS.
SAME = 1e-12


# -- the FMU and the oracle -----------------------------------------------------------------


@dataclass
class Fmu:
    path: Path
    unzipped: str
    guid: str
    outputs: list[str]
    refs: str                   # the outputs' value references, for the C master's run:


def _fmu(path: Path, folder: Path) -> Fmu:
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    unzipped = str(extract(str(path), unzipdir=str(folder / "RailVehicle")))
    return Fmu(path, unzipped, md.guid, outputs, ",".join(str(vr[n]) for n in outputs))


@pytest.fixture(scope="module")
def fmu(built_fmu, tmp_path_factory) -> Fmu:
    """What `railride build-fmu` writes: no flags."""
    return _fmu(built_fmu, tmp_path_factory.mktemp("portable"))


@pytest.fixture(scope="module")
def machine_bound(tmp_path_factory) -> Fmu:
    """What `railride build-fmu --machine-bound` writes."""
    from railride.fmi.build import build_fmu

    folder = tmp_path_factory.mktemp("machine_bound")
    return _fmu(build_fmu(folder / "RailVehicle.fmu", runtime="machine"), folder)


def descendants() -> set[int]:
    """Process ids of this process's children, theirs, and so on (from /proc/*/stat)."""
    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:                 # the process ended meanwhile
            continue
        parents[int(stat.parent.name)] = int(fields[1])
    found, frontier = set(), {os.getpid()}
    while frontier:
        frontier = {pid for pid, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


@dataclass
class Reference:
    rows: np.ndarray
    python_calls: set[str]      # Python functions the FMU ran in this interpreter while stepping
    children: set[int]          # this process's new descendants while the instance was alive


@pytest.fixture(scope="module")
def reference(fmu) -> Reference:
    """fmpy in the suite's process on the build machine: the oracle."""
    before = descendants()
    stepper = fmpy_steps.Stepper(fmu.unzipped)
    spawned = descendants() - before
    # fmpy calls the FMU through ctypes; any other Python function called in a step is the FMU's
    ours = tuple(os.path.dirname(m.__file__) for m in (fmpy, ctypes)) + (fmpy_steps.__file__,)
    calls = set()

    def profile(frame, event, arg):
        if event == "call" and not frame.f_code.co_filename.startswith(ours):
            calls.add(f"{frame.f_code.co_filename}:{frame.f_code.co_name}")

    rows = [stepper.step(0, H)]
    spawned |= descendants() - before   # a runtime started at the first step
    # the host's own garbage collector runs the callbacks of the host's libraries (hypothesis
    # registers one in the suite): not the FMU's Python, so no collection while profiling
    gc.disable()
    sys.setprofile(profile)
    try:
        for k in range(1, N):
            rows.append(stepper.step(k, H))
    finally:
        sys.setprofile(None)
        gc.enable()
    stepper.close()
    assert stepper.outputs == fmu.outputs
    return Reference(np.array(rows), calls, spawned)


@pytest.fixture(scope="module")
def master(tmp_path_factory) -> Path:
    if shutil.which("gcc") is None:
        pytest.skip("needs gcc to compile the C master")
    exe = tmp_path_factory.mktemp("master") / "rail_host"
    subprocess.run(["gcc", *GCC, "-o", str(exe), str(MASTER_SOURCE), f"-I{HEADERS}", "-ldl"],
                   check=True)
    return exe


# -- places -----------------------------------------------------------------------------------


def building_python() -> list[str]:
    """The folders of the Python that built the FMU and of this repository, outermost only."""
    candidates = {sys.prefix, sys.base_prefix, sys.exec_prefix, sys.base_exec_prefix,
                  sysconfig.get_config_var("LIBDIR"), *site.getsitepackages(),
                  os.path.dirname(os.path.realpath(sys.executable)), str(REPOSITORY)}
    folders = sorted({os.path.realpath(c) for c in candidates if c and os.path.isdir(c)})
    return [f for f in folders
            if not any(f != g and f.startswith(g.rstrip("/") + "/") for g in folders)]


def python_library() -> str:
    return os.path.join(sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY"))


@dataclass
class Place:
    """Where the master runs: ``work`` on this machine is ``inner`` as the master sees it."""
    name: str
    work: Path
    inner: str
    root: Path | None = None
    mounts: list[str] = field(default_factory=list)

    def run(self, *argv: str, timeout: float = 300) -> subprocess.CompletedProcess:
        return subprocess.run(roots.namespace_command(list(argv), root=self.root,
                                                      mounts=self.mounts),
                              capture_output=True, text=True, timeout=timeout)

    def install(self, fmu: Fmu, master: Path) -> tuple[str, str]:
        """The master and the FMU extracted (as fmpy extracts) into the place: inner paths."""
        shutil.copy2(master, self.work / "rail_host")
        extract(str(fmu.path), unzipdir=str(self.work / "RailVehicle"))
        return f"{self.inner}/rail_host", f"{self.inner}/RailVehicle"


def get_root(name: str) -> Path:
    """A cached root, or built now if that takes a few minutes, or a skip saying why not."""
    reason = roots.cannot_enter()
    if reason:
        pytest.skip(reason)
    try:
        return roots.ensure(name, build=roots.ROOTS[name].minutes <= 5)
    except roots.Unavailable as error:
        pytest.skip(f"no {name} root: {error}")


@pytest.fixture
def place(request, tmp_path):
    """A Place by name (indirect parametrisation)."""
    name = request.param
    if name == "namespace":
        reason = roots.cannot_enter()
        if reason:
            pytest.skip(reason)
        hidden = building_python()
        assert not any(str(tmp_path).startswith(h + "/") for h in hidden)
        yield Place(name, tmp_path, str(tmp_path),
                    mounts=[f"mount -t tmpfs -o size=1m railride-hidden {shlex.quote(h)}"
                            for h in hidden])
        return
    root = get_root(name)
    inner = f"/tmp/railride-test-{uuid.uuid4().hex[:12]}"
    work = root / inner.lstrip("/")
    work.mkdir(parents=True)
    try:
        yield Place(name, work, inner, root=root)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def rows_of(stdout: str) -> np.ndarray:
    return np.array([[float(x) for x in line.split(",")] for line in stdout.splitlines()
                     if "," in line])


def run_commands(fmu: Fmu) -> list[str]:
    return ["init", f"run:{N}:{H!r}:{fmu.refs}", "terminate", "free"]


def check_run(proc: subprocess.CompletedProcess, fmu: Fmu, reference: Reference,
              tolerance: float) -> None:
    """A run of run_commands: exit 0, no output on stderr but the master's logger lines,
    every step's outputs as the reference's."""
    assert proc.returncode == 0, proc.stderr
    assert all(LOGGER.fullmatch(line) for line in proc.stderr.splitlines()), proc.stderr
    rows = rows_of(proc.stdout)
    assert rows.shape == (N, 1 + len(fmu.outputs)), proc.stderr
    np.testing.assert_allclose(rows[:, 0], (np.arange(N) + 1) * H, rtol=1e-15)
    assert_close(rows[:, 1:], reference.rows, tolerance)


def check_refused(proc: subprocess.CompletedProcess) -> str:
    """A run with null-ok whose fmi2Instantiate returned NULL: exactly one message through the
    FMI logger (returned) and nothing else on stderr but the master's own line, exit 0."""
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == ["fmi2Instantiate NULL"], proc.stdout + proc.stderr
    lines = proc.stderr.splitlines()
    assert lines[-1:] == ["fmi2Instantiate failed"], proc.stderr
    assert len(lines) == 2 and LOGGER.fullmatch(lines[0]), proc.stderr
    status, _, message = LOGGER.fullmatch(lines[0]).groups()
    assert int(status) >= 3 and message.strip(), lines[0]    # fmi2Error or fmi2Fatal
    return message


# -- the test of the tests: the places hide the building Python --------------------------------


# lists those of its arguments that exist, folders only if not empty (a tmpfs over one is)
PROBE = 'for p; do if [ -d "$p" ]; then [ -z "$(ls -A "$p")" ] || echo "$p"; ' \
        'elif [ -e "$p" ]; then echo "$p"; fi; done'


@pytest.mark.slow
@pytest.mark.parametrize("place", ["namespace", "bookworm", "trixie", "bullseye"], indirect=True)
def test_the_place_hides_the_building_python(place):
    paths = [*building_python(), *site.getsitepackages(), python_library(), sys.executable]
    # the probe lists what it sees: on this machine, all of it
    here = subprocess.run(["sh", "-c", PROBE, "sh", *paths], capture_output=True, text=True)
    assert here.stdout.split() == paths
    there = place.run("/bin/sh", "-c", PROBE, "sh", *paths)
    assert there.returncode == 0 and there.stdout == "", there.stdout + there.stderr
    if place.name in ("bookworm", "bullseye"):     # and no Python at all there (sh: found)
        found = place.run("/usr/bin/env", f"PATH={roots.PATH}", "/bin/sh", "-c",
                          "command -v sh python3 python; ls /usr/lib | grep -i python")
        assert found.stdout.split() == ["/usr/bin/sh"], found.stdout + found.stderr


@pytest.mark.slow
@pytest.mark.parametrize("place", ["namespace", "bookworm", "trixie"], indirect=True)
def test_an_fmu_recording_the_building_python_fails_there(place, machine_bound, master):
    """The machine-bound FMU loads the libpython that resources/bridge.txt names by its absolute
    path: where the places hide it, fmi2Instantiate fails (the test of the places)."""
    bridge = Path(machine_bound.unzipped) / "resources" / "bridge.txt"
    assert "python_library /" in bridge.read_text()
    exe, unzipped = place.install(machine_bound, master)
    proc = place.run(exe, unzipped, machine_bound.guid, "null-ok", *run_commands(machine_bound))
    message = check_refused(proc)
    assert NOT_BUILT in message and "libpython" in message


# -- the C master where the building Python is not ---------------------------------------------


@pytest.mark.slow
@pytest.mark.self_contained
@pytest.mark.parametrize("place", ["namespace", "bookworm", "trixie"], indirect=True)
def test_c_master_without_the_building_python(place, fmu, master, reference):
    """20 runs, each exiting 0 with nothing on stderr but logger lines and every output within
    ACROSS of its RMS of fmpy's on the build machine (trixie: a root with another Python)."""
    exe, unzipped = place.install(fmu, master)
    for _ in range(RUNS):
        check_run(place.run(exe, unzipped, fmu.guid, *run_commands(fmu)), fmu, reference, ACROSS)


# -- Python hosts ------------------------------------------------------------------------------


def trixie_host(place: Place, fmu: Fmu, instances_start: list[dict], **options) -> dict:
    """fmpy_steps in the trixie root's python3.13 (the venv), on the FMU extracted there."""
    shutil.copy2(HERE / "fmpy_steps.py", place.work / "fmpy_steps.py")
    extract(str(fmu.path), unzipdir=str(place.work / "RailVehicle"))
    spec = {"n": N, "h": H, **options,
            "instances": [{"dir": f"{place.inner}/RailVehicle", **i} for i in instances_start]}
    proc = place.run(f"{roots.VENV}/bin/python", f"{place.inner}/fmpy_steps.py", json.dumps(spec))
    assert proc.returncode == 0, proc.stderr[-3000:]
    # the report and nothing else: the FMU writes nothing on its host's stdout
    assert len(proc.stdout.splitlines()) == 1, proc.stdout[:3000]
    report = json.loads(proc.stdout)
    assert report["python"].startswith("3.13.")
    return report


@pytest.mark.slow
@pytest.mark.self_contained
@pytest.mark.parametrize("place", ["trixie"], indirect=True)
def test_a_python313_host_gives_the_same_numbers(place, fmu, reference):
    report = trixie_host(place, fmu, [{}])
    assert_close(report["rows"][0], reference.rows, ACROSS)


@pytest.mark.slow
@pytest.mark.self_contained
@pytest.mark.parametrize("place", ["trixie"], indirect=True)
def test_a_python313_host_keeps_its_own_numpy(place, fmu, reference):
    """The host imports its numpy (2.3, the build's is 2.4) before loading the FMU: the FMU runs
    with its own and leaves the host's in place, and puts no module into the host."""
    report = trixie_host(place, fmu, [{}], import_numpy=True)
    version, file = report["numpy"]
    assert version == "2.3.5" and file.startswith(roots.VENV + "/")
    assert report["numpy_after"] == report["numpy"]
    assert report["foreign"] == []
    assert_close(report["rows"][0], reference.rows, ACROSS)


@pytest.mark.self_contained
def test_fmpy_in_the_building_environment(fmu, master, reference):
    """fmpy in the suite's own process, the environment that built the FMU: the model runs in a
    child process, not in this interpreter, and gives the C master's numbers (same machine)."""
    assert not reference.python_calls, "the FMU ran Python code in the host's interpreter"
    assert reference.children, "no child process while the instance was alive"
    proc = subprocess.run([str(master), fmu.unzipped, fmu.guid, *run_commands(fmu)],
                          capture_output=True, text=True, env={}, timeout=300)
    check_run(proc, fmu, reference, SAME)


def second_copy(fmu: Fmu, tmp_path: Path) -> str:
    """The FMU extracted a second time, into another folder: another build, as a host sees it."""
    return str(extract(str(fmu.path), unzipdir=str(tmp_path / "copy")))


@pytest.mark.parametrize("copies", ["one FMU", "two copies"])
def test_two_instances_in_one_process(fmu, tmp_path, copies):
    """Two instances, at different speeds, stepped interleaved in this process: each gives what
    it gives alone (two instances of one FMU; one each of two copies in different folders)."""
    other = fmu.unzipped if copies == "one FMU" else second_copy(fmu, tmp_path)
    instances = [{"dir": fmu.unzipped, "start": {"speed": 30.0}},
                 {"dir": other, "start": {"speed": 50.0}}]
    together = fmpy_steps.run(instances, N, H)
    alone = [fmpy_steps.run([i], N, H)[0] for i in instances]
    for rows, expected in zip(together, alone):
        assert_close(rows, expected, SAME)
    # the speeds do change the outputs: a mix-up would show
    assert not np.allclose(alone[0], alone[1])


def test_next_to_a_pythonfmu_fmu(fmu, reference, tmp_path):
    """Our FMU and a pythonfmu FMU (its own binary, which uses the host's Python) in one fmpy
    process, stepped interleaved: each works, ours gives the reference's numbers."""
    from railride.fmi.stub import build_stub_fmu

    stub = str(extract(str(build_stub_fmu(tmp_path, "noop", native=False)),
                   unzipdir=str(tmp_path / "stub")))
    spec = {"n": N, "h": H, "skip_exit_handlers": True,
            "instances": [{"dir": stub}, {"dir": fmu.unzipped}]}
    proc = subprocess.run([sys.executable, str(HERE / "fmpy_steps.py"), json.dumps(spec)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert len(proc.stdout.splitlines()) == 1, proc.stdout[:3000]
    stub_rows, rows = json.loads(proc.stdout)["rows"]
    assert len(stub_rows) == N and not np.any(stub_rows)  # the no-op stub's outputs: zeros
    assert_close(rows, reference.rows, SAME)


# -- when the runtime cannot start: one message, NULL, a clean exit -----------------------------


def either_runs_or_refuses(proc, fmu, reference, tolerance) -> str | None:
    """The FMU runs (checked as check_run does) or refuses (check_refused): its message."""
    if "fmi2Instantiate NULL" in proc.stdout:
        return check_refused(proc)
    check_run(proc, fmu, reference, tolerance)
    return None


NOEXEC = {
    # the FMU extracted into a noexec tmpfs, but for binaries/, which a host must map: the
    # runtime's files are on a noexec mount
    "FMU folder": ["mkdir /mnt/fmu", "mount -t tmpfs -o noexec railride-noexec /mnt/fmu",
                   "cp -r {fmu}/. /mnt/fmu/",
                   "mount --bind /mnt/fmu/binaries /mnt/fmu/binaries",
                   "mount -o remount,bind,exec /mnt/fmu/binaries"],
    # the FMU on an ordinary mount, the temporary folders noexec
    "temporary folders": ["cp -r {fmu} /mnt/fmu",
                          *(f"mount -t tmpfs -o noexec railride-noexec {d}"
                            for d in ("/tmp", "/var/tmp", "/dev/shm"))],
}


@pytest.mark.parametrize("noexec", NOEXEC)
def test_noexec(fmu, master, reference, noexec):
    """With the runtime's files or the temporary folders on a noexec mount, the FMU either runs
    or fmi2Instantiate returns NULL after one message, and the master exits 0."""
    reason = roots.cannot_enter()
    if reason:
        pytest.skip(reason)
    mounts = ["mount -t tmpfs railride-exec /mnt", f"cp {shlex.quote(str(master))} /mnt/rail_host",
              *(m.format(fmu=shlex.quote(fmu.unzipped)) for m in NOEXEC[noexec])]
    proc = subprocess.run(roots.namespace_command(
        ["/mnt/rail_host", "/mnt/fmu", fmu.guid, "null-ok", *run_commands(fmu)], mounts=mounts),
        capture_output=True, text=True, timeout=300)
    either_runs_or_refuses(proc, fmu, reference, SAME)


@pytest.mark.slow
@pytest.mark.self_contained
@pytest.mark.parametrize("place", ["bullseye"], indirect=True)
def test_older_glibc(place, fmu, reference):
    """Debian 11 (glibc 2.31, the build machine has 2.36), the master built there by its gcc:
    the FMU runs, or fmi2Instantiate returns NULL after one message that names the glibc it
    needs, and the master exits 0."""
    shutil.copy2(MASTER_SOURCE, place.work / "rail_host.c")
    shutil.copytree(HEADERS, place.work / "c-code")
    built = place.run("/usr/bin/env", f"PATH={roots.PATH}", "gcc", *GCC,
                      "-o", f"{place.inner}/rail_host.bullseye", f"{place.inner}/rail_host.c",
                      f"-I{place.inner}/c-code", "-ldl")
    assert built.returncode == 0, built.stderr
    exe, unzipped = place.install(fmu, place.work / "rail_host.bullseye")
    proc = place.run(exe, unzipped, fmu.guid, "null-ok", *run_commands(fmu))
    message = either_runs_or_refuses(proc, fmu, reference, ACROSS)
    if message is not None:             # "glibc", and a version the root does not have
        assert "glibc" in message.lower(), message
        assert any(int(minor) > 31 for minor in re.findall(r"\b2\.(\d+)\b", message)), message


def truncate_libpython(unzipped: Path) -> None:
    libraries = [p for p in (unzipped / "resources").rglob("libpython3*.so*")
                 if p.is_file() and not p.is_symlink()]
    assert libraries, "the FMU carries no libpython under resources/"
    for library in libraries:
        with open(library, "r+b") as stream:
            stream.truncate(library.stat().st_size // 2)


def remove_bridge_txt(unzipped: Path) -> None:
    bridge = unzipped / "resources" / "bridge.txt"
    assert bridge.exists(), "the FMU has no resources/bridge.txt"
    bridge.unlink()


@pytest.mark.parametrize("damage", [truncate_libpython, remove_bridge_txt],
                         ids=["libpython truncated", "bridge.txt removed"])
def test_damaged_resource(fmu, master, tmp_path, damage):
    """A damaged FMU on the build machine: one message, NULL, the master exits 0."""
    unzipped = Path(extract(str(fmu.path), unzipdir=str(tmp_path / "RailVehicle")))
    damage(unzipped)
    proc = subprocess.run([str(master), str(unzipped), fmu.guid, "null-ok", *run_commands(fmu)],
                          capture_output=True, text=True, env={}, timeout=300)
    check_refused(proc)
