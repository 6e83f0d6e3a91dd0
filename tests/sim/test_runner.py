import pytest

from signalsight.control.timing import TimingRules
from signalsight.sim.network import build_two_ring_network
from signalsight.sim.runner import RunConfig, design_greens_s, run_ring
from signalsight.sim.scenario import RingScenario

pytestmark = pytest.mark.sumo


@pytest.fixture(scope="module")
def network(tmp_path_factory):
    return build_two_ring_network(tmp_path_factory.mktemp("net"))


def test_fixed_run_serves_the_table_greens_and_is_deterministic(network):
    cfg = RunConfig(controller="fixed", duration_s=240.0, fixed_greens_s=(25.3, 25.4))
    a = run_ring(RingScenario(35, 37), network, cfg)
    b = run_ring(RingScenario(35, 37), network, cfg)
    assert a.metrics == b.metrics
    assert a.metrics.vehicles == 72
    full = a.cycles[:-1]
    assert full, "expected complete cycles in 240 s"
    for c in full:
        # greens run in 0.2 s ticks: each ends at the tick nearest its planned length
        assert c["greens_s"][0] == pytest.approx(25.3, abs=0.1 + 1e-9)
        assert c["greens_s"][1] == pytest.approx(25.4, abs=0.1 + 1e-9)
        assert c["cycle_s"] == pytest.approx(25.3 + 25.4 + 12, abs=0.2 + 1e-9)
    assert 0 < a.metrics.avg_speed_kmh <= 60.0 + 1e-6
    assert a.metrics.passes > 0


def test_a_lone_vehicle_drives_at_the_limit_except_at_the_junction(network):
    cfg = RunConfig(controller="fixed", duration_s=300.0, fixed_greens_s=(30.0, 30.0))
    r = run_ring(RingScenario(1, 0), network, cfg)
    assert r.metrics.avg_speed_kmh > 55.0
    assert r.metrics.sumo_time_loss_per_pass_s < 30.0


def test_smart_run_replans_from_measured_flows(network):
    cfg = RunConfig(controller="smart", duration_s=400.0, fixed_greens_s=(25.3, 25.4))
    r = run_ring(RingScenario(35, 37), network, cfg)
    plans = [p for p in r.plans if p["plan"] is not None]
    assert plans, "the smart controller never re-planned"
    assert all(g >= TimingRules().min_green_s for p in plans for g in p["plan"]["greens_s"])
    # after the first plan the greens differ from the initial fixed ones
    assert any(abs(c["greens_s"][0] - 25.3) > 1 for c in r.cycles[2:])


@pytest.mark.parametrize(
    ("left", "right", "match"),
    [
        pytest.param(-1, 10, ">= 0", id="negative"),
        pytest.param(0, 0, "at least one vehicle", id="none"),
        pytest.param(1000, 10, "do not fit", id="too-many"),
    ],
)
def test_bad_scenarios(network, left, right, match):
    with pytest.raises(ValueError, match=match):
        run_ring(RingScenario(left, right), network, RunConfig(duration_s=10.0))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        pytest.param({"duration_s": 0.0}, "duration", id="zero-duration"),
        pytest.param({"duration_s": -5.0}, "duration", id="negative-duration"),
        pytest.param({"controller": "magic"}, "controller", id="unknown-controller"),
        pytest.param({"sensor": "radar"}, "sensor", id="unknown-sensor"),
        pytest.param({"step_s": 0.0}, "step", id="zero-step"),
    ],
)
def test_bad_run_configs(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RunConfig(**kwargs)


def test_design_greens_grow_with_demand(network):
    low = design_greens_s(RingScenario(20, 20), network, 1679.0, TimingRules())
    high = design_greens_s(RingScenario(60, 20), network, 1679.0, TimingRules())
    assert high[0] > low[0] and high[1] <= high[0]
