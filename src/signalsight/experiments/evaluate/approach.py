"""``signalsight evaluate approach``: how well the cameras see queues and arriving vehicles.

For each condition and eval seed, one closed-loop run of the paper's rings with the look-ahead
controller on the vision sensor; once a second the cameras' view of each approach (halted
vehicles, queue length, arrival times of the moving vehicles, stop-zone occupancy) is scored
against SUMO's truth at the same instant (:mod:`signalsight.sim.approach_eval`). Errors are
pooled over seeds and lanes per condition.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

from signalsight.experiments.paper.groups import find_group
from signalsight.experiments.paper.reproduce import Job, Progress, run_jobs
from signalsight.sim.network import build_two_ring_network
from signalsight.sim.run_types import RunConfig
from signalsight.sim.scenario import RingScenario
from signalsight.vision.sensor import VisionConfig

__all__ = ["ApproachRun", "approach_from_options", "evaluate_approach", "pool_errors"]


def pool_errors(parts: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Errors of several runs pooled: means weighted by their sample counts, counts summed.

    >>> a = {"samples": 10, "queue_veh_mae": 0.2, "arrivals_matched": 5, "arrival_s_mae": 1.0,
    ...      "arrivals_missed": 1, "arrivals_unmatched": 0}
    >>> b = {"samples": 30, "queue_veh_mae": 0.6, "arrivals_matched": 15, "arrival_s_mae": 0.5,
    ...      "arrivals_missed": 2, "arrivals_unmatched": 3}
    >>> p = pool_errors([a, b]); p["queue_veh_mae"], p["arrival_s_mae"], p["arrivals_missed"]
    (0.5, 0.625, 3)
    """
    out: dict[str, Any] = {}
    for key in ("samples", "arrivals_matched", "arrivals_missed", "arrivals_unmatched"):
        out[key] = sum(int(p.get(key) or 0) for p in parts)
    weights = {
        "queue_veh_mae": "samples",
        "queue_m_mae": "samples",
        "mean_true_queue_veh": "samples",
        "mean_seen_queue_veh": "samples",
        "occupancy_mae": "samples",
        "arrival_s_mae": "arrivals_matched",
    }
    for key, by in weights.items():
        pairs = [(p[key], p.get(by) or 0) for p in parts if p.get(key) is not None]
        total = sum(w for _, w in pairs)
        out[key] = round(sum(v * w for v, w in pairs) / total, 3) if total else None
    return out


def evaluate_approach(
    groups: Sequence[str],
    conditions: Sequence[str],
    seeds: Sequence[int],
    *,
    duration_s: float = 300.0,
    controller: str = "lookahead",
    vision: VisionConfig | None = None,
    workers: int = 0,
    progress: Progress | Callable[[int, int, Job], None] | None = None,
) -> list[dict[str, Any]]:
    """One row per condition: the pooled errors and the counting accuracy of its runs."""
    base = vision or VisionConfig()
    jobs: list[tuple[str, Job]] = []
    for condition in conditions:
        for name in groups:
            g = find_group(name)
            for seed in seeds:
                cfg = RunConfig(
                    controller=controller,
                    sensor="vision",
                    duration_s=duration_s,
                    seed=seed,
                    fixed_greens_s=g.fixed_greens_s,
                    vision=replace(base, condition=condition),
                )
                jobs.append((condition, Job(RingScenario(g.left, g.right, label=g.group), cfg)))
    results = run_jobs(
        [j for _, j in jobs], build_two_ring_network(), workers=workers, progress=progress
    )
    rows = []
    for condition in conditions:
        runs = [results[j.key] for c, j in jobs if c == condition]
        errors = [r.vision["approach_errors"] for r in runs if r.vision]
        accuracy = [r.counting_accuracy for r in runs if r.counting_accuracy is not None]
        rows.append(
            {
                "condition": condition,
                "runs": len(runs),
                **pool_errors([e for e in errors if e]),
                "counting_accuracy": (
                    round(sum(accuracy) / len(accuracy), 4) if accuracy else None
                ),
            }
        )
    return rows


@dataclass(frozen=True)
class ApproachRun:
    """The groups and seeds ``evaluate approach`` ran and its rows, one per condition."""

    groups: list[str]
    seeds: tuple[int, ...]
    rows: list[dict[str, Any]]


def approach_from_options(
    groups: Sequence[str],
    conditions: Sequence[str],
    seeds: Sequence[int],
    *,
    duration: float = 300.0,
    controller: str = "lookahead",
    miss_rate: float = 0.0,
    latency: float = 0.0,
    geometry: str = "exact",
    jobs: int = 0,
    progress: Progress | None = None,
) -> ApproachRun:
    """The ``evaluate approach`` options (groups, conditions, seeds) checked and run; the runs
    reported to ``progress`` (see :func:`~signalsight.experiments.paper.reproduce.run_jobs`).

    Raises:
        ValueError: an unknown group or condition, a controller that reads no approach view.
    """
    from signalsight.sim.controllers import get_controller
    from signalsight.vision.render import CONDITION_NAMES

    names = list(groups)
    for name in names:
        find_group(name)
    conds = list(conditions)
    for c in conds:
        if c not in CONDITION_NAMES:
            raise ValueError(
                f"--conditions: expected some of {', '.join(CONDITION_NAMES)}, got {c!r}"
            )
    if not get_controller(controller).needs_queues:
        raise ValueError(
            f"--controller {controller!r} reads no approach view: expected one that does, "
            "e.g. lookahead, sotl, max-pressure"
        )
    vision = VisionConfig(miss_rate=miss_rate, latency_s=latency, geometry=geometry)
    seed_list = tuple(seeds)
    rows = evaluate_approach(
        names,
        conds,
        seed_list,
        duration_s=duration,
        controller=controller,
        vision=vision,
        workers=jobs,
        progress=progress,
    )
    return ApproachRun(names, seed_list, rows)
