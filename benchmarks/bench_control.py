"""Milliseconds per control tick of the camera controllers, on one core.

Records what a controller is given at every tick of a real run (the truth sensor's queues and
arrivals; the same fields as the cameras'), then replays those ticks through a fresh controller
and times each ``decide`` call. Prints the median, p99 and max per scenario: the target is at most
2 ms per tick, so that the cameras stay the only real cost.

    python benchmarks/bench_control.py [--controllers lookahead,sotl,max-pressure] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from signalsight.provenance import provenance
from signalsight.sim.runner import RunConfig, run
from signalsight.sim.scenario import RingScenario


def _scenarios(tmp: Path) -> list[tuple[str, object, float]]:
    from dataclasses import replace

    from signalsight.sim.fourarm import build_four_arm
    from signalsight.sim.netscenario import load_sumocfg

    built = build_four_arm(tmp / "four-arm", end_s=900.0)
    four = replace(load_sumocfg(built.sumocfg, warmup_s=0.0), name="four-arm")
    out: list[tuple[str, object, float]] = [
        ("rings 80/20", RingScenario(63, 14, label="80/20"), 900.0),
        ("rings 0.175", RingScenario(41, 43, label="0.175"), 900.0),
        ("four-arm", four, 900.0),
    ]
    city = Path(__file__).resolve().parents[2] / "shared/scenarios/ingolstadt1/ingolstadt1.sumocfg"
    if city.is_file():
        out.append(("ingolstadt1", load_sumocfg(city), 0.0))
    return out


def record(scenario: object, duration_s: float, controller: str) -> tuple[list, object, float]:
    """Every (t, measurements, state) the controller was given, the controller, the wall time."""
    from signalsight.sim import wiring

    ticks: list = []
    seen: list = []
    original = wiring.WatchedController.decide

    def spy(self, t_s, measurements, state):
        if not seen:
            seen.append(self.controller)
        ticks.append((t_s, measurements, state))
        return original(self, t_s, measurements, state)

    wiring.WatchedController.decide = spy  # type: ignore[method-assign]
    try:
        cfg = RunConfig(controller=controller, sensor="truth", duration_s=duration_s or 900.0)
        started = time.perf_counter()
        run(scenario, cfg)  # type: ignore[arg-type]
        return ticks, seen[0], time.perf_counter() - started
    finally:
        wiring.WatchedController.decide = original  # type: ignore[method-assign]


def replay(ticks: list, controller) -> list[float]:
    controller.reset()
    times = []
    for t, m, state in ticks:
        started = time.perf_counter()
        controller.decide(t, m, state)
        times.append((time.perf_counter() - started) * 1000.0)
    return times


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controllers", default="lookahead,sotl,max-pressure")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, scenario, duration in _scenarios(Path(tmp)):
            for controller in args.controllers.split(","):
                ticks, made, wall = record(scenario, duration, controller)
                times: list[float] = []
                for _ in range(args.repeat):
                    times += replay(ticks, made)
                times.sort()
                rows.append(
                    {
                        "scenario": name,
                        "controller": controller,
                        "ticks": len(ticks),
                        "median_ms": round(statistics.median(times), 4),
                        "p99_ms": round(times[int(0.99 * (len(times) - 1))], 4),
                        "max_ms": round(times[-1], 4),
                        "run_wall_s": round(wall, 2),
                    }
                )
    if args.json:
        json.dump({"rows": rows, "provenance": provenance(sys.argv)}, sys.stdout, indent=2)
        return 0
    print(
        f"{'scenario':<14}{'controller':<14}{'ticks':>7}{'median ms':>11}{'p99 ms':>9}{'max ms':>9}"
    )
    for r in rows:
        print(
            f"{r['scenario']:<14}{r['controller']:<14}{r['ticks']:>7}{r['median_ms']:>11.3f}"
            f"{r['p99_ms']:>9.3f}{r['max_ms']:>9.3f}"
        )
    print("one core; each tick replayed", args.repeat, "times; target: <= 2 ms per tick")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
