"""`railride sweep` on a local Dask cluster: results, equality with single runs, resume, failure."""

import hashlib
import json
import shutil
import time
from dataclasses import asdict, fields, replace
from pathlib import Path

import pandas as pd
import pytest
from distributed import Client, LocalCluster
from mcap.reader import make_reader

from railride.cli import main
from railride.errors import UserError
from railride.fmi.simulate import SimulationConfig, simulate
from railride.studies.sweep import (
    CARBODY_POINTS,
    RESULT_COLUMNS,
    STORE_NAME,
    PointStore,
    Sweep,
    SweepPoint,
    register_fmu,
    run_point,
    run_sweep,
    stop_points,
)
from railride.comfort.analysis import DEFAULT_TOPIC, analyse

# tiny runs: two 5 s records at 100 Hz, the least the Wz band (30 Hz) and one record allow
RUN = dict(duration_s=10.0, sample_rate_hz=100.0)
TINY = Sweep(speeds_kmh=(80.0, 160.0), zeta_secondary=(0.1, 0.3), seeds=(1, 2), **RUN)


@pytest.fixture(scope="module")
def client():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster, Client(cluster) as client:
        yield client


@pytest.fixture(scope="module")
def tiny(client, built_fmu, tmp_path_factory):
    """The tiny grid swept once with its logs kept: (folder, summary)."""
    out = tmp_path_factory.mktemp("tiny")
    return out, run_sweep(TINY, out, client, fmu=built_fmu, keep_logs=True)


def records(folder):
    return PointStore(folder / STORE_NAME).load()


def read_results(folder):
    return pd.read_csv(folder / "results.csv")


def cli(capsys, *argv):
    """``railride sweep ...`` in this process: (exit code, stdout, stderr)."""
    try:
        code = main(["sweep", *map(str, argv)])
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_tiny_grid_gives_a_row_per_point_index_and_carbody_point(tiny):
    out, summary = tiny
    assert (summary.points, summary.ran, summary.resumed, summary.failures) == (8, 8, 0, [])
    table = read_results(out)
    assert tuple(table.columns) == RESULT_COLUMNS
    assert len(table) == 8 * len(CARBODY_POINTS) * 2
    grid = table.groupby(["speed_kmh", "zeta_secondary", "seed"]).size()
    assert grid.to_dict() == {(v, z, s): 6 for v in (80.0, 160.0) for z in (0.1, 0.3)
                              for s in (1, 2)}
    # the Parquet copy is the same table, value for value
    pd.testing.assert_frame_equal(pd.read_parquet(out / "results.parquet"), table,
                                  check_exact=True)
    assert (table["wz"] > 0).all() and (table["method"] == "energy").all()
    assert (table["bending_frequency_hz"] == 0).all()   # the FMU's rigid carbody, from the logs
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["points"] == {"total": 8, "finished": 8, "failed": 0, "pending": 0}
    assert manifest["grid"]["speeds_kmh"] == [80.0, 160.0]
    for name in manifest["files"]["plots"]:
        assert (out / name).stat().st_size > 0
    assert {Path(n).name for n in manifest["files"]["plots"]} == {
        f"{kind}_{index}.png" for kind in ("heatmap", "wz_vs_speed")
        for index in ("quality", "comfort")}


def test_each_row_is_the_analysis_of_its_own_log(tiny):
    # results come back in completion order from two workers: each kept log must say it ran the
    # row's speed, damping ratio and seed, and its analysis must give the row's Wz exactly
    out, _ = tiny
    table = read_results(out)
    workers = {}
    for record in records(out).values():
        point = SweepPoint(**record["point"])
        log = out / record["log"]
        with open(log, "rb") as stream:
            metadata = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
        run = metadata["railride.run"]
        # km/h -> m/s -> km/h and zeta -> damping -> zeta each round by a few ulp
        assert float(run["speed_kmh"]) == pytest.approx(point.speed_kmh, rel=1e-14)
        assert float(run["zeta_secondary"]) == pytest.approx(point.zeta_secondary, rel=1e-14)
        assert metadata["railride.parameters"]["track.seed"] == str(point.seed)
        signals = {s["signal"]: s["wz"] for s in analyse(log).signals}
        rows = table[(table.speed_kmh == point.speed_kmh)
                     & (table.zeta_secondary == point.zeta_secondary) & (table.seed == point.seed)]
        for row in rows.itertuples():
            assert row.wz == signals[f"{DEFAULT_TOPIC}.{row.point}"][row.index]
        workers[record["worker"]] = workers.get(record["worker"], 0) + 1
    # 8 points on 2 workers: some worker ran several, so its FMU instance was reset in between
    assert sum(workers.values()) == 8 and max(workers.values()) >= 2


def test_a_point_gives_the_wz_of_simulate_then_wz(tiny, built_fmu, tmp_path, capsys):
    # The sweep runs the same code on the same inputs, so any difference beyond rounding is
    # state left in a worker's reused FMU instance or a point's result filed under another.
    # Rounding, because the workers are other processes in another environment (Dask's nanny
    # sets OMP_NUM_THREADS, OPENBLAS_NUM_THREADS, ... = 1, which may change the order of
    # OpenBLAS's sums): 1e-12, the tolerance of one computation done two ways everywhere
    # (tests/test_recursion.py, tests/test_c_host.py); a wrong point is off by order one.
    out, _ = tiny
    table = read_results(out)
    by_record = {(r["point"]["speed_kmh"], r["point"]["zeta_secondary"], r["point"]["seed"]): r
                 for r in records(out).values()}
    # one point through the two commands, as a user would type them
    log = tmp_path / "cli.mcap"
    assert main(["simulate", "--out", str(log), "--fmu", str(built_fmu), "--speed-kmh", "160",
                 "--zeta-secondary", "0.3", "--seed", "2", "--track", "good",
                 "--duration-s", "10", "--sample-rate-hz", "100"]) == 0
    capsys.readouterr()
    assert main(["wz", str(log), "--json"]) == 0
    by_cli = {s["signal"]: s["wz"] for s in json.loads(capsys.readouterr().out)["signals"]}
    # another through the library functions
    config = SimulationConfig(out=tmp_path / "lib.mcap", fmu=built_fmu, speed_kmh=80.0,
                              zeta_secondary=0.1, seed=1, **RUN)
    simulate(config)
    by_lib = {s["signal"]: s["wz"] for s in analyse(config.out).signals}
    for (speed, zeta, seed), single in (((160.0, 0.3, 2), by_cli), ((80.0, 0.1, 1), by_lib)):
        rows = table[(table.speed_kmh == speed) & (table.zeta_secondary == zeta)
                     & (table.seed == seed)]
        assert len(rows) == 6
        for row in rows.itertuples():
            assert row.wz == pytest.approx(single[f"{DEFAULT_TOPIC}.{row.point}"][row.index],
                                           rel=1e-12, abs=0)
        assert by_record[(speed, zeta, seed)]["status"] == "ok"


def test_a_point_without_a_log_is_its_kept_log_analysed(client, built_fmu, tmp_path):
    """Without --keep-logs a point is evaluated from the run's own samples, not from a log it
    writes and reads back: the same record as the analysis of the point's kept log, and no file
    left in the worker's scratch folder.

    Same FMU run (one worker: its instance is reset between the runs), same samples (CDR stores
    the float64 values exactly) and the same block-wise arithmetic; only the block boundaries
    differ (the run's 5 s blocks against the reader's chunks), which may regroup additions:
    1e-12 relative, the tolerance of one computation done two ways (measured: equal bit for
    bit here and at 300 s and 500 Hz, since each record's spectrum sees the same samples
    whatever the blocks); a lost or misplaced block is off by far more.
    """
    name = register_fmu(client, built_fmu)
    worker = sorted(client.nthreads())[0]
    # 30 s at 100 Hz: six 5 s blocks of the run, several chunks of the log
    point = replace(TINY.points()[-1], duration_s=30.0)

    def run(log_dir):
        return client.submit(run_point, point, "k", plugin_name=name, log_dir=log_dir,
                             workers=[worker], pure=False).result()

    def scratch(dask_worker, name=name):
        plugin = dask_worker.plugins[name]
        return sorted(p.name for p in plugin.folder.iterdir()), plugin.runner.fmu_path.name

    before = client.run(scratch, workers=[worker])[worker]
    unlogged = run(None)
    assert client.run(scratch, workers=[worker])[worker] == before  # the FMU and its folder only
    (tmp_path / "logs").mkdir()
    kept = run(str(tmp_path / "logs"))
    assert unlogged["status"] == kept["status"] == "ok", (unlogged, kept)
    assert unlogged["log"] is None and (tmp_path / kept["log"]).is_file()
    assert [(w["point"], w["index"], w["method"]) for w in unlogged["wz"]] == \
        [(w["point"], w["index"], w["method"]) for w in kept["wz"]]
    for a, b in zip(unlogged["wz"], kept["wz"]):
        assert a["wz"] == pytest.approx(b["wz"], rel=1e-12, abs=0)
    # the parameters the run used, from the run's metadata as its log records it
    assert unlogged["effective"] == kept["effective"]
    assert unlogged["effective"]["zeta_secondary"] == pytest.approx(point.zeta_secondary,
                                                                    rel=1e-14)
    assert unlogged["warnings"] == kept["warnings"]


def test_bending_frequency_is_a_grid_axis(client, built_fmu, tmp_path, capsys):
    """Each flexible point is `railride simulate --bending-frequency-hz F ...` then `railride wz`."""
    out = tmp_path / "bending"
    code, _, err = cli(capsys, "--out", out, "--fmu", built_fmu, "--speeds", "160",
                       "--bending-frequency-hz", "0,9", "--bending-damping-ratio", "0.03",
                       "--duration-s", "10", "--sample-rate-hz", "100", "--quiet")
    assert code == 0, err
    table = read_results(out)
    assert sorted(table["bending_frequency_hz"].unique()) == [0.0, 9.0]
    log = tmp_path / "flexible.mcap"
    assert main(["simulate", "--out", str(log), "--fmu", str(built_fmu), "--speed-kmh", "160",
                 "--bending-frequency-hz", "9", "--bending-damping-ratio", "0.03",
                 "--duration-s", "10", "--sample-rate-hz", "100", "--quiet"]) == 0
    single = {s["signal"]: s["wz"] for s in analyse(log).signals}
    rows = table[table["bending_frequency_hz"] == 9.0]
    assert len(rows) == 6
    for row in rows.itertuples():
        assert row.wz == single[f"{DEFAULT_TOPIC}.{row.point}"][row.index]
    rigid = table[(table["bending_frequency_hz"] == 0.0) & (table["point"] == "centre")]
    assert not (rigid["wz"].to_numpy() == rows[rows["point"] == "centre"]["wz"].to_numpy()).any()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["grid"]["bending_frequency_hz"] == [0.0, 9.0]
    assert manifest["grid"]["bending_damping_ratio"] == 0.03
    assert {Path(n).name for n in manifest["files"]["plots"]} == {
        f"{kind}_{index}.png" for kind in ("heatmap", "wz_vs_speed")
        for index in ("quality", "comfort")}


def test_rerun_skips_finished_points_and_a_killed_sweep_keeps_its_work(tiny, client, built_fmu,
                                                                       tmp_path):
    out = tmp_path / "sweep"
    shutil.copytree(tiny[0], out)
    original = read_results(out)
    again = run_sweep(TINY, out, client, fmu=built_fmu)
    assert (again.ran, again.resumed) == (0, 8)
    pd.testing.assert_frame_equal(read_results(out), original, check_exact=True)
    # a kill after three points, in the middle of writing the fourth
    lines = (out / STORE_NAME).read_text().splitlines(keepends=True)
    (out / STORE_NAME).write_text("".join(lines[:3]) + lines[3][:40])
    resumed = run_sweep(TINY, out, client, fmu=built_fmu)
    assert (resumed.ran, resumed.resumed) == (5, 3)
    assert len(records(out)) == 8
    # the re-run points give the same values: run time is the only column that may change
    pd.testing.assert_frame_equal(read_results(out).drop(columns="run_time_s"),
                                  original.drop(columns="run_time_s"), check_exact=True)
    # another run setting is another point: nothing is reused
    longer = run_sweep(replace(TINY, speeds_kmh=(80.0,), seeds=(1,), duration_s=15.0), out,
                       client, fmu=built_fmu)
    assert (longer.ran, longer.resumed) == (2, 0)


def test_a_failing_point_is_recorded_and_the_rest_completes(client, built_fmu, tmp_path,
                                                            capsys):
    # a ratio that is valid as such but makes this FMU's damping constant overflow: it can only
    # fail at its point (bad values that fail every point are refused up front)
    out = tmp_path / "sweep"
    code, stdout, stderr = cli(capsys, "--out", out, "--fmu", built_fmu, "--speeds", "120",
                               "--zeta-secondary=1e308,0.2", "--duration-s", "10",
                               "--sample-rate-hz", "100", "--scheduler",
                               client.scheduler.address)
    assert code == 1
    failure_lines = [line for line in stderr.splitlines() if "point failed" in line]
    assert failure_lines == ["railride sweep: point failed (speed 120 km/h, zeta_secondary 1e+308, "
                             "zeta_primary FMU default, seed 1): secondary_damping must be "
                             "positive and finite [N.s/m]; got inf"]
    failures = pd.read_csv(out / "failures.csv")
    assert failures[["speed_kmh", "zeta_secondary"]].values.tolist() == [[120.0, 1e308]]
    assert "secondary_damping must be positive" in failures["error"].iloc[0]
    table = read_results(out)
    assert set(table["zeta_secondary"]) == {0.2} and len(table) == 6
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["points"] == {"total": 2, "finished": 1, "failed": 1, "pending": 0}
    # a failed point is not finished: the re-run tries it again and skips the other
    code, stdout, stderr = cli(capsys, "--out", out, "--fmu", built_fmu, "--speeds", "120",
                               "--zeta-secondary=1e308,0.2", "--duration-s", "10",
                               "--sample-rate-hz", "100", "--scheduler",
                               client.scheduler.address)
    assert code == 1 and "1 run now, 1 finished before, 1 failed" in stdout


def test_a_fault_in_the_fmu_costs_one_line_and_its_traceback_goes_to_the_failures(
        client, tmp_path, capsys):
    """The scripted stub raises IndexError in its do_step for seed 13 (a bug in a model's
    code): the bridge reports it with its Python traceback. stderr gets one line for the
    point, failures.csv the whole error, and --debug adds the traceback on stderr."""
    from railride.fmi.stub import build_stub_fmu

    stub = build_stub_fmu(tmp_path / "stub")
    out = tmp_path / "sweep"
    argv = ("--out", out, "--fmu", stub, "--speeds", "120", "--seeds", "1,13", "--duration-s",
            "5", "--sample-rate-hz", "100", "--scheduler", client.scheduler.address)
    code, stdout, stderr = cli(capsys, *argv)
    assert code == 1 and "1 failed" in stdout
    assert stderr.splitlines() == [
        "railride sweep: point failed (speed 120 km/h, zeta_secondary FMU default, zeta_primary "
        "FMU default, seed 13): FMU error: fmi2DoStep returned error at t = 0.1 s: fmi2DoStep "
        "at t = 0.1 s failed: IndexError: tuple index out of range"]
    error = pd.read_csv(out / "failures.csv")["error"].iloc[0]
    assert "Traceback (most recent call last):" in error
    assert error.strip().splitlines()[-1] == "IndexError: tuple index out of range"
    shutil.rmtree(out)
    code, _, stderr = cli(capsys, "--debug", *argv)
    assert code == 1 and stderr.splitlines()[0].startswith("railride sweep: point failed")
    assert "Traceback (most recent call last):" in stderr and "OUTPUTS[len(OUTPUTS)]" in stderr


def test_worker_plugin_extracts_in_worker_scratch_and_cleans_up(client, built_fmu):
    name = register_fmu(client, built_fmu)

    def where(dask_worker, name=name):
        plugin = dask_worker.plugins[name]
        return str(plugin.folder), dask_worker.local_directory, (plugin.folder / "fmu").is_dir()

    folders = client.run(where)
    assert len(folders) == 2
    for folder, scratch, extracted in folders.values():
        assert Path(folder).parent == Path(scratch) and extracted
    assert len({folder for folder, _, _ in folders.values()}) == 2  # one folder per worker
    client.unregister_worker_plugin(name)
    assert not any(Path(folder).exists() for folder, _, _ in folders.values())


def test_stopping_a_sweep_ends_its_points_in_flight(client, built_fmu):
    """stop_points (what an interrupted sweep runs on every worker) ends the sweep's running
    point after its current step, long before its end; another sweep's points run on."""
    name = register_fmu(client, built_fmu)
    long = replace(TINY.points()[0], duration_s=3000.0, sample_rate_hz=500.0)  # ~30 s of work
    future = client.submit(run_point, long, "long", plugin_name=name, log_dir=None, call="a",
                           pure=False)

    def started(dask_worker):
        return "a" in dask_worker.plugins[name].stops

    while not any(client.run(started).values()):
        assert not future.done(), future.result()
        time.sleep(0.05)
    client.run(stop_points, name, "a")
    record = future.result()
    assert record["status"] == "failed" and record["error"].startswith("run stopped at t = "), \
        record
    assert 0 <= float(record["error"].split("t = ")[1].split(" s")[0]) < long.duration_s
    other = client.submit(run_point, TINY.points()[0], "other", plugin_name=name, log_dir=None,
                          call="b", pure=False).result()
    assert other["status"] == "ok", other


@pytest.mark.parametrize("changes, message", [
    (dict(sample_rate_hz=50.0),
     "sample rate must be >= 60 Hz to cover the 30 Hz band [Hz]; got 50"),
    (dict(duration_s=4.0), "duration must hold at least one Wz record of 5 s [s]; got 4"),
    (dict(seeds=(1, 1.5)), "seeds must be integers; got 1.5"),
    (dict(speeds_kmh=(80.0, 80.0)), "speeds_kmh lists 80.0 more than once"),
    (dict(method="peak"), "method must be one of energy, per-line, paper, paper-table5; got 'peak'"),
])
def test_settings_that_would_fail_every_point_are_refused(changes, message):
    with pytest.raises(UserError) as caught:
        replace(TINY, **changes)
    assert str(caught.value) == message


def test_cli_refuses_bad_settings_in_one_line(capsys, tmp_path):
    code, _, stderr = cli(capsys, "--out", tmp_path, "--sample-rate-hz", "50")
    assert code == 2
    assert stderr == ("railride sweep: error: sample rate must be >= 60 Hz to cover the 30 Hz "
                      "band [Hz]; got 50\n")
    code, _, stderr = cli(capsys, "--out", tmp_path, "--workers", "2", "--scheduler",
                          "tcp://127.0.0.1:1")
    assert code == 2 and "--workers starts a local cluster" in stderr


def test_the_key_depends_on_every_setting_and_the_fmu_only():
    point = TINY.points()[0]
    key = point.key("abc")
    assert SweepPoint(80, 0.1, None, 1, 4.032e-7, 10, 100).key("abc") == key  # int == float
    assert point.key("abd") != key
    changed = dict(speed_kmh=81.0, zeta_secondary=0.2, zeta_primary=0.2, seed=2, track_a=1.08e-6,
                   duration_s=15.0, sample_rate_hz=200.0, method="per-line", record_s=2.5,
                   track_spectrum="tbt3352", track_class=4, bending_frequency_hz=9.0,
                   bending_damping_ratio=0.03, damper_series_stiffness_n_m=5e6)
    assert set(changed) == {f.name for f in fields(SweepPoint)}
    for name, value in changed.items():
        assert replace(point, **{name: value}).key("abc") != key, name
    # ORE B176 points of the FMU's carbody keep the keys they had before the track spectrum and
    # carbody fields existed
    new = ("track_spectrum", "track_class", "bending_frequency_hz", "bending_damping_ratio",
           "damper_series_stiffness_n_m")
    before = {k: v for k, v in asdict(point).items() if k not in new}
    text = json.dumps({**before, "fmu": "abc"}, sort_keys=True)
    assert key == hashlib.sha256(text.encode()).hexdigest()[:24]
