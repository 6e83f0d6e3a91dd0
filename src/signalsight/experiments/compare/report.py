"""The comparison as files (JSON, CSV, a figure) and tables (terminal, Markdown)."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rich.table import Table

from signalsight.experiments.compare.core import Comparison

__all__ = [
    "atspm_markdown_table",
    "atspm_rich_table",
    "markdown_table",
    "rich_table",
    "write_outputs",
]


def _cell(row: dict[str, Any]) -> str:
    if row["mean"] is None:
        return "—"
    if row["ci_low"] is None:  # below MIN_SEEDS seeds: no interval, no test
        text = f"{row['mean']:.2f} (too few seeds)"
        if row["diff_vs_reference"] is not None:
            text += f" {row['diff_vs_reference']:+.2f}"
        return text
    text = f"{row['mean']:.2f} [{row['ci_low']:.2f}, {row['ci_high']:.2f}]"
    if row["diff_vs_reference"] is not None:
        mark = "†" if row.get("significant") else ""
        text += f" {row['diff_vs_reference']:+.2f}{mark}"
    return text


def _grid(c: Comparison) -> tuple[list[str], list[list[str]]]:
    controllers = list(dict.fromkeys(r["controller"] for r in c.rows))
    by = {(r["scenario"], r["controller"]): r for r in c.rows}
    scenarios = list(dict.fromkeys(r["scenario"] for r in c.rows))
    body = []
    for s in scenarios:
        means = {k: by[(s, k)]["mean"] for k in controllers if by[(s, k)]["mean"] is not None}
        best = min(means.values()) if means else math.nan
        line = [s]
        for k in controllers:
            text = _cell(by[(s, k)])
            line.append(f"**{text}**" if means.get(k) == best else text)
        body.append(line)
    return ["scenario", *controllers], body


def _pct(v: Any) -> str:
    return "—" if not isinstance(v, (int, float)) else f"{100 * v:.1f}"


def _atspm_grid(c: Comparison) -> tuple[list[str], list[list[str]]] | None:
    """Per scenario and controller: ATSPM's arrivals on green and split failures (% of
    cycles), each with SUMO's truth in brackets; ``None`` when the rows have none."""
    if not any(r.get("aog") is not None for r in c.rows):
        return None
    controllers = list(dict.fromkeys(r["controller"] for r in c.rows))
    by = {(r["scenario"], r["controller"]): r for r in c.rows}
    body = []
    for s in dict.fromkeys(r["scenario"] for r in c.rows):
        line = [s]
        for k in controllers:
            r = by[(s, k)]
            line.append(
                f"{_pct(r.get('aog'))} ({_pct(r.get('aog_truth'))}) / "
                f"{_pct(r.get('split_failure_rate'))} ({_pct(r.get('split_failure_rate_truth'))})"
            )
        body.append(line)
    return ["scenario", *controllers], body


_ATSPM_TITLE = (
    "ATSPM (the atspm package, from each run's hi-res log), mean over the seeds: arrivals on "
    "green % / split failures % of cycles, SUMO's truth in brackets; higher AoG and fewer split "
    "failures are better"
)


def atspm_rich_table(c: Comparison) -> Table | None:
    grid = _atspm_grid(c)
    if grid is None:
        return None
    header, body = grid
    t = Table(title=_ATSPM_TITLE, title_justify="left")
    for i, h in enumerate(header):
        t.add_column(h, justify="left" if i == 0 else "right")
    for line in body:
        t.add_row(*line)
    return t


def atspm_markdown_table(c: Comparison) -> str | None:
    grid = _atspm_grid(c)
    if grid is None:
        return None
    header, body = grid
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|",
    ]
    lines += ["| " + " | ".join(line) + " |" for line in body]
    return "\n".join(lines)


def rich_table(c: Comparison) -> Table:
    header, body = _grid(c)
    t = Table(
        title=f"mean over {len(c.seeds)} seeds [95 % studentised bootstrap CI], then the paired "
        f"difference to {c.reference!r} (†: Holm rejects at 0.05; no interval or test below "
        f"5 seeds); lower is better",
        title_justify="left",
    )
    for i, h in enumerate(header):
        t.add_column(h, justify="left" if i == 0 else "right")
    for line in body:
        t.add_row(*(x.replace("**", "") for x in line))
    return t


def markdown_table(c: Comparison) -> str:
    header, body = _grid(c)
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|",
    ]
    lines += ["| " + " | ".join(line) + " |" for line in body]
    return "\n".join(lines)


def write_outputs(c: Comparison, out: Path, argv: Sequence[str] | None = None) -> list[Path]:
    """``comparison.json`` (with provenance), ``comparison.csv`` and ``comparison.png``."""
    import pandas as pd

    from signalsight.provenance import provenance

    out.mkdir(parents=True, exist_ok=True)
    paths = []
    path = out / "comparison.json"
    path.write_text(json.dumps({**c.to_dict(), "provenance": provenance(argv)}, indent=2) + "\n")
    paths.append(path)
    path = out / "comparison.csv"
    frame = pd.DataFrame(c.rows)
    frame["tuned"] = frame["tuned"].map(lambda v: "" if v is None else json.dumps(v))
    frame.to_csv(path, index=False)
    paths.append(path)
    paths.append(_figure(c, out / "comparison.png"))
    return paths


def _figure(c: Comparison, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenarios = list(dict.fromkeys(r["scenario"] for r in c.rows))
    controllers = list(dict.fromkeys(r["controller"] for r in c.rows))
    by = {(r["scenario"], r["controller"]): r for r in c.rows}
    cols = min(4, len(scenarios))
    n_rows = math.ceil(len(scenarios) / cols)
    fig, axes = plt.subplots(
        n_rows,
        cols,
        figsize=(3.6 * cols, 0.45 * len(controllers) * n_rows + 1.2),
        dpi=110,
        squeeze=False,
    )
    for ax, s in zip(axes.flat, scenarios, strict=False):
        for y, k in enumerate(controllers):
            r = by[(s, k)]
            if r["mean"] is None:
                continue
            color = "#b2182b" if k == c.reference else "#2166ac"
            if r["ci_low"] is None:  # too few seeds: the mean alone, hollow
                ax.plot(r["mean"], y, "o", mfc="none", color=color)
                continue
            err = [[r["mean"] - r["ci_low"]], [r["ci_high"] - r["mean"]]]
            ax.errorbar(r["mean"], y, xerr=err, fmt="o", color=color, capsize=3)
        ax.set_yticks(range(len(controllers)), controllers, fontsize=8)
        ax.invert_yaxis()
        ax.set_title(s, fontsize=9)
        ax.grid(axis="x", alpha=0.3)
    for ax in list(axes.flat)[len(scenarios) :]:
        ax.axis("off")
    fig.suptitle(
        f"mean with 95 % studentised bootstrap CI over {len(c.seeds)} seeds (reference "
        f"{c.reference} in red; hollow: too few seeds for an interval)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
