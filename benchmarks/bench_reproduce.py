"""Benchmark (not a test): where a vision run of ``signalsight reproduce`` spends its time.

    python benchmarks/bench_reproduce.py                      # 4 vision runs of 120 s, one core
    python benchmarks/bench_reproduce.py --groups 80/20 --duration 300
    python benchmarks/bench_reproduce.py --from results/results.json   # a finished reproduce

Runs the paper's smart controller and our look-ahead controller through the cameras (the vision
sensor: four rendered cameras at 5 frames/s → bundled detector → ByteTrack → the two-sector
counter) on the given groups, one run after another in this process, and prints for each run
the seconds spent per stage — render, detect, track, count (counters, zones, approach view),
SUMO (its steps) and control (everything else: the controller, the guard, metrics) — then the
median per stage in ms per camera frame, and what that makes of the default ``reproduce --out
results`` (14 vision runs of 900 s) on this machine's cores. ``--from`` reads the same figures from
a ``results.json`` instead of running anything.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from signalsight.experiments.paper.results_page import STAGES, distinct_runs

DEFAULT_VISION_FRAMES = 14 * 900 * 5 * 4  # reproduce's default: 14 vision runs of 900 s, 4 cameras


def _run(groups: list[str], controllers: list[str], duration: float, seed: int) -> list[dict]:
    from signalsight.experiments.paper.groups import paper_groups
    from signalsight.experiments.paper.reproduce import row_for
    from signalsight.sim.network import build_two_ring_network
    from signalsight.sim.runner import RunConfig, run_ring
    from signalsight.sim.scenario import RingScenario

    by_name = {g.group: g for g in paper_groups()}
    net = build_two_ring_network()
    rows = []
    for name in groups:
        g = by_name[name]
        for controller in controllers:
            config = replace(
                RunConfig(duration_s=duration, seed=seed),
                controller=controller,
                sensor="vision",
                fixed_greens_s=g.fixed_greens_s,
            )
            result = run_ring(RingScenario(g.left, g.right, label=g.group), net, config)
            row = row_for(g, result)
            rows.append(row)
            _print_run(row)
    return rows


def _print_run(row: dict[str, Any]) -> None:
    t = row["vision"]["timings_s"]
    stages = "  ".join(f"{s.removesuffix('_s')} {t.get(s, 0.0):6.1f}" for s in STAGES)
    print(
        f"{row['group']:>6} {row['controller']:<10} {row['duration_s']:5.0f} s sim  "
        f"{int(t['frames']):6d} frames  wall {row['wall_s']:6.1f} s  {stages}",
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--groups", default="0.100,80/20", help="paper groups, comma-separated")
    parser.add_argument("--controllers", default="smart,lookahead")
    parser.add_argument("--duration", type=float, default=120.0, help="simulated s per run")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--from", dest="source", type=Path, help="a reproduce results.json")
    args = parser.parse_args()
    if args.source is not None:
        data = json.loads(args.source.read_text(encoding="utf-8"))
        rows = [r for r in distinct_runs(data["rows"]) if r.get("vision")]
        for row in rows:
            _print_run(row)
        command = data.get("provenance", {}).get("command", "?")
    else:
        rows = _run(args.groups.split(","), args.controllers.split(","), args.duration, args.seed)
        command = " ".join(sys.argv)
    if not rows:
        sys.exit("no vision runs")
    per_frame = {
        s: statistics.median(
            1000 * float(r["vision"]["timings_s"].get(s, 0.0)) / r["vision"]["timings_s"]["frames"]
            for r in rows
        )
        for s in STAGES
    }
    total = sum(per_frame.values())
    print(f"\n{len(rows)} vision runs ({command}); median ms per camera frame by stage:")
    for s in STAGES:
        share = 100 * per_frame[s] / total
        print(f"  {s.removesuffix('_s'):<8} {per_frame[s]:7.2f} ms  ({share:4.1f} %)")
    print(f"  {'all':<8} {total:7.2f} ms")
    cores = os.cpu_count() or 1
    cpu_s = total * DEFAULT_VISION_FRAMES / 1000
    print(
        f"reproduce --out results (14 vision runs x 900 s x 4 cameras x 5 frames/s = "
        f"{DEFAULT_VISION_FRAMES} frames): {cpu_s / 60:.0f} CPU-min of vision, about "
        f"{cpu_s / 60 / cores:.0f} min of wall on {cores} cores"
    )


if __name__ == "__main__":
    main()
