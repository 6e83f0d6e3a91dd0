"""From a scenario to what one run needs: files, SUMO arguments, the junction, plans and lanes.

A :class:`Prepared` run is the same shape for the paper's rings and for any SUMO net, so that one
run loop (:mod:`signalsight.sim.runner`) serves both:

* :func:`prepare_ring` — the two-ring map: vehicles placed evenly (our route file), the junction's
  stages from its netconvert program with the paper's 4 s amber and 2 s all-red, the fixed plan
  of Tables III/IV (or Webster's original formula from design flows);
* :func:`prepare_net` — a user's net: its files, the traffic light's own program (its clearances,
  lengthened to the rules' minima), its program greens as the fixed plan, Webster from the routes'
  demand, SUMO's trip records for the metrics.
"""

from __future__ import annotations

import itertools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from signalsight.control.junction import Junction
from signalsight.control.timing import TimingRules
from signalsight.sim.junction import read_junction, read_net
from signalsight.sim.netscenario import NetScenario, lane_demand_veh_h
from signalsight.sim.network import JUNCTION_ID, SPEED_LIMIT_MS, TwoRingNetwork
from signalsight.sim.rulesets import RuleSet
from signalsight.sim.scenario import RingScenario, laps_needed, place_vehicles, split_even
from signalsight.sim.scenario import write_routes as write_ring_routes
from signalsight.sim.sensors import LaneView
from signalsight.traffic.webster import flow_ratio, plan_greens

__all__ = [
    "VIEW_M",
    "Prepared",
    "demand_greens_s",
    "design_greens_s",
    "prepare_net",
    "prepare_ring",
]

VIEW_M = 80.0  # metres of each approach the cameras see (PlacementConfig.view_length_m)


@dataclass(frozen=True)
class Prepared:
    """Everything a run needs that does not need SUMO running.

    Attributes:
        name: the scenario's label.
        net_file: the network.
        sumo_args: SUMO's file and period arguments.
        tls_id: the traffic light.
        junction: stages, clearances, conflicts and lanes.
        rules: the timing rules (shortest amber and all-red, green and cycle bounds).
        lanes: approach lanes to count, in report order.
        fixed_greens_s: the fixed plan.
        demand_greens_s: one Webster plan from the demand.
        begin_s: simulation begin.
        end_s: simulation end.
        measured_from_s: start of the measured period.
        lane_names: lane id -> name of one-lane approaches (camera names).
        views: what a camera sees of each approach and exit lane (queues).
        exit_shapes: exit lane id -> its first ``VIEW_M`` (for the cameras).
        camera_node: the node whose incoming lanes the cameras watch (rings), else ``None``.
        additional: additional files of the scenario.
        ring: the ring scenario, for the per-pass metrics.
    """

    name: str
    net_file: Path
    sumo_args: tuple[str, ...]
    tls_id: str
    junction: Junction
    rules: TimingRules
    lanes: tuple[str, ...]
    fixed_greens_s: tuple[float, ...]
    demand_greens_s: tuple[float, ...]
    begin_s: float
    end_s: float
    measured_from_s: float
    lane_names: dict[str, str] = field(default_factory=dict)
    views: tuple[LaneView, ...] = ()
    exit_shapes: dict[str, tuple[tuple[float, float], ...]] = field(default_factory=dict)
    camera_node: str | None = None
    additional: tuple[Path, ...] = ()
    ring: RingScenario | None = None

    @property
    def kind(self) -> str:
        """``ring`` (per-pass metrics) or ``net`` (per-vehicle metrics)."""
        return "net" if self.ring is None else "ring"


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


def demand_greens_s(
    junction: Junction, demand_veh_h: dict[str, float], qmax_veh_h: float, rules: TimingRules
) -> tuple[float, ...]:
    """Webster's (1958) plan for lane demands: each stage's ratio is its critical lane's demand
    (its share where several stages serve the lane) over the saturation flow, the lost time the
    junction's clearances."""
    shares = junction.stage_shares()
    ratios = [
        flow_ratio(
            max(
                (
                    demand_veh_h.get(lane, 0.0) * shares.get(lane, 1.0)
                    for lane in junction.critical_lanes(k)
                ),
                default=0.0,
            ),
            qmax_veh_h,
        )
        for k in range(junction.n_stages)
    ]
    plan = plan_greens(
        ratios, junction.lost_time_s, formula="webster", limits=rules.webster_limits()
    )
    return tuple(round(g, 1) for g in plan.greens_s)


def prepare_ring(
    scenario: RingScenario,
    network: TwoRingNetwork,
    *,
    workdir: Path,
    duration_s: float,
    seed: int,
    qmax_veh_h: float,
    rules: TimingRules,
    fixed_greens_s: tuple[float, ...] | None,
    drivers: str = "paper",
    vehicle_mix: str = "cars",
) -> Prepared:
    """The rings: our route file, the junction with the paper's clearances."""
    greens = fixed_greens_s or design_greens_s(scenario, network, qmax_veh_h, rules)
    laps = laps_needed(duration_s, min(network.loop_lengths_m), SPEED_LIMIT_MS)
    placements = place_vehicles(scenario, network.loops, laps=laps, seed=seed)
    routes = write_ring_routes(
        placements,
        workdir / f"vehicles-{os.getpid()}.rou.xml",
        drivers,
        mix=vehicle_mix,
        seed=seed,
    )
    junction = read_junction(network.net_file, JUNCTION_ID).with_clearances(
        rules.amber_s, rules.all_red_s
    )
    lanes = tuple(a.lane_id for a in network.approaches)
    return Prepared(
        name=scenario.label or f"{scenario.left}/{scenario.right}",
        net_file=network.net_file,
        sumo_args=(
            "--net-file",
            str(network.net_file),
            "--route-files",
            str(routes),
            "--time-to-teleport",
            "-1",  # no vehicle may jump a queue
        ),
        tls_id=JUNCTION_ID,
        junction=junction,
        rules=rules,
        lanes=lanes,
        fixed_greens_s=tuple(greens),
        demand_greens_s=design_greens_s(scenario, network, qmax_veh_h, rules),
        begin_s=0.0,
        end_s=duration_s,
        measured_from_s=0.0,
        lane_names={a.lane_id: a.name for a in network.approaches},
        views=_views(network.net_file, junction),
        exit_shapes=_exit_shapes(network.net_file, junction),
        camera_node=JUNCTION_ID,
        ring=scenario,
    )


def _views(net_file: Path, junction: Junction, view_m: float = VIEW_M) -> tuple[LaneView, ...]:
    """What the cameras see: each approach lane's last ``view_m``, each exit lane's first."""
    net = read_net(net_file)
    views = []
    for lane_id in junction.lanes:
        length = net.getLane(lane_id).getLength()
        views.append(LaneView(lane_id, max(length - view_m, 0.0), length))
    for lane_id in junction.out_lanes:
        views.append(LaneView(lane_id, 0.0, min(view_m, net.getLane(lane_id).getLength())))
    return tuple(views)


def _first_stretch(
    shape: tuple[tuple[float, float], ...], keep_m: float
) -> tuple[tuple[float, float], ...]:
    """The first ``keep_m`` metres of a polyline.

    >>> _first_stretch(((0.0, 0.0), (10.0, 0.0), (10.0, 10.0)), 15.0)
    ((0.0, 0.0), (10.0, 0.0), (10.0, 5.0))
    """
    pts = [shape[0]]
    run = 0.0
    for a, b in itertools.pairwise(shape):
        seg = math.hypot(b[0] - a[0], b[1] - a[1])
        if seg > 0 and run + seg >= keep_m:
            f = (keep_m - run) / seg
            pts.append((a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])))
            return tuple(pts)
        pts.append(b)
        run += seg
    return tuple(pts)


def _exit_shapes(net_file: Path, junction: Junction) -> dict[str, tuple[tuple[float, float], ...]]:
    net = read_net(net_file)
    return {
        lane_id: _first_stretch(
            tuple((float(x), float(y)) for x, y, *_ in net.getLane(lane_id).getShape()), VIEW_M
        )
        for lane_id in junction.out_lanes
    }


def prepare_net(
    scenario: NetScenario,
    *,
    qmax_veh_h: float,
    min_amber_s: float,
    min_all_red_s: float,
    fixed_greens_s: tuple[float, ...] | None,
    base_rules: TimingRules | None = None,
    rule_set: RuleSet | None = None,
    keep_program: bool = False,
) -> Prepared:
    """A user's net: the traffic light's own program and the scenario's files.

    ``rule_set`` (:mod:`signalsight.sim.rulesets`) sets every stage's clearances exactly, the
    green bounds and the view; ``keep_program``: the program's own clearances stand (RESCO's
    fixed-time baseline runs the scenario's program as it is)."""
    scenario.check()
    rs = rule_set or RuleSet("paper")
    junction = read_junction(
        scenario.net_file, scenario.tls_id, min_amber_s=min_amber_s, min_all_red_s=min_all_red_s
    )
    if not junction.lanes:
        raise ValueError(f"traffic light {junction.name!r} has no approach lanes to measure")
    if not keep_program and rs.amber_s is not None and rs.all_red_s is not None:
        junction = junction.with_clearances(rs.amber_s, rs.all_red_s)
    base = base_rules or TimingRules()
    rules = TimingRules(
        amber_s=min_amber_s if rs.amber_s is None else rs.amber_s,
        all_red_s=min_all_red_s if rs.all_red_s is None else rs.all_red_s,
        min_green_s=base.min_green_s if rs.min_green_s is None else rs.min_green_s,
        max_green_s=base.max_green_s if rs.max_green_s is None else rs.max_green_s,
        max_cycle_s=base.max_cycle_s,
        saturation_y=base.saturation_y,
        n_phases=junction.n_stages,
    )
    program = tuple(
        min(max(s.green_s or rules.min_green_s, rules.min_green_s), rules.max_green_s)
        for s in junction.stages
    )
    if fixed_greens_s is not None and len(fixed_greens_s) != junction.n_stages:
        raise ValueError(
            f"--greens expects {junction.n_stages} green times (one per stage of "
            f"{junction.name!r}), got {len(fixed_greens_s)}"
        )
    demand = lane_demand_veh_h(scenario, junction, net=read_net(scenario.net_file))
    return Prepared(
        name=scenario.name,
        net_file=scenario.net_file,
        sumo_args=tuple(scenario.sumo_args()),
        tls_id=junction.name,
        junction=junction,
        rules=rules,
        lanes=junction.lanes,
        fixed_greens_s=tuple(fixed_greens_s or program),
        demand_greens_s=demand_greens_s(junction, demand, qmax_veh_h, rules),
        begin_s=scenario.begin_s,
        end_s=scenario.end_s,
        measured_from_s=scenario.measured_from_s,
        views=_views(scenario.net_file, junction, VIEW_M if rs.view_m is None else rs.view_m),
        exit_shapes=_exit_shapes(scenario.net_file, junction),
        additional=scenario.additional_files,
    )
