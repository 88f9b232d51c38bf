"""The Foxglove/Lichtblick layouts: shipped as generated, every message path a field of the logs
they are made for (a simulate log; two cosim runs merged with merge-logs), and railride
merge-logs itself."""

import re
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from railride.cli import main
from railride.log import layouts
from railride.log.reader import read_log
from railride.log.writer import RideLogWriter, output_names

ARTIFACTS = Path(__file__).resolve().parents[1] / "artifacts"
#: log time of the runs: two 5 s Wz windows (the shortest, one record each) and Cc(t) past its
#: settled start (8.9 s)
DURATION_S = 12.0
WINDOW_S = 5.0


def _fields(*paths, prefix=""):
    """``topic.field`` -> unit (channel metadata ``unit.<field>``) of every channel of the logs,
    the topics under ``prefix``."""
    units = {}
    for path in paths:
        with open(path, "rb") as stream:
            for channel in make_reader(stream).get_summary().channels.values():
                for key, unit in channel.metadata.items():
                    if key.startswith("unit."):
                        units[f"{prefix}{channel.topic}.{key.removeprefix('unit.')}"] = unit
    return units


def _script_fields(layout):
    """``topic.field`` -> unit of the user scripts' output topics, read from their source: the
    input topic's fields, scaled to mm (the only script the layouts ship)."""
    (script,) = layout["userNodes"].values()
    source = script["sourceCode"]
    output = re.search(r'export const output = "([^"]+)"', source).group(1)
    (source_topic,) = re.findall(r'export const inputs = \["([^"]+)"\]', source)
    scaled = re.findall(r"(\w+): m\.(\w+) \* 1000", source)
    return output, source_topic, {f"{output}.{out}": ("mm", f"{source_topic}.{inp}")
                                  for out, inp in scaled}


def _leaves(node):
    return [node] if isinstance(node, str) else _leaves(node["first"]) + _leaves(node["second"])


def _check_paths(layout, units):
    """Every panel's paths are fields of the logs, its y axis names their unit."""
    shown = {v: k for k, v in layouts.UNIT_LABELS.items()}
    assert sorted(_leaves(layout["layout"])) == sorted(layout["configById"])
    plotted = set()
    for name, panel in layout["configById"].items():
        assert panel["foxglovePanelTitle"] == panel["lichtblickPanelTitle"] != "", name
        assert panel["xAxisLabel"] == "time [s]" and panel["xAxisVal"] == "timestamp", name
        # legends above the plot hide no data; values off: the panel prints 16-17 digits
        assert panel["legendDisplay"] == "top" and not panel["showPlotValuesInLegend"], name
        unit = shown[re.search(r"\[([^\]]+)\]$", panel["yAxisLabel"]).group(1)]
        for p in panel["paths"]:
            assert p["value"] in units, (name, p["value"])
            assert units[p["value"]] == unit, (name, p["value"])
            plotted.add(p["value"])
    return plotted


def test_shipped_layouts_are_the_generated_ones():
    """Regenerate with ``python -m railride.log.layouts``."""
    for name, layout in layouts.layout_files().items():
        assert (ARTIFACTS / name).read_text(encoding="utf-8") == layouts.render(layout), name


def test_the_one_run_layout_plots_fields_of_a_simulate_log(built_fmu, tmp_path):
    """Carbody accelerations, track level in mm (the layout's script over /track), Wz per window
    as points and Cc(t) from its settled start, every path a field of a simulate log or of the
    comfort channels of its ``wz --annotate`` (the same topics)."""
    sim, annotated = tmp_path / "sim.mcap", tmp_path / "annotated.mcap"
    assert main(["simulate", "--fmu", str(built_fmu), "--out", str(sim), "--duration-s",
                 str(DURATION_S), "--quiet"]) == 0
    assert main(["wz", str(sim), "--window-s", str(WINDOW_S), "--annotate", str(annotated),
                 "--json"]) == 0
    layout = layouts.single_run_layout()
    units = _fields(sim, annotated)
    output, source_topic, scripted = _script_fields(layout)
    assert output.startswith(layouts.SCRIPT_PREFIX)
    for path, (unit, source) in scripted.items():
        assert units[source] == "m", source  # the script scales metres to mm
        units[path] = unit
    assert {f"{source_topic}.{f.name}" for f in layouts.TRACK.fields} == \
        {source for _, source in scripted.values()}  # every track field, each once
    plotted = _check_paths(layout, units)
    panels = layout["configById"]
    wz = panels["Plot!wz-comfort"]["paths"]
    assert all(p["value"].startswith(layouts.WZ_COMFORT) and p["showLine"] is False for p in wz)
    # Cc(t) is drawn where its 5 s window holds no start-up transient of the weighting
    assert panels["Plot!en12299-cc"]["minXValue"] >= layouts.cc_settled_s() > 5.0
    assert {"/carbody/acceleration.front", f"{layouts.TRACK_MM}.axle1",
            f"{layouts.CC}.centre"} <= plotted


@pytest.fixture(scope="module")
def merged_runs(built_fmu, skyhook_fmu, tmp_path_factory):
    """A skyhook cosim run and the same system with gain 0, merged as passive and active;
    and the ``topic.field`` -> unit of the merged log with the runs' comfort channels."""
    folder = tmp_path_factory.mktemp("passive_active")
    ssp = folder / "skyhook.ssp"
    assert main(["build-ssp", "--out", str(ssp), "--fmu", str(built_fmu), "--skyhook-fmu",
                 str(skyhook_fmu), "--skyhook-gain-ns-m", "40000", "--speed-kmh", "160"]) == 0
    units, runs = {}, []
    for run, extra in (("passive", ["--set", "controller.skyhook.gain=0"]), ("active", [])):
        log, annotated = folder / f"{run}.mcap", folder / f"{run}-wz.mcap"
        assert main(["cosim", str(ssp), "--out", str(log), "--duration-s", str(DURATION_S),
                     "--quiet", *extra]) == 0
        assert main(["wz", str(log), "--window-s", str(WINDOW_S), "--annotate",
                     str(annotated), "--json"]) == 0
        units |= _fields(annotated, prefix=f"/{run}")
        runs.append(f"{run}={log}")
    merged = folder / "merged.mcap"
    assert main(["merge-logs", str(merged), *runs, "--quiet"]) == 0
    units |= _fields(merged)
    return folder, merged, units


def test_the_passive_active_layout_plots_fields_of_two_merged_cosim_runs(merged_runs):
    _, _, units = merged_runs
    layout = layouts.passive_active_layout()
    plotted = _check_paths(layout, units)
    assert {"/passive/carbody/acceleration.front", "/active/carbody/acceleration.front",
            "/active/controller.actuator_force_front"} <= plotted
    assert {p["showLine"] for p in layout["configById"]["Plot!wz-comfort"]["paths"]} == {False}


def test_merge_logs_keeps_every_message_under_its_run(merged_runs):
    """Every field of each run bit for bit at its own log times, under /<run>, the runs'
    metadata under <run>/, and the passive run's actuators idle (gain 0)."""
    folder, merged, _ = merged_runs
    both = read_log(merged)
    for run in ("passive", "active"):
        alone = read_log(folder / f"{run}.mcap")
        for topic, series in alone.series.items():
            copy = both[f"/{run}{topic}"]
            assert copy.log_time_ns.tolist() == series.log_time_ns.tolist()
            for name, values in series.fields.items():
                assert copy.fields[name].tobytes() == values.tobytes(), (topic, name)
            assert copy.units == series.units
        assert both.metadata[f"{run}/railride.run"] == alone.metadata["railride.run"]
    assert set(both.metadata["railride.merge"]) == {"passive", "active"}
    assert not np.any(both["/passive/controller"].fields["actuator_force_front"])
    assert np.any(both["/active/controller"].fields["actuator_force_front"])


@pytest.mark.parametrize("runs, message", [
    (["Passive=LOG"], "run name 'Passive' must be lower-case letters"),
    (["a=LOG", "a=LOG"], "run name 'a' is given twice"),
    (["a=missing.mcap"], "log of run 'a' "),
])
def test_merge_logs_refuses_bad_runs_in_one_line(tmp_path, capsys, runs, message):
    log = tmp_path / "log.mcap"
    with RideLogWriter(log, 0.002) as writer:
        writer.write_samples(0, np.zeros((10, len(output_names()))))
    runs = [r.replace("LOG", str(log)).replace("missing", str(tmp_path / "missing"))
            for r in runs]
    assert main(["merge-logs", str(tmp_path / "out.mcap"), *runs]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "out.mcap").exists()

