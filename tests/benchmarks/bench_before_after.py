"""Benchmark: ``railride bench`` of an older railride and of this checkout, back to back.

Installs railride as of git revision ``--before`` (default 9ee7e1a, main before the speed work of
issue 12) into its own virtual environment (``--venv``, reused while it holds that revision),
copies this checkout's bench code into it (``railride/studies/bench.py``, ``railride/cli/bench.py``
and what builds the no-op FMUs: ``railride/fmi/stub.py``, ``railride/fmi/noop.py`` and ``noop.c``,
and ``railride/fmi/bridge.py`` with the bridge's sources where the older railride has none), so
that one and the same bench measures both installations against the same no-op FMUs (the older
railride builds its own RailVehicle FMU, with its own bridge), then runs
``railride bench --json`` there and in this environment in the order ``--order`` gives:
before, after by default; before,after,after,before evens out a drift in the machine's load.
Prints each run's table and then every figure side by side (medians, and after / before).
Run it from the environment this checkout is installed in:

    python tests/benchmarks/bench_before_after.py [--before REV] [--order before,after] [--quick]
        [--section fmu ...] [--json-out PATH]
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: this checkout's bench code, copied into the older installation: the bench, and what builds
#: its no-op FMU (the same pythonfmu FMU before and after)
BENCH_FILES = ("studies/bench.py", "fmi/stub.py", "fmi/noop.py", "fmi/noop.c", "cli/bench.py")
_RUN_BENCH = ("import argparse, sys\n"
              "from railride.cli import bench, leave\n"
              "parser = argparse.ArgumentParser()\n"
              "bench.add_arguments(parser)\n"
              "leave(bench.run(parser.parse_args(sys.argv[1:])))\n")


def _run(command: list[str], **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(command, check=True, text=True, **kwargs)


def prepare_before(revision: str, venv: Path) -> Path:
    """A virtual environment with railride of ``revision`` and this checkout's bench; its python."""
    commit = _run(["git", "-C", str(ROOT), "rev-parse", "--verify", f"{revision}^{{commit}}"],
                  capture_output=True).stdout.strip()
    python = venv / "bin" / "python"
    marker = venv / "railride-revision"
    if not (python.exists() and marker.exists() and marker.read_text().strip() == commit):
        shutil.rmtree(venv, ignore_errors=True)
        _run([sys.executable, "-m", "venv", str(venv)])
        with tempfile.TemporaryDirectory(prefix="railride_before_") as tmp:
            archive = subprocess.Popen(["git", "-C", str(ROOT), "archive", commit],
                                       stdout=subprocess.PIPE)
            _run(["tar", "-x", "-C", tmp], stdin=archive.stdout)
            if archive.wait():
                raise SystemExit(f"git archive {commit} failed")
            print(f"installing railride {commit[:10]} into {venv}", file=sys.stderr)
            _run([str(python), "-m", "pip", "install", "--quiet", tmp])
        marker.write_text(commit + "\n")
    package = Path(_run([str(python), "-c", "import railride, os; print(os.path.dirname(railride.__file__))"],
                        capture_output=True).stdout.strip())
    for name in BENCH_FILES:
        shutil.copyfile(ROOT / "harness" / name, package / name)
    if not (package / "fmi" / "bridge.py").exists():
        # older than the bridge: this one's build and sources, for the no-op FMUs' builds
        shutil.copyfile(ROOT / "harness" / "fmi" / "bridge.py", package / "fmi" / "bridge.py")
        shutil.copytree(ROOT / "fmu_src" / "railride_bridge", package.parent / "railride_bridge")
    return python


def bench(label: str, command: list[str], options: list[str]) -> dict:
    """Run one ``railride bench --json``; its report, with the run's label."""
    print(f"--- {label}: {' '.join(command[:1] + options)}", file=sys.stderr, flush=True)
    result = _run(command + ["--json"] + options, stdout=subprocess.PIPE)
    report = json.loads(result.stdout)
    report["label"] = label
    return report


def _values(reports: list[dict], key: str) -> list[float]:
    return [v for r in reports for f in r["figures"] if f["key"] == key for v in f["values"]]


def side_by_side(before: list[dict], after: list[dict]) -> str:
    """Every figure: min / median / max before and after (all runs pooled), after / before."""
    def cells(values):
        if not values:
            return f"{'n/a':>29}"
        return f"{min(values):9.4g} {statistics.median(values):9.4g} {max(values):9.4g}"

    keys = [(f["key"], f["label"], f["unit"]) for f in (after or before)[0]["figures"]]
    width = max(len(label) for _, label, _ in keys)
    lines = [f"{'':<{width}}  {'before: min, median, max':>29}  {'after: min, median, max':>29}"
             f"  {'after/before':>12}"]
    for key, label, unit in keys:
        b, a = _values(before, key), _values(after, key)
        ratio = (f"{statistics.median(a) / statistics.median(b):12.3f}" if a and b
                 and statistics.median(b) else f"{'':>12}")
        lines.append(f"{label:<{width}}  {cells(b)}  {cells(a)}  {ratio}  {unit}")
    for label, reports in (("before", before), ("after", after)):
        for r in reports:
            load = ", ".join(f"{s} {a:.2f}->{b:.2f}" for s, (a, b) in r["load_1min"].items())
            lines.append(f"{label}: railride {r['machine']['railride']}, {r['wall_s']:.0f} s, "
                         f"load {load}")
    m = (after or before)[0]["machine"]
    lines.append(f"machine: {m['cores']} cores ({m['cpu']}), Python {m['python']}, "
                 f"numpy {m['numpy']} ({m['blas']})")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default="9ee7e1a", help="git revision to compare against")
    parser.add_argument("--venv", type=Path, default=Path.home() / ".cache" / "railride-bench-before",
                        help="virtual environment for the older railride (reused)")
    parser.add_argument("--order", default="before,after",
                        help="runs in order, e.g. before,after,after,before or before alone "
                             "(default before,after)")
    parser.add_argument("--quick", action="store_true", help="railride bench --quick")
    parser.add_argument("--section", action="append", default=[],
                        help="railride bench --section (repeatable)")
    parser.add_argument("--json-out", type=Path, help="also write every run's report to this file")
    args = parser.parse_args()
    import railride

    if not Path(railride.__file__).resolve().is_relative_to(ROOT):
        raise SystemExit(f"this environment's railride is {railride.__file__}, not {ROOT}: "
                         f"activate the checkout's environment")
    options = (["--quick"] if args.quick else []) + [f"--section={s}" for s in args.section]
    old = [str(prepare_before(args.before, args.venv)), "-c", _RUN_BENCH]
    new = [sys.executable, "-m", "railride", "bench"]
    order = args.order.split(",")
    if not order or set(order) - {"before", "after"}:
        raise SystemExit(f"--order lists before and after runs; got {args.order!r}")
    reports = {"before": [], "after": []}
    for label in order:
        reports[label].append(bench(label, old if label == "before" else new, options))
        if args.json_out is not None:
            args.json_out.write_text(json.dumps({"before_revision": args.before, **reports},
                                                indent=1))
    print(side_by_side(reports["before"], reports["after"]))


if __name__ == "__main__":
    main()
