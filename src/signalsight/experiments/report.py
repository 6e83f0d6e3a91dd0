"""Reports: the paper's Tables V–VIII beside ours, and its performance figures."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rich.table import Table

__all__ = ["change_pct", "markdown_tables", "performance_figures", "rich_tables"]

TABLE_TITLES = {
    (1, "speed"): "Table V — average speed, experiment 1 (km/h)",
    (2, "speed"): "Table VI — average speed, experiment 2 (km/h)",
    (1, "lost"): "Table VII — average time lost per pass, experiment 1 (s)",
    (2, "lost"): "Table VIII — average time lost per pass, experiment 2 (s)",
}


def change_pct(fixed: float | None, smart: float | None) -> float | None:
    """Smart vs fixed, in percent of fixed.

    >>> round(change_pct(41.742, 30.517), 1)
    -26.9
    """
    if fixed is None or smart is None or fixed == 0:
        return None
    return (smart - fixed) / fixed * 100.0


def _pairs(rows: Sequence[dict[str, Any]], experiment: int) -> list[tuple[dict, dict]]:
    by_group: dict[str, dict[str, dict[str, Any]]] = {}
    order: list[str] = []
    for r in rows:
        if r["experiment"] != experiment or r.get("sensor", "truth") != "truth":
            continue
        if r["group"] not in by_group:
            order.append(r["group"])
        by_group.setdefault(r["group"], {})[r["controller"]] = r
    return [(by_group[g]["fixed"], by_group[g]["smart"]) for g in order if len(by_group[g]) == 2]


def _fmt(x: float | None, digits: int = 3) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def _pct(x: float | None) -> str:
    return "—" if x is None else f"{x:+.1f}%"


def _table_rows(
    rows: Sequence[dict[str, Any]], experiment: int, kind: str
) -> tuple[list[str], list[list[str]]]:
    pairs = _pairs(rows, experiment)
    label = "flow (veh/s)" if experiment == 1 else "flow ratio"
    if kind == "speed":
        header = [
            label,
            "paper fixed",
            "ours fixed",
            "paper smart",
            "ours smart",
            "paper change",
            "ours change",
        ]
        body = [
            [
                f["group"],
                _fmt(f["paper_avg_speed_kmh"]),
                _fmt(f["avg_speed_kmh"]),
                _fmt(s["paper_avg_speed_kmh"]),
                _fmt(s["avg_speed_kmh"]),
                _pct(change_pct(f["paper_avg_speed_kmh"], s["paper_avg_speed_kmh"])),
                _pct(change_pct(f["avg_speed_kmh"], s["avg_speed_kmh"])),
            ]
            for f, s in pairs
        ]
    else:
        header = [
            label,
            "paper fixed",
            "ours fixed",
            "SUMO fixed",
            "paper smart",
            "ours smart",
            "SUMO smart",
            "paper change",
            "ours change",
            "SUMO change",
        ]
        body = [
            [
                f["group"],
                _fmt(f["paper_time_lost_per_pass_s"]),
                _fmt(f["time_lost_per_pass_s"]),
                _fmt(f["sumo_time_loss_per_pass_s"]),
                _fmt(s["paper_time_lost_per_pass_s"]),
                _fmt(s["time_lost_per_pass_s"]),
                _fmt(s["sumo_time_loss_per_pass_s"]),
                _pct(change_pct(f["paper_time_lost_per_pass_s"], s["paper_time_lost_per_pass_s"])),
                _pct(change_pct(f["time_lost_per_pass_s"], s["time_lost_per_pass_s"])),
                _pct(change_pct(f["sumo_time_loss_per_pass_s"], s["sumo_time_loss_per_pass_s"])),
            ]
            for f, s in pairs
        ]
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


def performance_figures(rows: Sequence[dict[str, Any]], out: Path) -> list[Path]:
    """The paper's Figs. "performance" 1 and 2: time lost per pass, fixed vs smart, both sources."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    written = []
    for experiment in (1, 2):
        pairs = _pairs(rows, experiment)
        if not pairs:
            continue
        labels = [f["group"] for f, _ in pairs]
        x = np.arange(len(labels))
        series = [
            ("paper fixed", [f["paper_time_lost_per_pass_s"] for f, _ in pairs], "#9e9e9e", ""),
            ("paper smart", [s["paper_time_lost_per_pass_s"] for _, s in pairs], "#616161", ""),
            ("ours fixed (eq. 12)", [f["time_lost_per_pass_s"] for f, _ in pairs], "#ef8a62", "//"),
            ("ours smart (eq. 12)", [s["time_lost_per_pass_s"] for _, s in pairs], "#67a9cf", "//"),
            (
                "ours fixed (SUMO)",
                [f["sumo_time_loss_per_pass_s"] for f, _ in pairs],
                "#b2182b",
                "",
            ),
            (
                "ours smart (SUMO)",
                [s["sumo_time_loss_per_pass_s"] for _, s in pairs],
                "#2166ac",
                "",
            ),
        ]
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
