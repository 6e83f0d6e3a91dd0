"""The simulation run loop: SUMO moves the cars, a sensor counts, a controller times the signal.

One tick per simulation step (0.2 s by default — the paper's camera rate of 5 frames/s):

1. ``sensor.read(t)`` — counts since the previous tick, through the lane health monitor;
2. ``controller.decide(t, measurements, state)`` — keep or end the current green (a controller
   that raises or answers nonsense hands the signal to the guard's fallback plan);
3. ``sequencer.step(t, decision)`` — through the guard (conflict monitor, built from SUMO's
   junction foes), the only place the signal head changes;
4. ``simulationStep()`` and metric sampling.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

from signalsight.control.controllers import (
    Controller,
    FixedTimeController,
    WebsterConfig,
    WebsterController,
)
from signalsight.control.eventlog import NULL_LOG, EventLog, JsonlEventLog
from signalsight.control.guard import ConflictMatrix, GuardConfig, WatchedController
from signalsight.control.health import HealthConfig, HealthMonitor
from signalsight.control.signal import Interval, SignalSequencer, SignalState
from signalsight.control.timing import TimingRules
from signalsight.sim.metrics import MetricsCollector, RunMetrics
from signalsight.sim.network import JUNCTION_ID, SPEED_LIMIT_MS, TwoRingNetwork, sumo_binary
from signalsight.sim.scenario import (
    RingScenario,
    laps_needed,
    place_vehicles,
    split_even,
    write_routes,
)
from signalsight.sim.sensors import GroundTruthSensor
from signalsight.sim.sumo import import_libsumo
from signalsight.traffic.measurements import Sensor
from signalsight.traffic.webster import flow_ratio, plan_greens
from signalsight.vision.sensor import VisionConfig

if TYPE_CHECKING:
    from signalsight.sim.vision_loop import VisionLoop

__all__ = ["RunConfig", "RunResult", "SumoSignalHead", "design_greens_s", "run_ring"]

SENSORS = ("truth", "vision")


@dataclass(frozen=True)
class RunConfig:
    """Everything a run depends on besides the scenario.

    Attributes:
        controller: ``"fixed"`` or ``"smart"``.
        duration_s: simulated time (the same for both controllers of a group, for fairness).
        step_s: SUMO step and control tick (0.2 s = the paper's 5 frames/s).
        seed: SUMO's seed and the phase of the even vehicle placement.
        fixed_greens_s: the fixed-time greens (and the smart controller's initial ones); ``None``
            computes them with Webster's original formula from the scenario's design flows.
        qmax_veh_h: maximum flow used in every flow ratio.
        qmax_source: where ``qmax_veh_h`` came from (``paper``, ``calibrated``, ``user``).
        formula: the smart controller's cycle formula (``paper`` or ``webster``).
        sensor: what the smart controller reads: ``"truth"`` (SUMO stop-line counts) or
            ``"vision"`` (rendered cameras → detector → tracker → two-sector counter). Fixed-time
            control reads nothing.
        vision: the cameras and pipeline of the vision sensor.
        video_dir: with the vision sensor, write one annotated video per camera here.
        rules: amber, all-red and green bounds.
        event_log: a JSON-lines file to append the run's events to (plans, counts, faults,
            guard refusals); ``None`` for none.
    """

    controller: str = "fixed"
    duration_s: float = 900.0
    step_s: float = 0.2
    seed: int = 0
    fixed_greens_s: tuple[float, ...] | None = None
    qmax_veh_h: float = 1679.0
    qmax_source: str = "paper"
    formula: str = "paper"
    sensor: str = "truth"
    vision: VisionConfig = field(default_factory=VisionConfig)
    rules: TimingRules = field(default_factory=TimingRules)
    event_log: str | None = None
    video_dir: str | None = None

    def __post_init__(self) -> None:
        if self.controller not in ("fixed", "smart"):
            raise ValueError(f"controller must be 'fixed' or 'smart', got {self.controller!r}")
        if self.sensor not in SENSORS:
            raise ValueError(f"sensor must be one of {SENSORS}, got {self.sensor!r}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"duration must be > 0 s, got {self.duration_s}")
        if not 0 < self.step_s <= 1.0:
            raise ValueError(f"step must be in (0, 1] s, got {self.step_s}")
        flow_ratio(0.0, self.qmax_veh_h)


@dataclass(frozen=True)
class RunResult:
    """One run: what was simulated, how the signal ran, and the metrics."""

    left: int
    right: int
    label: str
    config: RunConfig
    greens_s: tuple[float, ...]
    metrics: RunMetrics
    cycles: list[dict[str, Any]]
    plans: list[dict[str, Any]]
    transitions: list[tuple[float, int, str]]
    wall_s: float
    guard_violations: int = 0
    guard_refusals: list[dict[str, Any]] = field(default_factory=list)
    vision: dict[str, Any] | None = None

    @property
    def counting_accuracy(self) -> float | None:
        """The vision sensor's counting accuracy over all lanes (``None`` without vision)."""
        return None if self.vision is None else self.vision["counting_accuracy"]

    @property
    def mean_cycle_s(self) -> float | None:
        cycles = [c["cycle_s"] for c in self.cycles]
        return sum(cycles) / len(cycles) if cycles else None

    def to_dict(self) -> dict[str, Any]:
        cfg = asdict(self.config)
        return {
            "left": self.left,
            "right": self.right,
            "group": self.label,
            "controller": self.config.controller,
            "sensor": self.config.sensor,
            "seed": self.config.seed,
            "duration_s": self.config.duration_s,
            "qmax_veh_h": self.config.qmax_veh_h,
            "initial_greens_s": list(self.greens_s),
            **self.metrics.to_dict(),
            "mean_cycle_s": self.mean_cycle_s,
            "n_cycles": len(self.cycles),
            "guard_violations": self.guard_violations,
            "counting_accuracy": self.counting_accuracy,
            "vision": self.vision,
            "wall_s": self.wall_s,
            "config": cfg,
        }


class SumoSignalHead:
    """Shows a :class:`SignalState` on SUMO's traffic light ``tls_id``.

    Each controlled link is green when its incoming lane's road has green, amber in its amber, red
    otherwise (straight-on links only; no permissive greens needed on the rings).
    """

    def __init__(self, sumo: ModuleType, tls_id: str, lane_road: dict[str, int]) -> None:
        self._sumo = sumo
        self._tls = tls_id
        links = sumo.trafficlight.getControlledLinks(tls_id)
        self._link_roads: list[int] = []
        for index, group in enumerate(links):
            if not group:
                raise RuntimeError(f"traffic light {tls_id!r} link {index} controls no connection")
            incoming = group[0][0]
            if incoming not in lane_road:
                raise RuntimeError(
                    f"link {index} of {tls_id!r} comes from unknown lane {incoming!r}"
                )
            self._link_roads.append(lane_road[incoming])
        self.last_state = ""

    @property
    def link_stages(self) -> tuple[int, ...]:
        """Stage (road) of each controlled link, in SUMO's link index order."""
        return tuple(self._link_roads)

    def state_string(self, state: SignalState) -> str:
        chars = []
        for road in self._link_roads:
            if road == state.stage and state.interval is Interval.GREEN:
                chars.append("G")
            elif road == state.stage and state.interval is Interval.AMBER:
                chars.append("y")
            else:
                chars.append("r")
        return "".join(chars)

    def apply(self, state: SignalState) -> None:
        s = self.state_string(state)
        self._sumo.trafficlight.setRedYellowGreenState(self._tls, s)
        self.last_state = s


def design_greens_s(
    scenario: RingScenario, network: TwoRingNetwork, qmax_veh_h: float, rules: TimingRules
) -> tuple[float, ...]:
    """Fixed-time greens for any vehicle amounts, with Webster's original formula.

    The design flow of a road is the flow its fuller lane carries at free speed:
    ``vehicles in that lane × speed limit / lane loop length``.
    """
    ratios = []
    for ring in (0, 1):
        per_lane = split_even(scenario.amounts[ring])
        flows = [
            n * SPEED_LIMIT_MS / network.loop_lengths_m[2 * ring + d] * 3600.0
            for d, n in enumerate(per_lane)
        ]
        ratios.append(flow_ratio(max(flows), qmax_veh_h))
    plan = plan_greens(ratios, rules.lost_time_s, formula="webster", limits=rules.webster_limits())
    return tuple(round(g, 1) for g in plan.greens_s)


def _cycles(transitions: list[tuple[float, int, str]], end_s: float) -> list[dict[str, Any]]:
    """Greens per cycle (a cycle starts at each green of phase 0)."""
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


def _vision_summary(vision: VisionLoop, metrics: RunMetrics, wall_s: float) -> dict[str, Any]:
    """Counts, counting accuracy (against the truth the controller did not use) and timings."""
    from signalsight.sim.vision_loop import counting_accuracy

    true = dict(metrics.passes_per_lane)
    counted = vision.sensor.totals
    overall, per_lane = counting_accuracy(counted, true)
    timings = vision.timings()
    busy = timings["render_s"] + timings["detect_s"] + timings["track_count_s"]
    timings["sumo_control_s"] = round(max(wall_s - busy, 0.0), 3)
    return {
        "config": asdict(vision.config),
        "counted": counted,
        "true": true,
        "counting_accuracy": overall,
        "counting_accuracy_per_lane": per_lane,
        "timings_s": timings,
    }


def run_ring(
    scenario: RingScenario,
    network: TwoRingNetwork,
    config: RunConfig,
    *,
    workdir: Path | None = None,
    on_step: Callable[[float, ModuleType], None] | None = None,
) -> RunResult:
    """Simulate ``scenario`` on the two-ring ``network`` under ``config``.

    Args:
        on_step: called after every simulation step with the time and the SUMO handle (used by
            the renderer to take vehicle poses; never by controllers).
    """
    sumo = import_libsumo()
    greens = config.fixed_greens_s or design_greens_s(
        scenario, network, config.qmax_veh_h, config.rules
    )
    tmp = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix="signalsight-run-"))
    tmp.mkdir(parents=True, exist_ok=True)
    laps = laps_needed(config.duration_s, min(network.loop_lengths_m), SPEED_LIMIT_MS)
    placements = place_vehicles(scenario, network.loops, laps=laps, seed=config.seed)
    routes = write_routes(placements, tmp / f"vehicles-{os.getpid()}.rou.xml")

    lanes = tuple(a.lane_id for a in network.approaches)
    lane_road = {a.lane_id: a.road for a in network.approaches}
    roads = tuple(tuple(a.lane_id for a in network.approaches if a.road == r) for r in (0, 1))

    events: EventLog = NULL_LOG
    if config.event_log is not None:
        events = JsonlEventLog(config.event_log)
        events.write("run", 0.0, scenario=asdict(scenario), config=asdict(config), pid=os.getpid())

    controller: Controller
    if config.controller == "fixed":
        controller = FixedTimeController(greens, tick_s=config.step_s)
    else:
        controller = WebsterController(
            WebsterConfig(
                roads=roads,
                initial_greens_s=greens,
                qmax_veh_h=config.qmax_veh_h,
                formula=config.formula,
                rules=config.rules,
            ),
            tick_s=config.step_s,
            log=events,
        )

    vision = None
    if config.controller == "smart" and config.sensor == "vision":
        from signalsight.sim.vision_loop import build_vision

        vision = build_vision(
            network,
            config.vision,
            seed=config.seed,
            video_dir=None if config.video_dir is None else Path(config.video_dir),
            video_prefix=f"{scenario.left}-{scenario.right}_",
        )

    started = time.perf_counter()
    sumo.start(
        [
            sumo_binary("sumo"),
            "--net-file",
            str(network.net_file),
            "--route-files",
            str(routes),
            "--step-length",
            str(config.step_s),
            "--seed",
            str(config.seed),
            "--time-to-teleport",
            "-1",  # no vehicle may jump a queue
            "--no-step-log",
            "true",
            "--no-warnings",
            "true",
            "--duration-log.disable",
            "true",
        ]
    )
    try:
        head = SumoSignalHead(sumo, JUNCTION_ID, lane_road)
        conflicts = ConflictMatrix.from_sumo_net(network.net_file, JUNCTION_ID, head.link_stages)
        sequencer = SignalSequencer(
            head, config.rules, GuardConfig(conflicts, fallback_greens_s=greens), log=events
        )
        watched = WatchedController(controller, sequencer.guard)
        # the truth sensor's cumulative totals are also the evaluation's passes per lane
        sensor = GroundTruthSensor(sumo, lanes)
        control_sensor: Sensor = sensor
        if vision is not None:
            control_sensor = vision.sensor  # the controller sees the cameras, not SUMO
        checked = HealthMonitor(
            control_sensor, lanes, HealthConfig(qmax_veh_h=config.qmax_veh_h), log=events
        )
        metrics = MetricsCollector(sumo, config.step_s)
        n_steps = round(config.duration_s / config.step_s)
        state = sequencer.start(0.0)
        for k in range(n_steps):
            t = k * config.step_s
            if k > 0:
                measured = checked.read(t)
                if measured.total:
                    events.write("count", t, counts=dict(measured.counts))
                state = sequencer.step(t, watched.decide(t, measured, state))
            sumo.simulationStep()
            sensor.observe()
            metrics.sample()
            if vision is not None:
                vision.feed(t + config.step_s, sumo)
            if on_step is not None:
                on_step(t + config.step_s, sumo)
        result_metrics = metrics.finish(
            passes=sum(sensor.totals.values()),
            passes_per_lane=sensor.totals,
            duration_s=n_steps * config.step_s,
        )
    finally:
        sumo.close()
        if isinstance(events, JsonlEventLog):
            events.close()
        if vision is not None:
            vision.close()
    wall = time.perf_counter() - started
    transitions = [
        (tr.t_s, tr.state.stage, tr.state.interval.value) for tr in sequencer.transitions
    ]
    plans = [p.to_dict() for p in getattr(controller, "history", [])]
    return RunResult(
        left=scenario.left,
        right=scenario.right,
        label=scenario.label,
        config=config,
        greens_s=tuple(greens),
        metrics=result_metrics,
        cycles=_cycles(transitions, n_steps * config.step_s),
        plans=plans,
        transitions=transitions,
        wall_s=wall,
        guard_violations=sequencer.guard.violations,
        vision=None if vision is None else _vision_summary(vision, result_metrics, wall),
        guard_refusals=[r.to_dict() for r in sequencer.guard.refusals + sequencer.guard.faults],
    )
