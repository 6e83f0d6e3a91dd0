"""Any SUMO junction: a four-arm, two-lane junction with a protected left phase, built with
netconvert here, run under every controller with both sensors; bad input; the N-stage Webster plan
held against SUMO's own tlsCycleAdaptation.py."""

from __future__ import annotations

import itertools
import json
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from signalsight.cli import main
from signalsight.control.state import Interval, SignalState
from signalsight.experiments.commands.simulate import NET_ROW_KEYS, net_row
from signalsight.sim.controllers import CONTROLLERS
from signalsight.sim.fourarm import build_four_arm
from signalsight.sim.junction import read_junction
from signalsight.sim.netscenario import NetScenario, lane_demand_veh_h, load_sumocfg
from signalsight.sim.network import sumo_binary
from signalsight.sim.runner import RunConfig, run
from signalsight.sim.setup import demand_greens_s
from signalsight.vision.sensor import VisionConfig

pytestmark = pytest.mark.sumo

SMALL = VisionConfig(width_px=320, height_px=180)


@pytest.fixture(scope="module")
def four_arm(tmp_path_factory):
    return build_four_arm(tmp_path_factory.mktemp("four_arm"))


@pytest.fixture(scope="module")
def scenario(four_arm):
    return replace(load_sumocfg(four_arm.sumocfg), end_s=240.0, warmup_s=60.0)


def test_the_junction_program_gives_four_stages_with_permitted_and_protected_lefts(four_arm):
    j = read_junction(four_arm.net_file)
    assert j.name == "C" and j.n_stages == 4 and j.n_links == 12
    greens = [s.green for s in j.stages]
    assert greens[0].count("g") == 2 and greens[1].count("G") == 2  # permitted, then protected
    assert all(s.amber_s == 3.0 and s.all_red_s == 0.0 for s in j.stages)
    # lane 0 of each approach carries two movements (through and right): a shared lane
    assert j.link_lanes.count("NC_0") == 2 and len(j.lanes) == 8
    assert j.critical_lanes(1) == ("NC_1", "SC_1")
    # the permitted left yields to the opposing through traffic, so both may be green
    left, through = j.link_lanes.index("NC_1"), j.link_lanes.index("SC_0") + 1
    assert j.conflicts.conflict(left, through)
    assert through in j.conflicts.yields[left]
    # its amber into the protected left phase keeps the left green
    amber = j.links(SignalState(0, Interval.AMBER, 0.0))
    assert amber[left] == "g" and amber.count("y") == 4


@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_every_controller_runs_on_the_four_arm_junction_with_the_truth_sensor(scenario, controller):
    result = run(scenario, RunConfig(controller=controller, sensor="truth", qmax_veh_h=1800.0))
    row = net_row(result)
    assert set(NET_ROW_KEYS) <= set(row)
    assert row["guard_violations"] == 0
    assert row["vehicles_departed"] > 30 and row["throughput_veh_h"] > 500
    assert 0.0 < row["mean_time_loss_s"] <= row["p95_time_loss_s"]
    assert row["duration_s"] == pytest.approx(240.0)
    assert result.transitions, "the signal never changed"


@pytest.mark.slow
@pytest.mark.parametrize("controller", [c for c, s in CONTROLLERS.items() if s.camera_input])
def test_every_controller_that_takes_camera_input_runs_on_the_vision_sensor(scenario, controller):
    short = replace(scenario, end_s=120.0, warmup_s=30.0)
    cfg = RunConfig(controller=controller, sensor="vision", qmax_veh_h=1800.0, vision=SMALL)
    row = net_row(run(short, cfg))
    assert row["guard_violations"] == 0
    assert row["counting_accuracy"] is not None and row["counting_accuracy"] > 0.9
    assert len(row["vision"]["counted"]) == 8  # per lane, both lanes of each approach


def test_delay_based_refuses_camera_input():
    with pytest.raises(ValueError, match="cannot take camera input"):
        RunConfig(controller="delay-based", sensor="vision")


def test_max_pressure_reads_queues_and_picks_stages_out_of_order(scenario):
    result = run(scenario, RunConfig(controller="max-pressure", sensor="truth", qmax_veh_h=1800))
    order = [stage for _, stage, interval in result.transitions if interval == "green"]
    assert len(set(order)) >= 3
    # not the program's round robin: it skips stages whose pressure is low
    assert any((b - a) % 4 != 1 for a, b in itertools.pairwise(order))
    assert result.guard_violations == 0


def test_smart_plans_four_greens_from_the_stage_windows(scenario):
    long = replace(scenario, end_s=900.0)
    result = run(long, RunConfig(controller="smart", sensor="truth", qmax_veh_h=1800.0))
    plans = [p["plan"] for p in result.plans if p["plan"] is not None]
    assert plans and all(len(p["greens_s"]) == 4 for p in plans)
    assert result.guard_violations == 0


def test_simulate_json_on_a_sumocfg(four_arm, capsys):
    argv = ["simulate", "--sumocfg", str(four_arm.sumocfg), "--controller", "actuated"]
    argv += ["--sensor", "truth", "--end", "120", "--warmup", "20", "--json"]
    assert main(argv) == 0
    row = json.loads(capsys.readouterr().out)
    assert set(NET_ROW_KEYS) <= set(row)
    assert row["scenario"] == "four_arm" and row["controller"] == "actuated"
    assert row["controller_params"] == {
        "max_gap_s": 3.0,
        "detector_gap_s": 2.0,
        "passing_time_s": 1.9,
        "min_green_s": None,
        "max_green_s": None,
    }


# -- bad input ----------------------------------------------------------------------------------


def _two_lights(tmp_path: Path) -> Path:
    nod = tmp_path / "two.nod.xml"
    nod.write_text(
        '<nodes><node id="a" x="0" y="0"/><node id="t1" x="200" y="0" type="traffic_light"/>'
        '<node id="t2" x="400" y="0" type="traffic_light"/><node id="b" x="600" y="0"/>'
        '<node id="n1" x="200" y="200"/><node id="s1" x="200" y="-200"/>'
        '<node id="n2" x="400" y="200"/><node id="s2" x="400" y="-200"/></nodes>'
    )
    edg = tmp_path / "two.edg.xml"
    edges = [
        ("a", "t1"),
        ("t1", "t2"),
        ("t2", "b"),
        ("n1", "t1"),
        ("t1", "s1"),
        ("n2", "t2"),
        ("t2", "s2"),
    ]
    edg.write_text(
        "<edges>"
        + "".join(f'<edge id="{f}{t}" from="{f}" to="{t}" numLanes="1"/>' for f, t in edges)
        + "</edges>"
    )
    net = tmp_path / "two.net.xml"
    subprocess.run(
        [
            sumo_binary("netconvert"),
            "-n",
            str(nod),
            "-e",
            str(edg),
            "-o",
            str(net),
            "--no-warnings",
            "true",
        ],
        check=True,
        capture_output=True,
    )
    return net


def _no_green(four_arm, tmp_path: Path) -> Path:
    text = four_arm.net_file.read_text()
    text = re.sub(r'state="[GgyrR]+"', 'state="rrrrrrrrrrrr"', text)
    out = tmp_path / "dark.net.xml"
    out.write_text(text)
    return out


@pytest.mark.parametrize(
    ("make_argv", "match"),
    [
        pytest.param(
            lambda fa, tmp: ["--sumocfg", str(fa.sumocfg), "--tls", "nope"],
            "no traffic light 'nope'",
            id="unknown-tls",
        ),
        pytest.param(
            lambda fa, tmp: ["--net", str(_two_lights(tmp)), "--routes", str(fa.route_file)],
            "2 traffic lights: choose one with --tls (t1, t2)",
            id="several-tls",
        ),
        pytest.param(
            lambda fa, tmp: ["--net", str(_no_green(fa, tmp)), "--routes", str(fa.route_file)],
            "has no green phase",
            id="program-without-green",
        ),
        pytest.param(
            lambda fa, tmp: ["--net", str(fa.net_file), "--routes", str(_garbage(tmp))],
            "does not parse",
            id="routes-do-not-parse",
        ),
        pytest.param(
            lambda fa, tmp: ["--sumocfg", str(_cfg_missing(fa, tmp))],
            "points at a missing file",
            id="sumocfg-missing-file",
        ),
        pytest.param(
            lambda fa, tmp: ["--sumocfg", str(fa.sumocfg), "--begin", "100", "--end", "50"],
            "--begin must be before --end",
            id="begin-after-end",
        ),
        pytest.param(
            lambda fa, tmp: ["--net", str(fa.net_file)],
            "--net needs --routes",
            id="net-without-routes",
        ),
        pytest.param(
            lambda fa, tmp: ["--sumocfg", str(fa.sumocfg), "--group", "80/20"],
            "not both",
            id="ring-and-net",
        ),
        pytest.param(
            lambda fa, tmp: ["--sumocfg", str(fa.sumocfg), "--greens", "10,10"],
            "--greens expects 4 green times",
            id="greens-per-stage",
        ),
        pytest.param(
            lambda fa, tmp: ["--sumocfg", str(fa.sumocfg), "--controller", "delay-based"],
            "cannot take camera input",
            id="delay-based-with-cameras",
        ),
        pytest.param(
            lambda fa, tmp: [
                "--sumocfg",
                str(fa.sumocfg),
                "--controller",
                "actuated",
                "--controller-option",
                "max_gap=3",
            ],
            "no option 'max_gap'",
            id="unknown-controller-option",
        ),
        pytest.param(
            lambda fa, tmp: ["--sumocfg", str(fa.sumocfg), "--drivers", "sumo"],
            "--drivers applies to the rings only",
            id="drivers-on-a-net",
        ),
    ],
)
def test_bad_junction_input_is_one_line_and_exit_2(four_arm, tmp_path, capsys, make_argv, match):
    log = tmp_path / "events.jsonl"
    argv = ["simulate", *make_argv(four_arm, tmp_path), "--log", str(log)]
    assert main(argv) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith("signalsight: error:"), err
    assert match in err[0]
    assert not log.exists()  # nothing half-written


def _garbage(tmp: Path) -> Path:
    p = tmp / "bad.rou.xml"
    p.write_text("<routes><vehicle id=")
    return p


def _cfg_missing(fa, tmp: Path) -> Path:
    p = tmp / "missing.sumocfg"
    p.write_text(
        f'<configuration><input><net-file value="{fa.net_file}"/>'
        '<route-files value="nowhere.rou.xml"/></input></configuration>'
    )
    return p


# -- reference: SUMO's own Webster tool ---------------------------------------------------------

REFERENCE_DEMAND = {
    **{(a, b): 520.0 for a, b in (("N", "S"), ("S", "N"))},
    **{(a, b): 80.0 for a, b in (("N", "W"), ("S", "E"))},
    **{(a, b): 200.0 for a, b in (("N", "E"), ("S", "W"))},
    **{(a, b): 300.0 for a, b in (("E", "W"), ("W", "E"))},
    **{(a, b): 50.0 for a, b in (("E", "N"), ("W", "S"))},
    **{(a, b): 150.0 for a, b in (("E", "S"), ("W", "N"))},
}


def _explicit_vehicles(path: Path, demand: dict[tuple[str, str], float]) -> Path:
    """One hour of evenly spaced vehicles with explicit routes (what tlsCycleAdaptation reads)."""
    rows = []
    for (a, b), rate in demand.items():
        n = int(rate)
        for k in range(n):
            rows.append((3600.0 * k / n, f"{a}{b}.{k}", f"{a}C C{b}"))
    lines = ["<routes>", '  <vType id="car"/>']
    for depart, vid, edges in sorted(rows):
        lines.append(f'  <vehicle id="{vid}" type="car" depart="{depart:.2f}">')
        lines.append(f'    <route edges="{edges}"/>')
        lines.append("  </vehicle>")
    path.write_text("\n".join([*lines, "</routes>"]) + "\n")
    return path


@pytest.mark.reference
def test_reference_n_stage_webster_matches_sumo_tls_cycle_adaptation(four_arm, tmp_path):
    """Our Webster plan for the junction's four stages against SUMO's tools/tlsCycleAdaptation.py
    for the same flows (1800 veh/h per lane, 3 s amber as the lost time of each phase, no
    all-red): the tool rounds to whole seconds, so greens and cycle agree within 1 s."""
    import sumo

    from signalsight.control.timing import TimingRules

    routes = _explicit_vehicles(tmp_path / "hour.rou.xml", REFERENCE_DEMAND)
    tool = Path(sumo.SUMO_HOME) / "tools" / "tlsCycleAdaptation.py"
    out = tmp_path / "adapted.add.xml"
    subprocess.run(
        [
            sys.executable,
            str(tool),
            "-n",
            str(four_arm.net_file),
            "-r",
            str(routes),
            "-b",
            "0",
            "-y",
            "3",
            "-a",
            "0",
            "-l",
            "3",
            "-o",
            str(out),
        ],
        check=True,
        capture_output=True,
    )
    theirs = [
        float(d)
        for d, state in re.findall(r'duration="([\d.]+)" state="([^"]+)"', out.read_text())
        if "G" in state and "y" not in state
    ]
    junction = read_junction(four_arm.net_file)
    scenario = NetScenario(four_arm.net_file, (routes,), begin_s=0.0, end_s=3600.0)
    demand = lane_demand_veh_h(scenario, junction)
    assert demand["NC_0"] == pytest.approx(600.0) and demand["NC_1"] == pytest.approx(200.0)
    ours = demand_greens_s(junction, demand, 1800.0, TimingRules(amber_s=3.0, all_red_s=0.0))
    assert len(theirs) == len(ours) == 4
    assert ours == pytest.approx(theirs, abs=1.0)
    assert sum(ours) + junction.lost_time_s == pytest.approx(sum(theirs) + 12.0, abs=1.5)


@pytest.mark.slow
def test_sumo_actuated_on_cameras_never_reads_the_truth_sensor(scenario, monkeypatch):
    """Under the vision sensor SUMO's actuated logic is fed by the cameras' virtual loops: the
    truth sensor is never read (it only observes, for the evaluation), and the loops' detections
    are overridden every tick."""
    from signalsight.sim.sensors import GroundTruthSensor

    calls: list[float] = []
    overrides: list[str] = []
    original = GroundTruthSensor.read
    monkeypatch.setattr(
        GroundTruthSensor, "read", lambda self, t: calls.append(t) or original(self, t)
    )
    import libsumo

    real = libsumo.inductionloop.overrideTimeSinceDetection

    def spy(loop_id, value):
        overrides.append(loop_id)
        return real(loop_id, value)

    monkeypatch.setattr(libsumo.inductionloop, "overrideTimeSinceDetection", spy)
    short = replace(scenario, end_s=40.0, warmup_s=10.0)
    cfg = RunConfig(controller="actuated", sensor="vision", qmax_veh_h=1800.0, vision=SMALL)
    row = net_row(run(short, cfg))
    assert calls == [] and row["guard_violations"] == 0
    assert len(set(overrides)) == 8  # one virtual loop per approach lane


@pytest.mark.sumo
def test_four_arm_peak_profile_slices_the_demand(tmp_path):
    import xml.etree.ElementTree as ET

    from signalsight.sim.fourarm import DEFAULT_DEMAND_VEH_H, PEAK_PROFILE, build_four_arm

    built = build_four_arm(tmp_path, end_s=600.0, profile=PEAK_PROFILE)
    flows = ET.parse(built.route_file).getroot().findall("flow")
    assert len(flows) == len(PEAK_PROFILE) * len(DEFAULT_DEMAND_VEH_H)
    assert len({f.get("id") for f in flows}) == len(flows)
    begins = sorted({float(f.get("begin")) for f in flows})
    assert begins == [100.0 * i for i in range(len(PEAK_PROFILE))]
    ns = [f for f in flows if f.get("id").startswith("NS_")]
    rates = [float(f.get("period")[4:-1]) * 3600 for f in sorted(ns, key=lambda f: f.get("id"))]
    assert rates == pytest.approx([520.0 * m for m in PEAK_PROFILE], rel=1e-4)
    with pytest.raises(ValueError, match="multipliers"):
        build_four_arm(tmp_path / "bad", end_s=600.0, profile=(1.0, -0.5))


def test_lookahead_serves_a_left_lane_in_its_protected_stage_not_beside_oncoming_traffic(
    scenario,
):
    """On the four-arm junction the left-turn lanes are permitted (``g``) in the through stage
    and protected in their own: the look-ahead model discharges them only in the protected
    one (taking them as discharged at saturation beside the oncoming traffic starved them)."""
    from signalsight.sim.controllers import stage_approach_lanes, stage_served_lanes
    from signalsight.sim.setup import prepare_net

    junction = prepare_net(
        scenario, qmax_veh_h=1800.0, min_amber_s=3.0, min_all_red_s=0.0, fixed_greens_s=None
    ).junction
    every, served = stage_approach_lanes(junction), stage_served_lanes(junction)
    lefts = {lane for lane in junction.lanes if lane.endswith("_1")}
    assert lefts and lefts & set(every[0])  # permitted beside the through traffic ...
    assert not lefts & set(served[0])  # ... but not served there
    assert {lane for k in range(junction.n_stages) for lane in served[k]} == set(junction.lanes)
