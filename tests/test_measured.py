"""Measured data in: tables through ``railride wz`` and ``railride convert``, three-axis N_MV,
``--annotate``; each format gives the same indices directly and through its converted log."""

import json

import numpy as np
import pytest
from mcap.reader import make_reader

from railride import cli
from railride.comfort import ride_index, standards
from railride.errors import Interrupted, RunError
from railride.log.reader import read_log
from railride.log.writer import RideLogWriter, float64_topic, open_log

FS = 200.0
G = 9.80665
# longitudinal, lateral, vertical floor accelerations: (amplitude [m/s^2], frequency [Hz])
SINES = {"ax": (0.15, 1.2), "ay": (0.25, 1.6), "az": (0.6, 4.0)}


@pytest.fixture(autouse=True)
def only_ours(monkeypatch):
    monkeypatch.setattr(cli, "COMMANDS", {"wz": "railride.cli.wz",
                                          "convert": "railride.cli.convert"})


def run(capsys, *argv):
    code = cli.main([*map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def signals(duration_s=60.0):
    t = np.arange(int(duration_s * FS)) / FS
    return t, {k: a * np.sin(2 * np.pi * f * t) for k, (a, f) in SINES.items()}


def write_table(path, t, x):
    """The three columns, az in g and the others in m/s^2, in the format of the suffix."""
    suffix = path.suffix
    az_g = x["az"] / G
    if suffix in (".csv", ".tsv"):
        sep = "," if suffix == ".csv" else "\t"
        rows = "".join(sep.join(repr(float(v)) for v in row) + "\n"
                       for row in zip(t, x["ax"], x["ay"], az_g))
        path.write_text(sep.join(["time [s]", "ax [m/s2]", "ay [m/s^2]", "az [g]"]) + "\n" + rows)
    elif suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        pq.write_table(pa.table({"time [s]": t, "ax [m/s2]": x["ax"], "ay [m/s2]": x["ay"],
                                 "az [g]": az_g}), path)
    elif suffix == ".mat":
        from scipy.io import savemat

        savemat(path, {"time": t, "ax": x["ax"], "ay": x["ay"], "az": az_g,
                       "units": {"ax": "m/s2", "ay": "m/s2", "az": "g"}})
    return path


def by_signal(doc):
    return {s["signal"].split(":")[-1].split(".")[-1]: s for s in doc["signals"]}


@pytest.mark.parametrize("suffix", [".csv", ".tsv", ".parquet", ".mat"])
def test_each_format_gives_the_same_wz_directly_and_through_convert(tmp_path, capsys, suffix):
    t, x = signals()
    table = write_table(tmp_path / f"run{suffix}", t, x)
    code, out, err = run(capsys, "wz", table, "--field", "az", "--json")
    assert code == 0, err
    direct = by_signal(json.loads(out))["az"]
    assert direct["signal"] == f"run{suffix}:az"
    # the g column became m/s^2: Wz of the sine as in test_wz_cli (Hann smoothing < 0.5 %)
    a, f = SINES["az"]
    assert direct["wz"]["comfort"] == pytest.approx(ride_index.wz_sine(a, f, "comfort"), rel=5e-3)
    log = tmp_path / "run.mcap"
    code, out, err = run(capsys, "convert", table, "--out", log)
    assert code == 0 and "12000 samples" in out and not err
    code, out, _ = run(capsys, "wz", log, "--topic", "/measured/acceleration", "--field", "az",
                       "--json")
    assert code == 0
    via = by_signal(json.loads(out))["az"]
    # the same samples at the same log times: the same numbers (float64 arithmetic, 1e-12)
    for index in ("quality", "comfort"):
        assert via["wz"][index] == pytest.approx(direct["wz"][index], rel=1e-12)
    for key in ("cc_max_m_s2", "n_mv"):
        assert via["en12299"][key] == pytest.approx(direct["en12299"][key], rel=1e-12)
    back = read_log(log)
    series = back["/measured/acceleration"]
    assert series.units == {"ax": "m/s2", "ay": "m/s2", "az": "m/s2"}
    np.testing.assert_allclose(series.fields["az"], x["az"], rtol=4.5e-16, atol=0)
    np.testing.assert_array_equal(series.log_time_ns, np.rint(t * 1e9).astype(np.int64))
    source = back.metadata["railride.source"]
    assert source["format"] == {".csv": "csv", ".tsv": "tsv", ".parquet": "parquet",
                                ".mat": "mat"}[suffix]
    assert "az <- az [g] x 9.80665 = [m/s2]" in source["fields"]
    assert source["spacing"] == "uniform, 0.005 s" and len(source["sha256"]) == 64


def test_mat_v73_round_trips_too(tmp_path, capsys):
    from test_tables import _save_mat73

    t, x = signals(30.0)
    path = tmp_path / "run73.mat"
    _save_mat73(path, {"time": t, "az": x["az"] * 100, "az_unit": "cm/s2"})
    code, out, _ = run(capsys, "wz", path, "--json")
    direct = by_signal(json.loads(out))["az"]
    assert run(capsys, "convert", path, "--out", tmp_path / "v.mcap")[0] == 0
    code, out, _ = run(capsys, "wz", tmp_path / "v.mcap", "--topic", "/measured/acceleration",
                       "--json")
    assert by_signal(json.loads(out))["az"]["wz"] == pytest.approx(direct["wz"], rel=1e-12)


def test_sample_rate_and_unit_flags_for_a_bare_table(tmp_path, capsys):
    _, x = signals(30.0)
    path = tmp_path / "bare.csv"
    path.write_text("az\n" + "".join(f"{float(v)!r}\n" for v in x["az"] / G))
    code, _, err = run(capsys, "wz", path)
    assert code == 2 and "no time column" in err and "--sample-rate-hz" in err
    code, _, err = run(capsys, "wz", path, "--sample-rate-hz", "200")
    assert code == 2 and "states no unit" in err and "--unit" in err
    code, out, _ = run(capsys, "wz", path, "--sample-rate-hz", "200", "--unit", "g", "--json")
    assert code == 0
    a, f = SINES["az"]
    assert by_signal(json.loads(out))["az"]["wz"]["quality"] == pytest.approx(
        ride_index.wz_sine(a, f, "quality"), rel=5e-3)
    code, _, err = run(capsys, "wz", path, "--sample-rate-hz", "-5", "--unit", "g")
    assert code == 2 and "--sample-rate-hz must be positive" in err


def test_gapped_time_base_is_reported_and_converted_as_measured(tmp_path, capsys):
    t, x = signals(40.0)
    t = t.copy()
    t[4000:] += 0.5  # half a second missing at 20 s
    path = write_table(tmp_path / "gap.csv", t, x)
    code, out, err = run(capsys, "convert", path, "--out", tmp_path / "gap.mcap")
    assert code == 0
    assert "1 gaps, the longest 0.505 s at 19.995 s" in err and "not resampled" in err
    back = read_log(tmp_path / "gap.mcap")
    np.testing.assert_array_equal(back["/measured/acceleration"].log_time_ns,
                                  np.rint(t * 1e9).astype(np.int64))
    assert "gaps" in back.metadata["railride.source"]["spacing"]
    code, out, err = run(capsys, "wz", path, "--json")
    # a gap of 100 samples is never interpolated: the records after it start afresh
    assert code == 0 and "gap.csv: time is not uniform" in err
    assert "gap.csv has 1 gaps longer than 10 samples, 0.500 s in all (the first at t = " \
           "19.995 s); they are not interpolated" in err
    assert json.loads(out)["signals"][0]["duration_s"] == pytest.approx(40.0 - 2 * 0.005)


def test_three_axis_n_mv_by_hand(tmp_path, capsys):
    """N_MV = 6 sqrt(sum a_P95^2): for steady sines each 5 s RMS is a |W(f)| / sqrt 2, with
    EN 12299's Wd on x and y and its Wb on z; the same from a table and from two topics of a
    log (x on one, y and z on another)."""
    t, x = signals(300.0)
    w = {"ax": standards.weighting_magnitude(1.2, "EN12299:Wd"),
         "ay": standards.weighting_magnitude(1.6, "EN12299:Wd"),
         "az": standards.weighting_magnitude(4.0, "EN12299:Wb")}
    p95 = {k: SINES[k][0] * w[k] / np.sqrt(2) for k in SINES}
    hand = 6 * np.sqrt(sum(v ** 2 for v in p95.values()))
    table = write_table(tmp_path / "floor.csv", t, x)
    code, out, err = run(capsys, "wz", table, "--axes", "x=ax,y=ay,z=az", "--json")
    assert code == 0, err
    doc = json.loads(out)
    mc = doc["en12299_mean_comfort"]
    # 60 steady 5 s values (the first holds the start transient; P95 interpolates between the
    # 57th and 58th): the hand value to the FIR's 1e-4
    assert mc["n_mv"] == pytest.approx(hand, rel=1e-3)
    assert mc["n_mv_rating"] == standards.scale_words(hand, standards.N_MV_SCALE)
    assert mc["partial"] is False and len(mc["n_mv_5min"]) == 1
    for axis, name in (("x", "ax"), ("y", "ay"), ("z", "az")):
        assert mc["axes"][axis]["a_p95_m_s2"] == pytest.approx(p95[name], rel=1e-3)
        assert mc["axes"][axis]["cc_max_m_s2"] == pytest.approx(p95[name], rel=1e-3)
    assert mc["axes"]["z"]["weighting"] == "Wb (EN 12299:2009 Table A.1)"
    signals_ = by_signal(doc)
    assert signals_["ax"]["direction"] == "horizontal" and signals_["az"]["direction"] == "vertical"
    # the same through a log whose axes sit on two topics
    lon = float64_topic("/floor/longitudinal", [("a", "ax", "m/s2")])
    rest = float64_topic("/floor/imu", [("lateral", "ay", "m/s2"), ("vertical", "az", "m/s2")])
    log = tmp_path / "floor.mcap"
    with RideLogWriter(log, 1 / FS, topics=[lon, rest]) as writer:
        writer.write_samples(0, np.column_stack([x["ax"], x["ay"], x["az"]]))
    code, out, err = run(capsys, "wz", log, "--axes",
                         "x=/floor/longitudinal.a,y=/floor/imu.lateral,z=/floor/imu.vertical")
    assert code == 0, err
    assert f"N_MV = {mc['n_mv']:.3f}: {mc['n_mv_rating']}" in out
    assert "partial" not in out.split("EN 12299 mean comfort")[1]


def test_annotate_writes_wz_running_rms_and_cc_next_to_the_accelerations(tmp_path, capsys):
    t, x = signals(60.0)
    table = write_table(tmp_path / "run.csv", t, x)
    out_log = tmp_path / "indices.mcap"
    code, out, err = run(capsys, "wz", table, "--axes", "x=ax,y=ay,z=az", "--window-s", "20",
                         "--annotate", out_log, "--json")
    assert code == 0, err
    doc = json.loads(out)
    back = read_log(out_log)
    topic = "/measured/acceleration"
    assert set(back.series) == {topic, f"{topic}/iso2631_rms_wb", f"{topic}/iso2631_rms_wk",
                                f"{topic}/iso2631_rms_wd", f"{topic}/en12299_cc",
                                f"{topic}/wz_quality", f"{topic}/wz_comfort"}
    # az was written in g and read back x 9.80665: one rounding each way
    np.testing.assert_allclose(back[topic].fields["az"], x["az"], rtol=4.5e-16, atol=0)
    sig = by_signal(doc)
    # the running RMS and Cc(t) logged at 10 Hz: every 20th value of the 200 Hz series, not
    # averaged (the batch functions as oracle: the streaming ones equal them to rounding, 1e-9
    # covers overlap-save FFT rounding on values ~0.1 m/s^2); its maximum is within the MTVV
    every = np.arange(0, t.size, 20)
    rms = back[f"{topic}/iso2631_rms_wb"]
    np.testing.assert_array_equal(rms.log_time_ns, every * 5_000_000)
    full = standards.running_rms(standards.weight(x["az"], FS, "Wb"), FS)
    np.testing.assert_allclose(rms.fields["az"], full[every], rtol=1e-9, atol=1e-12)
    settle = int(np.ceil(sig["az"]["iso2631"]["Wb"]["mtvv_settling_s"] * FS)) + int(FS) - 1
    settled = every >= settle
    assert rms.fields["az"][settled].max() <= sig["az"]["iso2631"]["Wb"]["mtvv_m_s2"] * (1 + 1e-9)
    cc = back[f"{topic}/en12299_cc"]
    full = standards.running_rms(standards.weight(x["ay"], FS, "EN12299:Wd"), FS,
                                 standards.EN12299_RMS_S)
    np.testing.assert_allclose(cc.fields["ay"], full[every], rtol=1e-9, atol=1e-12)
    assert cc.units["ay"] == "m/s2"
    with open(out_log, "rb") as stream:
        channels = make_reader(stream).get_summary().channels.values()
    notes = {c.topic: c.metadata.get("sample_rate_hz") for c in channels}
    assert notes[f"{topic}/en12299_cc"] == notes[f"{topic}/iso2631_rms_wd"] == "10"
    assert notes[topic] is None  # the accelerations themselves stay at the sample rate
    wz = back[f"{topic}/wz_comfort"]
    # each window [start, end) of the report at its midpoint, to the nanosecond
    np.testing.assert_array_equal(wz.log_time_ns, [round((w["start_s"] + w["end_s"]) / 2 * 1e9)
                                                   for w in sig["az"]["windows"]])
    assert wz.log_time_ns.tolist() == [10_000_000_000, 30_000_000_000, 50_000_000_000]
    with open(out_log, "rb") as stream:
        meta = {c.topic: c.metadata for c in make_reader(stream).get_summary().channels.values()}
    assert meta[f"{topic}/wz_comfort"]["window_s"] == "20"
    np.testing.assert_allclose(wz.fields["az"], [w["wz"]["comfort"]
                                                 for w in sig["az"]["windows"]], rtol=1e-12)
    record = back.metadata["railride.ride_indices"]
    assert json.loads(record["report_json"])["en12299_mean_comfort"]["n_mv"] == pytest.approx(
        doc["en12299_mean_comfort"]["n_mv"])
    # an annotation never replaces its input
    code, _, err = run(capsys, "wz", table, "--annotate", table)
    assert code == 2 and "must not overwrite an input" in err


@pytest.mark.parametrize("window", [None, "10"])
def test_annotation_keeps_the_true_times_across_a_gap(tmp_path, capsys, window):
    """A log with a pause: every annotated value is logged at the log time of the sample it
    describes, on both sides of the gap; Wz at the midpoint of each window or record, the
    records cut from the first sample after the gap as the analysis cuts them."""
    dt = 5_000_000  # 200 Hz [ns]
    t0, n1, n2, pause = 1_000_000_000, 11_500, 8_300, 7_303_000_000
    times = np.concatenate((t0 + np.arange(n1) * dt,
                            t0 + (n1 - 1) * dt + pause + np.arange(n2) * dt))
    rng = np.random.default_rng(7)
    az = 0.4 * np.sin(2 * np.pi * 3.0 * times * 1e-9) + 0.05 * rng.standard_normal(times.size)
    log = tmp_path / "paused.mcap"
    with RideLogWriter(log, None, topics=[float64_topic("/floor/z", [("az", "az", "m/s2")])]) as w:
        w.write_samples(0, az[:, None], times)
    out_log = tmp_path / "indices.mcap"
    code, out, err = run(capsys, "wz", log, "--topic", "/floor/z", "--annotate", out_log,
                         *(("--window-s", window) if window else ()))
    assert code == 0, err
    assert "gap" in err
    back = read_log(out_log)
    np.testing.assert_array_equal(back["/floor/z"].log_time_ns, times)
    np.testing.assert_array_equal(back["/floor/z"].fields["az"], az)
    # the 10 Hz series: every 20th sample of each segment, from its first
    kept = np.concatenate((times[:n1][::20], times[n1:][::20]))
    for topic in ("/floor/z/iso2631_rms_wb", "/floor/z/iso2631_rms_wk", "/floor/z/en12299_cc"):
        np.testing.assert_array_equal(back[topic].log_time_ns, kept)
    # 5 s records [start, end): 11 before the gap (its last 500 samples make none), 8 after it
    second = int(times[n1])
    spans = ([(t0 + r * 1000 * dt, t0 + (r + 1) * 1000 * dt) for r in range(11)]
             + [(second + r * 1000 * dt, second + (r + 1) * 1000 * dt) for r in range(8)])
    if window is not None:  # windows of two records; the sixth spans the gap
        spans = [(a[0], b[1]) for a, b in zip(spans[::2], spans[1::2])]
    expected = [(a + b) // 2 for a, b in spans]  # the midpoint of the time span each covers
    np.testing.assert_array_equal(back["/floor/z/wz_comfort"].log_time_ns, expected)


def test_bad_axes_and_table_flags_on_a_log(tmp_path, capsys):
    log = tmp_path / "x.mcap"
    with RideLogWriter(log, 1 / FS, topics=[float64_topic("/f", [("a", "a", "m/s2")])]) as w:
        w.write_samples(0, np.zeros((2000, 1)))
    for axes, message in (("x=/f", "give TOPIC.FIELD"), ("w=/f.a", "axis must be x, y or z"),
                          ("x=/f.a,x=/f.a", "axis x given twice"),
                          ("x=/f.a,y=/f.a", "two axes name the same signal"),
                          ("x", "expects AXIS=TOPIC.FIELD")):
        code, _, err = run(capsys, "wz", log, "--axes", axes)
        assert code == 2 and message in err, err
    code, _, err = run(capsys, "wz", log, "--unit", "g")
    assert code == 2 and "--unit apply to tables" in err
    code, _, err = run(capsys, "wz", log, "--axes", "x=/f.a", "--field", "a")
    assert code == 2 and "without --topic and --field" in err


def _writer(path):
    return RideLogWriter(path, 0.01, topics=[float64_topic("/m", [("a", "a", "m/s2")])])


def test_an_interrupted_log_is_finished_with_what_it_has(tmp_path):
    path = tmp_path / "int.mcap"
    with pytest.raises(Interrupted, match="interrupted by SIGINT; .* first 30 samples"):
        with open_log(_writer(path)) as log:
            log.write_samples(0, np.ones((30, 1)))
            raise KeyboardInterrupt("interrupted by SIGINT")
    back = read_log(path)
    assert back.complete and back["/m"].fields["a"].size == 30
    assert back.metadata["railride.stop"] == {"reason": "interrupted by SIGINT", "samples": "30"}


def test_a_full_disk_cuts_the_log_back_and_says_so(tmp_path, monkeypatch):
    import errno

    path = tmp_path / "full.mcap"
    log = _writer(path)
    with pytest.raises(RunError, match="No space left on device; the log is finished with the "
                                       "first 20 samples"):
        with open_log(log):
            log.write_samples(0, np.ones((20, 1)))
            log.flush()
            real = log._write

            def full(data):
                if len(data) > 50 and not getattr(full, "armed", False):
                    full.armed = True
                    raise OSError(errno.ENOSPC, "No space left on device")
                real(data)

            monkeypatch.setattr(log, "_write", full)
            log.write_samples(20, np.ones((20, 1)))
            log.flush()
    back = read_log(path)
    assert back.complete and back["/m"].fields["a"].size == 20
    assert back.metadata["railride.stop"]["samples"] == "20"


def test_convert_and_annotate_refuse_bad_paths_in_one_line(tmp_path, capsys):
    t, x = signals(10.0)
    table = write_table(tmp_path / "run.csv", t, x)
    (tmp_path / "folder.mcap").mkdir()
    cases = [
        (("convert", tmp_path / "none.csv", "--out", tmp_path / "o.mcap"), "does not exist"),
        (("convert", table, "--out", tmp_path / "folder.mcap"), "is a folder"),
        (("convert", table, "--out", table), "must not overwrite an input"),
        (("convert", table, "--out", tmp_path / "o.mcap", "--topic", "no-slash"),
         "topic name must start with /"),
        (("convert", table, "--out", tmp_path / "o.mcap", "--column", "nope"),
         "has no column 'nope'"),
        (("convert", table, "--out", tmp_path / "o.mcap", "--unit", "g"),
         "column 'ax' is in m/s2, not g as given"),
        (("convert", table, "--out", tmp_path / "o.mcap", "--unit", "furlong"),
         "unit 'furlong' is not a unit of acceleration"),
        (("wz", tmp_path / "none.csv"), "does not exist"),
        (("wz", table, "--annotate", tmp_path / "folder.mcap"), "is a folder"),
        (("wz", table, "--annotate", tmp_path / "nowhere" / "x.mcap", "--field", "nope"),
         "has no column 'nope'"),
    ]
    for argv, message in cases:
        code, _, err = run(capsys, *argv)
        assert code == 2 and message in err and err.count("\n") == 1, (argv, err)
    assert not (tmp_path / "o.mcap").exists() and not (tmp_path / "nowhere").exists()
