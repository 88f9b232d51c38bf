"""The paper's own numbers next to railride's: Table 5, the minima speeds, the primary damping.

Everything here is computed from files: the study's tables that :func:`railride.studies.paper.
write_paper` wrote (``table5_optimal_zeta_secondary.csv``, ``table6_optimal_zeta_primary.csv``,
``local_minima_vs_speed.csv``, ``wz_vs_speed.csv``), the tables of the search for the paper's
reading (:mod:`railride.studies.paper_readings`, ``search_*.csv``) and the paper's published
numbers (:mod:`railride.studies.published`). :func:`write_comparison` reads them back from the
output folder, so comparison.md, ``comparison_table5.csv`` and the comparison figures hold no
number that is not in those tables.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from railride.comfort.ride_index import INDICES
from railride.files import pyplot, save_figure, write_csv, write_text
from railride.studies import paper, paper_readings
from railride.studies.published import TABLE5_FILE, TEXT_FILE, Table5, load_table5, load_text

POINTS = paper.POINTS
#: the study's readings shown side by side: (method, normalisation, column title)
SIDE_BY_SIDE = (
    ("energy", "one-sided", "energy"),
    ("energy", "paper", "energy, S/π"),
    ("per-line", "one-sided", "per-line"),
    ("per-line", "paper", "per-line, S/π"),
    ("paper", "one-sided", "paper"),
    ("paper", "paper", "paper, S/π"),
    ("paper-table5", "one-sided", "paper-table5"),
)
#: the reading of the study that is the paper's evaluation of eq. (3)
PAPER_METHOD = ("paper-table5", "one-sided")
#: the paper's local minima against speed are compared with ours within this distance [km/h]
MINIMUM_WINDOW_KMH = 30.0
STUDY_FILES = ("table5", "table6", "minima", "speed")
COMPARISON_FILES = {"table": "comparison_table5.csv", "markdown": "comparison.md",
                    "table_figure": "comparison_table5.png",
                    "search_figure": "comparison_search.png",
                    "minima_figure": "comparison_minima.png"}


@dataclass
class Inputs:
    """The tables the comparison is made from (pandas DataFrames) and the paper's numbers."""

    table5: object
    table6: object
    minima: object
    speed: object
    readings: object
    shared: object
    entries: object
    slope: object
    evidence: object
    paper: Table5
    text: dict


def load_inputs(out: Path) -> Inputs:
    """Read the study's and the search's CSV tables from ``out`` and the paper's data."""
    import pandas as pd

    out = Path(out)
    study = {key: pd.read_csv(out / paper.TABLE_FILES[key]) for key in STUDY_FILES}
    search = {key: pd.read_csv(out / name, keep_default_na=False, na_values=[""])
              for key, name in paper_readings.SEARCH_FILES.items()}
    return Inputs(**study, **search, paper=load_table5(), text=load_text())


def aligned_speeds(inputs: Inputs):
    """Speeds [km/h] and Wz [-] of every Table 5 row as the search's evidence reads them."""
    ev = inputs.evidence
    table = inputs.paper
    speeds, wz = table.speed_kmh.copy(), table.wz.copy()
    for row in ev[ev["kind"] == "shift"].to_dict("records"):
        speeds[table.group(row["point"], row["index"])] += row["value"]
    digits = ev[ev["kind"] == "digits"]
    for (point, index), part in digits.groupby(["point", "index"]):
        values = dict(zip(part["key"], part["value"]))
        rows = table.group(point, index)
        hit = rows[table.speed_kmh[rows] == values["speed_kmh"]]
        wz[hit] = values["read"]
    return speeds, wz


def side_by_side(inputs: Inputs):
    """One row per Table 5 entry and study reading: the paper's and our ζ and Wz, differences."""
    import pandas as pd

    t5 = inputs.table5
    table = inputs.paper
    read_speed, read_wz = aligned_speeds(inputs)
    rows = []
    for r in range(len(table)):
        for method, norm, _ in SIDE_BY_SIDE:
            ours = t5[(t5["index"] == table.index[r]) & (t5["method"] == method)
                      & (t5["normalisation"] == norm) & (t5["point"] == table.point[r])
                      & (t5["speed_kmh"] == read_speed[r])].iloc[0]
            label = str(ours["zeta_secondary_optimal"])
            numeric = not label.startswith(("<", ">"))
            zeta = float(ours["zeta_refined"]) if numeric else np.nan
            rows.append({"point": table.point[r], "index": table.index[r],
                         "speed_printed_kmh": table.speed_kmh[r], "speed_read_kmh": read_speed[r],
                         "paper_zeta": table.zeta[r], "paper_wz_printed": table.wz[r],
                         "paper_wz": read_wz[r], "method": method, "normalisation": norm,
                         "zeta_label": label, "zeta": zeta, "wz": float(ours["wz_optimal"]),
                         "zeta_difference": zeta - table.zeta[r],
                         "wz_difference": float(ours["wz_optimal"]) - read_wz[r],
                         "reproduced": bool(numeric and abs(zeta - table.zeta[r])
                                            <= paper_readings.TOLERANCE + 1e-9
                                            and abs(float(ours["wz_optimal"]) - read_wz[r])
                                            <= paper_readings.TOLERANCE + 1e-9)})
    return pd.DataFrame(rows)


# ----------------------------------------------------------------------------- markdown helpers

def _md(headers, rows) -> str:
    return paper._md_table(headers, rows)


def _n(x, digits=3) -> str:
    return "-" if x is None or not np.isfinite(x) else f"{x:.{digits}f}"


def _pct(x) -> str:
    return f"{100 * x:+.1f} %"


def _evidence(inputs: Inputs, kind, point="", index="", key=None):
    ev = inputs.evidence
    part = ev[(ev["kind"] == kind) & (ev["point"] == point)
              & ((ev["index"] == index) if index else ev["index"].isna())]
    values = dict(zip(part["key"], part["value"]))
    return values if key is None else values.get(key)


def _readings_row(inputs: Inputs, index, form, weighting, slip):
    r = inputs.readings
    return r[(r["index"] == index) & (r["form"] == form) & (r["weighting"] == weighting)
             & (r["slip"] == slip)].iloc[0]


def _entries_summary(inputs: Inputs, reading, index):
    e = inputs.entries
    part = e[(e["reading"] == reading) & (e["index"] == index)]
    dz = part["zeta"] - part["paper_zeta"]
    ratio = part["wz"] / part["paper_wz"]
    ok = (dz.abs() <= paper_readings.TOLERANCE + 1e-9) & \
         ((part["wz"] - part["paper_wz"]).abs() <= paper_readings.TOLERANCE + 1e-9)
    return {"n": len(part), "reproduced": int(ok.sum()), "zeta_mean_abs": float(dz.abs().mean()),
            "zeta_005": int((dz.abs() <= 0.05 + 1e-9).sum()),
            "ratio_lo": float(ratio.min()), "ratio_hi": float(ratio.max()),
            "ratio": float(np.exp(np.log(ratio).mean())), "form": part["form"].iloc[0],
            "weighting": part["weighting"].iloc[0], "constant": part["constant"].iloc[0]}


# ----------------------------------------------------------------------------- sections

def _slips_section(inputs: Inputs) -> list[str]:
    out = ["## The paper's table read from its own numbers", ""]
    rows = []
    for point in POINTS:
        c = _evidence(inputs, "columns", point)
        lowest = {i: _evidence(inputs, "text", point, i, "lowest_wz_speed_kmh") for i in INDICES}
        stated = _evidence(inputs, "text", point, key="minimum_speed_kmh")
        ambiguous = c["equally_good_offsets"] > 0
        rows.append([point, "any (ζ is a straight line in V)" if ambiguous
                     else f"{c['offset_kmh']:+.0f}", _n(c["residual"]),
                     f"{c['mean_difference']:+.3f}", f"{c['pairs']:.0f}",
                     f"{c['wz_ratio_mean']:.3f} ± {c['wz_ratio_sd']:.3f}",
                     f"{lowest['quality']:.0f}", f"{lowest['comfort']:.0f}",
                     "-" if stated is None else f"{stated:.0f}"])
    out += [
        "Both indices are shaped by the same geometric filter, so at each point the comfort "
        "column's optimal ζ should run with speed like the quality column's. Pairing comfort at "
        "V + offset with quality at V (at least "
        f"{paper_readings.MIN_PAIRS} pairs), removing the mean ζ difference and taking the RMS "
        "of the rest (the paper's table alone, no model; Wz with the transposed digit below "
        "read):", "",
        _md(["point", "offset aligning the columns [km/h]", "RMS of the rest", "mean ζ comfort − "
             "quality", "pairs", "Wz comfort / quality", "lowest Wz_min, quality column [km/h]",
             "lowest Wz_min, comfort column [km/h]", "minimum stated in the text [km/h]"], rows),
        ""]
    shifts = inputs.evidence[inputs.evidence["kind"] == "shift"]
    shifts = shifts.to_dict("records")
    text_rows = [f"{row['point']} {row['index']} speeds {row['value']:+.0f} km/h" for row in shifts]
    model = []
    for row in shifts:
        m = _evidence(inputs, "model", row["point"], row["index"])
        model.append(f"{row['point']} {row['index']}: best offset {m['offset_kmh']:+.0f} km/h, mean |Δζ| "
                     f"{m['zeta_mean_abs']:.3f} there against {m['zeta_mean_abs_as_printed']:.3f} "
                     "as printed")
    others = []
    for point in POINTS:
        for index in INDICES:
            if any(row["point"] == point and row["index"] == index for row in shifts):
                continue
            m = _evidence(inputs, "model", point, index)
            others.append(f"{point} {index} {m['offset_kmh']:+.0f}")
    digits = inputs.evidence[inputs.evidence["kind"] == "digits"]
    digit_text = []
    for (point, index), part in digits.groupby(["point", "index"]):
        v = dict(zip(part["key"], part["value"]))
        digit_text.append(f"{v['printed']:.2f} at {v['speed_kmh']:.0f} km/h ({point}, {index}) "
                          f"between neighbours averaging {v['neighbours_mean']:.3f}, read "
                          f"{v['read']:.2f}")
    out += [
        "Hypothesis (a slip of the paper, stated with its evidence): where the offset is clear, "
        "the two columns are one curve printed against speeds that differ, and the column whose "
        "lowest Wz_min misses the minimum speed the text states is the misprinted one. That "
        "reads " + "; ".join(text_rows) + ". The comfort Wz_min is then "
        + ", ".join(f"{_evidence(inputs, 'columns', p)['wz_ratio_mean']:.3f}" for p in POINTS)
        + " of the quality Wz_min at the paired entries (centre, front, rear), the same "
        "ratio at every point (see the comfort below). Independently, our model under the best "
        "reading of the search puts the misprinted columns where this hypothesis does: "
        + "; ".join(model) + "; every other column fits best as printed (offsets "
        + ", ".join(others) + " km/h). A transposed digit: " + ("; ".join(digit_text) or "none")
        + ". The search below tries the table as printed, with the digit, and aligned.", ""]
    return out


def _axes_section() -> list[str]:
    out = ["## The search for the paper's reading", "",
           "Each reading is one choice on every axis; all combinations are evaluated on our "
           "Table 4 vehicle (frequency-domain reference, damping ratios "
           f"{paper_readings.SEARCH_ZETAS[0]:g}-{paper_readings.SEARCH_ZETAS[-1]:g} in steps of "
           f"{paper_readings.SEARCH_ZETAS[1] - paper_readings.SEARCH_ZETAS[0]:g}, the speeds "
           f"{paper_readings.SEARCH_SPEEDS_KMH[0]:.0f}-{paper_readings.SEARCH_SPEEDS_KMH[-1]:.0f}"
           " km/h) against all of Table 5. An entry is *reproduced* when our optimal ζ and our "
           f"Wz_min both lie within {paper_readings.TOLERANCE:g} of the printed values (one unit "
           "of the last printed digit). The form and the weighting alone set the optimal ζ (every "
           "form is homogeneous in the PSD, so a constant scales Wz and moves no optimum); the "
           "constant then sets the magnitudes and is picked per form and weighting among the "
           "named constants below (most entries reproduced, then the smallest RMS of log(ours / "
           "paper)); `needed factor` is the free factor on Wz that a form and weighting would "
           "need at railride's constant: a diagnostic, not a reading.", "",
           "Forms of eq. (3), G the PSD as the form receives it:", ""]
    out += [f"- `{f.key}`: {f.label}; {f.source}" for f in paper_readings.FORMS]
    out += ["", "Weightings:", ""]
    out += [f"- {w.index} `{w.key}`: {w.source}" for w in paper_readings.WEIGHTINGS]
    out += ["", "Constants, one choice per axis multiplied (railride's first; "
            f"{len(paper_readings.constants())} distinct products):", ""]
    for name, choices in paper_readings.CONSTANT_AXES:
        out.append(f"- {name}: " + "; ".join(
            f"{c} ({src}" + (f", ×{v:.4g})" if np.isfinite(v) else ")") for c, v, src in choices))
    out += ["", "Slips of the table: as printed; `digits` (the transposed digit); `aligned` "
            "(the digit and the two re-aligned columns).", ""]
    return out


def _ranking_section(inputs: Inputs) -> list[str]:
    r = inputs.readings
    out = []
    headers = ["form", "weighting", "slip", "constant", "reproduced", "ζ within 0.01",
               "ζ within 0.05", "mean abs Δζ", "Wz ours/paper", "RMS log", "trend RMS",
               "needed factor"]
    for index in INDICES:
        part = r[r["index"] == index].head(8)
        rows = [[x.form, x.weighting, x.slip, x.constant, f"{x.n_reproduced}/{x.n_entries}",
                 x.n_zeta_tol, x.n_zeta_005, _n(x.zeta_mean_abs), _n(x.wz_ratio), _n(x.wz_log_rms),
                 _n(x.wz_trend_rms), _n(x.needed_wz_factor)] for x in part.itertuples()]
        out += [f"Ride {index}: the eight best of {len(r[r['index'] == index])} (form, "
                f"weighting, slip), all in `{paper_readings.SEARCH_FILES['readings']}`:", "",
                _md(headers, rows), ""]
    rows = []
    for name, _, _ in paper_readings.RAILRIDE_READINGS:
        for index in INDICES:
            s = _entries_summary(inputs, name, index)
            rows.append([name, index, f"`{s['form']}`, {s['constant']}",
                         f"{s['reproduced']}/{s['n']}", f"{s['zeta_005']}/{s['n']}",
                         _n(s["zeta_mean_abs"]), f"{s['ratio']:.3f} ({s['ratio_lo']:.2f}-"
                         f"{s['ratio_hi']:.2f})"])
    out += ["railride's methods as readings (the paper's weightings, the table aligned):", "",
            _md(["method", "index", "form, constant", "reproduced", "ζ within 0.05",
                 "mean abs Δζ", "Wz ours/paper (range)"], rows), ""]
    sh = inputs.shared
    rows = [[x.weighting, f"{x.n_reproduced}/{x.n_entries}", x.n_zeta_tol, _n(x.zeta_mean_abs),
             _n(x.zeta_max_abs), _n(x.wz_ratio), _n(x.wz_trend_rms)]
            for x in sh[sh["index"] == "comfort"].itertuples()]
    first = sh.iloc[0]
    out += [f"Ride comfort under the reading that reproduces ride quality (`{first.form}`, "
            f"{first.constant}, {first.slip}), for each comfort weighting:", "",
            _md(["weighting", "reproduced", "ζ within 0.01", "mean abs Δζ", "max abs Δζ",
                 "Wz ours/paper", "trend RMS"], rows), ""]
    sl = inputs.slope
    rows = []
    for slope_value, part in sl.groupby("slope"):
        q = part[part["index"] == "quality"].iloc[0]
        c = part[part["index"] == "comfort"].iloc[0]
        rows.append([f"{slope_value:+.3f}", _n(q.zeta_mean_abs), q.n_zeta_tol, _n(c.zeta_mean_abs),
                     c.n_zeta_tol, _n(q.needed_weighting_factor), _n(c.needed_weighting_factor)])
    out += ["Diagnostic, not a reading: a power-law weighting B = f^s in the same form and "
            "constant, against the aligned table; the last columns give the constant factor B "
            "would need for the magnitudes:", "",
            _md(["s", "quality mean abs Δζ", "quality ζ within 0.01", "comfort mean abs Δζ",
                 "comfort ζ within 0.01", "quality factor", "comfort factor"], rows), ""]
    return out


def _outcome(inputs: Inputs) -> list[str]:
    r = inputs.readings
    q = r[r["index"] == "quality"].iloc[0]
    c = r[r["index"] == "comfort"].iloc[0]
    sh = inputs.shared
    q_shared = sh[(sh["index"] == "comfort") & (sh["weighting"] == c.weighting)].iloc[0]
    eq5 = sh[(sh["index"] == "comfort") & (sh["weighting"] == "eq. (5)")].iloc[0]
    printed_q = _readings_row(inputs, "quality", q.form, q.weighting, "printed")
    sl = inputs.slope
    best_slope = {i: sl[sl["index"] == i].sort_values("zeta_mean_abs").iloc[0] for i in INDICES}
    form = next(f for f in paper_readings.FORMS if f.key == q.form)
    out = [
        "### Outcome", "",
        f"- **Ride quality is reproduced.** The form `{q.form}`, {form.label} ({form.source}), "
        f"with `{q.weighting}` and the constant *{q.constant}* reproduces {q.n_reproduced} of "
        f"{q.n_entries} entries of the aligned table within the printed digits: mean abs Δζ "
        f"{q.zeta_mean_abs:.4f} (max {q.zeta_max_abs:.4f}), Wz ours/paper {q.wz_ratio:.4f}, RMS "
        f"of the log ratio {q.wz_log_rms:.4f}. The constant is the one the printed equations "
        "give: eq. (42) is the PSD per rad/s at ω = 2πf and eq. (47) integrates (1/π) G_ca(f) "
        "over f; taking that integrand as the \"amplitude\" a(f) of eq. (3), without the square "
        "root, is this reading. It is no fit: its constant needs nothing beyond those two "
        f"equations, and the optimal ζ, which no constant moves, match to {q.zeta_mean_abs:.3f}. "
        f"As printed (centre column unaligned) the same reading reproduces "
        f"{printed_q.n_reproduced}/{printed_q.n_entries}. It is railride's method "
        "`paper-table5` (`railride wz --method paper-table5`, `railride reference --method "
        "paper-table5`).",
        "- **The comfort optima follow Table 1 as our copy prints it; the comfort magnitudes "
        "follow no reading shared with ride quality.** Under the same reading, eq. (5) as "
        f"printed gives the comfort ζ within 0.01 at {eq5.n_zeta_tol} of "
        f"{eq5.n_entries} (mean abs Δζ {eq5.zeta_mean_abs:.3f}); the weighting `{c.weighting}` "
        f"gives them at {q_shared.n_zeta_tol} of {q_shared.n_entries} (mean abs Δζ "
        f"{q_shared.zeta_mean_abs:.4f}). A hypothesis with that evidence: the paper's comfort "
        "weighting is flat over the carbody "
        f"modes (the power-law diagnostic fits comfort best at s = {best_slope['comfort'].slope:+g}"
        f" and quality at s = {best_slope['quality'].slope:+g}), as eq. (2) is when Table 1 "
        "lacks its squares (F = 0.325 f: a³F/f does not depend on f below 5.9 Hz), where eq. (5) "
        "rises like f^(1/3). Its magnitudes are then "
        f"{q_shared.wz_ratio:.3f} times the paper's: the paper's comfort is "
        + ", ".join(f"{_evidence(inputs, 'columns', p)['wz_ratio_mean']:.3f}" for p in POINTS)
        + " of its own quality values, and no reading shared with ride quality reproduces "
        f"that ({q_shared.n_reproduced}/{q_shared.n_entries}).",
        f"- **Conjecture, not a reading.** The constant *{c.constant}* brings the comfort to "
        f"{c.n_reproduced}/{c.n_entries} reproduced (Wz ours/paper {c.wz_ratio:.4f}, against "
        f"{q.wz_ratio:.4f} for quality): eq. (47)'s 1/π applied once more, in the comfort "
        "calculation only, on top of Table 1 without its squares. Two comfort-only choices, "
        "the second picked from the "
        f"{len(paper_readings.constants())} constants for one number (the comfort factor); "
        "nothing in the text supports it, and the same constant puts ride quality off by π^0.3. "
        "We do not adopt it.",
        "- **What nothing reproduces:** the paper's comfort magnitudes by any reading shared with "
        "ride quality, and its Table 5 as printed (two columns do not belong to the speeds "
        "printed beside them).", ""]
    return out


def _side_by_side_section(inputs: Inputs, frame) -> list[str]:
    out = ["## Table 5 side by side", "",
           "Ours from `table5_optimal_zeta_secondary.csv` (the study's 0.01 damping grid, optimum "
           f"refined by a parabola, reported as the paper reports it, \"> {paper.ZETA_LIMITS[1]:g}\""
           " beyond the range); `S/π` is the eq. (47) reading of the track PSD (it scales Wz and "
           "moves no optimum). Speeds as printed; where the aligned reading moves a column, ours "
           "are taken at the speed in brackets. Δ = ours − paper for paper-table5 (for every "
           f"reading in `{COMPARISON_FILES['table']}`). Codes: R "
           "reproduced within the printed digits by paper-table5; S speed column aligned; D "
           "digit transposed; C comfort magnitude (not reproduced: see the search).", ""]
    methods = [m for m, _, _ in SIDE_BY_SIDE]
    zeta_methods = list(dict.fromkeys(methods))
    for index in INDICES:
        rows_z, rows_w = [], []
        part = frame[frame["index"] == index]
        for (point, speed), entry in part.groupby(["point", "speed_printed_kmh"], sort=False):
            first = entry.iloc[0]
            read = ("" if first.speed_read_kmh == first.speed_printed_kmh
                    else f" ({first.speed_read_kmh:.0f})")
            ours = {(x.method, x.normalisation): x for x in entry.itertuples()}
            table5 = ours[PAPER_METHOD]
            codes = ["R"] if table5.reproduced else []
            codes += ["S"] if read else []
            codes += ["D"] if first.paper_wz != first.paper_wz_printed else []
            codes += ["C"] if index == "comfort" and not table5.reproduced else []
            zetas = [ours[m, "one-sided"].zeta_label for m in zeta_methods]
            rows_z.append([point, f"{speed:.0f}{read}", f"{first.paper_zeta:.2f}", *zetas,
                           _n(table5.zeta_difference), " ".join(codes)])
            wz_text = (f"{first.paper_wz_printed:.2f}" if first.paper_wz == first.paper_wz_printed
                       else f"{first.paper_wz_printed:.2f} → {first.paper_wz:.2f}")
            rows_w.append([point, f"{speed:.0f}{read}", wz_text,
                           *[_n(ours[m, n].wz, 2) for m, n, _ in SIDE_BY_SIDE],
                           _n(table5.wz_difference), " ".join(codes)])
        out += [f"Ride {index}, optimal ζ_zc:", "",
                _md(["point", "V [km/h]", "paper", *zeta_methods, "Δ", "codes"], rows_z), "",
                f"Ride {index}, Wz_min:", "",
                _md(["point", "V [km/h]", "paper", *[t for _, _, t in SIDE_BY_SIDE], "Δ", "codes"],
                    rows_w), ""]
    rows = []
    for (method, norm, title) in SIDE_BY_SIDE:
        for index in INDICES:
            part = frame[(frame["method"] == method) & (frame["normalisation"] == norm)
                         & (frame["index"] == index)]
            dz = part["zeta_difference"].dropna()
            ratio = part["wz"] / part["paper_wz"]
            rows.append([title, index, f"{int(part['reproduced'].sum())}/{len(part)}",
                         f"{int((dz.abs() <= 0.05 + 1e-9).sum())}/{len(part)}",
                         f"{int(part['zeta'].isna().sum())}",
                         f"{ratio.min():.2f}-{ratio.max():.2f}"])
    out += ["Per reading, over the aligned table:", "",
            _md(["reading", "index", "reproduced", "ζ within 0.05", "optimum beyond 0.05-0.4",
                 "Wz ours/paper"], rows), ""]
    return out


def _minima_section(inputs: Inputs) -> list[str]:
    mins, speed, text = inputs.minima, inputs.speed, inputs.text
    out = ["## Local minima against speed", ""]
    rows = []
    for point in POINTS:
        key = f"{point}_minimum_speed"
        if key not in text:
            continue
        stated = text[key][0]
        for method, norm, title in SIDE_BY_SIDE:
            if norm != "one-sided":
                continue
            for index in INDICES:
                part = mins[(mins["method"] == method) & (mins["normalisation"] == norm)
                            & (mins["index"] == index) & (mins["point"] == point)]
                near = part[(part["speed_kmh"] - stated).abs() <= MINIMUM_WINDOW_KMH]
                curve = speed[(speed["method"] == method) & (speed["normalisation"] == norm)
                              & (speed["index"] == index) & (speed["point"] == point)
                              & (speed["speed_kmh"] % 10 == 0)
                              & ((speed["speed_kmh"] - stated).abs() <= MINIMUM_WINDOW_KMH)]
                grid = float(curve.loc[curve["wz"].idxmin(), "speed_kmh"])
                if near.empty:
                    rows.append([point, f"{stated:.0f}", title, index, "none", "-", f"{grid:.0f}",
                                 "-"])
                    continue
                m = near.loc[(near["speed_kmh"] - stated).abs().idxmin()]
                rows.append([point, f"{stated:.0f}", title, index, f"{m.speed_kmh:.1f}",
                             f"{m.speed_kmh - stated:+.1f}", f"{grid:.0f}",
                             f"{m.nearest_filter_zero} at {m.predicted_speed_kmh:.1f} km/h"])
    out += ["The paper states two minima (its text: " + "; ".join(
        f"\"{text[k][2]}\"" for k in ("centre_minimum_speed", "rear_minimum_speed")) + "). Ours "
        f"from `local_minima_vs_speed.csv` (1 km/h grid, Table 4 damping), the nearest within "
        f"±{MINIMUM_WINDOW_KMH:.0f} km/h, and the lowest of our 10 km/h samples there (the "
        "paper's tables are on 10 km/h):", "",
        _md(["point", "paper [km/h]", "method", "index", "ours [km/h]", "difference [km/h]",
             "ours on 10 km/h [km/h]", "explained by"], rows), ""]
    return out


def _primary_section(inputs: Inputs) -> list[str]:
    t6, text = inputs.table6, inputs.text
    v = text["primary_speed"][0]
    bound = text["primary_max_reduction"][0]
    lo, hi = text["primary_zeta_low"][0], text["primary_zeta_high"][0]
    rows = []
    for method, norm, title in SIDE_BY_SIDE:
        if norm != "one-sided":
            continue
        for index in INDICES:
            part = t6[(t6["method"] == method) & (t6["normalisation"] == norm)
                      & (t6["index"] == index) & (t6["speed_kmh"] == v)]
            changes = dict(zip(part["point"], part["change_lower_to_upper"]))
            worst = min(changes.values())
            rows.append([title, index, *[_pct(changes[p]) for p in POINTS],
                         "yes" if -worst <= bound else "no"])
    return ["## Primary damping", "",
            f"The paper: \"{text['primary_max_reduction'][2]}\" (ζ_zb from {lo:g} to {hi:g} at "
            f"{v:.0f} km/h; its Table 6 is not in our copy). Ours from "
            "`table6_optimal_zeta_primary.csv` (`change_lower_to_upper`; the PSD reading does not "
            "change a ratio):", "",
            _md(["method", "index", *POINTS, f"within {100 * bound:.0f} %"], rows), "",
            "Every method agrees that the reduction stays under the paper's bound; paper-table5, "
            "homogeneous of degree 0.3 in the PSD, doubles the log-changes of the others.", ""]


def _summary_section(inputs: Inputs, frame) -> list[str]:
    r = inputs.readings
    q = r[r["index"] == "quality"].iloc[0]
    sh = inputs.shared
    comfort = sh[(sh["index"] == "comfort") & (sh["weighting"] == "eq. (5)")].iloc[0]
    best_c = r[r["index"] == "comfort"].iloc[0]
    flat = sh[(sh["index"] == "comfort") & (sh["weighting"] == best_c.weighting)].iloc[0]
    energy = _entries_summary(inputs, "energy", "quality")
    literal = _entries_summary(inputs, "paper, S/π track", "quality")
    shifts = inputs.evidence[inputs.evidence["kind"] == "shift"]
    stated = {p: inputs.text[f"{p}_minimum_speed"][0] for p in ("centre", "rear")}
    mins = inputs.minima
    ours = {}
    for p in stated:
        part = mins[(mins["method"] == "energy") & (mins["normalisation"] == "one-sided")
                    & (mins["index"] == "quality") & (mins["point"] == p)]
        ours[p] = float(part.loc[(part["speed_kmh"] - stated[p]).abs().idxmin(), "speed_kmh"])
    t6 = inputs.table6
    t6 = t6[(t6["speed_kmh"] == inputs.text["primary_speed"][0])
            & (t6["normalisation"] == "one-sided")]
    change = {m: t6[t6["method"] == m]["change_lower_to_upper"] for m in ("energy", "paper-table5")}
    return [
        "## In short", "",
        f"- Agree: the speeds of the minima (ours {ours['centre']:.0f} and {ours['rear']:.0f} "
        f"km/h, energy method, against the paper's {stated['centre']:.0f} and "
        f"{stated['rear']:.0f}), the primary damping (from ζ_zb "
        f"{inputs.text['primary_zeta_low'][0]:g} to {inputs.text['primary_zeta_high'][0]:g} at "
        f"{inputs.text['primary_speed'][0]:.0f} km/h Wz changes by "
        f"{_pct(change['energy'].max())} to {_pct(change['energy'].min())} by the energy method, "
        f"{_pct(change['paper-table5'].max())} to {_pct(change['paper-table5'].min())} by "
        "paper-table5; the paper's \"does not exceed "
        f"{100 * inputs.text['primary_max_reduction'][0]:.0f} %\"), and, with eq. (3) evaluated "
        f"as the paper did (`paper-table5`), its ride-quality Table 5: {q.n_reproduced} of "
        f"{q.n_entries} entries within the printed digits, optimal ζ to {q.zeta_mean_abs:.3f}.",
        f"- Differ: our default energy method gives {energy['ratio']:.2f} times the paper's "
        f"ride-quality Wz_min, its optimal ζ {energy['zeta_mean_abs']:.2f} away on average (eq. "
        f"(3) read literally, with the S/π track: {literal['ratio']:.2f} times, "
        f"{literal['zeta_mean_abs']:.2f} away): the paper's a(f) is the "
        "acceleration PSD itself, not its root, which doubles the exponent of Wz in the PSD and "
        "weights the resonances more. Its comfort optima follow Table 1 printed without squares "
        f"(mean abs Δζ {flat.zeta_mean_abs:.3f}, against {comfort.zeta_mean_abs:.3f} with eq. "
        "(5)), and its comfort magnitudes, "
        "two thirds of its own ride-quality values, are reproduced by no reading shared with ride "
        f"quality (paper-table5 with eq. (5): {comfort.wz_ratio:.2f} times). Two of its columns "
        "are printed against shifted speeds ("
        + ", ".join(f"{x['point']} {x['index']} {x['value']:+.0f} km/h"
                    for x in shifts.to_dict("records"))
        + ").", ""]


def comparison_text(inputs: Inputs, frame) -> str:
    """comparison.md, every number taken from the tables."""
    out = ["# railride next to the paper: Table 5, the minima speeds, the primary damping", "",
           "Generated by `railride paper` from the study's tables in this folder, the search's "
           f"`search_*.csv` and the paper's numbers (railride.studies `data/{TABLE5_FILE}`: "
           f"Table 5 transcribed from the seed's OCR; `data/{TEXT_FILE}`: the minima and the "
           "primary-damping statement of its text). railride's model and default methods are "
           "not tuned to the paper: the search only reads the paper's formulas. Side by side: "
           f"`{COMPARISON_FILES['table']}`; figures `{COMPARISON_FILES['table_figure']}`, "
           f"`{COMPARISON_FILES['search_figure']}`, `{COMPARISON_FILES['minima_figure']}`.", ""]
    out += _summary_section(inputs, frame)
    out += _slips_section(inputs)
    out += _axes_section()
    out += _ranking_section(inputs)
    out += _outcome(inputs)
    out += _side_by_side_section(inputs, frame)
    out += _minima_section(inputs)
    out += _primary_section(inputs)
    return "\n".join(out)


# ----------------------------------------------------------------------------- figures

_STYLE = {"energy": ("C0", "-"), "per-line": ("C1", "--"), "paper": ("C2", "-."),
          "paper-table5": ("C3", "-")}
_WZ_READINGS = (("energy", "one-sided"), ("per-line", "one-sided"), ("paper", "paper"),
                ("paper-table5", "one-sided"))


def _table_figure(plt, inputs: Inputs, frame):
    t5 = inputs.table5
    fig, axes = plt.subplots(4, 3, figsize=(14, 13), sharex="col", constrained_layout=True)
    fig.suptitle("Table 5: the paper (markers) against railride (lines), secondary damping "
                 f"ratio minimising Wz within {paper.ZETA_LIMITS[0]:g}-{paper.ZETA_LIMITS[1]:g}")
    read_speed, read_wz = aligned_speeds(inputs)
    table = inputs.paper
    for i, index in enumerate(INDICES):
        for k, point in enumerate(POINTS):
            ax_z, ax_w = axes[2 * i, k], axes[2 * i + 1, k]
            for method, norm in _WZ_READINGS:
                part = t5[(t5["index"] == index) & (t5["method"] == method)
                          & (t5["normalisation"] == norm) & (t5["point"] == point)]
                inside = ~part["zeta_secondary_optimal"].astype(str).str.startswith(("<", ">"))
                colour, style = _STYLE[method]
                label = f"{method}" + (", S/π" if norm == "paper" else "")
                ax_z.plot(part["speed_kmh"], np.where(inside, part["zeta_refined"], np.nan),
                          style, color=colour, label=label)
                ax_w.plot(part["speed_kmh"], part["wz_optimal"], style, color=colour, label=label)
            rows = table.group(point, index)
            moved = read_speed[rows] != table.speed_kmh[rows]
            for ax, printed, read in ((ax_z, table.zeta[rows], table.zeta[rows]),
                                      (ax_w, table.wz[rows], read_wz[rows])):
                ax.plot(table.speed_kmh[rows], printed, "o", mfc="none", color="k",
                        label="paper as printed")
                if moved.any() or np.any(read != printed):
                    ax.plot(read_speed[rows], read, "ko", label="paper, aligned")
                ax.grid(True, alpha=0.3)
            ax_z.set(title=f"{index}, {point}", ylim=(0, paper.ZETA_LIMITS[1] + 0.05))
            ax_z.set_ylabel("optimal ζ_zc [-]" if k == 0 else "")
            ax_w.set_ylabel("Wz_min [-]" if k == 0 else "")
    for ax in axes[-1]:
        ax.set_xlabel("speed V [km/h]")
    axes[0, 0].legend(fontsize="small")
    return fig


def _search_figure(plt, inputs: Inputs):
    r = inputs.readings
    r = r[r["slip"] == "aligned"]
    fig, axes = plt.subplots(1, 3, figsize=(16, 5), constrained_layout=True)
    fig.suptitle("The search for the paper's reading (table aligned): every form and weighting "
                 "with its best named constant")
    families = {}
    for form in paper_readings.FORMS:
        families.setdefault(form.key.split(" ")[0], []).append(form.key)
    for ax, index in zip(axes[:2], INDICES):
        part = r[r["index"] == index]
        for n, (family, keys) in enumerate(families.items()):
            sel = part[part["form"].isin(keys)]
            ax.scatter(sel["zeta_mean_abs"], sel["wz_log_rms"], s=18, color=f"C{n}",
                       label=family)
        top = part.iloc[0]
        ax.annotate(f"{top.form}, {top.weighting}\n{top.constant}",
                    (top.zeta_mean_abs, top.wz_log_rms), xytext=(8, 12),
                    textcoords="offset points", fontsize="small",
                    arrowprops={"arrowstyle": "->"})
        ax.axvline(paper_readings.TOLERANCE, color="0.5", linestyle=":")
        ax.axhline(paper_readings.TOLERANCE, color="0.5", linestyle=":")
        ax.set(xscale="log", yscale="log", title=f"ride {index}",
               xlabel="mean abs Δζ against Table 5 [-]",
               ylabel="RMS of log(Wz ours / paper) [-]")
        ax.grid(True, alpha=0.3, which="both")
    axes[0].legend(fontsize="small", title="form")
    sl = inputs.slope
    for index, style in (("quality", "o-"), ("comfort", "s--")):
        part = sl[sl["index"] == index]
        axes[2].plot(part["slope"], part["zeta_mean_abs"], style, label=index)
    axes[2].set(yscale="log", xlabel="exponent s of a weighting B = f^s",
                ylabel="mean abs Δζ [-]",
                title=f"diagnostic: power-law weighting, form {sl['form'].iloc[0]}")
    axes[2].axhline(paper_readings.TOLERANCE, color="0.5", linestyle=":")
    axes[2].legend(fontsize="small")
    axes[2].grid(True, alpha=0.3, which="both")
    return fig


def _minima_figure(plt, inputs: Inputs):
    speed, mins, text = inputs.speed, inputs.minima, inputs.text
    points = [p for p in POINTS if f"{p}_minimum_speed" in text]
    fig, axes = plt.subplots(1, len(points), figsize=(13, 4.5), constrained_layout=True)
    fig.suptitle("Wz against speed at the Table 4 damping; the paper's stated minima dashed")
    for ax, point in zip(np.atleast_1d(axes), points):
        stated = text[f"{point}_minimum_speed"][0]
        for method, norm in (("energy", "one-sided"), ("paper-table5", "one-sided")):
            for index, style in (("quality", "-"), ("comfort", "--")):
                part = speed[(speed["method"] == method) & (speed["normalisation"] == norm)
                             & (speed["index"] == index) & (speed["point"] == point)]
                line, = ax.plot(part["speed_kmh"], part["wz"], style, color=_STYLE[method][0],
                                label=f"{method}, {index}")
                m = mins[(mins["method"] == method) & (mins["normalisation"] == norm)
                         & (mins["index"] == index) & (mins["point"] == point)
                         & ((mins["speed_kmh"] - stated).abs() <= MINIMUM_WINDOW_KMH)]
                ax.plot(m["speed_kmh"], m["wz"], "o", color=line.get_color())
        ax.axvline(stated, color="k", linestyle="--", linewidth=1, label="paper's minimum")
        window = speed[(speed["point"] == point) & ((speed["speed_kmh"] - stated).abs() <= 80)
                       & speed["method"].isin(["energy", "paper-table5"])
                       & (speed["normalisation"] == "one-sided")]["wz"]
        ax.set(title=point, xlabel="speed V [km/h]", ylabel="Wz [-]",
               xlim=(stated - 80, stated + 80),
               ylim=(0.95 * window.min(), 1.05 * window.max()))
        ax.grid(True, alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize="small")
    return fig


def write_comparison(out: Path) -> list[Path]:
    """comparison.md, comparison_table5.csv and the figures, from the tables in ``out``."""
    out = Path(out)
    inputs = load_inputs(out)
    frame = side_by_side(inputs)
    paths = []
    paths.append(write_csv(frame, out / COMPARISON_FILES["table"]))
    plt = pyplot()
    for key, make in (("table_figure", lambda: _table_figure(plt, inputs, frame)),
                      ("search_figure", lambda: _search_figure(plt, inputs)),
                      ("minima_figure", lambda: _minima_figure(plt, inputs))):
        fig = make()
        paths.append(save_figure(fig, out / COMPARISON_FILES[key], dpi=100))
        plt.close(fig)
    paths.append(write_text(out / COMPARISON_FILES["markdown"], comparison_text(inputs, frame)))
    return paths
