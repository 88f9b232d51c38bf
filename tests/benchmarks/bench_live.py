"""Benchmark: what a ``--live`` client receives, and what ``--live`` costs a run.

1. The rate: ``railride simulate --live`` of the RailVehicle FMU (the default one, built when
   missing) for ``--rate-s`` simulated seconds at ``--realtime-factor 1`` and 500 Hz, watched by
   one WebSocket client subscribed to every topic; prints the messages and the bytes (WebSocket
   frames: opcode, subscription id, log time, CDR payload) it received per wall second over the
   span from its first message to its last, and how many of them arrived right after a time
   broadcast of their own log time (the time the app stamps them with), and the largest gap
   between the two.
2. The cost: the same simulation for ``--cost-s`` simulated seconds, without ``--live`` and with
   ``--live --realtime-factor inf`` (unpaced, no client; then with one client), each
   ``--repeat`` times alternately; prints the medians of the run's own wall time (its "in X s"
   summary, which leaves out start-up and the FMU's build).
3. The tap alone, in this process: RideLogWriter.write_samples of 30 001 samples of the seven
   topics in blocks of 256, without a tap and with a LiveServer, unpaced, without a client;
   medians of ``--repeat`` runs, per sample. (A client in this process would compete for its
   interpreter lock: the cost with a client is the end-to-end figure of 2.)

    python tests/benchmarks/bench_live.py [--rate-s 20] [--cost-s 60] [--repeat 3] [--fmu PATH]
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import tempfile
import math
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, for its helper modules
from live_client import LiveClient  # noqa: E402


def start(fmu, out, duration_s, *live):
    argv = [sys.executable, "-m", "railride", "simulate", "--out", str(out), "--duration-s",
            str(duration_s), *(["--fmu", str(fmu)] if fmu else []), *live]
    process = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    port = None
    if live:
        line = process.stderr.readline()
        port = int(re.search(r"ws://127\.0\.0\.1:(\d+) ", line).group(1))
    return process, port


def wall_s(process) -> float:
    out, err = process.communicate()
    if process.returncode:
        raise SystemExit(err)
    return float(re.search(r" in ([0-9.]+) s \(", out).group(1))


def tap_cost(path: Path, repeat: int) -> None:
    from railride.log.live import LiveServer
    from railride.log.writer import RideLogWriter

    rows = np.random.default_rng(1).standard_normal((30_001, 23))

    def write(live: LiveServer | None) -> float:
        with RideLogWriter(path, 0.002, tap=live) as log:
            started = time.perf_counter()
            for k in range(0, len(rows), 256):
                log.write_samples(k, rows[k:k + 256])
            return time.perf_counter() - started

    times: dict[str, list[float]] = {"no tap": [], "tap, no client": []}
    for _ in range(repeat):
        times["no tap"].append(write(None))
        with LiveServer("127.0.0.1", 0, math.inf) as live:
            times["tap, no client"].append(write(live))
    for name, values in times.items():
        median = statistics.median(values)
        print(f"write_samples, {name}: {median / len(rows) * 1e6:.1f} us per sample "
              f"(7 messages)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate-s", type=float, default=20.0)
    parser.add_argument("--cost-s", type=float, default=60.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--fmu", type=Path)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch) / "run.mcap"
        process, port = start(args.fmu, out, args.rate_s, "--live", "--live-port", "0",
                              "--quiet")
        client = LiveClient(f"ws://127.0.0.1:{port}")
        process.communicate()
        client.join(30)
        span = client.last_s - client.first_s
        count = len(client.arrivals)
        # a Message Data frame: opcode, subscription id, log time, payload
        frames = sum(1 + 4 + 8 + len(payload) for received in client.messages.values()
                     for _, payload in received)
        errors = [abs(log_time - clock) for _, log_time, clock in client.arrivals
                  if clock is not None]
        on_time = errors.count(0)
        print(f"rate at 1 x real time, 500 Hz, {args.rate_s:g} s: {count} messages in "
              f"{span:.2f} s: {count / span:,.0f} messages/s, {frames / span / 1e6:.3f} MB/s; "
              f"{on_time} ({on_time / count:.1%}) at their own log time, the others within "
              f"{max(errors, default=0) * 1e-6:.0f} ms")

        times: dict[str, list[float]] = {"plain": [], "live, no client": [],
                                         "live, one client": []}
        for _ in range(args.repeat):
            times["plain"].append(wall_s(start(args.fmu, out, args.cost_s)[0]))
            live = ("--live", "--live-port", "0", "--realtime-factor", "inf")
            times["live, no client"].append(wall_s(start(args.fmu, out, args.cost_s, *live)[0]))
            process, port = start(args.fmu, out, args.cost_s, *live)
            client = LiveClient(f"ws://127.0.0.1:{port}")
            times["live, one client"].append(wall_s(process))
            client.join(30)
        plain = statistics.median(times["plain"])
        for name, values in times.items():
            median = statistics.median(values)
            print(f"{args.cost_s:g} s at 500 Hz, {name}: {median:.2f} s "
                  f"({median / plain:.2f} x plain; runs {', '.join(f'{v:.2f}' for v in values)})")
        tap_cost(out, args.repeat)


if __name__ == "__main__":
    main()
