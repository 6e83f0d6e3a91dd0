import json

import pytest

from signalsight.cli import main


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        pytest.param(
            ["evaluate", "detect", "--backend", "yolo9"], "unknown detector", id="backend"
        ),
        pytest.param(
            ["evaluate", "detect", "--backend", "darknet"], "needs --weights", id="no-weights"
        ),
        pytest.param(
            ["evaluate", "detect", "--backend", "darknet", "--weights", "/nope/y.weights"],
            "/nope/y.weights",
            id="missing-weights",
        ),
        pytest.param(
            ["evaluate", "detect", "--backend", "onnx", "--model", "/nope/m.onnx"],
            "/nope/m.onnx",
            id="missing-model",
        ),
        pytest.param(
            ["evaluate", "detect", "--backend", "bgsub", "--seeds", "1000"],
            "eval seeds",
            id="training-seed",
        ),
        pytest.param(
            ["evaluate", "detect", "--backend", "bgsub", "--conditions", "snow"],
            "unknown name 'snow'",
            id="condition",
        ),
        pytest.param(["evaluate", "detect", "--seeds", "3-1"], "--seeds", id="seeds"),
        pytest.param(["evaluate", "detect", "--frames", "0"], "--frames", id="frames"),
        pytest.param(["bench", "detect", "--backends", "gpu"], "unknown name 'gpu'", id="bench"),
        pytest.param(["bench", "detect", "--batch", "0"], "--batch", id="batch"),
        pytest.param(
            ["evaluate", "detect", "--backend", "bgsub", "--set", "speed=9"], "speed", id="set"
        ),
        pytest.param(["evaluate", "detect", "--set", "oops"], "KEY=VALUE", id="set-syntax"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, match, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err


@pytest.mark.slow
@pytest.mark.sumo
def test_evaluate_detect_bgsub_json(capsys):
    argv = ["evaluate", "detect", "--backend", "bgsub", "--conditions", "day"]
    fast = ["--set", "warmup_s=4", "--set", "history_s=4"]  # a short bgsub warm-up
    assert main([*argv, "--seeds", "0", "--frames", "3", *fast, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["backend"] == "bgsub" and out["iou"] == 0.5
    (row,) = out["results"]
    assert set(row) >= {"condition", "precision", "recall", "ap50", "n_frames", "n_vehicles"}
    assert row["condition"] == "day" and row["n_frames"] == 12  # 3 frames x 4 cameras
    assert row["n_vehicles"] > 0
    assert 0.0 <= row["recall"] <= 1.0
    assert out["config"]["method"] == "mog2" and out["config"]["warmup_s"] == 4
    assert "provenance" in out


@pytest.mark.slow
def test_bench_detect_bgsub_json(capsys):
    assert main(["bench", "detect", "--backends", "bgsub", "--frames", "5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    (row,) = out["results"]
    assert row["backend"] == "bgsub" and row["ms_per_frame"] > 0
    assert row["frames_per_s"] == pytest.approx(1000 / row["ms_per_frame"], rel=0.01)
