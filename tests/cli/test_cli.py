import json
import subprocess
import sys

import pytest

from signalsight.cli import main

SMART = ["simulate", "--group", "80/20", "--controller", "smart", "--duration", "5"]


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        pytest.param(["simulate", "--left", "-3", "--right", "5"], ">= 0", id="negative-amount"),
        pytest.param(
            ["simulate", "--left", "0", "--right", "0"], "at least one vehicle", id="no-vehicles"
        ),
        pytest.param(["simulate", "--left", "900", "--right", "5"], "do not fit", id="too-many"),
        pytest.param(["simulate", "--group", "0.999"], "unknown group", id="unknown-group"),
        pytest.param(
            ["simulate", "--left", "5", "--right", "5", "--duration", "0"],
            "duration",
            id="zero-duration",
        ),
        pytest.param(
            ["simulate", "--left", "5", "--right", "5", "--controller", "rl"],
            "controller",
            id="unknown-controller",
        ),
        pytest.param(
            ["simulate", "--left", "5", "--right", "5", "--greens", "10"],
            "--greens",
            id="bad-greens",
        ),
        pytest.param(
            ["simulate", "--left", "5", "--right", "5", "--qmax", "lots"], "--qmax", id="bad-qmax"
        ),
        pytest.param(["simulate", "--left", "5"], "--right", id="missing-right"),
        pytest.param(["reproduce", "--experiment", "3"], "--experiment", id="unknown-experiment"),
        pytest.param(["reproduce", "--sensor", "eyes"], "--sensor", id="unknown-sensor"),
        pytest.param(
            [*SMART, "--backend", "nope"], "unknown detector backend", id="unknown-backend"
        ),
        pytest.param([*SMART, "--detector-option", "=1"], "KEY=VALUE", id="bad-detector-option"),
        pytest.param(
            [*SMART, "--detector-option", "foo=1"], "unexpected keyword", id="unknown-option"
        ),
        pytest.param([*SMART, "--condition", "snow"], "--condition", id="unknown-condition"),
        pytest.param(
            [*SMART, "--backend", "darknet", "--detector-option", "weights=/no/such.weights"],
            "not found",
            id="missing-weights",
        ),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, match, capsys):
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("signalsight: error:")
    assert match in lines[0]
    assert "Traceback" not in captured.err


def test_usage_errors_exit_non_zero(capsys):
    assert main(["simulate", "--left", "abc"]) == 2
    assert "Traceback" not in capsys.readouterr().err


@pytest.mark.sumo
def test_simulate_json_row_has_the_stable_names(capsys):
    assert (
        main(
            ["simulate", "--group", "80/20", "--controller", "fixed", "--duration", "120", "--json"]
        )
        == 0
    )
    row = json.loads(capsys.readouterr().out)
    for key in (
        "experiment",
        "group",
        "left",
        "right",
        "controller",
        "sensor",
        "avg_speed_kmh",
        "time_lost_per_pass_s",
        "sumo_time_loss_per_pass_s",
        "paper_avg_speed_kmh",
        "paper_time_lost_per_pass_s",
    ):
        assert key in row
    assert (row["group"], row["left"], row["right"], row["controller"]) == (
        "80/20",
        63,
        14,
        "fixed",
    )
    assert row["paper_time_lost_per_pass_s"] == pytest.approx(83.716)


@pytest.mark.sumo
def test_reproduce_json_covers_every_table_row_and_is_deterministic(capsys, tmp_path):
    argv = ["reproduce", "--duration", "180", "--jobs", "2", "--sensor", "truth", "--json"]
    argv += ["--out", str(tmp_path)]
    assert main(argv) == 0
    first = json.loads(capsys.readouterr().out)
    assert {"seed", "duration_s", "qmax_veh_h", "rows"} <= set(first)
    rows = first["rows"]
    assert len(rows) == 24  # 8 table rows x fixed, smart and ours (lookahead)
    ours = [r for r in rows if r.get("role") == "ours"]
    assert len(ours) == 8 and {r["controller"] for r in ours} == {"lookahead"}
    from signalsight.experiments.paper.report import markdown_tables

    assert "ours lookahead (truth)" in markdown_tables(rows)
    assert {(r["experiment"], r["group"]) for r in rows} == {
        (1, "0.100"),
        (1, "0.125"),
        (1, "0.150"),
        (1, "0.175"),
        (2, "50/50"),
        (2, "60/40"),
        (2, "70/30"),
        (2, "80/20"),
    }
    for name in (
        "results.json",
        "results.csv",
        "performance_experiment1.png",
        "performance_experiment2.png",
    ):
        assert (tmp_path / name).stat().st_size > 0
    assert (
        main(["reproduce", "--duration", "180", "--jobs", "1", "--sensor", "truth", "--json"]) == 0
    )
    second = json.loads(capsys.readouterr().out)
    strip = lambda rs: [{k: v for k, v in r.items() if k != "wall_s"} for r in rs]  # noqa: E731
    assert strip(second["rows"]) == strip(rows)  # serial == parallel, run twice


def test_console_script_help():
    out = subprocess.run(
        [sys.executable, "-m", "signalsight.cli", "--help"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.returncode == 0
    assert "reproduce" in out.stdout and "simulate" in out.stdout


@pytest.mark.sumo
def test_evaluate_approach_scores_the_cameras_per_condition(capsys):
    argv = ["evaluate", "approach", "--groups", "80/20", "--conditions", "day,fog"]
    argv += ["--seeds", "0", "--duration", "30", "--jobs", "1", "--json"]
    assert main(argv) == 0
    body = json.loads(capsys.readouterr().out)
    assert [r["condition"] for r in body["rows"]] == ["day", "fog"]
    for r in body["rows"]:
        assert r["samples"] >= 25 and r["queue_veh_mae"] is not None
        assert r["mean_seen_queue_veh"] is not None and r["mean_true_queue_veh"] is not None
        assert r["arrivals_matched"] > 0 and r["arrival_s_mae"] < 5.0
    assert body["seeds"] == [0] and "command" in body["provenance"]


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--conditions", "sunny"], "--conditions"),
        (["--controller", "fixed"], "reads no approach view"),
        (["--groups", "0.999"], "0.999"),
    ],
)
def test_evaluate_approach_bad_input_is_one_line(argv, expected, capsys):
    assert main(["evaluate", "approach", *argv]) != 0
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err
