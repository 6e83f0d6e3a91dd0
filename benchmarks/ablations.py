"""The ablations of docs/compare.md: what each part of the camera pipeline is worth to `lookahead`.

On one paper group (default 80/20), `lookahead` is tuned once on the tuning seeds (truth sensor, the
grid `compare` searches), and that one tuned controller then runs on the evaluation seeds with one
thing changed at a time:

- ``clean``: through the cameras (bundled detector, day), the reference of every row;
- ``truth``: SUMO's own queues and arrivals instead of the cameras;
- ``miss10`` / ``miss5``: 10 % / 5 % of the detections lost (seeded, inside the sensor);
- ``counts``: the cameras' stop-line counts only, no view of the approach
  (``lookahead:inputs=counts``);
- ``latency``: every frame processed 0.6 s late (three frames at 5 fps).

Every row is paired by seed with ``clean``: a studentised bootstrap interval of the mean
difference, the test it inverts, Holm's step-down over the rows (an interval is drawn at the level
of Holm's step, so it excludes 0 exactly when Holm rejects). Runs go to a store (``--out``), so an
interrupted sweep resumes where it stopped, and the runs are ordered seed by seed, so a partial
sweep is still paired.

    python benchmarks/ablations.py --seeds 10 --out abl          # 50 camera runs + 10 truth runs
    python benchmarks/ablations.py --seeds 10 --out abl --report  # the table from the store only
    python benchmarks/ablations.py --seeds 10 --out abl2 --variants clean  # one row, e.g. new code
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from signalsight.experiments.compare import core, stats
from signalsight.experiments.compare.engine import run_tasks
from signalsight.experiments.compare.scenarios import parse_scenarios
from signalsight.experiments.compare.tasks import Store, Task, metric_of
from signalsight.provenance import build_identity

VARIANTS: dict[str, dict[str, Any]] = {
    "clean": {"label": "clean vision (bundled detector, day)"},
    "truth": {"label": "truth sensor (SUMO's queues and arrivals)", "sensor": "truth"},
    "miss10": {"label": "10 % of detections missed", "vision": (("miss_rate", 0.1),)},
    "miss5": {"label": "5 % of detections missed", "vision": (("miss_rate", 0.05),)},
    "counts": {
        "label": "counts only (queues estimated from the stop-line counts)",
        "options": (("inputs", "counts"),),
    },
    "latency": {
        "label": "0.6 s latency (each frame processed once the frame 0.6 s later has come)",
        "vision": (("latency_s", 0.6),),
    },
}


def _tuned(spec: Any, tune_seeds: int, duration_s: float, store: Store) -> tuple[Any, ...]:
    """The tuned setting of `lookahead` on ``spec``, as `compare` finds it (truth, tuning seeds)."""

    def run(tasks: list[Task], label: str) -> tuple[dict[str, dict[str, Any]], list[Any]]:
        return run_tasks(tasks, workers=0, store=store)

    seeds = [core.TUNE_SEED_BASE + k for k in range(tune_seeds)]
    best = core._tune([spec], ["lookahead"], seeds, duration_s, None, run)
    cand, info = best[(spec.name, "lookahead")]
    print(f"tuned lookahead on {spec.name}: {info['setting']} (score {info['score']:.2f})")
    return tuple(cand.options)


def _tasks(
    spec: Any, options: tuple[Any, ...], seeds: int, duration_s: float
) -> dict[str, list[Task]]:
    out: dict[str, list[Task]] = {name: [] for name in VARIANTS}
    for seed in range(seeds):  # seed by seed: a partial sweep stays paired
        for name, v in VARIANTS.items():
            sensor = v.get("sensor", "vision")
            opts = tuple({**dict(options), **dict(v.get("options", ()))}.items())
            vision = v.get("vision", ()) if sensor == "vision" else ()
            out[name].append(
                Task(spec, "lookahead", seed, sensor, opts, None, duration_s, "eval", vision)
            )
    return out


def summarise(
    tasks: dict[str, list[Task]], rows: dict[str, dict[str, Any]]
) -> list[dict[str, Any]]:
    """One row per variant, paired with ``clean`` over the seeds both have."""
    value = {
        name: {t.seed: metric_of(rows[t.key()], None) for t in ts if t.key() in rows}
        for name, ts in tasks.items()
    }
    counting = {
        name: [rows[t.key()].get("counting_accuracy") for t in ts if t.key() in rows]
        for name, ts in tasks.items()
    }
    clean = value["clean"]
    diffs: dict[str, tuple[list[float], list[float]]] = {}
    for name in VARIANTS:
        if name == "clean":
            continue
        common = sorted(set(value[name]) & set(clean))
        diffs[name] = ([value[name][s] for s in common], [clean[s] for s in common])
    tested = [n for n, (a, _) in diffs.items() if len(a) >= stats.MIN_SEEDS]
    ps = {n: stats.paired_difference(*diffs[n])[1] for n in tested}
    rejected, levels = stats.holm_levels([ps[n] for n in tested]) if tested else ([], [])
    out = []
    for name, v in VARIANTS.items():
        vals = list(value[name].values())
        acc = [a for a in counting[name] if isinstance(a, (int, float))]
        row: dict[str, Any] = {
            "variant": name,
            "label": v["label"],
            "n_seeds": len(vals),
            "mean": float(np.mean(vals)) if vals else None,
            "counting_accuracy_min": min(acc) if acc else None,
            "counting_accuracy_max": max(acc) if acc else None,
        }
        if name in diffs:
            a, b = diffs[name]
            row["n_pairs"] = len(a)
            row["diff"] = float(np.mean(np.subtract(a, b))) if a else None
            row["clean_mean_paired"] = float(np.mean(b)) if b else None
            if name in tested:
                i = tested.index(name)
                iv, _ = stats.paired_difference(a, b, level=1 - levels[i])
                row.update(
                    ci_low=iv.low,
                    ci_high=iv.high,
                    level=1 - levels[i],
                    p=ps[name],
                    significant=rejected[i],
                )
            else:
                row["note"] = "too few seeds"
        out.append(row)
    return out


def markdown(summary: list[dict[str, Any]], metric: str) -> str:
    lines = [
        f"| variant | seeds | {metric} | change against clean vision | counting |",
        "|---|---:|---:|---:|---:|",
    ]
    for r in summary:
        mean = "—" if r["mean"] is None else f"{r['mean']:.2f}"
        if r["variant"] == "clean" or r.get("diff") is None:
            change = "—"
        elif "ci_low" in r:
            rel = 100 * r["diff"] / r["clean_mean_paired"]
            mark = "†" if r["significant"] else ""
            change = (
                f"{r['diff']:+.2f}{mark} [{r['ci_low']:+.2f}, {r['ci_high']:+.2f}] ({rel:+.1f} %)"
                f" at {100 * r['level']:.1f} %"
            )
        else:
            change = f"{r['diff']:+.2f}; too few seeds for an interval"
        acc = r["counting_accuracy_min"]
        counting = (
            "—" if acc is None else f"{100 * acc:.1f}–{100 * r['counting_accuracy_max']:.1f} %"
        )
        lines.append(f"| {r['label']} | {r['n_seeds']} | {mean} | {change} | {counting} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="80/20", help="a paper group (default 80/20)")
    ap.add_argument("--seeds", type=int, default=10, help="evaluation seeds 0..K-1 (default 10)")
    ap.add_argument("--tune-seeds", type=int, default=2, help="tuning seeds 1000.. (default 2)")
    ap.add_argument("--duration", type=float, default=900.0, help="simulated s per run")
    ap.add_argument("--workers", type=int, default=0, help="Dask workers (0: one per core)")
    ap.add_argument("--out", type=Path, required=True, help="the store and ablations.json")
    ap.add_argument("--report", action="store_true", help="no runs: the table from the store")
    ap.add_argument(
        "--variants",
        default=",".join(VARIANTS),
        help=f"comma-separated variants to run (default all: {','.join(VARIANTS)})",
    )
    a = ap.parse_args(argv)
    chosen = [v.strip() for v in a.variants.split(",") if v.strip()]
    unknown = sorted(set(chosen) - set(VARIANTS))
    if unknown or not chosen:
        ap.error(f"--variants expects names among {', '.join(VARIANTS)}, got {a.variants!r}")
    started = time.perf_counter()
    (spec,) = parse_scenarios(a.scenario)
    store = Store(a.out)
    options = _tuned(spec, a.tune_seeds, a.duration, store)
    tasks = _tasks(spec, options, a.seeds, a.duration)
    flat = [
        t
        for seed in range(a.seeds)
        for name, ts in tasks.items()
        if name in chosen
        for t in ts
        if t.seed == seed
    ]
    if a.report:
        rows = {t.key(): r for t in flat if (r := store.get(t)) is not None}
    else:

        def progress(done: int, total: int, task: Task) -> None:
            print(
                f"[{done}/{total}] {task.describe()} {task.sensor} {dict(task.vision)}",
                file=sys.stderr,
                flush=True,
            )

        rows, failures = run_tasks(flat, workers=a.workers, store=store, progress=progress)
        for f in failures:
            print(f"failed: {f}", file=sys.stderr)
    summary = summarise(tasks, rows)
    table = markdown(summary, "time loss per pass (s)")
    print(table)
    record = {
        "command": " ".join(["python", "benchmarks/ablations.py", *(argv or sys.argv[1:])]),
        "scenario": spec.name,
        "seeds": list(range(a.seeds)),
        "tune_seeds": [core.TUNE_SEED_BASE + k for k in range(a.tune_seeds)],
        "tuned": dict(options),
        "build": build_identity(vision=True),
        "rows": summary,
        "wall_s": time.perf_counter() - started,
    }
    (a.out / "ablations.json").write_text(json.dumps(record, indent=2, default=str) + "\n")
    (a.out / "ablations.md").write_text(table + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
