"""compare end to end: tuning, evaluation, statistics, the Dask cluster against a serial run,
resuming from the store, failures that do not stop a sweep, bad input."""

from __future__ import annotations

import json

import pytest

from signalsight.cli import main
from signalsight.experiments.compare import engine
from signalsight.experiments.compare.core import compare
from signalsight.experiments.compare.scenarios import ScenarioSpec, parse_scenarios
from signalsight.experiments.compare.tasks import Store

pytestmark = pytest.mark.sumo

ROW_KEYS = {
    "scenario",
    "controller",
    "sensor",
    "n_seeds",
    "mean",
    "ci_low",
    "ci_high",
    "diff_vs_reference",
    "diff_ci_low",
    "diff_ci_high",
    "mean_stops",
    "throughput_veh_h",
    "guard_violations",
}


def _small(workers, store=None):
    return compare(
        parse_scenarios("80/20,60/40"),
        ["fixed", "best-fixed", "smart"],
        seeds=2,
        tune_seeds=1,
        duration_s=60.0,
        workers=workers,
        store=store,
    )


def test_a_two_worker_cluster_gives_the_serial_results():
    serial = _small(workers=1)
    parallel = _small(workers=2)
    assert serial.rows == parallel.rows
    assert serial.tuning == parallel.tuning
    rows = serial.rows
    assert len(rows) == 6 and set(rows[0]) >= ROW_KEYS
    assert all(r["n_seeds"] == 2 and r["guard_violations"] == 0 for r in rows)
    ref = [r for r in rows if r["controller"] == "fixed"]
    assert all(r["diff_vs_reference"] is None for r in ref)
    best = next(r for r in rows if r["controller"] == "best-fixed")
    assert best["tuned"]["greens_s"] and best["diff_vs_reference"] is not None
    assert serial.tuning["80/20 / best-fixed"]["grid_size"] == 25


def test_rerunning_with_the_same_store_runs_nothing(tmp_path, monkeypatch):
    store = Store(tmp_path)
    first = _small(workers=1, store=store)
    calls = []
    monkeypatch.setattr(engine, "run_task", lambda t: calls.append(t) or {"error": "ran"})
    again = _small(workers=1, store=store)
    assert calls == [] and again.rows == first.rows


def test_a_failed_run_is_reported_and_the_rest_go_on():
    specs = [ScenarioSpec("ok", group="80/20"), ScenarioSpec("too-full", left=900, right=5)]
    result = compare(specs, ["fixed", "smart"], seeds=2, tune_seeds=0, duration_s=30.0, workers=1)
    assert {(f.scenario, f.controller) for f in result.failures} == {
        ("too-full", "fixed"),
        ("too-full", "smart"),
    }
    assert "do not fit" in result.failures[0].error
    ok = [r for r in result.rows if r["scenario"] == "ok"]
    assert all(r["n_seeds"] == 2 for r in ok)


def test_compare_command_writes_json_csv_and_a_figure(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = [
        "compare",
        "--scenarios",
        "80/20",
        "--controllers",
        "fixed,actuated",
        "--seeds",
        "2",
        "--tune-seeds",
        "0",
        "--duration",
        "60",
        "--workers",
        "1",
        "--out",
        str(out),
        "--json",
    ]
    assert main(argv) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["reference"] == "fixed" and data["seeds"] == [0, 1]
    assert {r["controller"] for r in data["rows"]} == {"fixed", "actuated"}
    for name in ("comparison.json", "comparison.csv", "comparison.png"):
        assert (out / name).is_file()
    assert len(list((out / "runs").glob("*.json"))) == 4


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        pytest.param(["--controllers", "fixed,rl"], "unknown controller 'rl'", id="controller"),
        pytest.param(["--scenarios", "moon"], "unknown scenario", id="scenario"),
        pytest.param(["--seeds", "0"], "--seeds must be >= 1", id="no-seeds"),
        pytest.param(["--reference", "actuated"], "--reference 'actuated'", id="reference"),
        pytest.param(["--vision-option", "zoom=2"], "not a camera setting", id="vision-key"),
        pytest.param(["--vision-option", "miss_rate=1.5"], "miss_rate", id="vision-value"),
        pytest.param(
            ["--controller-option", "actuated:max_gap_s=2"], "NAME one of", id="option-name"
        ),
        pytest.param(
            ["--controller-option", "smart:hold_s=2"], "has no option 'hold_s'", id="option-key"
        ),
        pytest.param(
            ["--address", "tcp://127.0.0.1:9"],
            "cannot reach the Dask scheduler",
            id="unreachable-address",
        ),
    ],
)
def test_bad_compare_input_is_one_line_and_exit_2(capsys, extra, match):
    argv = [
        "compare",
        "--scenarios",
        "80/20",
        "--controllers",
        "fixed,smart",
        "--seeds",
        "1",
        "--tune-seeds",
        "0",
        "--duration",
        "30",
        *extra,
    ]
    assert main(argv) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert err[-1].startswith("signalsight: error:") and match in err[-1], err


def test_ablation_options_reach_the_evaluation_runs_only_and_key_them(tmp_path):
    """--controller-option sets options on top of the tuned setting in the evaluation runs;
    --vision-option keys vision runs; a controller that reads no camera runs on truth."""
    store = Store(tmp_path)
    specs = parse_scenarios("80/20")
    base = compare(
        specs,
        ["fixed", "lookahead"],
        seeds=1,
        tune_seeds=0,
        duration_s=60.0,
        workers=1,
        store=store,
    )
    counts = compare(
        specs,
        ["fixed", "lookahead"],
        seeds=1,
        tune_seeds=0,
        duration_s=60.0,
        workers=1,
        store=store,
        fixed_options={"lookahead": (("inputs", "counts"),)},
    )
    look = lambda c: next(r for r in c.rows if r["controller"] == "lookahead")  # noqa: E731
    assert look(base)["mean"] != look(counts)["mean"]
    assert len(list(store.dir.glob("*.json"))) == 3  # fixed once, lookahead twice
    from signalsight.experiments.compare.tasks import Task

    spec = specs[0]
    plain = Task(spec, "lookahead", 0, "vision")
    missing = Task(spec, "lookahead", 0, "vision", vision=(("miss_rate", 0.1),))
    assert plain.key() != missing.key()
    assert (
        Task(spec, "lookahead", 0, "truth", vision=(("miss_rate", 0.1),)).key()
        == Task(spec, "lookahead", 0, "truth").key()
    )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        pytest.param(
            {"seeds": 1001, "tune_seeds": 2}, "overlaps the tuning seeds", id="seeds-overlap"
        ),
        pytest.param(
            {"names": ["fixed", "delay-based"], "sensor": "vision"},
            "cannot take camera input",
            id="vision-cannot-feed",
        ),
    ],
)
def test_requests_that_cannot_work_are_refused_before_any_run(kwargs, match):
    from signalsight.experiments.compare.core import check_request

    args = {"names": ["fixed", "lookahead"], "reference": "fixed", **kwargs}
    with pytest.raises(ValueError, match=match):
        check_request(args.pop("names"), args.pop("reference"), **args)


def test_a_code_change_changes_the_stores_key(monkeypatch):
    import signalsight.provenance as prov
    from signalsight.experiments.compare.scenarios import parse_scenarios
    from signalsight.experiments.compare.tasks import Task

    (spec,) = parse_scenarios("80/20")
    before = Task(spec, "fixed", 0).key()
    vision_before = Task(spec, "lookahead", 0, "vision").key()
    monkeypatch.setattr(prov, "source_hash", lambda: "another-source")
    assert Task(spec, "fixed", 0).key() != before
    monkeypatch.undo()
    monkeypatch.setattr(prov, "model_hash", lambda path=None: "another-model")
    assert Task(spec, "fixed", 0).key() == before  # the model does not make a truth run
    assert Task(spec, "lookahead", 0, "vision").key() != vision_before


def test_resco_rules_and_metric_through_compare_and_simulate(tmp_path, capsys):
    """--rules resco --metric resco-delay --tune-seeds 0: every controller with its defaults,
    the rows keyed by the rule set, RESCO's delay as the compared value; simulate takes both."""
    from signalsight.sim.fourarm import build_four_arm

    built = build_four_arm(tmp_path / "net")
    toml = tmp_path / "s.toml"
    toml.write_text(f'[[scenario]]\nname = "x"\nsumocfg = "{built.sumocfg}"\nend = 600\n')
    out = tmp_path / "cmp"
    argv = ["compare", "--scenarios", str(toml), "--controllers", "fixed,max-pressure"]
    argv += ["--seeds", "1", "--tune-seeds", "0", "--rules", "resco", "--metric", "resco-delay"]
    assert main([*argv, "--out", str(out), "--no-atspm", "--workers", "1", "--json", "-q"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["rules"] == "resco" and data["metric"] == "resco-delay"
    rows = {r["controller"]: r for r in data["rows"]}
    stored = [json.loads(p.read_text()) for p in (out / "runs").glob("*.json")]
    by = {s["task"]["controller"]: s for s in stored}
    assert {s["task"]["rules"] for s in stored} == {"resco"}
    for name in ("fixed", "max-pressure"):
        assert rows[name]["mean"] == pytest.approx(by[name]["row"]["resco_delay_s"])
    sim = ["simulate", "--sumocfg", str(built.sumocfg), "--end", "600", "--sensor", "truth"]
    sim += ["--controller", "max-pressure", "--rules", "resco", "--metric", "resco-delay"]
    assert main([*sim, "--json"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["rules"] == "resco" and row["metric"] == "resco_delay_s"
    assert row["metric_value"] == pytest.approx(by["max-pressure"]["row"]["resco_delay_s"])


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        pytest.param(["--rules", "rsco"], "--rules must be one of paper, resco", id="rules"),
        pytest.param(["--metric", "delay"], "--metric 'delay' is not a measure", id="metric"),
        pytest.param(["--rules", "resco", "--sensor", "vision"], "--sensor truth", id="vision"),
    ],
)
def test_bad_rules_or_metric_are_one_line_before_the_run(tmp_path, capsys, argv, match):
    from signalsight.sim.fourarm import build_four_arm

    built = build_four_arm(tmp_path / "net")
    base = ["simulate", "--sumocfg", str(built.sumocfg), "--end", "60", "--controller", "fixed"]
    assert main([*base, *argv]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert err[-1].startswith("signalsight: error:") and match in err[-1], err


def test_another_sumo_through_traci_changes_the_stores_key(monkeypatch):
    """A run on an older SUMO through TraCI (RESCO's 1.9.2) never reuses a row of the wheels'."""
    import signalsight.provenance as prov
    from signalsight.experiments.compare.tasks import Task
    from signalsight.sim.sumo import SUMO_API_ENV

    (spec,) = parse_scenarios("80/20")
    wheels = Task(spec, "fixed", 0).key()
    monkeypatch.setenv(SUMO_API_ENV, "traci")
    monkeypatch.setattr(prov, "sumo_binary_version", lambda: "Eclipse SUMO sumo Version 1.9.2")
    assert Task(spec, "fixed", 0).key() != wheels
    assert prov.provenance([])["sumo"] == "Eclipse SUMO sumo Version 1.9.2"
