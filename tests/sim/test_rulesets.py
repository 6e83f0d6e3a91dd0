"""Rule sets (issue 27): RESCO's rules as its code sets them, on a real SUMO junction.

The four-arm junction is built here (netconvert); its program is copied with 5 s ambers so that
"RESCO's 3 s yellow" and "fixed keeps the program's own ambers" can be told apart.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import pytest

from signalsight.experiments.compare.core import check_request
from signalsight.experiments.compare.scenarios import parse_scenarios
from signalsight.sim.fourarm import build_four_arm
from signalsight.sim.netscenario import load_sumocfg
from signalsight.sim.network import sumo_writes_undeparted
from signalsight.sim.rulesets import RULE_SETS, get_rule_set
from signalsight.sim.run_types import RunConfig
from signalsight.sim.runner import prepare, run, sumo_args
from signalsight.sim.scenario import RingScenario

pytestmark = pytest.mark.sumo


@pytest.fixture(scope="module")
def five_s_ambers(tmp_path_factory) -> Path:
    """The four-arm junction with its program's ambers lengthened to 5 s: a sumocfg."""
    built = build_four_arm(tmp_path_factory.mktemp("four_arm_resco"))
    net = built.net_file.read_text(encoding="utf-8")

    def longer(m: re.Match[str]) -> str:
        return m.group(0).replace(m.group(1), 'duration="5"') if "y" in m.group(2) else m.group(0)

    net = re.sub(r'<phase (duration="[0-9.]+")\s+state="([^"]+)"', longer, net)
    built.net_file.write_text(net, encoding="utf-8")
    return built.sumocfg


def _short(cfg: Path, seconds: float = 600.0):
    s = load_sumocfg(cfg)
    return replace(s, end_s=s.begin_s + seconds)


def test_an_unknown_rule_set_is_refused_in_one_line():
    with pytest.raises(ValueError, match=r"--rules must be one of paper, resco, got 'rsco'"):
        get_rule_set("rsco")
    with pytest.raises(ValueError, match="--rules must be one of"):
        RunConfig(rule_set="rsco")


def test_resco_steps_sumo_at_one_second_and_refuses_the_cameras():
    assert RunConfig(rule_set="resco", sensor="truth").step_s == 1.0
    assert RunConfig(sensor="truth").step_s == 0.2
    with pytest.raises(ValueError, match=r"--rules resco steps SUMO at 1 s.*--sensor truth"):
        RunConfig(rule_set="resco", sensor="vision", controller="lookahead")


def test_resco_is_for_junctions_not_the_rings(tmp_path):
    config = RunConfig(rule_set="resco", sensor="truth")
    with pytest.raises(ValueError, match="--rules resco is for SUMO junctions"):
        prepare(RingScenario(10, 10), config, workdir=tmp_path)
    with pytest.raises(ValueError, match="not the rings"):
        check_request(["fixed"], "fixed", rules="resco", specs=parse_scenarios("80/20"))
    with pytest.raises(ValueError, match="--sensor truth"):
        check_request(["lookahead"], "lookahead", rules="resco", sensor="vision")


def test_resco_clearances_view_and_teleporting(five_s_ambers, tmp_path):
    scenario = _short(five_s_ambers)
    resco = prepare(
        scenario, RunConfig("lookahead", sensor="truth", rule_set="resco"), workdir=tmp_path
    )
    assert {(s.amber_s, s.all_red_s) for s in resco.junction.stages} == {(3.0, 0.0)}
    assert max(v.end_m - v.start_m for v in resco.views) > 80.0  # 200 m where the lane has it
    fixed = prepare(
        scenario, RunConfig("fixed", sensor="truth", rule_set="resco"), workdir=tmp_path
    )
    assert {s.amber_s for s in fixed.junction.stages} == {5.0}  # the scenario's own program
    paper = prepare(scenario, RunConfig("lookahead", sensor="truth"), workdir=tmp_path)
    assert {s.amber_s for s in paper.junction.stages} == {5.0}
    assert max(v.end_m - v.start_m for v in paper.views) <= 80.0
    args = sumo_args(resco, RunConfig("lookahead", sensor="truth", rule_set="resco"), tmp_path, [])
    assert args[args.index("--time-to-teleport") + 1] == "-1"
    assert "--time-to-teleport" not in sumo_args(paper, RunConfig(sensor="truth"), tmp_path, [])


def test_under_resco_greens_end_only_on_the_ten_second_decisions(five_s_ambers):
    scenario = _short(five_s_ambers)
    for controller in ("lookahead", "max-pressure"):
        result = run(scenario, RunConfig(controller, sensor="truth", rule_set="resco"))
        ends = [t for t, _, interval in result.transitions if interval == "amber"]
        assert len(ends) >= 5, (controller, result.transitions[:8])
        off = [
            t
            for t in ends
            if abs((t - scenario.begin_s) / 10.0 - round((t - scenario.begin_s) / 10.0)) > 1e-6
        ]
        assert not off, (controller, off)
        greens = [t for t, _, interval in result.transitions if interval == "green"]
        # 3 s yellow, no all-red: each new green starts 3 s after its decision
        assert all(any(abs(g - e - 3.0) < 1e-6 for e in ends) for g in greens[1:])
        assert result.guard_violations == 0
        assert result.metrics.resco_delay_s > 0


def test_the_fixed_baseline_is_not_held_to_the_decision_step(five_s_ambers):
    scenario = _short(five_s_ambers)
    result = run(scenario, RunConfig("fixed", sensor="truth", rule_set="resco"))
    ends = [t - scenario.begin_s for t, _, i in result.transitions if i == "amber"]
    assert any(abs(t / 10.0 - round(t / 10.0)) > 1e-6 for t in ends), ends


def test_this_sumo_writes_the_vehicles_never_inserted():
    # SUMO 1.9.2 refuses the option beside write-unfinished; the SUMO we install takes both
    assert sumo_writes_undeparted() is True


def test_the_rule_sets_say_what_they_fix():
    assert RULE_SETS["paper"].decision_s is None and RULE_SETS["paper"].teleport
    r = RULE_SETS["resco"]
    assert (r.step_s, r.decision_s, r.amber_s, r.all_red_s, r.view_m) == (
        1.0,
        10.0,
        3.0,
        0.0,
        200.0,
    )
    assert r.to_dict()["name"] == "resco"
