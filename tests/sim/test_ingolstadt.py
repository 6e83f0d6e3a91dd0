"""A real-city junction from the RESCO benchmark (InTAS Ingolstadt): three green stages, a
protected turn, 3 s ambers in which one link stays green, no all-red. Runs where ../shared is
present (CI has it); the project's own four-arm junction tests stand without it."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from signalsight.cli import main
from signalsight.experiments.commands.simulate import NET_ROW_KEYS, net_row
from signalsight.sim.controllers import CONTROLLERS
from signalsight.sim.junction import read_junction
from signalsight.sim.netscenario import load_sumocfg
from signalsight.sim.runner import RunConfig, run
from signalsight.vision.sensor import VisionConfig

CFG = (
    Path(__file__).resolve().parents[3]
    / "shared"
    / "scenarios"
    / "ingolstadt1"
    / "ingolstadt1.sumocfg"
)

pytestmark = [
    pytest.mark.external,
    pytest.mark.sumo,
    pytest.mark.skipif(not CFG.is_file(), reason=f"{CFG} is not here"),
]


@pytest.fixture(scope="module")
def short():
    # the first 3 minutes of the evening hour, the first minute not measured
    s = load_sumocfg(CFG)
    return replace(s, end_s=s.begin_s + 180.0, warmup_s=60.0)


def test_the_program_reads_as_three_stages_with_a_link_green_through_the_amber():
    j = read_junction(load_sumocfg(CFG).net_file)
    assert j.name == "gneJ207" and j.n_stages == 3
    assert [s.green_s for s in j.stages] == [38.0, 6.0, 37.0]
    assert all(s.amber_s == 3.0 and s.all_red_s == 0.0 for s in j.stages)
    assert j.lost_time_s == 9.0
    # link 2 (a permitted turn, 'g') stays green from stage 0 into the protected stage 1
    from signalsight.control.state import Interval, SignalState

    assert j.links(SignalState(0, Interval.AMBER, 0.0))[2] == "g"


@pytest.mark.parametrize("sensor", ["truth", "vision"])
@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_every_controller_runs_on_ingolstadt(short, controller, sensor):
    if sensor == "vision" and CONTROLLERS[controller].camera_input is None:
        with pytest.raises(ValueError, match="cannot take camera input"):
            RunConfig(controller=controller, sensor=sensor)
        return
    vision = VisionConfig(width_px=320, height_px=180)
    cfg = RunConfig(controller=controller, sensor=sensor, qmax_veh_h=1800.0, vision=vision)
    row = net_row(run(short, cfg))
    assert set(NET_ROW_KEYS) <= set(row)
    assert row["guard_violations"] == 0
    assert row["vehicles_departed"] > 30
    if sensor == "vision":
        assert row["counting_accuracy"] > 0.8


def test_simulate_command_on_the_ingolstadt_sumocfg(capsys):
    argv = [
        "simulate",
        "--sumocfg",
        str(CFG),
        "--controller",
        "actuated",
        "--duration",
        "120",
        "--sensor",
        "truth",
        "--json",
    ]
    assert main(argv) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["scenario"] == "ingolstadt1" and row["guard_violations"] == 0
    assert row["junction"]["tls_id"] == "gneJ207"
