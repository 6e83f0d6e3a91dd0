import csv
import json

import pytest

from signalsight.cli import main

WARMUP_S = 20.0
DURATION_S = 60.0


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """A rendered 60 s clip of the north camera at 5 fps, its lane's sectors and true crossings."""
    from signalsight.sim.cameras import CameraRecorder, build_camera_rig, vehicle_poses
    from signalsight.sim.network import JUNCTION_ID, build_two_ring_network
    from signalsight.sim.runner import RunConfig, run_ring
    from signalsight.sim.scenario import RingScenario
    from signalsight.vision.count import sectors_for_lane
    from signalsight.vision.io import VideoWriter

    folder = tmp_path_factory.mktemp("clip")
    net = build_two_ring_network(folder)
    names = {a.lane_id: a.name for a in net.approaches}
    rig = build_camera_rig(net.net_file, JUNCTION_ID, lane_names=names).select(["north"])
    writer = VideoWriter(folder / "north.mp4", 5.0, 640, 360)
    recorder = CameraRecorder(
        rig, "day", fps=5.0, seed=3, on_frame=lambda cam, i, t, f: writer.write(f.image)
    )

    def on_step(t_s, sumo):
        if t_s + 1e-9 >= WARMUP_S:
            recorder.observe(round(t_s - WARMUP_S, 6), vehicle_poses(sumo, seed=3))

    run_ring(
        RingScenario(50, 30),
        net,
        RunConfig(controller="fixed", duration_s=WARMUP_S + DURATION_S, seed=3),
        on_step=on_step,
    )
    writer.close()
    sectors = sectors_for_lane(rig.cameras[0], rig.lanes[0])
    spec = "north=" + ";".join(
        " ".join(f"{x:.1f},{y:.1f}" for x, y in poly)
        for poly in (sectors.sector1_px, sectors.sector2_px)
    )
    truth = [e.t_s for e in recorder.logs["north"].crossings]
    return folder / "north.mp4", spec, sectors, truth, rig


@pytest.mark.sumo
@pytest.mark.slow
def test_count_cli_counts_a_rendered_clip(clip, tmp_path, capsys):
    video, spec, _, truth, _ = clip
    # bgsub: weight-free and always present (the bundled model is trained separately)
    backend = "bgsub"
    out = tmp_path / "out"
    rc = main(
        [
            "count",
            str(video),
            "--backend",
            backend,
            "--lane",
            spec,
            "--interval",
            "20",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    with open(out / "counts.csv", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    starts = [float(r["interval_start_s"]) for r in rows]
    ends = [float(r["interval_end_s"]) for r in rows]
    assert starts[0] == 0.0 and starts[1:] == ends[:-1] and starts[1] == 20.0
    assert ends[-1] == pytest.approx(summary["duration_s"])
    counted = sum(int(r["count"]) for r in rows)
    assert counted == summary["totals"]["north"]
    assert (out / "annotated.mp4").stat().st_size > 0
    assert summary["frames"] in (int(DURATION_S * 5), int(DURATION_S * 5) + 1)
    # bgsub is a weak detector (about 60-80 % counting accuracy): a loose bound
    assert len(truth) >= 5
    assert abs(counted - len(truth)) <= max(2, 0.35 * len(truth)), (counted, len(truth))


@pytest.mark.sumo
@pytest.mark.slow
def test_count_cli_counts_the_lanes_of_a_camera_calibration(clip, tmp_path, capsys):
    """A 4-click calibration of the camera (what a user makes with ``camera calibrate``) gives
    the lane its sectors; the counts match the clip's truth as loosely as pixel sectors do."""
    from signalsight.vision.calibration import calibration_toml, clicked_calibration
    from signalsight.vision.camera import LaneGeometry, lane_point_from_end

    video, _, _, truth, rig = clip
    lane = rig.lanes[0]
    watched = LaneGeometry(  # the 80 m the camera watches, as a user would mark it
        "north", (tuple(lane_point_from_end(lane, 80.0)), tuple(lane.stop_point_m)), lane.width_m
    )
    cal_file = tmp_path / "north.toml"
    cal_file.write_text(calibration_toml(clicked_calibration(rig.cameras[0], [watched], seed=1)))
    rc = main(["count", str(video), "--backend", "bgsub", "--calibration", str(cal_file),
               "--no-video", "--out", str(tmp_path / "out"), "--json"])  # fmt: skip
    assert rc == 0
    counted = json.loads(capsys.readouterr().out)["totals"]["north"]
    assert abs(counted - len(truth)) <= max(2, 0.35 * len(truth)), (counted, len(truth))


@pytest.mark.parametrize(
    ("args", "match"),
    [
        pytest.param(["--lane", "0,0 10,0;0,0 1,1 2,2"], "polygon", id="degenerate-lane"),
        pytest.param(
            ["--lane", "0,0 10,0 10,10 0,10;0,5 10,5 10,20 0,20"], "overlap", id="overlapping"
        ),
        pytest.param(
            ["--lane", "0,0 10,0 10,10 0,10;0,10 10,10 10,20", "--fps", "0"], "fps", id="fps-zero"
        ),
        pytest.param([], "at least one --lane", id="no-lane"),
    ],
)
def test_count_cli_bad_input_is_one_line(tmp_path, args, match, capsys):
    import cv2
    import numpy as np

    video = tmp_path / "tiny.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter.fourcc(*"MJPG"), 5.0, (64, 48))
    for k in range(5):
        writer.write(np.full((48, 64, 3), 40 * k, np.uint8))
    writer.release()
    rc = main(["count", str(video), "--backend", "bgsub", *args, "--no-video"])
    err = capsys.readouterr().err
    assert rc == 2 and match in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("name", "content", "match"),
    [
        pytest.param("empty.mp4", b"", "empty", id="zero-length"),
        pytest.param("junk.mp4", b"junk" * 100, "cannot decode", id="unreadable"),
    ],
)
def test_count_cli_bad_video(tmp_path, name, content, match, capsys):
    path = tmp_path / name
    path.write_bytes(content)
    rc = main(
        [
            "count",
            str(path),
            "--backend",
            "bgsub",
            "--lane",
            "0,0 10,0 10,10 0,10;0,10 10,10 10,20 0,20",
        ]
    )
    assert rc == 2 and match in capsys.readouterr().err


def test_count_cli_unreachable_stream(capsys, monkeypatch):
    import signalsight.vision.io.stream as stream

    monkeypatch.setattr(
        stream.FrameSource.__init__,
        "__kwdefaults__",
        {**stream.FrameSource.__init__.__kwdefaults__, "backoff_s": 0.001, "max_retries": 2},
    )
    rc = main(
        [
            "count",
            "rtsp://127.0.0.1:9/none",
            "--backend",
            "bgsub",
            "--lane",
            "0,0 10,0 10,10 0,10;0,10 10,10 10,20 0,20",
        ]
    )
    assert rc == 2 and "unreachable after 2 retries" in capsys.readouterr().err


def test_lanes_file(tmp_path):
    from signalsight.experiments.evaluate.counting import load_lanes

    j = tmp_path / "lanes.json"
    j.write_text(
        json.dumps(
            {
                "lanes": [
                    {
                        "name": "n",
                        "sector1": [[0, 0], [10, 0], [10, 10]],
                        "sector2": [[0, 0], [10, 10], [0, 10]],
                    }
                ]
            }
        )
    )
    t = tmp_path / "lanes.toml"
    t.write_text(
        '[[lanes]]\nname = "n"\nsector1 = [[0, 0], [10, 0], [10, 10]]\n'
        'sector2 = [[0, 0], [10, 10], [0, 10]]\ndirection = "reverse"\n'
    )
    assert load_lanes(j)[0].name == "n" and load_lanes(t)[0].direction == "reverse"
    bad = tmp_path / "x.txt"
    bad.write_text("")
    with pytest.raises(ValueError, match=r"\.json or \.toml"):
        load_lanes(bad)


def test_score_lane_separates_over_and_under_counts():
    from signalsight.experiments.evaluate.count_scoring import score_lane
    from signalsight.vision.count import Crossing

    truth = [20.0, 22.0, 40.0, 42.0]
    counted = [
        Crossing("n", 1, 20.8),  # matches 20.0
        Crossing("n", 2, 21.0, vehicles=2),  # one matches 22.0 (a count may not precede by >2 s)
        Crossing("n", 3, 80.0),  # outside the window: ignored
    ]
    s = score_lane("n", 0, truth, counted, 100.0, warmup_s=3.0)
    assert s.window_s == (10.0, 71.0)
    assert (s.true, s.counted, s.over, s.under) == (4, 3, 1, 2)
    assert s.accuracy == pytest.approx(0.75)


def test_noisy_truth_is_seeded_and_noisy():
    import numpy as np

    from signalsight.experiments.evaluate.count_scoring import noisy_truth_detections
    from signalsight.vision.render import ObjectTruth

    objs = [
        ObjectTruth(
            f"v{k}", (10 * k, 10, 10 * k + 30, 40), (10 * k, 10, 10 * k + 30, 40), 1.0, 900, 20.0
        )
        for k in range(20)
    ]
    a = noisy_truth_detections(objs, np.random.default_rng(1))
    b = noisy_truth_detections(objs, np.random.default_rng(1))
    assert np.array_equal(a.xyxy, b.xyxy)
    assert 0 < len(a) < len(objs)  # some dropped or merged
