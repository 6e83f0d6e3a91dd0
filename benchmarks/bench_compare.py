"""Benchmark (not a test): ``compare`` on a local Dask cluster against the same runs in one process.

    python benchmarks/bench_compare.py            # paper scenarios, fixed and smart, 4 seeds

Runs ``signalsight compare --scenarios paper --controllers fixed,smart --seeds 4 --tune-seeds 0``
twice with no store — ``--workers 1`` (one process, one run after another) and ``--workers 2``
(a two-worker local cluster, its start-up included) — and prints both wall times and their ratio.
"""

from __future__ import annotations

import argparse
import os
import time

from signalsight.experiments.compare.core import compare
from signalsight.experiments.compare.scenarios import parse_scenarios


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default="paper")
    parser.add_argument("--controllers", default="fixed,smart")
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    specs = parse_scenarios(args.scenarios)
    controllers = args.controllers.split(",")
    times = {}
    results = {}
    for workers in (1, args.workers):
        started = time.perf_counter()
        results[workers] = compare(
            specs, controllers, seeds=args.seeds, tune_seeds=0, workers=workers
        )
        times[workers] = time.perf_counter() - started
    runs = len(specs) * len(controllers) * args.seeds
    same = results[1].rows == results[args.workers].rows
    print(f"{runs} runs on {os.cpu_count()} cores; identical rows: {same}")
    print(f"one process:        {times[1]:7.1f} s")
    print(f"{args.workers}-worker cluster:   {times[args.workers]:7.1f} s")
    print(f"speed-up:           {times[1] / times[args.workers]:7.2f} x")


if __name__ == "__main__":
    main()
