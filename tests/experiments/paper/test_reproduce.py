"""The reproduction of experiments 1 and 2: which runs it plans, that a shared scenario runs once,
the rows it builds from results and the files it writes. The runs themselves are stand-ins
(``run_ring`` patched) except in the one SUMO test."""

import csv
import json
from dataclasses import replace

import pytest

from signalsight.experiments.paper import reproduce as rp
from signalsight.experiments.paper.groups import find_group
from signalsight.sim.metrics import RunMetrics
from signalsight.sim.runner import RunConfig, RunResult
from signalsight.sim.scenario import RingScenario
from signalsight.vision.sensor import VisionConfig


def fake_result(scenario, config):
    """A result whose numbers say which run it was: speed = left vehicles, time lost = right."""
    metrics = RunMetrics(
        avg_speed_kmh=float(scenario.left),
        time_lost_per_pass_s=float(scenario.right),
        total_time_lost_s=1.0,
        average_passes=2.0,
        sumo_time_loss_per_pass_s=float(scenario.left + scenario.right),
        stops_per_pass=0.5,
        waiting_time_per_pass_s=3.0,
        passes=40,
        passes_per_lane={"n": 40},
        vehicles=scenario.left + scenario.right,
        sim_time_s=config.duration_s,
    )
    vision = {"counting_accuracy": 0.97} if config.sensor == "vision" else None
    return RunResult(
        label=scenario.label,
        config=config,
        greens_s=config.fixed_greens_s or (20.0, 20.0),
        metrics=metrics,
        cycles=[{"cycle_s": 50.0}, {"cycle_s": 70.0}],
        plans=[],
        transitions=[],
        wall_s=0.5,
        vision=vision,
        left=scenario.left,
        right=scenario.right,
    )


@pytest.fixture
def runs(monkeypatch):
    """Patch the module's ``run_ring``; the list records each run (left, right, controller,
    sensor) in the order they ran."""
    ran = []

    def run_ring(scenario, network, config, **kwargs):
        ran.append((scenario.left, scenario.right, config.controller, config.sensor))
        return fake_result(scenario, config)

    monkeypatch.setattr(rp, "run_ring", run_ring)
    return ran


def test_job_key_is_what_makes_two_runs_the_same():
    scenario = RingScenario(35, 37, label="0.150")
    config = RunConfig(controller="smart", duration_s=600.0)
    same = rp.Job(RingScenario(35, 37, label="50/50"), replace(config))  # the label is no part
    assert rp.Job(scenario, config).key == same.key
    # the vision settings count only where the vision sensor runs
    other_vision = replace(config, vision=VisionConfig(width_px=320, height_px=180))
    assert rp.Job(scenario, other_vision).key == rp.Job(scenario, config).key
    vision = replace(config, sensor="vision")
    assert (
        rp.Job(scenario, vision).key
        != rp.Job(scenario, replace(vision, vision=other_vision.vision)).key
    )
    for change in ({"seed": 1}, {"duration_s": 300.0}, {"controller": "fixed"}):
        assert rp.Job(scenario, replace(config, **change)).key != rp.Job(scenario, config).key


def test_run_jobs_runs_each_distinct_job_once_and_reports_progress(runs):
    a = rp.Job(RingScenario(22, 24), RunConfig(duration_s=60.0))
    b = rp.Job(RingScenario(30, 30), RunConfig(duration_s=60.0))
    seen = []
    results = rp.run_jobs(
        [a, b, a], network=None, workers=1, progress=lambda d, n, j: seen.append((d, n, j.key))
    )
    assert runs == [(22, 24, "fixed", "truth"), (30, 30, "fixed", "truth")]
    assert seen == [(1, 2, a.key), (2, 2, b.key)]
    assert set(results) == {a.key, b.key} and results[b.key].left == 30


def test_reproduce_plans_the_paper_tables_in_order(runs):
    base = RunConfig(duration_s=120.0, seed=7)
    rep = rp.reproduce(
        base=base,
        network=None,
        workers=1,
        sensors=("truth", "vision"),
        ours="max-pressure",
        controllers=("actuated", "smart"),  # smart is already there: not run twice
    )
    # per group: fixed, smart (truth, vision), ours (truth, vision); then actuated per group
    groups = ["0.100", "0.125", "0.150", "0.175", "50/50", "60/40", "70/30", "80/20"]
    kinds = [
        ("fixed", None),
        ("smart", "truth"),
        ("smart", "vision"),
        ("max-pressure", "truth"),
        ("max-pressure", "vision"),
    ]
    expected = [(g, *k) for g in groups for k in kinds] + [(g, "actuated", "truth") for g in groups]
    assert [(r["group"], r["controller"], r["sensor"]) for r in rep.rows] == expected
    # 0.150 and 50/50 are the same 35/37 scenario: run once per controller and sensor
    assert len(runs) == len(expected) - 6 and len(set(runs)) == len(runs)
    # the vision runs (the long ones) first
    n_vision = sum(1 for r in runs if r[3] == "vision")
    assert n_vision == 2 * 7 and all(r[3] == "vision" for r in runs[:n_vision])

    by = {(r["group"], r["controller"], r["sensor"]): r for r in rep.rows}
    fixed, smart = by["80/20", "fixed", None], by["80/20", "smart", "vision"]
    assert (fixed["left"], fixed["right"], fixed["avg_speed_kmh"]) == (63, 14, 63.0)
    assert fixed["initial_greens_s"] == [42.1, 10.6]  # the paper's fixed plan for 80/20
    assert fixed["paper_avg_speed_kmh"] == 40.953 and fixed["paper_time_lost_per_pass_s"] == 83.716
    assert smart["paper_avg_speed_kmh"] == 48.007 and smart["formula"] == "paper"
    assert smart["counting_accuracy"] == 0.97 and fixed["counting_accuracy"] is None
    assert fixed["mean_cycle_s"] == 60.0 and fixed["n_cycles"] == 2
    assert fixed["seed"] == 7 and fixed["duration_s"] == 120.0 and fixed["formula"] is None
    ours = by["80/20", "max-pressure", "truth"]
    assert ours["role"] == "ours" and ours["paper_avg_speed_kmh"] is None
    assert "role" not in by["80/20", "actuated", "truth"]
    assert by["50/50", "fixed", None]["experiment"] == 2
    assert by["0.150", "fixed", None]["experiment"] == 1
    assert (rep.seed, rep.duration_s, rep.formula) == (7, 120.0, "paper")


def test_reproduce_one_experiment_and_the_truth_sensor_only(runs):
    rep = rp.reproduce(base=RunConfig(duration_s=60.0), experiments=(2,), network=None, workers=1)
    assert [(r["group"], r["controller"]) for r in rep.rows] == [
        (g, c) for g in ("50/50", "60/40", "70/30", "80/20") for c in ("fixed", "smart")
    ]
    assert all(r["experiment"] == 2 for r in rep.rows) and len(runs) == 8


def test_row_for_rejects_a_net_run_and_works_without_a_group():
    result = fake_result(RingScenario(10, 12, label="mine"), RunConfig(controller="sotl"))
    row = rp.row_for(None, result)
    assert row["group"] == "mine" and row["experiment"] is None
    assert row["paper_avg_speed_kmh"] is None and row["sensor"] == "truth"
    with pytest.raises(TypeError, match="ring run"):
        rp.row_for(None, replace(result, metrics=object()))


def test_write_outputs_json_csv_and_figures(runs, tmp_path):
    rep = rp.reproduce(base=RunConfig(duration_s=60.0), experiments=(1,), network=None, workers=1)
    written = rp.write_outputs(rep, tmp_path / "out", argv=["reproduce", "--experiment", "1"])
    out = tmp_path / "out"
    assert written == [
        out / "results.json",
        out / "results.md",
        out / "results.csv",
        out / "performance_experiment1.png",
    ]
    page = (out / "results.md").read_text()  # the results page, made of the same JSON
    assert page.startswith("# Results\n") and "Table VII" in page
    data = json.loads((out / "results.json").read_text())
    assert data["rows"] == json.loads(json.dumps(rep.rows))
    assert data["provenance"]["command"] == "signalsight reproduce --experiment 1"
    assert (data["seed"], data["duration_s"], data["qmax_veh_h"]) == (0, 60.0, 1679.0)
    with (out / "results.csv").open() as f:
        table = list(csv.DictReader(f))
    assert len(table) == len(rep.rows) == 8
    assert "initial_greens_s" not in table[0] and "vision" not in table[0]
    assert table[0]["group"] == "0.100" and float(table[0]["avg_speed_kmh"]) == 22.0


@pytest.mark.sumo
def test_a_real_run_becomes_a_row_and_a_timeline(tmp_path):
    """One short SUMO run of the paper's group 0.100 under smart control (120 s)."""
    from signalsight.sim.network import build_two_ring_network

    group = find_group("0.100")
    job = rp.Job(
        RingScenario(group.left, group.right, label=group.group),
        RunConfig(controller="smart", duration_s=120.0, fixed_greens_s=group.fixed_greens_s),
    )
    results = rp.run_jobs([job], build_two_ring_network(tmp_path / "net"), workers=1)
    result = results[job.key]
    row = rp.row_for(group, result)
    m = result.metrics
    assert row["avg_speed_kmh"] == m.avg_speed_kmh and 0 < m.avg_speed_kmh <= 60.0
    assert row["time_lost_per_pass_s"] == m.time_lost_per_pass_s
    assert row["sumo_time_loss_per_pass_s"] == m.sumo_time_loss_per_pass_s
    assert row["passes"] == m.passes > 0 and row["vehicles"] == group.left + group.right
    assert row["initial_greens_s"] == [13.7, 14.1] and row["guard_violations"] == 0
    assert row["paper_time_lost_per_pass_s"] == 12.701  # the paper's smart value for 0.100
    rep = rp.Reproduction([row], results, 0, 120.0, 1679.0, "paper", "paper", 1.0)
    (figure,) = rp.write_timelines(rep, tmp_path)
    assert figure == tmp_path / "timeline_22-24_truth.png" and figure.stat().st_size > 0
