"""The longest wait of each stage between two of its green starts, in SUMO runs: what the guard's
service bound (issue 24: every stage served within the max cycle) gives in practice.

    python benchmarks/service_waits.py [--scenario four-arm] [--controllers smart,lookahead]
        [--seed 0] [--json]

Prints, per controller, each stage's longest wait between green starts (s), the bound, the
number of next stages the guard replaced (``service_overrides``) and ``guard_violations``.
Controllers without detection (``fixed``, ``smart``) must stay within the bound on every stage.
Controllers that read queues (``max-pressure``, ``lookahead``, ``sotl``) hand the guard the stages
with demand, and the bound holds only while a stage has demand: a protected-left stage whose
vehicles all leave in the permitted phase may wait longer. ``tests/sim/test_guard_on_nets.py``
measures their waits with demand.
"""

from __future__ import annotations

import argparse
import itertools
import json
import tempfile
from pathlib import Path

from signalsight.experiments.compare.scenarios import parse_scenarios
from signalsight.provenance import provenance
from signalsight.sim.run_types import RunConfig
from signalsight.sim.runner import run


def longest_waits(transitions: list[tuple[float, int, str]], begin_s: float) -> dict[int, float]:
    starts: dict[int, list[float]] = {}
    for t, stage, interval in transitions:
        if interval == "green":
            starts.setdefault(stage, [begin_s]).append(t)
    return {k: max(b - a for a, b in itertools.pairwise(ts)) for k, ts in sorted(starts.items())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="four-arm")
    ap.add_argument("--controllers", default="fixed,smart,max-pressure,lookahead")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    spec = parse_scenarios(args.scenario)[0]
    rows = []
    for name in args.controllers.split(","):
        with tempfile.TemporaryDirectory() as tmp:
            config = RunConfig(controller=name, seed=args.seed)
            result = run(spec.build(Path(tmp)), config, workdir=Path(tmp))
        rows.append(
            {
                "controller": name,
                "longest_wait_s": longest_waits(result.transitions, result.period_s[0]),
                "bound_s": config.rules.max_cycle_s,
                "service_overrides": result.service_overrides,
                "guard_violations": result.guard_violations,
            }
        )
    if args.json:
        print(
            json.dumps(
                {
                    "scenario": args.scenario,
                    "seed": args.seed,
                    "rows": rows,
                    "provenance": provenance(),
                },
                indent=2,
            )
        )
        return
    print(f"{args.scenario}, seed {args.seed}: longest wait between green starts per stage (s)")
    for r in rows:
        waits = ", ".join(f"{k}: {w:.1f}" for k, w in r["longest_wait_s"].items())
        print(
            f"  {r['controller']:<14} {waits}  (bound {r['bound_s']:g}; "
            f"{r['service_overrides']} overrides, {r['guard_violations']} violations)"
        )


if __name__ == "__main__":
    main()
