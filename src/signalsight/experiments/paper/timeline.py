"""The signal timeline of one run: phases over time, greens per cycle, measured flows."""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["timeline_figure"]

_COLOURS = {"green": "#1a9850", "amber": "#fdae61", "all_red": "#d73027", "red": "#d73027"}


def _intervals(
    transitions: list[tuple[float, int, str]], end_s: float, n_roads: int
) -> list[list[tuple[float, float, str]]]:
    """Per road, ``(start_s, duration_s, colour name)`` spans from the sequencer's transitions."""
    spans: list[list[tuple[float, float, str]]] = [[] for _ in range(n_roads)]
    for i, (t, stage, interval) in enumerate(transitions):
        nxt = transitions[i + 1][0] if i + 1 < len(transitions) else end_s
        for road in range(n_roads):
            if road == stage and interval in ("green", "amber"):
                spans[road].append((t, nxt - t, interval))
            else:
                spans[road].append((t, nxt - t, "red"))
    return spans


def timeline_figure(run: dict[str, Any], path: Path, *, title: str = "") -> Path:
    """Draw ``run`` (a :meth:`RunResult.to_dict`-like mapping with ``transitions``, ``cycles``,
    ``plans``, ``duration_s``) into ``path`` (PNG): three panels sharing the time axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.patches
    import matplotlib.pyplot as plt

    end_s = float(run["duration_s"])
    transitions = [tuple(t) for t in run["transitions"]]
    n_roads = 2
    fig, axes = plt.subplots(
        3, 1, figsize=(10, 6.5), dpi=110, sharex=True, gridspec_kw={"height_ratios": [1, 2, 2]}
    )
    ax = axes[0]
    for road, spans in enumerate(_intervals(transitions, end_s, n_roads)):
        ax.broken_barh(
            [(s, d) for s, d, _ in spans],
            (road - 0.4, 0.8),
            facecolors=[_COLOURS[c] for _, _, c in spans],
        )
    ax.set_yticks(range(n_roads), [f"road {r}" for r in range(n_roads)])
    ax.set_ylim(-0.6, n_roads - 0.4)
    ax.set_xlim(0, end_s)
    handles = [
        matplotlib.patches.Patch(color=_COLOURS[k], label=k) for k in ("green", "amber", "red")
    ]
    ax.legend(
        handles=handles,
        fontsize=8,
        loc="lower right",
        bbox_to_anchor=(1.0, 1.0),
        ncols=3,
        frameon=False,
    )
    ax.set_title(title or "signal timeline", loc="left")

    ax = axes[1]
    cycles = run.get("cycles") or []
    for road in range(n_roads):
        xs = [c["start_s"] for c in cycles if len(c["greens_s"]) > road]
        ys = [c["greens_s"][road] for c in cycles if len(c["greens_s"]) > road]
        if ys:  # each cycle's value holds until the next cycle starts (the last: the run's end)
            ax.step([*xs, end_s], [*ys, ys[-1]], where="post", label=f"green road {road}")
    if cycles:
        ax.step(
            [*(c["start_s"] for c in cycles), end_s],
            [*(c["cycle_s"] for c in cycles), cycles[-1]["cycle_s"]],
            where="post",
            color="black",
            linestyle="--",
            label="cycle",
        )
    ax.set_ylabel("seconds per cycle")
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)

    ax = axes[2]
    plans = run.get("plans") or []
    for road in range(n_roads):
        pts = [
            (p["t_s"], p["flows_veh_h"][road])
            for p in plans
            if p.get("flows_veh_h") and p["flows_veh_h"][road] is not None
        ]
        if pts:
            ax.plot(*zip(*pts, strict=True), marker="o", markersize=3, label=f"road {road}")
    ax.set_ylabel("measured flow (veh/h)")
    ax.set_xlabel("time (s)")
    ax.grid(alpha=0.3)
    if plans:
        ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
