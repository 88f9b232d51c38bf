"""Benchmark: time and peak memory of ``railride merge-logs`` of two runs.

Two ``railride simulate`` runs of ``--duration-s`` (default 300 s, 500 Hz: the log of a default
run) on the good and the poor track, merged as ``good=`` and ``poor=`` by a fresh
``railride merge-logs`` process, ``--repeat`` times; prints the median wall time of the merge
process and its peak resident set size (the kernel's accounting of that child, ``os.wait4``, so
no peak is missed), beside the peak of ``railride merge-logs --help`` (the interpreter and the
imports, what the merge itself does not cost) and the sizes of the inputs (files, and the
values they hold as float64 arrays with their log times, what a reader of a whole log holds).
The RailVehicle FMU is built into a temporary folder. Run:
``python tests/benchmarks/bench_merge.py [--duration-s 300] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from railride.log.reader import LogReader


def child(args: list[str]) -> tuple[float, float]:
    """(wall time [s], peak RSS [MiB]) of one ``railride`` process."""
    start = time.monotonic()
    process = subprocess.Popen([sys.executable, "-m", "railride", *args],
                               stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(process.pid, 0)
    if os.waitstatus_to_exitcode(status):
        raise SystemExit(f"railride {args[0]} exited with {os.waitstatus_to_exitcode(status)}")
    return time.monotonic() - start, usage.ru_maxrss / 1024  # ru_maxrss is in KiB on Linux


def values_mib(path: Path) -> float:
    """The log's messages as float64 values and int64 log times [MiB]."""
    total = 0
    for _, t, x in LogReader(path).iter_blocks():
        total += t.nbytes + x.nbytes
    return total / 2**20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=300.0, help="each run [s]")
    parser.add_argument("--repeat", type=int, default=3, help="merges timed [-]")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        from railride.fmi.build import build_fmu

        fmu = build_fmu(folder / "RailVehicle.fmu")
        runs = {}
        for track in ("good", "poor"):
            runs[track] = folder / f"{track}.mcap"
            child(["simulate", "--fmu", str(fmu), "--out", str(runs[track]), "--track", track,
                   "--duration-s", str(args.duration_s), "--quiet"])
        out = folder / "merged.mcap"
        merge = ["merge-logs", str(out), *(f"{name}={path}" for name, path in runs.items()),
                 "--quiet"]
        figures = [child(merge) for _ in range(args.repeat)]
        _, imports = child(["merge-logs", "--help"])
        print(f"railride merge-logs of two {args.duration_s:g} s simulate logs (500 Hz), "
              f"median of {args.repeat}")
        for name, path in runs.items():
            print(f"  {name}: {path.stat().st_size / 2**20:.1f} MiB file, "
                  f"{values_mib(path):.1f} MiB of values and log times")
        print(f"  merged: {out.stat().st_size / 2**20:.1f} MiB file")
        print(f"  wall time {statistics.median(w for w, _ in figures):.2f} s, peak RSS "
              f"{statistics.median(r for _, r in figures):.0f} MiB "
              f"(merge-logs --help: {imports:.0f} MiB)")


if __name__ == "__main__":
    main()
