"""Real cameras at a junction, played from video files: the pipeline counts, the dry-run head
records what it would switch, and a camera that is gone (at start, or when its video ends) shows
in the health and sends its road to the fixed plan while the service keeps serving."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from signalsight.cli import main
from signalsight.serve.config import config_from_mapping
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


def _engine(videos: Path, tmp_path: Path, **edit) -> LiveJunction:
    data = tomllib.loads((videos / "serve.toml").read_text(encoding="utf-8"))
    data["interval_s"] = 10
    for cam in data["cameras"]:
        cam.update(edit.get(cam["name"], {}))
    cfg = config_from_mapping(data, base=videos, source="serve.toml")
    return LiveJunction(cfg, SqliteStore(tmp_path / "live.db"), workdir=tmp_path, speed=0)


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
