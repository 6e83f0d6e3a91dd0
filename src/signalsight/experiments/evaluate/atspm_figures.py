"""What ``signalsight atspm --out`` writes: ``atspm``'s tables, the summary, and the Purdue
Coordination Diagram and split monitor of the log (``atspm`` has no figures), drawn from its events
and the measures of :func:`~signalsight.experiments.evaluate.atspm_measures.compute`."""

from __future__ import annotations

import bisect
import itertools
import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from signalsight.experiments.evaluate.atspm_measures import AtspmResult, phases_of

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["draw_pcd", "draw_split_monitor", "write_outputs"]

_TERMINATIONS = {
    4: ("gap-out", "tab:green", "o"),
    5: ("max-out", "tab:red", "^"),
    6: ("force-off", "tab:blue", "s"),
}


def _intervals(raw: pd.DataFrame, phase: int) -> list[tuple[float, str]]:
    """(seconds from the log's start, "G" | "y" | "r") at each of the phase's changes."""
    t0 = raw["TimeStamp"].min()
    codes = {1: "G", 8: "y", 10: "r"}
    ev = raw[(raw["Parameter"] == phase) & raw["EventId"].isin(list(codes))]
    return [
        ((ts - t0).total_seconds(), codes[int(c)])
        for ts, c in zip(ev["TimeStamp"], ev["EventId"], strict=True)
    ]


def _atspm_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("atspm")
    except PackageNotFoundError:
        return "?"


def _panels(n: int, height_in: float) -> tuple[Any, Any]:
    """A figure of ``n`` stacked panels, one per phase."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(n, 1, figsize=(9, height_in * n), squeeze=False)
    return fig, axes[:, 0]


def _finish(fig: Any, result: AtspmResult, path: str | Path, title: str, xlabel: str) -> Path:
    """Title, x label, the footer that says what made the figure; saved and closed."""
    import matplotlib.pyplot as plt

    from signalsight import __version__

    fig.axes[-1].set_xlabel(xlabel)
    fig.suptitle(title.strip(": "), fontsize=11)
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    fig.text(
        0.01,
        0.005,
        f"signalsight atspm {result.log.name} (signalsight {__version__}; atspm "
        f"{_atspm_version()}); arrivals shifted {result.travel_s:g} s",
        fontsize=7,
        color="0.35",
    )
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def draw_pcd(
    result: AtspmResult, path: str | Path, phases: Sequence[int] | None = None, label: str = ""
) -> Path:
    """The Purdue Coordination Diagram: per cycle (each begin of green), the seconds into the
    cycle of every advance-detector actuation (shifted by the travel time), over the green,
    yellow and red of the phase."""
    raw, cfg = result.raw, result.detector_config
    t0 = raw["TimeStamp"].min()
    phases = list(phases or phases_of(raw))
    fig, axes = _panels(len(phases), 2.6)
    for ax, phase in zip(axes, phases, strict=True):
        changes = _intervals(raw, phase)
        starts = [t for t, c in changes if c == "G"]
        if len(starts) < 2:
            ax.set_title(f"phase {phase}: fewer than two cycles")
            continue
        for a, b in itertools.pairwise(starts):
            y_at = next((t for t, c in changes if c == "y" and a < t < b), b)
            r_at = next((t for t, c in changes if c == "r" and a < t < b), b)
            ax.vlines(a, 0, y_at - a, color="tab:green", lw=2)
            ax.vlines(a, y_at - a, r_at - a, color="gold", lw=2)
            ax.vlines(a, r_at - a, b - a, color="tab:red", lw=2, alpha=0.5)
        channels = set(
            cfg.loc[(cfg["Function"] == "Advance") & (cfg["Phase"] == phase), "Parameter"]
        )
        on = raw[(raw["EventId"] == 82) & raw["Parameter"].isin(list(channels))]
        xs, ys = [], []
        for ts in on["TimeStamp"]:
            t = (ts - t0).total_seconds() + result.travel_s
            k = bisect.bisect_right(starts, t) - 1  # the cycle it arrives in (a complete one)
            if 0 <= k < len(starts) - 1:
                xs.append(starts[k])
                ys.append(t - starts[k])
        ax.scatter(xs, ys, s=6, color="black", zorder=3, label="arrivals (advance detector)")
        aog = result.summary.get(str(phase), {}).get("aog")
        title = f"phase {phase}"
        if aog is not None:
            title += f": arrivals on green {100 * aog:.1f} %"
        ax.set_title(title, fontsize=10)
        ax.set_ylabel("s into cycle")
    title = f"Purdue Coordination Diagram: {label}"
    return _finish(fig, result, path, title, "cycle start, s from the log's start")


def draw_split_monitor(
    result: AtspmResult, path: str | Path, phases: Sequence[int] | None = None, label: str = ""
) -> Path:
    """The split monitor: every green of each phase over time, marked by how it ended."""
    raw = result.raw
    t0 = raw["TimeStamp"].min()
    phases = list(phases or phases_of(raw))
    fig, axes = _panels(len(phases), 2.2)
    for ax, phase in zip(axes, phases, strict=True):
        ev = raw[raw["Parameter"] == phase].sort_values("TimeStamp", kind="stable")
        begin = None
        seen: set[int] = set()
        for ts, code in zip(ev["TimeStamp"], ev["EventId"], strict=True):
            t = (ts - t0).total_seconds()
            if code == 1:
                begin = t
            elif code in _TERMINATIONS and begin is not None:
                name, colour, m = _TERMINATIONS[int(code)]
                label_ = None if code in seen else name
                ax.scatter(begin, t - begin, color=colour, marker=m, s=14, label=label_)
                seen.add(int(code))
                begin = None
        ax.set_title(f"phase {phase}", fontsize=10)
        ax.set_ylabel("green, s")
        if seen:
            ax.legend(fontsize=8, loc="upper right")
    return _finish(
        fig, result, path, f"Split monitor: {label}", "green start, s from the log's start"
    )


def write_outputs(
    result: AtspmResult,
    out_dir: str | Path,
    label: str = "",
    phases: Sequence[int] | None = None,
) -> list[Path]:
    """``atspm``'s tables as CSV, the summary as JSON, and the two figures, into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, df in result.tables.items():
        if not df.empty:
            p = out / f"{name}.csv"
            df.to_csv(p, index=False)
            written.append(p)
    known = set(phases_of(result.raw))
    unknown = sorted(set(phases or ()) - known)
    if unknown:
        raise ValueError(
            f"--phases {unknown} have no greens in the log: expected some of {sorted(known)}"
        )
    written.append(draw_pcd(result, out / "pcd.png", phases, label=label))
    written.append(draw_split_monitor(result, out / "split_monitor.png", phases, label=label))
    result.written = [*written, out / "atspm.json"]
    (out / "atspm.json").write_text(json.dumps(result.to_dict(), indent=1) + "\n", encoding="utf-8")
    return result.written
