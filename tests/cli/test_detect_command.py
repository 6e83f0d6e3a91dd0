"""``signalsight detect``: JSON shape, annotated copies, and bad input as one line with exit 2."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from signalsight.cli import main


def street(h=360, w=640, shift=0):
    """A grey road with a few dark and coloured car-sized blocks."""
    img = np.full((h, w, 3), 110, np.uint8)
    img[: h // 3] = (170, 150, 120)  # sky-ish band
    blocks = ((60, 200, (30, 30, 180)), (300, 230, (40, 40, 40)), (480, 190, (200, 200, 200)))
    for x0, y, colour in blocks:
        x = x0 + shift
        cv2.rectangle(img, (x, y), (x + 90, y + 45), colour, -1)
        cv2.rectangle(img, (x + 15, y - 18), (x + 70, y), (60, 60, 60), -1)
    return img


@pytest.fixture
def photo(tmp_path):
    path = tmp_path / "street.png"
    cv2.imwrite(str(path), street())
    return path


@pytest.fixture
def video(tmp_path):
    path = tmp_path / "street.mp4"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), 5, (320, 180))
    assert writer.isOpened()
    for k in range(6):
        writer.write(cv2.resize(street(shift=8 * k), (320, 180)))
    writer.release()
    return path


def run_json(argv, capsys):
    assert main(argv) == 0
    captured = capsys.readouterr()
    return json.loads(captured.out), captured


def check_shape(body, source, backend, width, height):
    assert set(body) == {"source", "backend", "detections"}
    assert body["source"] == str(source) and body["backend"] == backend
    for d in body["detections"]:
        assert set(d) == {"frame", "class_name", "score", "xyxy"}
        assert isinstance(d["frame"], int) and isinstance(d["class_name"], str)
        assert isinstance(d["score"], float) and 0.0 <= d["score"] <= 1.0
        x1, y1, x2, y2 = d["xyxy"]
        assert 0 <= x1 < x2 <= width and 0 <= y1 < y2 <= height


def test_json_on_a_photo_with_the_bundled_backend(photo, capsys):
    body, _ = run_json(["detect", str(photo), "--json", "--conf", "0.05"], capsys)
    check_shape(body, photo, "bundled", 640, 360)
    assert body["detections"], "a low threshold finds something on the blocks"
    assert {d["frame"] for d in body["detections"]} == {0}
    assert {d["class_name"] for d in body["detections"]} == {"vehicle"}
    scores = [d["score"] for d in body["detections"]]
    assert min(scores) >= 0.05


def test_annotated_photo_is_written(photo, tmp_path, capsys):
    out = tmp_path / "out"
    body, captured = run_json(
        ["detect", str(photo), "--json", "--conf", "0.05", "--out", str(out)], capsys
    )
    written = out / "street_bundled.png"
    assert written.is_file() and f"wrote {written}" in captured.err.replace("\n", "")
    img = cv2.imread(str(written))
    assert img.shape == (360, 640, 3)
    assert body["detections"] and not np.array_equal(img, cv2.imread(str(photo)))


def test_table_without_json(photo, capsys):
    assert main(["detect", str(photo)]) == 0
    out = capsys.readouterr().out
    assert "bundled on street.png" in out and "in 1 frame" in out


def test_video_frames_json_and_annotated_mp4(video, tmp_path, capsys):
    out = tmp_path / "out"
    argv = [
        "detect",
        str(video),
        "--json",
        "--conf",
        "0.05",
        "--max-frames",
        "4",
        "--out",
        str(out),
    ]
    body, _ = run_json(argv, capsys)
    check_shape(body, video, "bundled", 320, 180)
    assert {d["frame"] for d in body["detections"]} <= {0, 1, 2, 3}
    cap = cv2.VideoCapture(str(out / "street_bundled.mp4"))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == 4


def test_bgsub_on_a_video(video, capsys):
    body, _ = run_json(["detect", str(video), "--backend", "bgsub", "--json"], capsys)
    check_shape(body, video, "bgsub", 320, 180)


# a 64x64 net: conv (BN) -> maxpool to a 2x2 grid -> 1x1 conv, 3 anchors x (5 + 2 classes)
TINY_CFG = (Path(__file__).parents[1] / "data" / "tiny_yolo.cfg").read_text()


def test_darknet_through_detector_options(photo, tmp_path, capsys):
    cfg = tmp_path / "tiny.cfg"
    cfg.write_text(TINY_CFG)
    bias = np.zeros(21)
    bias[4], bias[5], bias[6] = 10.0, 10.0, -10.0  # anchor 0: a sure car in every cell
    bias[7 + 4] = bias[14 + 4] = -10.0
    weights = tmp_path / "tiny.weights"
    with weights.open("wb") as fh:
        np.array([0, 2, 0], np.int32).tofile(fh)
        np.array([0], np.int64).tofile(fh)
        for arr in (np.zeros(4), np.ones(4), np.zeros(4), np.ones(4), np.zeros(4 * 3 * 9)):
            arr.astype(np.float32).tofile(fh)
        bias.astype(np.float32).tofile(fh)
        np.zeros(21 * 4, np.float32).tofile(fh)
    argv = ["detect", str(photo), "--backend", "darknet", "--json", "--conf", "0.5"]
    for opt in (f"cfg={cfg}", f"weights={weights}", 'names=["car", "truck"]', "input_size_px=64"):
        argv += ["--detector-option", opt]
    body, _ = run_json(argv, capsys)
    check_shape(body, photo, "darknet", 640, 360)
    assert len(body["detections"]) == 4  # the 2x2 grid's cells, letterboxed back to the frame
    assert {d["class_name"] for d in body["detections"]} == {"car"}


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        pytest.param(["--detector-option", "=1"], "KEY=VALUE", id="option-syntax"),
        pytest.param(["--detector-option", "foo=1"], "unexpected keyword", id="unknown-option"),
        pytest.param(["--detector-option", "nms_iou=5"], "nms_iou", id="bad-option-value"),
        pytest.param(["--backend", "darknet"], "needs --detector-option weights=", id="no-weights"),
        pytest.param(
            ["--backend", "darknet", "--detector-option", "weights=/no/such.weights"],
            "not found",
            id="missing-weights",
        ),
        pytest.param(
            ["--backend", "onnx", "--detector-option", "model=/no/such.onnx"],
            "not found",
            id="missing-model",
        ),
        pytest.param(["--backend", "nope"], "unknown detector backend", id="unknown-backend"),
        pytest.param(["--backend", "bgsub"], "give it a video", id="bgsub-photo"),
        pytest.param(["--conf", "2"], "--conf", id="bad-conf"),
        pytest.param(["--backend", "bgsub", "--conf", "0.5"], "--conf", id="bgsub-conf"),
        pytest.param(["--max-frames", "-1"], "--max-frames", id="bad-max-frames"),
    ],
)
def test_bad_options_are_one_line_and_exit_2(photo, extra, match, capsys):
    assert main(["detect", str(photo), "--json", *extra]) == 2
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("signalsight: error:") and match in lines[0]
    assert captured.out == ""


@pytest.mark.parametrize(
    ("name", "content", "match"),
    [
        pytest.param("missing.jpg", None, "no such file", id="missing"),
        pytest.param("broken.png", b"not a png", "cannot read", id="unreadable-image"),
        pytest.param("empty.jpg", b"", "cannot read", id="empty-image"),
        pytest.param("broken.mp4", b"not a video", "cannot read", id="unreadable-video"),
        pytest.param("notes.txt", b"hello", "cannot read", id="not-media"),
    ],
)
def test_bad_sources_are_one_line_and_exit_2(tmp_path, name, content, match, capsys):
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    assert main(["detect", str(path), "--json"]) == 2
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("signalsight: error:") and match in lines[0]
    assert captured.out == ""


def test_help_has_an_example(capsys):
    assert main(["detect", "--help"]) == 0
    assert "Example: signalsight detect" in capsys.readouterr().out
