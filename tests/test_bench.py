"""railride bench: every figure of every section measured, consistent and reported (no timing
is asserted: figures depend on the machine and its load)."""

import dataclasses
import json
import math
import subprocess
import sys

import pytest

from railride.cli import main
from railride.studies.bench import SECTIONS, BenchReport, Figure, Settings

TINY = Settings(fmu_steps=400, fmu_rounds=2, wz_duration_s=6.0, wz_foreign_duration_s=6.0,
                wz_repeats=2, paper_repeats=1, sweep_points=2, sweep_duration_s=6.0,
                sweep_rounds=1, comfort_duration_s=6.0, comfort_rounds=2)


#: the bench in a child process: it loads FMUs on pythonfmu's binary, which must stay out of
#: the test process (tests/test_fmu_build.py checks that only the bridge's are mapped)
_CHILD = """
import dataclasses, json, sys
from railride.cli import leave
from railride.studies.bench import Settings, run_bench
report = run_bench(settings=Settings(**json.loads(sys.argv[1])))
print(json.dumps(report.as_json()))
leave(0)
"""


@pytest.fixture(scope="module")
def report():
    child = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(dataclasses.asdict(TINY))],
                           capture_output=True, text=True, timeout=600)
    assert child.returncode == 0, child.stderr
    document = json.loads(child.stdout)
    names = {f.name for f in dataclasses.fields(Figure)}
    figures = [Figure(**{k: v for k, v in f.items() if k in names}) for f in document["figures"]]
    return BenchReport(document["machine"], document["quick"], figures,
                       {k: tuple(v) for k, v in document["load_1min"].items()},
                       document["skipped"], document["wall_s"])


def test_every_figure_has_a_value_per_repeat(report):
    keys = {f.key: f for f in report.figures}
    repeats = {"fmu": TINY.fmu_rounds, "wz": TINY.wz_repeats, "paper": TINY.paper_repeats,
               "comfort": TINY.comfort_rounds}
    for name in ("real", "noop"):
        for loop in ("dostep", "dostep_getreal", "bare", "pipeline", "fixed"):
            assert f"fmu.{name}.{loop}" in keys
    for name in ("real", "noop_c"):  # the raw loops against the C floor
        for loop in ("raw", "raw_inputs"):
            assert f"fmu.{name}.{loop}" in keys
    for key in ("wz.cdr", "wz.protobuf", "wz.json", "paper.study", "sweep.point_s",
                "sweep.wall_1", "ratio.pipeline_real_over_bare_noop",
                "ratio.bare_real_over_bare_noop", "ratio.raw_real_over_raw_noop_c",
                "ratio.raw_inputs_real_over_raw_inputs_noop_c",
                "ratio.pipeline_real_over_raw_noop_c", "comfort.with", "comfort.without",
                "comfort.cost", "comfort.share", "comfort.cpu_cost", "comfort.log_with", "comfort.log_without"):
        assert key in keys
    for f in report.figures:
        assert f.values and all(math.isfinite(v) for v in f.values), f.key
        if f.section in repeats:
            assert len(f.values) == repeats[f.section], f.key
        # timed directly, so positive; the pipeline's per-step and fixed costs are differences
        # of two runs, which runs this short leave to noise
        if f.unit in ("steps/s", "samples/s", "s") and "pipeline" not in f.key:
            assert min(f.values) > 0, f.key
        assert f.min <= f.median <= f.max


def test_ratios_are_taken_round_by_round(report):
    """Each ratio is the quotient of the two loops' times of the same round."""
    keys = {f.key: f for f in report.figures}
    bare_real, bare_noop = keys["fmu.real.bare"].values, keys["fmu.noop.bare"].values
    ratio = keys["ratio.bare_real_over_bare_noop"].values
    for r, real, noop in zip(ratio, bare_real, bare_noop):
        assert r == pytest.approx(noop / real, rel=1e-12)   # rates are steps per second


def test_report_renders_and_names_the_machine(report):
    table = report.table()
    for f in report.figures:
        assert f.label in table
    document = json.loads(json.dumps(report.as_json()))
    assert document["machine"]["cores"] >= 1
    assert {"python", "numpy", "blas", "cpu"} <= set(document["machine"])
    assert set(document["load_1min"]) == set(SECTIONS)


def test_bench_command_json(capsys):
    assert main(["bench", "--quick", "--section", "paper", "--json"]) == 0
    document = json.loads(capsys.readouterr().out)
    assert [f["key"] for f in document["figures"]] == ["paper.study"]
    assert len(document["figures"][0]["values"]) == 2
