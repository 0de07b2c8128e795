"""tables.md: the evaluation's rows in the layout of the dissertation's Tables 6.1-6.4.

Each cell shows our figure and, in brackets, the dissertation's for the map ours stands for.
With `--repeat K` a cell shows the mean and the spread (standard deviation) over the seeds,
and success as a count.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

from app.eval import dissertation as diss
from app.eval.matrix import MATRIX
from app.eval.metrics import mean_spread, replan_reduction

TITLES = {
    "off": "Table 6.1: Recovery pipeline disabled",
    "on": "Table 6.2: Recovery pipeline enabled, without replanning",
    "replan": "Table 6.3: Recovery pipeline enabled, with replanning",
}
ANOMALY_TITLES = {
    "none": "No additional obstacles",
    "flip": "Wheels off ground",
    "doorway": "Doorway boundary",
    "cable": "Cable",
    "mixture": "Mixture",
}


def render_tables(rows: list[dict[str, Any]]) -> str:
    """The whole of tables.md."""
    out = ["# Results against the dissertation (Tables 6.1-6.4)", ""]
    out.append(
        "Each cell: ours, then the dissertation's in brackets (its map: "
        + ", ".join(
            f"{m} = {diss.COLUMNS[c]}" for m in _maps(rows) if (c := diss.column_of(m)) is not None
        )
        + "). Times are sim time."
    )
    out.append("")
    for detection in sorted({r["detection"] for r in rows}):
        sub = [r for r in rows if r["detection"] == detection]
        out += [f"## Detection: {detection}", ""]
        for mode in ("off", "on", "replan"):
            out += _mode_table(sub, mode)
        out += _overhead_table(sub)
        out += _extras(sub)
        out += _extra_cases_table(sub)
    notes = sorted({(r["map"], r["anomaly"], r["note"]) for r in rows if r.get("note")})
    if notes:
        out += ["## Placements", ""]
        out += [f"- {m}, {a}: {n}" for m, a, n in notes]
        out.append("")
    return "\n".join(out)


def _maps(rows: list[dict[str, Any]]) -> list[str]:
    seen: list[str] = []
    for r in rows:
        if r["map"] not in seen:
            seen.append(r["map"])
    return seen


def _cells(rows: list[dict[str, Any]], mode: str, anomaly: str, name: str) -> list[dict]:
    return [r for r in rows if (r["mode"], r["anomaly"], r["map"]) == (mode, anomaly, name)]


def _mode_table(rows: list[dict[str, Any]], mode: str) -> list[str]:
    maps = _maps(rows)
    if not any(r["mode"] == mode for r in rows):
        return []
    out = [f"### {TITLES[mode]}", "", "| | " + " | ".join(maps) + " |"]
    out.append("|---" * (len(maps) + 1) + "|")
    for anomaly in MATRIX[mode]:
        out.append(f"| **{ANOMALY_TITLES[anomaly]}** |" + " |" * len(maps))
        lines: dict[str, list[str]] = defaultdict(list)
        for name in maps:
            runs = _cells(rows, mode, anomaly, name)
            col = diss.column_of(name)
            theirs_time = diss.EXECUTION_TIME_S.get(mode, {}).get(anomaly)
            if mode == "off" and anomaly != "none":
                their_success, their_reason = "NO", diss.FAILURE_REASON[anomaly]
            else:
                their_success, their_reason = "YES", "-"
            known = col is not None
            lines["Execution success?"].append(
                _with(_success(runs), their_success if known else None)
            )
            lines["Execution time (if success)"].append(
                _with(
                    _time(runs),
                    _clock(theirs_time[col]) if known and theirs_time else ("-" if known else None),
                )
            )
            lines["Reason for failure (if not success)"].append(
                _with(_reasons(runs), their_reason if known else None)
            )
            lines["Floor coverage %"].append(
                _with(
                    _coverage(runs), ("100" if their_success == "YES" else "-") if known else None
                )
            )
        for label, values in lines.items():
            out.append(f"| {label} | " + " | ".join(values) + " |")
    out.append("")
    return out


def per_cell(rows: list[dict[str, Any]], mode: str, anomaly: str, name: str) -> float | None:
    stats = mean_spread(r["overhead_per_cell_s"] for r in _cells(rows, mode, anomaly, name))
    return stats[0] if stats else None


def _overhead_table(rows: list[dict[str, Any]]) -> list[str]:
    maps = _maps(rows)
    out = [
        "### Table 6.4: Overhead time per cell (s)",
        "",
        "| | " + " | ".join(maps) + " | Average |",
        "|---" * (len(maps) + 2) + "|",
    ]
    for mode, title in (("on", "Without replanning"), ("replan", "With replanning")):
        out.append(f"| **{title}** |" + " |" * (len(maps) + 1))
        for anomaly in ("doorway", "cable"):
            theirs = diss.OVERHEAD_PER_CELL_S[(mode, anomaly)]
            values = []
            for name in maps:
                col = diss.column_of(name)
                stats = mean_spread(
                    r["overhead_per_cell_s"] for r in _cells(rows, mode, anomaly, name)
                )
                values.append(
                    _with(_stat(stats), f"{theirs[col]:.2f}" if col is not None else None)
                )
            mean = mean_spread(per_cell(rows, mode, anomaly, m) for m in maps)
            values.append(_with(_stat(mean), f"{theirs[3]:.2f}"))
            out.append(f"| {ANOMALY_TITLES[anomaly]} | " + " | ".join(values) + " |")
    out.append("| **Reduction with replanning** |" + " |" * (len(maps) + 1))
    for anomaly in ("doorway", "cable"):
        values = []
        for name in maps:
            cut = replan_reduction(
                per_cell(rows, "on", anomaly, name), per_cell(rows, "replan", anomaly, name)
            )
            values.append(_pct(cut))
        averages = [
            mean_spread(per_cell(rows, mode, anomaly, m) for m in maps) for mode in ("on", "replan")
        ]
        cut = replan_reduction(*(a[0] if a else None for a in averages))
        values.append(_with(_pct(cut), f"{diss.REPLAN_REDUCTION[anomaly]:.0%}"))
        out.append(f"| {ANOMALY_TITLES[anomaly]} | " + " | ".join(values) + " |")
    out.append("")
    return out


def _extras(rows: list[dict[str, Any]]) -> list[str]:
    maps = _maps(rows)
    out = [
        "### Beside Table 6.4",
        "",
        "| | " + " | ".join(maps) + " |",
        "|---" * (len(maps) + 1) + "|",
    ]

    def line(label: str, values: list[str]) -> None:
        out.append(f"| {label} | " + " | ".join(values) + " |")

    nominal = []
    for name in maps:
        col = diss.column_of(name)
        stats = mean_spread(r["nominal_s_per_cell"] for r in _cells(rows, "on", "none", name))
        their = diss.NOMINAL_S_PER_CELL_BY_MAP[col] if col is not None else None
        nominal.append(
            _with(
                _stat(stats), f"{their or diss.NOMINAL_S_PER_CELL:.2f}" if col is not None else None
            )
        )
    line("Nominal time per cell, s (no anomaly, pipeline on)", nominal)
    for mode, anomaly, label, theirs in (
        ("on", "doorway", "Doorway overhead / nominal, no replanning", 7.17),
        ("on", "cable", "Cable overhead / nominal, no replanning", 9.10),
        ("replan", "doorway", "Doorway overhead / nominal, replanning", 2.83),
        ("replan", "cable", "Cable overhead / nominal, replanning", 4.54),
    ):
        values = []
        for name in maps:
            stats = mean_spread(r["overhead_ratio"] for r in _cells(rows, mode, anomaly, name))
            values.append(_with(_stat(stats), f"{theirs / diss.NOMINAL_S_PER_CELL:.2f}"))
        line(label, values)
    values = []
    for name in maps:
        col = diss.column_of(name)
        stats = mean_spread(r["recovery_cells"] for r in _cells(rows, "on", "cable", name))
        values.append(
            _with(_stat(stats, 0), str(diss.CABLE_AREA_CELLS[col]) if col is not None else None)
        )
    line("Cells the cable was moved across (no replanning)", values)
    values = []
    for name in maps:
        stats = mean_spread(r["recovery_cells"] for r in _cells(rows, "on", "doorway", name))
        values.append(_with(_stat(stats, 0), "2 per doorway"))
    line("Cells the doorway recoveries added (no replanning)", values)
    values = []
    for name in maps:
        runs = [r for r in rows if r["map"] == name and r["mode"] != "off"]
        stats = mean_spread(r["latency_s"] for r in runs)
        values.append(_with(_stat(stats, 2), f"{diss.RESPONSE_LATENCY_S:.2f}"))
    line("Detection-to-response latency, s (worst)", values)
    values = []
    for name in maps:
        over = mean_spread(r["overhead_s"] for r in _cells(rows, "on", "flip", name))
        excl = mean_spread(r["overhead_excl_ack_s"] for r in _cells(rows, "on", "flip", name))
        values.append(f"{_stat(over)} ({_stat(excl)} without the wait for the person)")
    line("Wheels off ground overhead, s", values)
    out.append("")
    return out


def _extra_cases_table(rows: list[dict[str, Any]]) -> list[str]:
    """The extra cases (anomalies beyond the dissertation's), pipeline off and on."""
    extras = list(dict.fromkeys(r["anomaly"] for r in rows if r["anomaly"] not in ANOMALY_TITLES))
    if not extras:
        return []
    maps = _maps(rows)
    out = [
        "### Beyond the dissertation: other FMEA causes (`--extra-cases`)",
        "",
        "| | " + " | ".join(maps) + " |",
        "|---" * (len(maps) + 1) + "|",
    ]
    for anomaly in extras:
        out.append(f"| **{anomaly}** |" + " |" * len(maps))
        for mode, label in (("off", "pipeline off"), ("on", "pipeline on")):
            cells = [_cells(rows, mode, anomaly, name) for name in maps]
            out.append(
                f"| {label}: success (reason) | "
                + " | ".join(f"{_success(c)} ({_reasons(c)})" for c in cells)
                + " |"
            )
        cells = [_cells(rows, "on", anomaly, name) for name in maps]
        out.append("| pipeline on: time | " + " | ".join(_time(c) for c in cells) + " |")
        out.append(
            "| pipeline on: coverage % (of cleanable cells), cells reported blocked | "
            + " | ".join(_cleanable(c) for c in cells)
            + " |"
        )
    out.append("")
    return out


def _cleanable(runs: list[dict]) -> str:
    """Coverage, coverage of the cleanable cells and the cells reported blocked, of `runs`."""
    cleanable = mean_spread(r["cleanable_coverage"] for r in runs)
    blocked = mean_spread(r["blocked_cells"] for r in runs)
    if cleanable is None or blocked is None:
        return "-"
    return f"{_coverage(runs)} ({_pct(cleanable[0])}), {blocked[0]:.0f}"


# -- cell formatting ----------------------------------------------------------------------


def _with(ours: str, theirs: str | None) -> str:
    return ours if theirs is None else f"{ours} ({theirs})"


def _success(runs: list[dict]) -> str:
    if not runs:
        return "not run"
    ok = sum(bool(r["success"]) for r in runs)
    if len(runs) == 1:
        return "YES" if ok else "NO"
    return f"{ok}/{len(runs)}"


def _time(runs: list[dict]) -> str:
    stats = mean_spread(r["sim_time_s"] for r in runs if r["success"])
    if stats is None:
        return "-"
    mean, spread, n = stats
    return _clock(mean) + (f" ± {spread:.0f} s" if n > 1 else "")


def _reasons(runs: list[dict]) -> str:
    reasons = sorted({r["failure_reason"] for r in runs if not r["success"]})
    return ", ".join(reasons) if reasons else "-"


def _coverage(runs: list[dict]) -> str:
    stats = mean_spread(100 * r["coverage"] for r in runs if r["success"])
    if stats is None:
        return "-"
    mean, spread, n = stats
    return f"{mean:.1f}" + (f" ± {spread:.1f}" if n > 1 else "")


def _stat(stats: tuple[float, float, int] | None, digits: int = 2) -> str:
    if stats is None:
        return "-"
    mean, spread, n = stats
    return f"{mean:.{digits}f}" + (f" ± {spread:.{digits}f}" if n > 1 else "")


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{value:.0%}"


def _clock(seconds: float) -> str:
    minutes, secs = divmod(int(round(seconds)), 60)
    return f"{minutes}m {secs:02d}s"
