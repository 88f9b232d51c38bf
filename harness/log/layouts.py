"""Foxglove and Lichtblick layouts for railride logs, generated from the log's topic definitions.

``python -m railride.log.layouts [DIR]`` writes (default DIR ``artifacts/``):

* ``foxglove-layout.json``, for one run (a ``simulate`` or ``cosim`` log): the carbody
  accelerations, the track level at the leading and trailing axles in mm, Sperling Wz per window
  and EN 12299 Cc(t);
* ``foxglove-layout-passive-active.json``, for two runs side by side: a log made by ``railride
  merge-logs OUT passive=P.mcap active=A.mcap``, every topic of each run under ``/passive`` and
  ``/active``; the accelerations above the leading bogie and at the centre, Wz per window of
  both runs and the actuator forces of the active one.

The panels are Plot panels (the config schema of Lichtblick's ``panels/Plot/utils/config.ts``,
which Foxglove's Plot panel reads too):

* every x axis is the log time since the start of the log, labelled "time [s]"; every y axis is
  labelled with the unit of every field it plots, and every panel is titled for both apps
  (``foxglovePanelTitle``, ``lichtblickPanelTitle``);
* legends sit above the plot (``legendDisplay`` "top"), where they hide no data, and show the
  series names only: the Plot panel prints a legend value as the raw float64 (16-17 digits) and
  has no setting for the number of digits, so the values are left to the hover tooltip;
* Wz is one value per window, drawn as points without a connecting line (``showLine`` false);
* Cc(t) is drawn from :data:`CC_SETTLED_S` on (``minXValue``): before it the 5 s RMS window
  still holds the start-up transient of the EN 12299 weighting (:func:`cc_settled_s`);
* the track level is in mm through a user script shipped in the layout (``userNodes``):
  message paths can apply a function (``.@abs``, ``.@negative``, ...) but cannot scale, and the
  script, which both apps run in the browser, costs the log nothing; it publishes
  ``/studio_script/track_mm`` (the prefix both apps require of a script's output topic) with the
  fields of ``/track``, in mm (a display topic in mm would add 16 % to a simulate log). Its
  panel fills in after the others, and Lichtblick 1.28 raises the alert "User script output
  buffer exceeded" (its cache of script results is bounded; the panel still gets every one).

Every message path is built from :data:`railride.log.writer.RIDE_TOPICS` and the comfort
topics' names (``T/wz_comfort``, ``T/en12299_cc`` for T = ``/carbody/acceleration``), so a
renamed field changes the layouts when they are regenerated; the tests check the shipped files
against this module and every path against real logs.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from railride.comfort import standards
from railride.log.writer import RIDE_TOPICS, LogTopic

#: where the layouts are shipped, relative to the repository
DEFAULT_DIR = Path("artifacts")
SINGLE_RUN_FILE = "foxglove-layout.json"
PASSIVE_ACTIVE_FILE = "foxglove-layout-passive-active.json"

#: the prefix of a user script's output topic in Foxglove and Lichtblick
SCRIPT_PREFIX = "/studio_script/"
#: the run names of the side-by-side layout (``railride merge-logs`` prefixes)
RUNS = ("passive", "active")
#: the controller component of ``railride build-ssp`` systems, logged as ``/<component>``
CONTROLLER_TOPIC = "/controller"
CONTROLLER_FIELDS = (("actuator_force_front", "front actuator"),
                     ("actuator_force_rear", "rear actuator"))

#: colours of the runs, a dark and a light shade each: passive blue, active orange
RUN_COLORS = (("#1f77b4", "#9ecae1"), ("#e6550d", "#fdae6b"))
X_AXIS_LABEL = "time [s]"
#: how the units of the channel metadata are printed on the axes
UNIT_LABELS = {"m/s2": "m/s²", "m": "m", "mm": "mm", "1": "-", "N": "N"}
POINTS = ("centre", "front", "rear")
POINT_NAMES = {"centre": "centre", "front": "front (above the leading bogie)",
               "rear": "rear (above the trailing bogie)"}
#: radius of a Wz point is 1.2 times the series' lineSize [px] (Plot panel)
WZ_POINT_SIZE = 3
#: height of a legend row above the plot, and what the legend needs beyond its rows [px]: a
#: "top" legend is ``sidebarDimension`` high (240 px unless set, which leaves little plot), of
#: which Lichtblick 1.28 showed about 55 px fewer than that as rows (screenshots)
LEGEND_ROW_PX, LEGEND_PAD_PX = 30, 60


def _topic(name: str) -> LogTopic:
    return next(t for t in RIDE_TOPICS if t.name == name)


ACCELERATION = _topic("/carbody/acceleration")
TRACK = _topic("/track")
WZ_COMFORT = f"{ACCELERATION.name}/wz_comfort"
CC = f"{ACCELERATION.name}/en12299_cc"
TRACK_MM = f"{SCRIPT_PREFIX}track_mm"


def cc_settled_s() -> float:
    """First time at which Cc(t), the 5 s RMS of the EN 12299-weighted vertical acceleration,
    no longer holds the weighting's start-up transient: its settling time (3.9 s, see
    :func:`railride.comfort.standards.settling_time_s`) plus the 5 s window [s]."""
    settle = standards.settling_time_s(standards.en12299_weighting("z"))
    return settle + standards.EN12299_RMS_S


#: Cc(t) is drawn from here on [s], rounded up to 0.1 s
CC_SETTLED_S = float(f"{cc_settled_s() + 0.05:.1f}")


def track_mm_script() -> str:
    """TypeScript of the user script that republishes /track in mm."""
    fields = [f.name for f in TRACK.fields]
    out_type = "; ".join(f"{f}: number" for f in fields)
    body = ", ".join(f"{f}: m.{f} * 1000" for f in fields)
    return (f"// {TRACK.name} in mm for the Plot panels (railride.log.layouts)\n"
            f'import {{ Input }} from "./types";\n\n'
            f'export const inputs = ["{TRACK.name}"];\n'
            f'export const output = "{TRACK_MM}";\n\n'
            f"type TrackMm = {{ {out_type} }};\n\n"
            f'export default function script(event: Input<"{TRACK.name}">): TrackMm {{\n'
            f"  const m = event.message;\n"
            f"  return {{ {body} }};\n"
            f"}}\n")


def _series(path: str, label: str, *, points: bool = False, color: str | None = None) -> dict:
    series = {"value": path, "enabled": True, "timestampMethod": "receiveTime", "label": label}
    if color:
        series["color"] = color
    if points:
        series.update(showLine=False, lineSize=WZ_POINT_SIZE)
    return series


def _plot(title: str, unit: str, quantity: str, series: list[dict], **extra) -> dict:
    return {
        "foxglovePanelTitle": title,
        "lichtblickPanelTitle": title,
        "paths": series,
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "xAxisLabel": X_AXIS_LABEL,
        "yAxisLabel": f"{quantity} [{UNIT_LABELS[unit]}]",
        "showLegend": True,
        "legendDisplay": "top",
        "showPlotValuesInLegend": False,
        "isSynced": True,
        "xAxisVal": "timestamp",
        "sidebarDimension": LEGEND_ROW_PX * len(series) + LEGEND_PAD_PX,
        **extra,
    }


def _layout(panels: dict, tree: dict, user_nodes: dict | None = None) -> dict:
    return {"configById": panels, "globalVariables": {}, "userNodes": user_nodes or {},
            "linkedGlobalVariables": [], "playbackConfig": {"speed": 1}, "layout": tree}


def _column(*names: str, split: float = 50) -> dict | str:
    """A column of panels, the first ``split`` % high, the rest sharing the remainder."""
    if len(names) == 1:
        return names[0]
    return {"direction": "column", "first": names[0], "second": _column(*names[1:]),
            "splitPercentage": split}


def single_run_layout() -> dict:
    """The layout of one run's log."""
    panels = {
        "Plot!carbody-acceleration": _plot(
            "Carbody vertical acceleration [m/s²]", "m/s2", "acceleration",
            [_series(f"{ACCELERATION.name}.{p}", POINT_NAMES[p]) for p in POINTS]),
        "Plot!track-at-axles": _plot(
            "Track level at the axles [mm]", "mm", "level",
            [_series(f"{TRACK_MM}.axle1", "axle 1 (leading)"),
             _series(f"{TRACK_MM}.axle4", "axle 4 (trailing)")]),
        "Plot!wz-comfort": _plot(
            "Sperling Wz (ride comfort) per window, at window midpoints [-]", "1", "Wz",
            [_series(f"{WZ_COMFORT}.{p}", POINT_NAMES[p], points=True) for p in POINTS]),
        "Plot!en12299-cc": _plot(
            f"EN 12299 comfort Cc(t), settled from {CC_SETTLED_S:g} s [m/s²]", "m/s2", "Cc",
            [_series(f"{CC}.{p}", POINT_NAMES[p]) for p in POINTS],
            minXValue=CC_SETTLED_S),
    }
    tree = {"direction": "row", "splitPercentage": 55,
            "first": _column("Plot!carbody-acceleration", "Plot!track-at-axles", split=65),
            "second": _column("Plot!wz-comfort", "Plot!en12299-cc")}
    return _layout(panels, tree, {"railride-track-mm": {"name": "track_mm",
                                                        "sourceCode": track_mm_script()}})


def passive_active_layout() -> dict:
    """The layout of two runs side by side: ``railride merge-logs`` with the runs of
    :data:`RUNS`, each run's topics under ``/<run>``."""
    passive, active = (f"/{run}" for run in RUNS)

    def both(topic: str, field: str, what: str, shade: int = 0, **kw) -> list[dict]:
        return [_series(f"{prefix}{topic}.{field}", f"{run}, {what}", color=colors[shade], **kw)
                for run, prefix, colors in zip(RUNS, (passive, active), RUN_COLORS)]

    panels = {
        "Plot!acceleration-front": _plot(
            "Carbody acceleration above the leading bogie, passive and active [m/s²]", "m/s2",
            "acceleration", both(ACCELERATION.name, "front", "front")),
        "Plot!acceleration-centre": _plot(
            "Carbody acceleration at the centre, passive and active [m/s²]", "m/s2",
            "acceleration", both(ACCELERATION.name, "centre", "centre")),
        "Plot!wz-comfort": _plot(
            "Sperling Wz (ride comfort) per window, passive and active [-]", "1", "Wz",
            both(WZ_COMFORT, "front", "front", points=True)
            + both(WZ_COMFORT, "centre", "centre", 1, points=True)),
        "Plot!actuator-force": _plot(
            "Actuator force of the active run [N]", "N", "force",
            [_series(f"{active}{CONTROLLER_TOPIC}.{f}", name) for f, name in CONTROLLER_FIELDS]),
    }
    tree = {"direction": "row", "splitPercentage": 55,
            "first": _column("Plot!acceleration-front", "Plot!acceleration-centre"),
            "second": _column("Plot!wz-comfort", "Plot!actuator-force", split=60)}
    return _layout(panels, tree)


def layout_files() -> dict[str, dict]:
    """File name -> layout, as shipped in ``artifacts/``."""
    return {SINGLE_RUN_FILE: single_run_layout(), PASSIVE_ACTIVE_FILE: passive_active_layout()}


def render(layout: dict) -> str:
    """The layout's JSON text as shipped."""
    return json.dumps(layout, indent=2, ensure_ascii=False) + "\n"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    folder = Path(argv[0]) if argv else DEFAULT_DIR
    folder.mkdir(parents=True, exist_ok=True)
    for name, layout in layout_files().items():
        (folder / name).write_text(render(layout), encoding="utf-8")
        print(f"wrote {folder / name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
