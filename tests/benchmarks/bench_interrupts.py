"""Benchmark: how long each command takes to exit after SIGINT or SIGTERM.

Starts every command on work that lasts (a long simulation, the paper's figures, a large
reference grid, a sweep on a local cluster, a long log for wz, ...), sends the signal once the
work shows (or after a fixed delay) and prints, per command and signal, the time from the signal
to the exit, the exit code and the one line on stderr. Includes simulations at both ends of the
speed range (1 and 500 km/h). Run: ``python tests/benchmarks/bench_interrupts.py [--repeat 2]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from railride.fmi.build import build_fmu
from railride.log.writer import RideLogWriter, output_names


def _long_log(path: Path, seconds: float, fs: float = 500.0) -> None:
    n = int(seconds * fs) + 1
    t = np.arange(n) / fs
    x = np.column_stack([0.3 * np.sin(2 * np.pi * (1 + 0.7 * i) * t)
                         for i in range(len(output_names()))])
    with RideLogWriter(path, 1 / fs) as log:
        for first in range(0, n, 5000):
            log.write_samples(first, x[first:first + 5000])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1, help="runs per command and signal")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_interrupts_") as root:
        w = Path(root)
        (w / "artifacts").mkdir()
        fmu = build_fmu(w / "artifacts" / "RailVehicle.fmu")
        _long_log(w / "long.mcap", 1800.0)
        t = np.arange(400_000) / 500.0
        np.savetxt(w / "long.csv", np.column_stack([t, 0.1 * np.sin(t)]), delimiter=",",
                   header="time [s],az [m/s2]", comments="", fmt="%.6f")

        def out(name):
            return w / "out" / name

        jobs = [
            ("simulate 160 km/h", ["simulate", "--fmu", fmu, "--out", out("a.mcap"),
                                   "--duration-s", "3000", "--quiet"],
             lambda: out("a.mcap").exists()),
            ("simulate 1 km/h", ["simulate", "--fmu", fmu, "--out", out("b.mcap"),
                                 "--duration-s", "3000", "--quiet", "--speed-kmh", "1"],
             lambda: out("b.mcap").exists()),
            ("simulate 500 km/h", ["simulate", "--fmu", fmu, "--out", out("c.mcap"),
                                   "--duration-s", "3000", "--quiet", "--speed-kmh", "500"],
             lambda: out("c.mcap").exists()),
            ("demo", ["demo"], lambda: (w / "artifacts" / "demo" / "demo.mcap").exists()),
            ("validate", ["validate", "--out", out("val"), "--fmu", fmu], None),
            ("paper", ["paper", "--out", out("paper")], None),
            ("reference", ["reference", "--speeds", "20:300:0.005", "--json"], None),
            # signalled while its second point runs (the first one recorded)
            ("sweep", ["sweep", "--out", out("sweep"), "--speeds", "100,120,140", "--workers",
                       "1", "--duration-s", "300", "--fmu", fmu, "--quiet"],
             lambda: (out("sweep") / "points.jsonl").exists()
             and (out("sweep") / "points.jsonl").read_text().count("\n") >= 1),
            ("wz", ["wz", w / "long.mcap", "--json"], None),
            ("build-fmu", ["build-fmu", "--out", out("x.fmu")], None),
            ("convert", ["convert", w / "long.csv", "--out", out("c2.mcap"), "--quiet"], None),
            ("track synth", ["track", "synth", "--out", out("p.csv"), "--length-m", "2e7"], None),
        ]
        print(f"{'command':20s} {'signal':8s} {'exit':>4s} {'to exit [s]':>11s}  stderr")
        for name, argv, ready in jobs:
            for sig in (signal.SIGINT, signal.SIGTERM):
                for _ in range(args.repeat):
                    shutil.rmtree(w / "out", ignore_errors=True)
                    shutil.rmtree(w / "artifacts" / "demo", ignore_errors=True)
                    (w / "out").mkdir()
                    process = subprocess.Popen(
                        [sys.executable, "-m", "railride", *map(str, argv)], cwd=w,
                        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                        env={**os.environ, "TMPDIR": str(w)})
                    started = time.monotonic()
                    while process.poll() is None and time.monotonic() - started < 60:
                        if ready is None and time.monotonic() - started > 1.5:
                            break
                        if ready is not None and ready():
                            time.sleep(0.3)
                            break
                        time.sleep(0.02)
                    sent = time.monotonic()
                    process.send_signal(sig)
                    _, err = process.communicate()
                    took = time.monotonic() - sent
                    line = err.strip().splitlines()[-1] if err.strip() else ""
                    print(f"{name:20s} {sig.name:8s} {process.returncode:4d} {took:11.2f}  "
                          f"{line[:90]}", flush=True)


if __name__ == "__main__":
    main()
