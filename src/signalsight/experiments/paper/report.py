"""Reports: the paper's Tables V–VIII beside ours, and its performance figures."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rich.table import Table

from signalsight.sim.run_types import SENSORS, SensorKind

__all__ = [
    "change_pct",
    "controller_table",
    "markdown_tables",
    "performance_figures",
    "rich_tables",
]

TABLE_TITLES = {
    (1, "speed"): "Table V — average speed, experiment 1 (km/h)",
    (2, "speed"): "Table VI — average speed, experiment 2 (km/h)",
    (1, "lost"): "Table VII — average time lost per pass, experiment 1 (s)",
    (2, "lost"): "Table VIII — average time lost per pass, experiment 2 (s)",
    (1, "sumo"): "SUMO time loss per junction pass, experiment 1 (s), and vision counting accuracy",
    (2, "sumo"): "SUMO time loss per junction pass, experiment 2 (s), and vision counting accuracy",
}


def change_pct(fixed: float | None, smart: float | None) -> float | None:
    """Smart vs fixed, in percent of fixed.

    >>> round(change_pct(41.742, 30.517), 1)
    -26.9
    """
    if fixed is None or smart is None or fixed == 0:
        return None
    return (smart - fixed) / fixed * 100.0


RUN_KINDS = ("fixed", "truth", "vision")  # fixed-time; smart with the truth / vision sensor


def _kind(row: dict[str, Any]) -> str:
    if row["controller"] == "fixed":
        return "fixed"
    sensor: str = SensorKind.VISION if row.get("sensor") == SensorKind.VISION else SensorKind.TRUTH
    return f"ours-{sensor}" if row.get("role") == "ours" else sensor


def _groups(rows: Sequence[dict[str, Any]], experiment: int) -> list[dict[str, dict[str, Any]]]:
    """Per group of ``experiment`` (paper order): its rows by run kind (fixed, truth, vision,
    ours-truth, ours-vision)."""
    by_group: dict[str, dict[str, dict[str, Any]]] = {}
    for r in rows:
        paper_run = r["controller"] in ("fixed", "smart") or r.get("role") == "ours"
        if r["experiment"] != experiment or not paper_run:
            continue
        by_group.setdefault(r["group"], {})[_kind(r)] = r
    return [g for g in by_group.values() if "fixed" in g and len(g) > 1]


def _fmt(x: float | None, digits: int = 3) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def _pct(x: float | None) -> str:
    return "—" if x is None else f"{x:+.1f}%"


def _acc(x: float | None) -> str:
    return "—" if x is None else f"{100 * x:.1f}%"


_SMART_LABEL = {"truth": "smart (truth)", "vision": "smart (vision)"}


def _table_rows(
    rows: Sequence[dict[str, Any]], experiment: int, kind: str
) -> tuple[list[str], list[list[str]]]:
    groups = _groups(rows, experiment)
    label = "flow (veh/s)" if experiment == 1 else "flow ratio"
    smart_kinds = [k for k in SENSORS if any(k in g for g in groups)]
    ours_kinds = [k for k in ("ours-truth", "ours-vision") if any(k in g for g in groups)]
    ours_name = next((g[k]["controller"] for g in groups for k in ours_kinds if k in g), "")
    if kind == "speed":
        field, paper_field = "avg_speed_kmh", "paper_avg_speed_kmh"
    elif kind == "lost":
        field, paper_field = "time_lost_per_pass_s", "paper_time_lost_per_pass_s"
    else:  # SUMO's own time loss per pass, and the vision sensor's counting accuracy
        field, paper_field = "sumo_time_loss_per_pass_s", ""
    header = [label]
    if paper_field:
        header += ["paper fixed", "paper smart", "paper change"]
    header += ["ours fixed"] + [f"ours {_SMART_LABEL[k]}" for k in smart_kinds]
    header += [f"change {k}" for k in smart_kinds]
    header += [f"ours {ours_name} ({k.removeprefix('ours-')})" for k in ours_kinds]
    header += [f"change {ours_name} ({k.removeprefix('ours-')})" for k in ours_kinds]
    if kind == "sumo" and SensorKind.VISION in smart_kinds:
        header += ["counting accuracy"]
    body = []
    for g in groups:
        f = g["fixed"]
        line = [f["group"]]
        if paper_field:
            smart_any = g.get("truth") or g.get("vision") or {}
            pf, ps = f[paper_field], smart_any.get(paper_field)
            line += [_fmt(pf), _fmt(ps), _pct(change_pct(pf, ps))]
        line.append(_fmt(f[field]))
        line += [_fmt(g[k][field]) if k in g else "—" for k in smart_kinds]
        line += [_pct(change_pct(f[field], g[k][field])) if k in g else "—" for k in smart_kinds]
        line += [_fmt(g[k][field]) if k in g else "—" for k in ours_kinds]
        line += [_pct(change_pct(f[field], g[k][field])) if k in g else "—" for k in ours_kinds]
        if kind == "sumo" and SensorKind.VISION in smart_kinds:
            line.append(_acc(g["vision"].get("counting_accuracy")) if "vision" in g else "—")
        body.append(line)
    return header, body


def rich_tables(rows: Sequence[dict[str, Any]]) -> list[Table]:
    """Tables V–VIII as rich tables (paper | ours, and the change smart vs fixed)."""
    tables = []
    for (experiment, kind), title in TABLE_TITLES.items():
        header, body = _table_rows(rows, experiment, kind)
        if not body:
            continue
        t = Table(title=title, title_justify="left")
        for i, h in enumerate(header):
            t.add_column(h, justify="left" if i == 0 else "right")
        for line in body:
            t.add_row(*line)
        tables.append(t)
    return tables


def markdown_tables(rows: Sequence[dict[str, Any]]) -> str:
    """Tables V–VIII as Markdown (for the README)."""
    parts = []
    for (experiment, kind), title in TABLE_TITLES.items():
        header, body = _table_rows(rows, experiment, kind)
        if not body:
            continue
        parts.append(f"**{title}**\n")
        parts.append("| " + " | ".join(header) + " |")
        parts.append("|" + "|".join("---" if i == 0 else "---:" for i in range(len(header))) + "|")
        parts.extend("| " + " | ".join(line) + " |" for line in body)
        parts.append("")
    return "\n".join(parts)


def controller_table(
    rows: Sequence[dict[str, Any]], field: str = "sumo_time_loss_per_pass_s"
) -> tuple[list[str], list[list[str]]]:
    """Every controller's ``field`` per group (paper order), the best of each group in bold
    (``**x**``); smart with its sensor in the column name."""
    columns: list[str] = []
    by_group: dict[str, dict[str, float]] = {}
    for r in rows:
        name = r["controller"] if r["controller"] != "smart" else f"smart ({r.get('sensor')})"
        if name not in columns:
            columns.append(name)
        by_group.setdefault(r["group"], {})[name] = r[field]
    body = []
    for group, values in by_group.items():
        best = min(values.values())
        body.append(
            [group]
            + [
                "—"
                if c not in values
                else (f"**{values[c]:.2f}**" if values[c] == best else f"{values[c]:.2f}")
                for c in columns
            ]
        )
    return ["group", *columns], body


def controller_rich_table(rows: Sequence[dict[str, Any]], title: str) -> Table:
    header, body = controller_table(rows)
    t = Table(title=title, title_justify="left")
    for i, h in enumerate(header):
        t.add_column(h, justify="left" if i == 0 else "right")
    for line in body:
        t.add_row(*(cell.replace("**", "") for cell in line))
    return t


def performance_figures(rows: Sequence[dict[str, Any]], out: Path) -> list[Path]:
    """The paper's Figs. "performance" 1 and 2: time lost per pass, fixed vs smart, both sources."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    written = []
    for experiment in (1, 2):
        groups = _groups(rows, experiment)
        if not groups:
            continue
        labels = [g["fixed"]["group"] for g in groups]
        x = np.arange(len(labels))

        def col(kind: str, field: str, groups=groups) -> list[float]:
            return [g[kind][field] if kind in g else np.nan for g in groups]

        def paper_smart(groups=groups) -> list[float]:
            return [(g.get("truth") or g["vision"])["paper_time_lost_per_pass_s"] for g in groups]

        series = [
            ("paper fixed", col("fixed", "paper_time_lost_per_pass_s"), "#9e9e9e", ""),
            ("paper smart", paper_smart(), "#616161", ""),
            ("ours fixed (SUMO)", col("fixed", "sumo_time_loss_per_pass_s"), "#b2182b", ""),
        ]
        if any("truth" in g for g in groups):
            series.append(
                (
                    "ours smart, truth sensor (SUMO)",
                    col("truth", "sumo_time_loss_per_pass_s"),
                    "#67a9cf",
                    "//",
                )
            )
        if any("vision" in g for g in groups):
            series.append(
                (
                    "ours smart, vision sensor (SUMO)",
                    col("vision", "sumo_time_loss_per_pass_s"),
                    "#2166ac",
                    "",
                )
            )
        width = 0.8 / len(series)
        fig, ax = plt.subplots(figsize=(9, 4.5), dpi=120)
        for i, (name, values, color, hatch) in enumerate(series):
            ax.bar(
                x + (i - (len(series) - 1) / 2) * width,
                values,
                width,
                label=name,
                color=color,
                hatch=hatch,
                edgecolor="white" if not hatch else "black",
                linewidth=0.4,
            )
        ax.set_xticks(x, labels)
        ax.set_xlabel("flow (veh/s)" if experiment == 1 else "flow ratio left / right")
        ax.set_ylabel("average time lost per junction pass (s)")
        ax.set_title(f"Experiment {experiment}: fixed-time vs smart signal control")
        ax.legend(ncols=3, fontsize=8, loc="upper left")
        ax.grid(axis="y", alpha=0.3)
        fig.tight_layout()
        path = out / f"performance_experiment{experiment}.png"
        fig.savefig(path)
        plt.close(fig)
        written.append(path)
    return written
