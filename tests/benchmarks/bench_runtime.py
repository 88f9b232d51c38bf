"""Benchmark: size, build, extraction and start times of the FMU's Python runtime.

Prints, for the runtime of this environment (:mod:`railride.fmi.runtime`): the probe's and the
assembly's time; the size uncompressed and in the FMU's zip (deflate level 6), per part; the
time to extract it (``zipfile``, as a tool unpacking the FMU would); each bundled ELF file with
its ``DT_NEEDED`` and the glibc version it needs; and the time the stand-in launcher
(``tests/c_host/runtime_launcher.c``) takes to start Python, import the model and instantiate
the slave through the bridge, with site-packages as sourceless ``.pyc`` and as ``.py``.
Times are medians over ``--runs`` after one warm-up run. Run:
``python tests/benchmarks/bench_runtime.py [--runs 5]``.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sysconfig
import tempfile
import time
import zipfile
from pathlib import Path

from railride.fmi import runtime
from railride.fmi.bridge import write_reproducible_zip

ROOT = Path(__file__).resolve().parents[2]
# import the model and the bridge, instantiate the slave: what fmi2Instantiate makes Python do
_START = """import time
start = time.perf_counter()
from railride_bridge.bridge import Bridge
Bridge("railride_model.fmi", "RailVehicle", "bench", "", False, False, "bench")
print(time.perf_counter() - start)
"""


def _timed(call) -> tuple[float, object]:
    start = time.perf_counter()
    result = call()
    return time.perf_counter() - start, result


def _start_times(bundle: runtime.Runtime, launcher: Path, runs: int) -> tuple[float, float]:
    """(process wall time, import + instantiation inside Python) [s], medians."""
    with tempfile.TemporaryDirectory(prefix="railride_bench_runtime_") as tmp:
        fmu = Path(tmp)
        archive = fmu / "runtime.zip"
        write_reproducible_zip(bundle.entries, archive)
        zipfile.ZipFile(archive).extractall(fmu)
        resources = fmu / "resources"
        for package in ("railride_model", "railride_bridge"):
            source = Path(__import__(package).__file__).parent
            shutil.copytree(source, resources / package,
                            ignore=shutil.ignore_patterns("__pycache__"))
        for name in bundle.entries:
            if ".so" in name:
                (fmu / name).chmod(0o755)
        (resources / "start.py").write_text(_START)
        command = ["env", "-i", str(launcher), str(fmu / bundle.layout.library),
                   str(fmu / bundle.layout.root), str(resources / "start.py"),
                   str(len(bundle.preload)), *(str(fmu / p) for p in bundle.preload),
                   *(str(fmu / p) for p in bundle.layout.module_search_paths), str(resources)]
        walls, inner = [], []
        for _ in range(runs + 1):
            wall, done = _timed(lambda: subprocess.run(command, capture_output=True, text=True,
                                                       check=True))
            walls.append(wall)
            inner.append(float(done.stdout))
    return statistics.median(walls[1:]), statistics.median(inner[1:])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="timed runs of each start")
    args = parser.parse_args()

    t_probe, found = _timed(runtime.probe)
    t_assemble, bundle = _timed(lambda: runtime.runtime_entries(found))
    print(f"probe: {len(found.modules)} modules in sys.modules, {t_probe:.1f} s; "
          f"assembly: {len(bundle.entries)} entries, {t_assemble:.1f} s")
    with tempfile.TemporaryDirectory(prefix="railride_bench_runtime_") as tmp:
        archive = Path(tmp) / "runtime.zip"
        t_zip, _ = _timed(lambda: write_reproducible_zip(bundle.entries, archive))
        extract = [_timed(lambda i=i: zipfile.ZipFile(archive).extractall(Path(tmp) / str(i)))[0]
                   for i in range(args.runs)]
        packed = archive.stat().st_size
    total = sum(map(len, bundle.entries.values()))
    print(f"size: {total / 1e6:.1f} MB, {packed / 1e6:.1f} MB in the FMU's zip (written in "
          f"{t_zip:.1f} s); extraction {statistics.median(extract):.2f} s")
    print(f"{'part':<48} {'MB':>7} {'zip MB':>7}")
    for part, (size, deflated) in bundle.sizes().items():
        print(f"{part:<48} {size / 1e6:7.2f} {deflated / 1e6:7.2f}")

    glibc = runtime.required_glibc({n: bundle.sources[n] for n in bundle.needed})
    print(f"\nminimum glibc {'.'.join(map(str, glibc.minimum))}, set by {', '.join(glibc.set_by)}")
    for name, needed in bundle.needed.items():
        version = glibc.by_file[name]
        print(f"  {name} [glibc {'.'.join(map(str, version)) if version else '-'}]: "
              f"{', '.join(needed) or '-'}")
    print(f"preloaded: {', '.join(bundle.preload)}")

    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        raise SystemExit("the start times need a C compiler for the stand-in launcher")
    with tempfile.TemporaryDirectory(prefix="railride_bench_launcher_") as tmp:
        launcher = Path(tmp) / "runtime_launcher"
        subprocess.run([compiler, "-O1", "-o", str(launcher),
                        str(ROOT / "tests" / "c_host" / "runtime_launcher.c"),
                        f"-I{sysconfig.get_paths()['include']}", "-ldl"], check=True)
        for label, sourceless in (("sourceless .pyc", True), (".py", False)):
            variant = bundle if sourceless else runtime.runtime_entries(found, sourceless=False)
            wall, inner = _start_times(variant, launcher, args.runs)
            print(f"start, site-packages as {label}: {wall:.3f} s the process, {inner:.3f} s "
                  "importing the model and instantiating the slave")


if __name__ == "__main__":
    main()
