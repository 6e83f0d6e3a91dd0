"""Real cameras at a junction, played from video files: the pipeline counts, the dry-run head
records what it would switch, and a camera that is gone (at start, or when its video ends) shows
in the health and sends its road to the fixed plan while the service keeps serving. The rendered
cameras come with four-click calibrations: their lanes' queues and approaching vehicles reach the
controllers that read them, and the dashboard's picture shows the calibration."""

from __future__ import annotations

import dataclasses
import json
import re
import tomllib
from pathlib import Path

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient

from signalsight.cli import main
from signalsight.serve.api import _jpeg, create_app
from signalsight.serve.config import ConfigError, config_from_mapping
from signalsight.serve.engine import LiveJunction
from signalsight.serve.store import SqliteStore

pytestmark = [pytest.mark.sumo, pytest.mark.slow]

SECONDS = 40


@pytest.fixture(scope="module")
def videos(tmp_path_factory):
    out = tmp_path_factory.mktemp("videos")
    rc = main(
        [
            "render",
            "--left",
            "44",
            "--right",
            "30",
            "--camera",
            "all",
            "--duration",
            str(SECONDS),
            "--out",
            str(out),
        ]
    )
    assert rc == 0 and (out / "serve.toml").is_file()
    return out


def _engine(
    videos: Path, tmp_path: Path, *, controller: str = "smart", text: str | None = None, **edit
) -> LiveJunction:
    data = tomllib.loads(text or (videos / "serve.toml").read_text(encoding="utf-8"))
    data["interval_s"] = 10
    data["controller"]["name"] = controller
    for cam in data["cameras"]:
        cam.update(edit.get(cam["name"], {}))
    cfg = config_from_mapping(data, base=videos, source="serve.toml")
    return LiveJunction(cfg, SqliteStore(tmp_path / "live.db"), workdir=tmp_path, speed=0)


def _uncalibrated(videos: Path) -> str:
    """The rendered serve.toml as a user who counts with pixel sectors edits it: no calibration,
    the commented pixel sectors given."""
    text = (videos / "serve.toml").read_text(encoding="utf-8")
    text = re.sub(r"^(calibration|calibrated) = .*\n", "", text, flags=re.M)
    return re.sub(r"^# (sector[12] = )", r"\1", text, flags=re.M)


def _record_readings(e: LiveJunction) -> list:
    """What the controller reads each tick (the health monitor's checked measurements)."""
    readings: list = []
    tick = e.site.tick

    def recording(k: int, t: float):
        measured = tick(k, t)
        if measured is not None:
            readings.append(measured)
        return measured

    e.site.tick = recording  # type: ignore[method-assign]
    return readings


def _true_crossings(videos: Path) -> dict[str, int]:
    out = {}
    for name in ("north", "south", "east", "west"):
        truth = json.loads((videos / f"{name}_gt.json").read_text(encoding="utf-8"))
        out[name] = len(truth["crossings"])
    return out


def test_video_cameras_count_and_the_dry_run_head_records(videos, tmp_path):
    e = _engine(videos, tmp_path)
    try:
        e.advance(round(SECONDS / e.step_s))
        s = e.snapshot
        assert s["mode"] == "cameras"
        # every tick timed, whole and without the cameras' share (detect, track, count)
        assert e.tick_times.n == e.control_times.n == round(SECONDS / e.step_s)
        assert e.site.camera_s() > 0
        assert e.control_times.percentile(50) <= e.tick_times.percentile(50)
        assert e.control_times.max_ms <= e.tick_times.max_ms
        lanes_by_camera = {c.name: c.lane_ids[0] for c in e.config.cameras}
        true = _true_crossings(videos)
        counted = s["counts_since_start"]
        for cam, lane in lanes_by_camera.items():
            assert abs(counted[lane] - true[cam]) <= 1, (cam, counted, true)
        switches = [ev for ev in e.store.events(limit=1000) if ev["kind"] == "switch"]
        assert switches and {sw["links"] for sw in switches} >= {"GrGr", "yryr", "rrrr"}
        assert e.site.sequencer.guard.violations == 0
        assert sum(sum(r["counts"].values()) for r in e.store.intervals()) == sum(counted.values())
        # the videos end: stale cameras, every lane excluded, the roads on the fixed plan
        e.advance(round(20 / e.step_s))
        s = e.snapshot
        assert not any(c["ok"] for c in s["health"]["cameras"].values())
        assert all("stale" in h["faults"] for h in s["health"]["lanes"].values())
        assert s["controller"]["mode"] == "fixed_plan"
        modes = [ev for ev in e.store.events(limit=1000) if ev["kind"] == "mode"]
        assert modes and modes[-1]["mode"] == "fixed_plan"
    finally:
        e.stop()


def test_an_unreachable_camera_shows_in_health_and_the_rest_keep_counting(videos, tmp_path):
    e = _engine(videos, tmp_path, west={"source": str(tmp_path / "gone.mp4")})
    try:
        e.advance(round(20 / e.step_s))
        s = e.snapshot
        west = s["health"]["cameras"]["west"]
        assert not west["ok"] and "not found" in west["error"]
        lane_w = next(c.lane_ids[0] for c in e.config.cameras if c.name == "west")
        assert "stale" in s["health"]["lanes"][lane_w]["faults"]
        others = [lane for lane in s["health"]["lanes"] if lane != lane_w]
        assert all(s["health"]["lanes"][lane]["healthy"] for lane in others)
        assert sum(s["counts_since_start"][lane] for lane in others) > 0
        assert s["error"] is None and not s["finished"]
    finally:
        e.stop()


def test_calibrated_cameras_give_lookahead_queues_and_approaching_vehicles(videos, tmp_path):
    e = _engine(videos, tmp_path, controller="lookahead")
    readings = _record_readings(e)
    try:
        lanes = [lane for c in e.config.cameras for lane in c.lane_ids]
        assert all(c.calibration is not None and all(c.calibrated) for c in e.config.cameras)
        e.advance(round(SECONDS / e.step_s))
        for lane in lanes:
            assert any(lane in m.approach for m in readings), lane
            assert max(m.queue_veh.get(lane, 0) for m in readings) > 0, lane
        seen = sum(len(m.approach[lane].approaching) for m in readings for lane in m.approach)
        assert seen > 0
        assert any(m.approach[lane].halted_veh > 0 for m in readings for lane in m.approach)
        s = e.snapshot
        assert s["controller"]["name"] == "lookahead" and s["error"] is None
        assert e.site.sequencer.guard.violations == 0
        switches = [ev for ev in e.store.events(limit=1000) if ev["kind"] == "switch"]
        assert {sw["links"] for sw in switches} >= {"GrGr", "rGrG"}
    finally:
        e.stop()


def test_the_camera_picture_shows_the_calibration_under_the_annotations(videos, tmp_path):
    e = _engine(videos, tmp_path)
    try:
        e.advance(round(10 / e.step_s))
        client = TestClient(create_app(e))
        latest = e.site.cameras["north"]
        assert latest.overlay is not None and latest.result is not None
        r = client.get("/api/v1/cameras/north.jpg")
        assert r.status_code == 200
        shown = cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_COLOR).astype(float)
        plain = _jpeg(dataclasses.replace(latest, overlay=None))
        before = cv2.imdecode(np.frombuffer(plain, np.uint8), cv2.IMREAD_COLOR).astype(float)
        drawn = (1.0 - latest.overlay.keep[..., 0]) > 0
        away = cv2.dilate(drawn.astype(np.uint8), np.ones((9, 9), np.uint8)) == 0
        diff = np.abs(shown - before).mean(axis=2)
        assert drawn.mean() > 0.05 and away.mean() > 0.2
        assert diff[drawn].mean() > 20  # the grid, lanes and sectors over the road
        assert diff[away].mean() < 2  # elsewhere the same picture (JPEG noise aside)
    finally:
        e.stop()


def test_pixel_sectors_without_calibration_count_and_refuse_queue_controllers(videos, tmp_path):
    text = _uncalibrated(videos)
    with pytest.raises(ConfigError, match="camera 'north' lane 'Lne_J_0' has no calibration"):
        _engine(videos, tmp_path, controller="lookahead", text=text)
    e = _engine(videos, tmp_path, text=text)
    try:
        assert all(c.calibration is None for c in e.config.cameras)
        e.advance(round(SECONDS / e.step_s))
        assert e.site.cameras["north"].overlay is None
        true = _true_crossings(videos)
        counted = e.snapshot["counts_since_start"]
        for c in e.config.cameras:
            assert abs(counted[c.lane_ids[0]] - true[c.name]) <= 1, (c.name, counted, true)
    finally:
        e.stop()
