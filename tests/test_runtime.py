"""The FMU's Python runtime runs the model on its own: no building Python, no environment.

The bundle is written out as the FMU would be extracted, and a stand-in for the launcher
(tests/c_host/runtime_launcher.c) starts it with ``env -i`` in a mount namespace where every
Python installation of the machine is hidden under an empty tmpfs.
"""

import ast
import os
import re
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest

from railride.fmi import runtime
from railride.fmi.runtime_probe import SCENARIOS

ROOT = Path(__file__).resolve().parent.parent
LAUNCHER = ROOT / "tests" / "c_host" / "runtime_launcher.c"
# what the script in the bundle prints: its outputs, every module file it loaded and every
# shared library mapped
_SCRIPT = """import sys
import runtime_probe
outputs = runtime_probe.workload()
files = sorted({getattr(m, "__file__", None) or "" for m in list(sys.modules.values())})
print(repr({"outputs": outputs, "files": files, "maps": runtime_probe._mapped_files()}))
"""


def _hidden_pythons() -> list[str]:
    """The folders of every Python of this machine: the build's and the system's."""
    candidates = {sys.base_prefix, sys.prefix, *map(str, Path("/usr/lib").glob("python3*")),
                  *map(str, Path("/usr/local/lib").glob("python3.*"))}
    return sorted(c for c in candidates if os.path.isdir(c))


@pytest.fixture(scope="module")
def built():
    """(probe, runtime) of this environment, built once for the module."""
    found = runtime.probe()
    return found, runtime.runtime_entries(found)


def _extract(bundle: runtime.Runtime, resources: Path) -> None:
    """Write the runtime, the model, the bridge and the probe as an extracted FMU has them."""
    for name, data in bundle.entries.items():
        path = resources.parent / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        path.chmod(0o755 if ".so" in path.name else 0o644)
    for package in ("railride_model", "railride_bridge"):
        source = Path(__import__(package).__file__).parent
        shutil.copytree(source, resources / package, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(runtime.PROBE_SCRIPT, resources / "runtime_probe.py")


def _compile_launcher(out: Path) -> Path:
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        pytest.skip("needs a C compiler for the stand-in launcher")
    include = sysconfig.get_paths()["include"]
    subprocess.run([compiler, "-O1", "-Wall", "-o", str(out), str(LAUNCHER), f"-I{include}",
                    "-ldl"], check=True)
    return out


def _run_isolated(command: list[str], hidden_files: list[Path]) -> subprocess.CompletedProcess:
    """``command`` under ``env -i`` with every Python folder of the machine hidden, and
    ``hidden_files`` (the machine's copies of the bundled libraries) replaced by /dev/null."""
    if shutil.which("unshare") is None:
        pytest.skip("needs unshare (util-linux) for a mount namespace")
    mounts = " && ".join([*(f"mount -t tmpfs railride-hidden '{d}'" for d in _hidden_pythons()),
                          *(f"mount --bind /dev/null '{f}'" for f in hidden_files)])
    probe = subprocess.run(["unshare", "-m", "true"], capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip(f"cannot make a mount namespace (unshare -m needs root or user "
                    f"namespaces): {probe.stderr.strip()}")
    shell = f"{mounts} && exec env -i {' '.join(map(repr, command))}"
    return subprocess.run(["unshare", "-m", "sh", "-c", shell], capture_output=True, text=True,
                          timeout=300)


def test_runtime_runs_the_model_without_the_building_python(built, tmp_path):
    found, bundle = built
    resources = tmp_path / "fmu" / "resources"
    _extract(bundle, resources)
    (resources / "check.py").write_text(_SCRIPT)
    launcher = _compile_launcher(tmp_path / "runtime_launcher")
    fmu = resources.parent
    paths = [str(fmu / p) for p in bundle.layout.module_search_paths] + [str(resources)]
    preload = [str(fmu / p) for p in bundle.preload]
    done = _run_isolated([str(launcher), str(fmu / bundle.layout.library),
                          str(fmu / bundle.layout.root), str(resources / "check.py"),
                          str(len(preload)), *preload, *paths],
                         [bundle.sources[name] for name in bundle.preload])
    assert done.returncode == 0, done.stderr
    report = ast.literal_eval(done.stdout)

    # everything came from the FMU's folder
    assert [f for f in report["files"] if f and not f.startswith(str(fmu))] == []
    assert [f for f in report["maps"] if ".so" in f and not f.startswith(str(fmu))
            and runtime.read_elf(f).soname not in runtime.SYSTEM_SONAMES] == []
    outputs = report["outputs"]
    assert set(outputs) == set(found.outputs) >= {name for name, _ in SCENARIOS}
    for name, expected in found.outputs.items():
        expected, got = np.array(expected), np.array(outputs[name])
        assert got.shape == expected.shape, name
        # the same code on the same data; only the BLAS kernels chosen (by the CPU and the
        # environment) may order sums differently: rounding in the last digits over 40 steps
        # of a stable recursion stays far below 1e-12 of an output's RMS
        rms = np.sqrt(np.mean(expected ** 2, axis=0))
        assert np.all(np.abs(got - expected) <= 1e-12 * rms), name


def test_every_needed_library_is_bundled_or_glibc(built):
    _, bundle = built
    bundled = {Path(name).name for name in bundle.entries}
    for name, needed in bundle.needed.items():
        missing = [s for s in needed if s not in runtime.SYSTEM_SONAMES and s not in bundled]
        assert missing == [], name
    assert set(bundle.preload) <= set(bundle.entries)


def test_the_same_environment_gives_the_same_bytes(built):
    found, bundle = built
    again = runtime.runtime_entries(found)
    assert list(again.entries) == list(bundle.entries)
    assert [n for n in bundle.entries if again.entries[n] != bundle.entries[n]] == []


def test_required_glibc_agrees_with_objdump(built):
    _, bundle = built
    library = bundle.sources[bundle.layout.library]
    needs = runtime.required_glibc({"libpython": library})
    # the oracle: the versions of the dynamic symbols libpython imports, as objdump lists them
    symbols = subprocess.run(["objdump", "-T", str(library)], capture_output=True, text=True,
                             check=True).stdout
    versions = {tuple(map(int, v.split("."))) for v in re.findall(r"\bGLIBC_([\d.]+\d)", symbols)}
    assert needs.minimum == max(versions)
    machine = tuple(map(int, os.confstr("CS_GNU_LIBC_VERSION").split()[1].split(".")))
    assert runtime.required_glibc(
        {n: p for n, p in bundle.sources.items() if n in bundle.needed}).minimum <= machine


def test_bridge_lines_name_the_bundled_files(built):
    _, bundle = built
    lines = dict(line.split(" ", 1) for line in bundle.bridge_lines()
                 if not line.startswith("python_path"))
    assert lines["runtime"] == "bundled"
    assert f"resources/{lines['python_library']}" == bundle.layout.library in bundle.entries
    assert set(bundle.preload) <= {n for n in bundle.entries
                                   if n.startswith(f"resources/{lines['library_path']}/")}
    for line in bundle.bridge_lines():
        key, path = line.split(" ", 1)
        if key in ("python_home", "python_path", "library_path"):
            name = f"resources/{path}"
            assert name in bundle.entries or any(n.startswith(name + "/")
                                                 for n in bundle.entries), line


def test_a_module_from_elsewhere_is_refused_with_its_file(tmp_path):
    stray = tmp_path / "stray.py"
    stray.write_text("")
    found = runtime.Probe({"stray": str(stray)}, (), {})
    with pytest.raises(RuntimeError, match="stray.py, which is neither in the standard"):
        runtime.runtime_entries(found)
