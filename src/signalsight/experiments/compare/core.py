"""A comparison: tune the baselines on tuning seeds, run every controller on every scenario over
the evaluation seeds, and summarise with paired statistics."""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from signalsight.experiments.compare.engine import Failure, run_tasks
from signalsight.experiments.compare.scenarios import ScenarioSpec
from signalsight.experiments.compare.stats import (
    MIN_SEEDS,
    bootstrap_mean,
    holm,
    holm_levels,
    paired_difference,
)
from signalsight.experiments.compare.tasks import BEST_FIXED, Store, Task, metric_of
from signalsight.experiments.compare.tuning import (
    TUNE_SEED_BASE,
    TUNED,
    Candidate,
    JunctionFacts,
    candidates,
)
from signalsight.sim.run_types import SENSORS, SensorKind

__all__ = ["Comparison", "check_request", "compare"]

Progress = Callable[[str, int, int, Task], None]


@dataclass
class Comparison:
    """What ``compare`` found: one row per scenario × controller, the tuning, the failures."""

    reference: str
    metric: str | None
    seeds: list[int]
    tune_seeds: list[int]
    sensor: str
    rows: list[dict[str, Any]]
    tuning: dict[str, dict[str, Any]] = field(default_factory=dict)
    failures: list[Failure] = field(default_factory=list)
    wall_s: float = 0.0
    rules: str = "paper"

    def to_dict(self) -> dict[str, Any]:
        return {
            "reference": self.reference,
            "metric": self.metric or "sumo_time_loss_per_pass_s (rings) / mean_time_loss_s",
            "rules": self.rules,
            "seeds": self.seeds,
            "tune_seeds": self.tune_seeds,
            "sensor": self.sensor,
            "rows": self.rows,
            "tuning": self.tuning,
            "failures": [f.to_dict() for f in self.failures],
            "wall_s": self.wall_s,
        }


def check_request(
    names: Sequence[str],
    reference: str,
    *,
    seeds: int = 1,
    tune_seeds: int = 0,
    sensor: str = "truth",
    workers: int = 0,
    rules: str = "paper",
    specs: Sequence[ScenarioSpec] = (),
) -> None:
    """Raise a one-line ``ValueError`` for an unknown controller or reference, a bad count, or a
    request that cannot work (seeds that overlap, a sensor or rule set a run cannot take)."""
    from signalsight.sim.controllers import CONTROLLERS
    from signalsight.sim.rulesets import get_rule_set

    get_rule_set(rules)
    if rules == "resco" and sensor == SensorKind.VISION:
        raise ValueError(
            "--rules resco steps SUMO at 1 s, as RESCO does, and the cameras need 0.2 s: "
            "use --sensor truth with it"
        )
    rings = [s.name for s in specs if s.is_ring]
    if rules != "paper" and rings:
        raise ValueError(
            f"--rules {rules} is for SUMO junctions, not the rings ({', '.join(rings)}): "
            "give a junction (four-arm, FILE.toml) or leave --rules out"
        )

    known = [*CONTROLLERS, BEST_FIXED]
    for name in names:
        if name not in known:
            raise ValueError(f"unknown controller {name!r}: expected one of {', '.join(known)}")
    if not names:
        raise ValueError("expected at least one controller in --controllers, got none")
    if reference not in names:
        raise ValueError(
            f"--reference {reference!r} must be one of --controllers ({', '.join(names)})"
        )
    if seeds <= 0:
        raise ValueError(f"--seeds must be >= 1, got {seeds}")
    if tune_seeds < 0:
        raise ValueError(f"--tune-seeds must be >= 0, got {tune_seeds}")
    if sensor not in SENSORS:
        raise ValueError(f"--sensor must be one of {', '.join(SENSORS)}, got {sensor!r}")
    if workers < 0:
        raise ValueError(f"--workers must be >= 0, got {workers}")
    if tune_seeds and seeds > TUNE_SEED_BASE:
        last = TUNE_SEED_BASE + tune_seeds - 1
        raise ValueError(
            f"--seeds {seeds} (evaluation seeds 0-{seeds - 1}) overlaps the tuning seeds "
            f"{TUNE_SEED_BASE}-{last}: expected --seeds <= {TUNE_SEED_BASE}"
        )
    if sensor == SensorKind.VISION:
        from signalsight.sim.controllers import get_controller

        blind = [
            n
            for n in names
            if get_controller("fixed" if n == BEST_FIXED else n).camera_input is None
        ]
        if blind:
            raise ValueError(
                f"--sensor vision: {', '.join(blind)} cannot take camera input (SUMO's own "
                "detectors only): leave it out of --controllers or use --sensor truth"
            )


def _tune(
    specs: Sequence[ScenarioSpec],
    controllers: Sequence[str],
    tune_seeds: list[int],
    duration_s: float,
    metric: str | None,
    run: Callable[[list[Task], str], tuple[dict[str, dict[str, Any]], list[Failure]]],
    rules: str = "paper",
) -> dict[tuple[str, str], tuple[Candidate, dict[str, Any]]]:
    tuned = [c for c in controllers if c in TUNED]
    if not tuned or not tune_seeds:
        return {}
    plan: dict[tuple[str, str], list[tuple[Candidate, list[Task]]]] = {}
    with tempfile.TemporaryDirectory(prefix="signalsight-facts-") as tmp:
        for spec in specs:
            facts = JunctionFacts.of(spec, tmp) if BEST_FIXED in tuned else None
            for name in tuned:
                grid = candidates(name, facts)
                plan[(spec.name, name)] = [
                    (
                        cand,
                        [
                            Task(
                                spec,
                                name,
                                seed,
                                "truth",
                                cand.options,
                                cand.greens_s,
                                duration_s,
                                "tune",
                                rules=rules,
                            )
                            for seed in tune_seeds
                        ],
                    )
                    for cand in grid
                ]
    tasks = [t for entries in plan.values() for _, ts in entries for t in ts]
    rows, _ = run(tasks, "tuning")
    best: dict[tuple[str, str], tuple[Candidate, dict[str, Any]]] = {}
    for key, entries in plan.items():
        scores = []
        for cand, ts in entries:
            got = [metric_of(rows[t.key()], metric) for t in ts if t.key() in rows]
            scores.append((float(np.mean(got)) if len(got) == len(ts) else np.inf, cand))
        score, cand = min(scores, key=lambda x: x[0])
        best[key] = (
            cand,
            {
                "setting": cand.to_dict(),
                "score": score,
                "grid_size": len(entries),
                "tried": len([s for s, _ in scores if np.isfinite(s)]),
            },
        )
    return best


def compare(
    specs: Sequence[ScenarioSpec],
    controllers: Sequence[str],
    *,
    seeds: int,
    tune_seeds: int = 2,
    sensor: str = "truth",
    reference: str = "fixed",
    metric: str | None = None,
    duration_s: float = 900.0,
    workers: int = 0,
    address: str | None = None,
    store: Store | None = None,
    progress: Progress | None = None,
    vision: tuple[tuple[str, Any], ...] = (),
    fixed_options: dict[str, tuple[tuple[str, Any], ...]] | None = None,
    atspm: bool = False,
    hires_dir: str | None = None,
    rules: str = "paper",
) -> Comparison:
    """Tune, evaluate and summarise (see the package docstring). Controllers that read no
    camera (fixed plans) are evaluated with the truth sensor under ``sensor="vision"`` too:
    their runs are the same, without the rendering. ``fixed_options`` (controller name → option
    pairs) are set on top of the tuned setting in the evaluation runs only (ablations: the same
    tuned controller, one input changed). ``rules``: the runs' rule set (``resco``: RESCO's
    step, yellow and decision step; :mod:`signalsight.sim.rulesets`)."""
    from signalsight.sim.controllers import get_controller

    check_request(
        controllers,
        reference,
        seeds=seeds,
        tune_seeds=tune_seeds,
        sensor=sensor,
        workers=workers,
        rules=rules,
        specs=specs,
    )
    started = time.perf_counter()
    failures: list[Failure] = []

    def run(tasks: list[Task], label: str) -> tuple[dict[str, dict[str, Any]], list[Failure]]:
        cb = None if progress is None else (lambda d, n, t: progress(label, d, n, t))
        rows, failed = run_tasks(tasks, workers=workers, address=address, store=store, progress=cb)
        failures.extend(failed)
        return rows, failed

    eval_seeds = list(range(seeds))
    tune_list = [TUNE_SEED_BASE + k for k in range(tune_seeds)]
    best = _tune(specs, controllers, tune_list, duration_s, metric, run, rules)
    tasks: dict[tuple[str, str], list[Task]] = {}
    for spec in specs:
        for name in controllers:
            cand = best.get((spec.name, name), (Candidate(), {}))[0]
            if name == BEST_FIXED and cand.greens_s is None:
                raise ValueError("best-fixed needs --tune-seeds >= 1 to find its plan")
            options = cand.options
            extra = (fixed_options or {}).get(name, ())
            if extra:
                options = tuple({**dict(cand.options), **dict(extra)}.items())
            blind = get_controller("fixed" if name == BEST_FIXED else name).camera_input
            run_sensor = "truth" if blind == "nothing" else sensor
            tasks[(spec.name, name)] = [
                Task(
                    spec,
                    name,
                    s,
                    run_sensor,
                    options,
                    cand.greens_s,
                    duration_s,
                    "eval",
                    vision if run_sensor == SensorKind.VISION else (),
                    atspm,
                    hires_dir,
                    rules,
                )
                for s in eval_seeds
            ]
    rows, _ = run([t for ts in tasks.values() for t in ts], "evaluating")
    summary = _summarise(specs, controllers, tasks, rows, reference, metric, sensor, best)
    return Comparison(
        reference=reference,
        metric=metric,
        seeds=eval_seeds,
        tune_seeds=tune_list,
        sensor=sensor,
        rows=summary,
        tuning={f"{s} / {c}": info for (s, c), (_, info) in best.items()},
        failures=failures,
        wall_s=time.perf_counter() - started,
        rules=rules,
    )


def _summarise(
    specs: Sequence[ScenarioSpec],
    controllers: Sequence[str],
    tasks: dict[tuple[str, str], list[Task]],
    rows: dict[str, dict[str, Any]],
    reference: str,
    metric: str | None,
    sensor: str,
    best: dict[tuple[str, str], tuple[Candidate, dict[str, Any]]],
) -> list[dict[str, Any]]:
    out: dict[tuple[str, str], dict[str, Any]] = {}
    values: dict[tuple[str, str], dict[int, float]] = {}
    for (scenario, name), ts in tasks.items():
        got = {t.seed: rows[t.key()] for t in ts if t.key() in rows}
        values[(scenario, name)] = {s: metric_of(r, metric) for s, r in got.items()}
        v = list(values[(scenario, name)].values())
        iv = bootstrap_mean(v) if len(v) >= MIN_SEEDS else None
        out[(scenario, name)] = {
            "scenario": scenario,
            "controller": name,
            "sensor": sensor,
            "n_seeds": len(v),
            "mean": float(np.mean(v)) if v else None,
            "ci_low": None if iv is None else iv.low,
            "ci_high": None if iv is None else iv.high,
            "diff_vs_reference": None,
            "diff_ci_low": None,
            "diff_ci_high": None,
            "p_value": None,
            "p_holm": None,
            "significant": None,
            "note": "too few seeds" if v and len(v) < MIN_SEEDS else None,
            "mean_stops": _mean(got, "mean_stops"),
            "mean_waiting_time_s": _mean(got, "mean_waiting_time_s"),
            "throughput_veh_h": _mean(got, "throughput_veh_h"),
            **_atspm_means(got),
            "guard_violations": int(sum(r.get("guard_violations", 0) for r in got.values())),
            "service_overrides": int(sum(r.get("service_overrides", 0) for r in got.values())),
            "tuned": best[(scenario, name)][1]["setting"] if (scenario, name) in best else None,
        }
    for name in controllers:
        if name == reference:
            continue
        tests = []
        for spec in specs:
            mine, ref = values[(spec.name, name)], values[(spec.name, reference)]
            common = sorted(set(mine) & set(ref))
            a, b = [mine[s] for s in common], [ref[s] for s in common]
            if len(common) >= MIN_SEEDS:
                tests.append((spec.name, a, b))
            elif common:  # the difference without an interval or a test
                out[(spec.name, name)]["diff_vs_reference"] = float(np.mean(a) - np.mean(b))
        if not tests:
            continue
        p_values = [paired_difference(a, b)[1] for _, a, b in tests]
        adjusted, _ = holm(p_values)
        rejected, alphas = holm_levels(p_values)
        for (scenario, a, b), p, p_adj, reject, alpha in zip(
            tests, p_values, adjusted, rejected, alphas, strict=True
        ):
            # drawn at the level of the Holm step that decided it: it excludes 0 iff rejected
            iv, _ = paired_difference(a, b, level=1 - alpha)
            out[(scenario, name)].update(
                diff_vs_reference=iv.mean,
                diff_ci_low=iv.low,
                diff_ci_high=iv.high,
                diff_ci_level=1 - alpha,
                p_value=p,
                p_holm=p_adj,
                significant=reject,
            )
    return [out[(s.name, c)] for s in specs for c in controllers]


def _atspm_means(rows: dict[int, dict[str, Any]]) -> dict[str, float | None]:
    """Arrivals on green and split failures over the seeds (with SUMO's truth of each)."""
    keys = ("aog", "aog_truth", "split_failure_rate", "split_failure_rate_truth")
    got = [r["atspm"] for r in rows.values() if isinstance(r.get("atspm"), dict)]
    if not got:
        return {}
    out: dict[str, float | None] = {}
    for k in keys:
        xs = [float(g[k]) for g in got if isinstance(g.get(k), (int, float))]
        out[k] = float(np.mean(xs)) if xs else None
    return out


def _mean(rows: dict[int, dict[str, Any]], key: str) -> float | None:
    xs = [float(r[key]) for r in rows.values() if isinstance(r.get(key), (int, float))]
    return float(np.mean(xs)) if xs else None
