"""One scenario under one controller: the paper's rings or any SUMO junction.

:func:`scenario_from_options` turns the ``simulate`` options into a scenario (a paper group, any
ring amounts, a ``.sumocfg``, or net + routes), :func:`simulate_one` runs it and returns the row
the command prints. Rows of the rings keep the reproduction's keys
(:func:`~signalsight.experiments.reproduce.row_for`); rows of a net have the per-vehicle metrics.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from signalsight.experiments.paper import PaperGroup, find_group
from signalsight.sim.netscenario import NetScenario, open_net_scenario
from signalsight.sim.runner import RunConfig, RunResult, run
from signalsight.sim.scenario import RingScenario

__all__ = ["NET_ROW_KEYS", "ScenarioChoice", "net_row", "scenario_from_options", "simulate_one"]

DEFAULT_NET_QMAX_VEH_H = 1800.0  # saturation flow of one lane, the usual planning value

NET_ROW_KEYS = (
    "scenario",
    "controller",
    "sensor",
    "seed",
    "duration_s",
    "vehicles_departed",
    "vehicles_arrived",
    "mean_time_loss_s",
    "p95_time_loss_s",
    "mean_waiting_time_s",
    "mean_stops",
    "mean_speed_kmh",
    "throughput_veh_h",
    "guard_violations",
    "wall_s",
)


@dataclass(frozen=True)
class ScenarioChoice:
    """What ``simulate`` was asked to run."""

    scenario: RingScenario | NetScenario
    group: PaperGroup | None = None

    @property
    def is_ring(self) -> bool:
        return isinstance(self.scenario, RingScenario)

    @property
    def title(self) -> str:
        s = self.scenario
        if isinstance(s, RingScenario):
            return f"{s.left}/{s.right} vehicles"
        return f"{s.name} ({s.begin_s:g}-{s.end_s:g} s)"


def scenario_from_options(
    *,
    group: str | None = None,
    left: int | None = None,
    right: int | None = None,
    sumocfg: Path | None = None,
    net: Path | None = None,
    routes: Sequence[Path] = (),
    additional: Sequence[Path] = (),
    tls: str | None = None,
    begin: float | None = None,
    end: float | None = None,
    warmup: float = 0.0,
    duration: float | None = None,
) -> ScenarioChoice:
    """The scenario the options name.

    Raises:
        ValueError: options of two scenario kinds mixed, a ring without amounts, a net without
            routes, a missing or unparsable file, ``begin >= end``.
    """
    ring_given = group is not None or left is not None or right is not None
    net_given = sumocfg is not None or net is not None
    if ring_given and net_given:
        raise ValueError(
            "give either a ring scenario (--group, --left/--right) or a SUMO net "
            "(--sumocfg, --net), not both"
        )
    if not net_given:
        if routes or additional or tls is not None or begin is not None or end is not None:
            raise ValueError(
                "--routes, --additional, --tls, --begin and --end need --net or --sumocfg"
            )
        paper_group = None
        if group is not None:
            paper_group = find_group(group)
            if left is not None or right is not None:
                raise ValueError("give either --group or --left/--right, not both")
            left, right = paper_group.left, paper_group.right
        if left is None or right is None:
            raise ValueError(
                "expected a scenario: --group NAME, --left N --right M (vehicle amounts on the "
                "rings), --sumocfg FILE, or --net FILE --routes FILE"
            )
        label = paper_group.group if paper_group else ""
        return ScenarioChoice(RingScenario(left, right, label=label), paper_group)
    scenario = open_net_scenario(
        sumocfg=sumocfg,
        net=net,
        routes=routes,
        additional=additional,
        tls=tls,
        begin=begin,
        end=end,
        warmup=warmup,
        duration=duration,
    )
    return ScenarioChoice(scenario, None)


def net_row(result: RunResult) -> dict[str, Any]:
    """One machine-readable row of a net run (the keys of :data:`NET_ROW_KEYS` and more)."""
    m = result.metrics.to_dict()
    c = result.config
    sensor = None if c.controller in ("fixed", "webster-fixed") else c.sensor
    return {
        "scenario": result.label,
        "controller": c.controller,
        "sensor": sensor,
        "seed": c.seed,
        "duration_s": result.period_s[1] - result.period_s[0],
        **m,
        "guard_violations": result.guard_violations,
        "counting_accuracy": result.counting_accuracy,
        "mean_cycle_s": result.mean_cycle_s,
        "n_cycles": len(result.cycles),
        "initial_greens_s": list(result.greens_s),
        "controller_params": result.controller_params,
        "qmax_veh_h": c.qmax_veh_h,
        "junction": result.junction,
        "vision": result.vision,
        "wall_s": result.wall_s,
    }


def simulate_one(choice: ScenarioChoice, config: RunConfig) -> tuple[RunResult, dict[str, Any]]:
    """Run the scenario and return the result and its row."""
    from signalsight.experiments.reproduce import row_for

    scenario = choice.scenario
    if isinstance(scenario, RingScenario):
        if config.fixed_greens_s is not None and len(config.fixed_greens_s) != 2:
            raise ValueError(
                f"--greens expects two green times on the rings, got {len(config.fixed_greens_s)}"
            )
        result = run(scenario, config)
        return result, row_for(choice.group, result)
    result = run(scenario, config)
    return result, net_row(result)
