"""The simulation run loop: SUMO moves the cars, a sensor counts, a controller times the signal.

:func:`run` takes any scenario (the paper's rings or a SUMO net), prepares it
(:mod:`signalsight.sim.setup`), picks the controller from the registry
(:mod:`signalsight.sim.controllers`) and the sensor, and runs one loop. One tick per simulation
step (0.2 s by default — the paper's camera rate of 5 frames/s):

1. ``sensor.read(t)`` — counts since the previous tick (and queues, virtual-loop gaps), through
   the lane health monitor;
2. ``controller.decide(t, measurements, state)`` — keep or end the current green (a controller
   that raises or answers nonsense hands the signal to the guard's fallback plan); for SUMO's own
   logics SUMO decides inside the step, fed by the cameras' virtual loops under the vision sensor;
3. ``sequencer.step(t, decision)`` — through the guard, the only place the signal head changes;
   for SUMO's logics the guard checks every state SUMO shows and takes over on a problem;
4. ``simulationStep()`` and metric sampling.

With ``RunConfig(check_tls=True)`` SUMO also records what its traffic light displayed
(``SaveTLSStates``); after the run :mod:`signalsight.sim.tls_check` checks that record on its own
and against the guard's log, and :attr:`RunResult.tls_check` holds the outcome.
"""

from __future__ import annotations

import itertools
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

from signalsight.control.eventlog import JsonlEventLog
from signalsight.control.state import Interval
from signalsight.sim.metrics import RunMetrics
from signalsight.sim.netscenario import NetScenario, additional_files_args
from signalsight.sim.network import (
    TwoRingNetwork,
    build_two_ring_network,
    sumo_binary,
    sumo_writes_undeparted,
)
from signalsight.sim.rulesets import get_rule_set
from signalsight.sim.run_types import SENSORS, RunConfig, RunResult
from signalsight.sim.scenario import RingScenario
from signalsight.sim.setup import Prepared, design_greens_s, prepare_net, prepare_ring
from signalsight.sim.sumo import import_libsumo
from signalsight.sim.tls_check import (
    agree,
    check_states,
    read_tls_states,
    summarize,
    write_save_tls_states,
)
from signalsight.sim.trips import TripMetrics, trip_metrics
from signalsight.sim.wiring import Wiring, junction_summary, make_controller, make_vision, open_log

if TYPE_CHECKING:
    from signalsight.sim.vision_loop import VisionLoop

__all__ = [
    "SENSORS",
    "RunConfig",
    "RunResult",
    "design_greens_s",
    "prepare",
    "run",
    "run_ring",
    "simulate",
    "sumo_args",
    "tls_record_path",
]


def _cycles(transitions: list[tuple[float, int, str]], end_s: float) -> list[dict[str, Any]]:
    """Greens per cycle (a cycle starts at each green of stage 0)."""
    greens: list[tuple[float, int, float]] = []
    for i, (t, stage, interval) in enumerate(transitions):
        if interval == Interval.GREEN.value:
            nxt = transitions[i + 1][0] if i + 1 < len(transitions) else end_s
            greens.append((t, stage, nxt - t))
    cycles: list[dict[str, Any]] = []
    current: dict[str, Any] | None = None
    for t, stage, g in greens:
        if stage == 0:
            if current is not None:
                current["cycle_s"] = t - current["start_s"]
                cycles.append(current)
            current = {"start_s": t, "greens_s": [g]}
        elif current is not None:
            current["greens_s"].append(g)
    return cycles


def _vision_summary(
    vision: VisionLoop,
    true: dict[str, int],
    wall_s: float,
    approach: dict[str, Any] | None,
    sumo_s: float = 0.0,
) -> dict[str, Any]:
    """Counts, counting accuracy (against the truth the controller did not use), the errors of
    the approach view (where a controller read it) and timings."""
    from signalsight.traffic.paper_metrics import counting_accuracy

    counted = vision.sensor.totals
    overall, per_lane = counting_accuracy(counted, true)
    timings = vision.timings()
    busy = sum(timings[k] for k in ("render_s", "detect_s", "track_s", "count_s"))
    timings["sumo_s"] = round(sumo_s, 3)
    timings["control_s"] = round(max(wall_s - busy - sumo_s, 0.0), 3)
    return {
        "config": asdict(vision.config),
        "counted": counted,
        "true": dict(true),
        "counting_accuracy": overall,
        "counting_accuracy_per_lane": per_lane,
        "approach_errors": approach,
        "timings_s": timings,
    }


def sumo_args(prepared: Prepared, config: RunConfig, workdir: Path, extra: list[Path]) -> list[str]:
    """SUMO's command line for ``prepared`` (``extra``: more additional files, ours).

    The scenario's additional files (the user's, a sumocfg's) and ``extra`` go in one
    ``--additional-files``, which replaces a sumocfg's own value (it holds those files too)."""
    args = [sumo_binary("sumo"), *prepared.sumo_args]
    args += additional_files_args(prepared.additional, extra)
    args += [
        "--step-length",
        str(config.step_s),
        "--seed",
        str(config.seed),
        "--no-step-log",
        "true",
        "--no-warnings",
        "true",
        "--duration-log.disable",
        "true",
    ]
    if not get_rule_set(config.rule_set).teleport:
        args += ["--time-to-teleport", "-1"]
    if prepared.kind == "net":
        args += [
            "--tripinfo-output",
            str(workdir / "tripinfo.xml"),
            "--tripinfo-output.write-unfinished",
            "true",
        ]
        if sumo_writes_undeparted():  # SUMO 1.9.2 refuses it beside write-unfinished
            args += ["--tripinfo-output.write-undeparted", "true"]
    return args


def prepare(
    scenario: RingScenario | NetScenario,
    config: RunConfig,
    *,
    workdir: Path,
    network: TwoRingNetwork | None = None,
) -> Prepared:
    """What a run of ``scenario`` under ``config`` needs (files written into ``workdir``)."""
    rule_set = get_rule_set(config.rule_set)
    if isinstance(scenario, RingScenario):
        if rule_set.name != "paper":
            raise ValueError(
                f"--rules {rule_set.name} is for SUMO junctions (--sumocfg, --net or a scenario "
                "file); the rings follow the paper's rules"
            )
        return prepare_ring(
            scenario,
            network or build_two_ring_network(workdir),
            workdir=workdir,
            duration_s=config.duration_s,
            seed=config.seed,
            qmax_veh_h=config.qmax_veh_h,
            rules=config.rules,
            fixed_greens_s=config.fixed_greens_s,
            drivers=config.drivers,
            vehicle_mix=config.vehicle_mix,
        )
    return prepare_net(
        scenario,
        qmax_veh_h=config.qmax_veh_h,
        min_amber_s=config.min_amber_s,
        min_all_red_s=config.min_all_red_s,
        fixed_greens_s=config.fixed_greens_s,
        base_rules=config.rules,
        rule_set=rule_set,
        keep_program=rule_set.fixed_keeps_program and config.controller == "fixed",
    )


def run(
    scenario: RingScenario | NetScenario,
    config: RunConfig,
    *,
    network: TwoRingNetwork | None = None,
    workdir: Path | None = None,
    on_step: Callable[[float, ModuleType], None] | None = None,
) -> RunResult:
    """Simulate ``scenario`` (the rings, on ``network``, or a SUMO net) under ``config``.

    Args:
        on_step: called after every simulation step with the time and the SUMO handle (used by
            the renderer to take vehicle poses; never by controllers).
    """
    tmp = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix="signalsight-run-"))
    tmp.mkdir(parents=True, exist_ok=True)
    prepared = prepare(scenario, config, workdir=tmp, network=network)
    return simulate(prepared, config, workdir=tmp, on_step=on_step)


def run_ring(
    scenario: RingScenario,
    network: TwoRingNetwork,
    config: RunConfig,
    *,
    workdir: Path | None = None,
    on_step: Callable[[float, ModuleType], None] | None = None,
) -> RunResult:
    """:func:`run` on the paper's two-ring ``network``."""
    return run(scenario, config, network=network, workdir=workdir, on_step=on_step)


def tls_record_path(config: RunConfig, workdir: Path) -> Path | None:
    """Where SUMO records the displayed signal states in a run under ``config`` (``None``: no
    check)."""
    if config.tls_states is not None:
        return Path(config.tls_states)
    if config.check_tls:
        return workdir / f"tls-states-{os.getpid()}.xml"
    return None


_TRACI_RUNS = itertools.count(1)


def _start(sumo: ModuleType, args: list[str]) -> None:
    try:
        if sumo.__name__ == "traci":  # a connection of its own: one a failed run left open
            label = f"signalsight-{os.getpid()}-{next(_TRACI_RUNS)}"  # cannot block the next
            sumo.start(args, label=label)
        else:
            sumo.start(args)
    except Exception as exc:  # libsumo's TraCIException; SUMO printed its reason above
        if isinstance(exc, (ValueError, RuntimeError, OSError)):
            raise
        reason = str(exc).strip() or type(exc).__name__
        raise RuntimeError(
            f"SUMO did not start ({reason}); its own 'Error:' line above says why"
        ) from exc


def _tls_check(
    record: Path, prepared: Prepared, config: RunConfig, guard: Any, end_s: float
) -> dict[str, Any]:
    """The independent check of what SUMO displayed, and its agreement with the guard's log."""
    states = read_tls_states(record, prepared.tls_id)
    problems = check_states(
        states, prepared.junction, prepared.rules.amber_s, prepared.rules.all_red_s
    )
    log = getattr(guard, "shown_log", None)
    disagreements = None if log is None else agree(states, log, config.step_s, end_s=end_s)
    return summarize(len(states), problems, disagreements, record=record)


def simulate(
    prepared: Prepared,
    config: RunConfig,
    *,
    workdir: Path,
    on_step: Callable[[float, ModuleType], None] | None = None,
) -> RunResult:
    """The one run loop every scenario shares."""
    sumo = import_libsumo()
    events = open_log(prepared, config)
    controller, controller_params, extra = make_controller(prepared, config, events, workdir)
    record = tls_record_path(config, workdir)
    if record is not None:
        record.parent.mkdir(parents=True, exist_ok=True)
        add = workdir / f"save-tls-states-{os.getpid()}.add.xml"
        extra = [*extra, write_save_tls_states(prepared.tls_id, record, add)]
    vision = make_vision(prepared, config)
    n_steps = round((prepared.end_s - prepared.begin_s) / config.step_s)
    end_s = prepared.begin_s + n_steps * config.step_s
    started = time.perf_counter()
    _start(sumo, sumo_args(prepared, config, workdir, extra))
    passes_at_warmup: dict[str, int] | None = None
    try:
        w = Wiring(sumo, prepared, config, controller, vision, events)
        for k in range(n_steps):
            t = prepared.begin_s + k * config.step_s
            if passes_at_warmup is None and t >= prepared.measured_from_s - 1e-9:
                passes_at_warmup = w.truth.totals
            w.tick(k, t)
            if on_step is not None:
                on_step(t + config.step_s, sumo)
        totals = w.truth.totals
        if w.ring_metrics is not None:
            metrics: RunMetrics | TripMetrics = w.ring_metrics.finish(
                passes=sum(totals.values()), passes_per_lane=totals, duration_s=end_s
            )
    finally:
        sumo.close()
        if isinstance(events, JsonlEventLog):
            events.close()
        if vision is not None:
            vision.close()
    if prepared.kind == "net":
        before = passes_at_warmup or dict.fromkeys(totals, 0)
        metrics = trip_metrics(
            workdir / "tripinfo.xml",
            measured_from_s=prepared.measured_from_s,
            end_s=end_s,
            stop_line_passes=sum(totals.values()) - sum(before.values()),
        )
    wall = time.perf_counter() - started
    transitions = w.transitions()
    guard = w.sequencer.guard
    ring = prepared.ring
    tls_check = None if record is None else _tls_check(record, prepared, config, guard, end_s)
    hires = None
    if w.hires is not None and config.hires_log is not None:
        path = w.hires.write(config.hires_log, end_s)
        truth = w.hires.truth
        hires = {
            "log": str(path),
            "events": len(w.hires.recorder.events),
            "start": w.hires.recorder.start.isoformat(),
            "measured_from_s": prepared.measured_from_s,
            "nema": w.hires.nema.to_dict(),
            # the whole run, as the log: the cross-check compares the same period
            "truth": None if truth is None else truth.summary(),
        }
    return RunResult(
        label=prepared.name if ring is None else ring.label,
        config=config,
        greens_s=tuple(prepared.fixed_greens_s),
        metrics=metrics,
        cycles=_cycles(transitions, end_s),
        plans=[p.to_dict() for p in getattr(controller, "history", [])],
        transitions=transitions,
        wall_s=wall,
        guard_violations=guard.violations,
        service_overrides=guard.service_overrides,
        vision=None
        if vision is None
        else _vision_summary(
            vision,
            totals,
            wall,
            None if w.approach_errors is None else w.approach_errors.summary(),
            w.sumo_s,
        ),
        guard_refusals=[r.to_dict() for r in guard.refusals + guard.faults],
        left=None if ring is None else ring.left,
        right=None if ring is None else ring.right,
        junction=junction_summary(prepared),
        controller_params=controller_params,
        period_s=(prepared.begin_s, end_s),
        tls_check=tls_check,
        hires=hires,
    )
