"""Calibrated cameras in the service's configuration: a camera's calibration file, its lanes taken
from it (sectors cut to the image), and a controller that reads queues refused, in one line naming
the camera, where a lane has no calibrated geometry — at the config check and when an operator
switches to it."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from signalsight.serve.api import RateLimit, Tokens, create_app
from signalsight.serve.camera_config import missing_camera_input
from signalsight.serve.config import ConfigError, config_from_mapping
from signalsight.serve.engine import LiveJunction
from signalsight.serve.sites import Overlay, calibrated_zones
from signalsight.serve.store import SqliteStore
from signalsight.vision.calibration import (
    calibration_overlay,
    calibration_toml,
    clicked_calibration,
)
from signalsight.vision.camera import CameraIntrinsics, LaneGeometry, place_camera
from signalsight.vision.count import clip_to_image

SQ = [[0, 0], [100, 0], [100, 50], [0, 50]]
SQ2 = [[0, 50], [100, 50], [100, 100], [0, 100]]
QUEUE_CONTROLLERS = ("lookahead", "max-pressure", "sotl", "smart-demand")
WRITE = "w" * 20
AUTH = {"Authorization": f"Bearer {WRITE}"}


def make_calibration(
    folder: Path, camera: str, lane_id: str, *, size: tuple[int, int] = (320, 180)
) -> Path:
    """``<camera>.toml``: a four-click calibration of a camera over one straight lane (named
    ``<camera>_lane``, marked as junction lane ``lane_id``), as ``camera calibrate`` writes it."""
    lane = LaneGeometry(f"{camera}_lane", ((0.0, -90.0), (0.0, 0.0)), 3.5, lane_id)
    cam = dataclasses.replace(place_camera(lane, CameraIntrinsics(*size)), name=camera)
    path = folder / f"{camera}.toml"
    path.write_text(calibration_toml(clicked_calibration(cam, [lane])), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def cal_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("calibrations")
    make_calibration(folder, "a", "a_0")
    make_calibration(folder, "b", "b_0")
    big = folder / "big"
    big.mkdir()
    make_calibration(big, "a", "a_0", size=(640, 360))
    (folder / "broken.toml").write_text("[camera\n", encoding="utf-8")
    return folder


def site(controller: str = "smart", *, calibrated: tuple[str, ...] = ("a", "b")) -> dict:
    """Two cameras at a two-stage junction, one lane each: the cameras named in ``calibrated``
    with ``calibration = "<camera>.toml"`` and their lane from it, the others with pixel
    sectors."""
    cameras = []
    for cam in ("a", "b"):
        lane: dict = {"lane": f"{cam}_0"}
        table = {"name": cam, "source": f"{cam}.mp4", "width_px": 320, "height_px": 180}
        if cam in calibrated:
            table["calibration"] = f"{cam}.toml"
        else:
            lane.update(sector1=SQ, sector2=SQ2)
        cameras.append({**table, "lanes": [lane]})
    return {
        "junction": {"stages": ["Gr", "rG"], "links": ["a_0", "b_0"]},
        "controller": {"name": controller},
        "cameras": cameras,
    }


def _camera(d: dict, **kw) -> dict:
    d["cameras"][0].update(kw)
    return d


def _lane(d: dict, **kw) -> dict:
    d["cameras"][0]["lanes"][0].update(kw)
    return d


@pytest.mark.parametrize(
    ("change", "message"),
    [
        pytest.param(
            lambda: _camera(site(), calibration="gone.toml"),
            "gone.toml: no such file",
            id="missing-calibration-file",
        ),
        pytest.param(
            lambda: _camera(site(), calibration="broken.toml"),
            "broken.toml: not TOML",
            id="calibration-not-toml",
        ),
        pytest.param(
            lambda: _camera(site(), calibration="big/a.toml"),
            "cameras[0].calibration: big/a.toml calibrates a 640x360 picture, but width_px and "
            "height_px say 320x180",
            id="size-mismatch",
        ),
        pytest.param(
            lambda: _lane(site(), calibrated="nowhere"),
            "cameras[0].lanes[0].calibrated: expected a lane of a.toml ['a_lane'], got 'nowhere'",
            id="unknown-calibrated-lane",
        ),
        pytest.param(
            lambda: _lane(site(calibrated=("b",)), calibrated="a_lane"),
            "cameras[0].lanes[0].calibrated: camera 'a' has no calibration to take lane 'a_lane' "
            "from",
            id="calibrated-without-calibration",
        ),
        pytest.param(
            lambda: _camera(site(), calibration="b.toml"),
            "cameras[0].lanes[0]: lane 'a_0' has no sectors and b.toml no lane for it",
            id="no-sectors-and-no-calibrated-lane",
        ),
        pytest.param(
            lambda: _lane(site(), colour="red"),
            "cameras[0].lanes[0]: unknown key(s) ['colour']",
            id="unknown-lane-key",
        ),
        pytest.param(
            lambda: site("lookahead", calibrated=("b",)),
            "cams.toml: [controller].name: 'lookahead' reads queues and approaching vehicles "
            "(camera_input in the registry) but camera 'a' lane 'a_0' has no calibration: add "
            'calibration = "a.toml" (signalsight camera calibrate) to its [[cameras]] table',
            id="queues-controller-on-an-uncalibrated-camera",
        ),
        pytest.param(
            lambda: site("max-pressure", calibrated=()),
            "'max-pressure' reads vehicles in view (camera_input in the registry) but camera 'a' "
            "lane 'a_0' has no calibration: add calibration = \"a.toml\" (signalsight camera "
            "calibrate) to its [[cameras]] table (and 1 more lane(s) like it)",
            id="queues-controller-on-no-calibrated-camera",
        ),
        pytest.param(
            lambda: _lane(_camera(site("sotl"), calibration="b.toml"), sector1=SQ, sector2=SQ2),
            "[controller].name: 'sotl' reads queues and approaching vehicles (camera_input in the "
            "registry) but camera 'a' lane 'a_0' is not a lane of its calibration b.toml "
            "['b_lane']: add calibrated = \"<lane name>\" to its [[cameras.lanes]] table",
            id="queues-controller-on-a-lane-its-calibration-lacks",
        ),
    ],
)
def test_a_bad_calibrated_config_is_one_line_naming_the_key(cal_dir, change, message):
    with pytest.raises(ConfigError) as info:
        config_from_mapping(change(), base=cal_dir, source="cams.toml")
    text = str(info.value)
    assert message in text and "\n" not in text
    assert text.startswith("cams.toml: ")


@pytest.mark.parametrize("controller", [*QUEUE_CONTROLLERS, "smart"])
def test_calibrated_cameras_take_every_controller(cal_dir, controller):
    cfg = config_from_mapping(site(controller), base=cal_dir, source="cams.toml")
    for cam in cfg.cameras:
        assert cam.calibration is not None and cam.calibration_file == f"{cam.name}.toml"
        (lane,) = cam.calibrated
        assert lane is not None and lane.name == f"{cam.name}_lane"
        (s,) = cam.lanes
        assert s.name == f"{cam.name}_0" and s.px_to_road is not None
        # the calibration's sector 2 runs out of the bottom of the picture: cut to it
        whole = cam.calibration.sectors(lane, lateral_margin_m=cam.lateral_margin_m)
        assert max(y for _, y in whole.sector2_px) > 180
        for poly in (s.sector1_px, s.sector2_px):
            assert all(0 <= x <= 320 and 0 <= y <= 180 for x, y in poly)
        assert s.sector1_px == tuple((round(x, 1), round(y, 1)) for x, y in whole.sector1_px)
    assert missing_camera_input(controller, cfg.cameras) is None


def test_pixel_sectors_count_and_the_calibration_still_gives_the_queue_view(cal_dir):
    d = _lane(site("lookahead"), sector1=SQ, sector2=SQ2)
    cfg = config_from_mapping(d, base=cal_dir, source="cams.toml")
    a = cfg.cameras[0]
    assert a.lanes[0].sector1_px == tuple(map(tuple, np.array(SQ, float)))
    assert a.calibrated[0] is not None and a.calibrated[0].name == "a_lane"
    (zone,) = calibrated_zones(a)
    assert (zone.camera, zone.lane_id, zone.kind) == ("a", "a_0", "queue")
    assert zone.ruler is not None and zone.ruler.distances_m[-1] == pytest.approx(90.0, abs=0.1)


def test_an_uncalibrated_camera_has_no_zone(cal_dir):
    cfg = config_from_mapping(site(calibrated=("b",)), base=cal_dir, source="cams.toml")
    assert calibrated_zones(cfg.cameras[0]) == []
    assert [z.lane_id for z in calibrated_zones(cfg.cameras[1])] == ["b_0"]


@pytest.mark.parametrize(
    ("polygon", "expected"),
    [
        pytest.param(
            [(10, 10), (50, 10), (50, 40)], ((10.0, 10.0), (50.0, 10.0), (50.0, 40.0)), id="inside"
        ),
        pytest.param(
            [(10, 150), (50, 150), (50, 250), (10, 250)],
            ((10.0, 150.0), (50.0, 150.0), (50.0, 180.0), (10.0, 180.0)),
            id="out-of-the-bottom",
        ),
        pytest.param(
            [(-20, -20), (340, -20), (340, 200), (-20, 200)],
            ((0.0, 0.0), (320.0, 0.0), (320.0, 180.0), (0.0, 180.0)),
            id="over-the-whole-image",
        ),
        pytest.param(
            [(0, 0), (100, 0), (100, 50), (0, 50)],
            ((0.0, 0.0), (100.0, 0.0), (100.0, 50.0), (0.0, 50.0)),
            id="on-the-border",
        ),
    ],
)
def test_clip_to_image(polygon, expected):
    got = clip_to_image(polygon, 320, 180)
    assert set(got) == set(expected) and len(got) == len(expected)


def test_a_sector_wholly_outside_the_image_is_refused():
    with pytest.raises(ValueError, match="wholly outside the 320x180 image"):
        clip_to_image([(400, 10), (500, 10), (500, 60)], 320, 180)


def test_the_overlay_blends_the_calibration_layer_once_premultiplied(cal_dir):
    from signalsight.vision.calibration import load_calibration

    layer, alpha = calibration_overlay(load_calibration(cal_dir / "a.toml"))
    overlay = Overlay.from_layer(layer, alpha)
    image = np.full((180, 320, 3), 100, np.uint8)
    out = overlay.blend(image)
    drawn = alpha > 0
    assert drawn.any() and not drawn.all()
    expected = image * (1 - alpha[..., None]) + layer * alpha[..., None]
    np.testing.assert_allclose(out, expected, atol=0.51)
    assert (out[~drawn] == 100).all()


@pytest.fixture
def uncalibrated_engine(cal_dir, tmp_path):
    """A site whose cameras have no calibration (their videos do not exist: no frame is needed
    to switch controllers), run by the smart controller."""
    cfg = config_from_mapping(site(calibrated=()), base=tmp_path, source="cams.toml")
    e = LiveJunction(cfg, SqliteStore(tmp_path / "live.db"), workdir=tmp_path, speed=0)
    yield e
    e.stop()


@pytest.mark.parametrize("controller", QUEUE_CONTROLLERS)
def test_switching_to_a_queue_controller_without_calibration_is_422_and_changes_nothing(
    uncalibrated_engine, controller
):
    e = uncalibrated_engine
    client = TestClient(create_app(e, tokens=Tokens(frozenset({WRITE})), rate=RateLimit(burst=50)))
    e.advance(3)
    before = e.site.watched
    r = client.post("/api/v1/controller", json={"name": controller}, headers=AUTH)
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert detail == missing_camera_input(controller, e.config.cameras)
    assert (
        f"{controller!r} reads" in detail and "camera 'a' lane 'a_0' has no calibration" in detail
    )
    assert "\n" not in detail
    assert e.site.watched is before and e.site.controller_name == "smart"
    assert client.get("/api/v1/state").json()["controller"]["name"] == "smart"
    refused = [ev for ev in e.store.events(limit=100) if ev.get("action") == "controller"]
    assert refused[-1]["accepted"] is False and refused[-1]["reason"] == detail
    # a controller that reads stop-line counts only is still taken
    r = client.post("/api/v1/controller", json={"name": "webster-fixed"}, headers=AUTH)
    assert r.status_code == 200 and e.site.controller_name == "webster-fixed"


def test_calibrated_lanes_get_the_hi_res_logs_detector_zones(cal_dir):
    from signalsight.serve.sites import calibrated_detector_zones, camera_nema

    cfg = config_from_mapping(site(calibrated=("b",)), base=cal_dir, source="cams.toml")
    nema = camera_nema(cfg.junction, cfg.cameras)
    advance = {d.lane: d for d in nema.detectors if d.function == "Advance"}
    assert advance["b_0"].far_m == pytest.approx(47.0)  # half the marked 90 m, a 2 m zone
    zones = calibrated_detector_zones(cfg.cameras, nema)
    # only the calibrated camera: a stop-bar zone and an advance zone, on the map's channels
    assert {(z.camera, z.lane_id, z.kind) for z in zones} == {("b", "b_0", "detector")}
    assert sorted(z.channel for z in zones) == sorted(
        d.channel for d in nema.detectors if d.lane == "b_0"
    )
