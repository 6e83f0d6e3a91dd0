"""The run metrics collector: eq. (9)'s average speed, halts, waiting time and SUMO's time loss,
checked against values worked out by hand (a scripted libsumo stand-in, and a tiny SUMO run)."""

import subprocess
from types import SimpleNamespace

import pytest

from signalsight.sim.metrics import HALT_SPEED_MS, PAPER_LAP_TIME_S, MetricsCollector
from signalsight.sim.network import SPEED_LIMIT_MS, sumo_binary


class ScriptedVehicles:
    """libsumo's ``vehicle`` domain for a script: per step ``{id: speed}``; time loss fixed."""

    def __init__(self, steps, time_loss):
        self.steps, self.time_loss, self.k = steps, time_loss, -1

    def getIDList(self):
        return tuple(self.steps[self.k])

    def getSpeed(self, vid):
        return self.steps[self.k][vid]

    def getTimeLoss(self, vid):
        return self.time_loss[vid]


def test_collector_on_a_scripted_run():
    steps = [
        {"a": 10.0, "b": 0.05},  # b halts (below 0.1 m/s): a stop
        {"a": 10.0, "b": 0.0},  # b still halted: no new stop, waiting on
        {"a": 0.0, "b": 5.0},  # a halts: a stop
        {"a": 8.0, "b": 0.09, "c": 2.0},  # b halts again: a third stop; c enters
        {"b": 1.0, "c": 0.0},  # a has left; c halts: a fourth stop
    ]
    vehicles = ScriptedVehicles(steps, {"b": 4.0, "c": 6.0})
    collector = MetricsCollector(SimpleNamespace(vehicle=vehicles), step_s=0.5)
    for k in range(len(steps)):
        vehicles.k = k
        collector.sample()
    lanes = {"n": 3, "s": 1}
    m = collector.finish(passes=4, passes_per_lane=lanes, duration_s=900.0)

    # eq. (9): the sum of every sampled speed over the number of samples, in km/h
    speed_sum = 10.0 + 0.05 + 10.0 + 0.0 + 0.0 + 5.0 + 8.0 + 0.09 + 2.0 + 1.0 + 0.0  # 36.14
    assert m.avg_speed_kmh == pytest.approx(speed_sum / 11 * 3.6)  # 11.8276... km/h
    assert m.stops_per_pass == pytest.approx(4 / 4)
    # halted samples: b, b, a, b, c = 5 of 0.5 s
    assert m.waiting_time_per_pass_s == pytest.approx(5 * 0.5 / 4)
    # SUMO's time loss of the vehicles in the network at the end (b and c), per pass
    assert m.sumo_time_loss_per_pass_s == pytest.approx((4.0 + 6.0) / 4)
    assert m.vehicles == 2 and m.passes == 4 and m.sim_time_s == 900.0
    assert m.passes_per_lane == lanes and m.passes_per_lane is not lanes
    # eqs. (10)-(12) with the paper's 60 km/h and 3-minute lap
    lost = (60.0 - m.avg_speed_kmh) / 60.0 * 900.0
    passes = (900.0 - lost) / 180.0
    assert m.total_time_lost_s == pytest.approx(lost)
    assert m.average_passes == pytest.approx(passes)
    assert m.time_lost_per_pass_s == pytest.approx(lost / passes)
    assert m.to_dict()["avg_speed_kmh"] == m.avg_speed_kmh
    assert HALT_SPEED_MS == 0.1 and PAPER_LAP_TIME_S == 180.0
    assert round(SPEED_LIMIT_MS * 3.6, 9) == 60.0


def test_a_halt_is_strictly_below_the_threshold():
    vehicles = ScriptedVehicles([{"a": HALT_SPEED_MS}, {"a": 0.0}], {"a": 0.0})
    collector = MetricsCollector(SimpleNamespace(vehicle=vehicles), step_s=0.2)
    for k in range(2):
        vehicles.k = k
        collector.sample()
    m = collector.finish(passes=0, passes_per_lane={}, duration_s=10.0)
    # 0.1 m/s is not a halt, 0 m/s is; no pass: per-pass values divide by one
    assert m.stops_per_pass == 1.0 and m.waiting_time_per_pass_s == pytest.approx(0.2)


# -- a tiny SUMO run --------------------------------------------------------------------------

ROUTES = """<routes>
    <vType id="exact" sigma="0" speedFactor="1" speedDev="0" accel="2.5" decel="5"/>
    <vType id="slow" sigma="0" speedFactor="1" speedDev="0" maxSpeed="5"/>
    <vehicle id="slowed" type="exact" depart="0" departSpeed="max"><route edges="r0"/></vehicle>
    <vehicle id="steady" type="slow" depart="0" departSpeed="max"><route edges="r1"/></vehicle>
    <vehicle id="halted" type="exact" depart="0" departSpeed="max"><route edges="r2"/></vehicle>
</routes>
"""


def three_roads(tmp_path):
    """Three separate straight 2 km roads, 10 m/s, one lane each (no vehicle meets another)."""
    nod = tmp_path / "roads.nod.xml"
    nod.write_text(
        "<nodes>"
        + "".join(
            f'<node id="a{i}" x="0" y="{100 * i}"/><node id="b{i}" x="2000" y="{100 * i}"/>'
            for i in range(3)
        )
        + "</nodes>"
    )
    edg = tmp_path / "roads.edg.xml"
    edg.write_text(
        "<edges>"
        + "".join(
            f'<edge id="r{i}" from="a{i}" to="b{i}" numLanes="1" speed="10"/>' for i in range(3)
        )
        + "</edges>"
    )
    net = tmp_path / "roads.net.xml"
    subprocess.run(
        [sumo_binary("netconvert"), "-n", str(nod), "-e", str(edg), "-o", str(net)],
        check=True,
        capture_output=True,
    )
    routes = tmp_path / "roads.rou.xml"
    routes.write_text(ROUTES)
    return net, routes


@pytest.mark.sumo
def test_collector_on_a_tiny_sumo_run(tmp_path):
    """30 s in steps of 0.5 s; each vehicle on its own road (10 m/s), every speed set by hand:

    * ``steady`` drives its own top speed, 5 m/s, throughout: 60 samples of 5, no time loss;
    * ``slowed`` is held at 5 m/s from 5 s to 10 s (10 samples), then accelerates at 2.5 m/s²
      (6.25, 7.5, 8.75) back to 10: samples 10 × 10 + 10 × 5 + 22.5 + 37 × 10 = 542.5 m/s;
      time loss ``Σ dt (10 − v) / 10`` = 10 × 0.25 + 0.5 × (3.75 + 2.5 + 1.25) / 10 = 2.875 s;
    * ``halted`` stops dead at 10 s for 5 s (10 samples at 0: one halt, 5 s waiting), then
      accelerates at 2.5 m/s² (1.25 … 10 in 8 steps): samples 20 × 10 + 45 + 22 × 10 = 465 m/s;
      time loss 10 × 0.5 + 0.05 × (70 − 1.25 × 28) = 6.75 s.
    """
    import libsumo

    net, routes = three_roads(tmp_path)
    quiet = ["--no-step-log", "true", "--no-warnings", "true", "--duration-log.disable", "true"]
    libsumo.start(
        [sumo_binary("sumo"), "-n", str(net), "-r", str(routes), "--step-length", "0.5", *quiet]
    )
    try:
        collector = MetricsCollector(libsumo, step_s=0.5)
        v = libsumo.vehicle
        for k in range(1, 61):
            libsumo.simulationStep()
            collector.sample()
            t = k * 0.5
            if t == 5.0:  # speed mode 0: the set speed applies at once
                v.setSpeedMode("slowed", 0)
                v.setSpeed("slowed", 5.0)
            if t == 10.0:
                v.setSpeed("slowed", -1)
                v.setSpeedMode("slowed", 31)
                v.setSpeedMode("halted", 0)
                v.setSpeed("halted", 0.0)
            if t == 15.0:
                v.setSpeed("halted", -1)
                v.setSpeedMode("halted", 31)
        assert libsumo.simulation.getTime() == 30.0
        m = collector.finish(passes=5, passes_per_lane={"r0": 5}, duration_s=30.0)
    finally:
        libsumo.close()

    speed_sum = 542.5 + 60 * 5.0 + 465.0  # 1307.5 m/s over 180 samples
    assert m.avg_speed_kmh == pytest.approx(speed_sum / 180 * 3.6)  # 26.15 km/h
    assert m.avg_speed_kmh == pytest.approx(26.15)
    assert m.sumo_time_loss_per_pass_s == pytest.approx((2.875 + 0.0 + 6.75) / 5)
    assert m.stops_per_pass == pytest.approx(1 / 5)
    assert m.waiting_time_per_pass_s == pytest.approx(5.0 / 5)
    assert m.vehicles == 3 and m.passes == 5
    # eqs. (10)-(12): (60 − 26.15) / 60 × 30 s = 16.925 s lost over (30 − 16.925) / 180 passes
    assert m.total_time_lost_s == pytest.approx(16.925)
    assert m.average_passes == pytest.approx(13.075 / 180)
    assert m.time_lost_per_pass_s == pytest.approx(16.925 * 180 / 13.075)  # 233.0 s
