import dataclasses

import numpy as np
import pytest

from signalsight.vision.camera import lane_point_from_end, place_camera
from signalsight.vision.render import (
    CONDITIONS,
    Renderer,
    VehiclePose,
    cross_junction,
    get_condition,
    queue_poses,
    resolve_condition,
)

CLEAN_DAY = dataclasses.replace(get_condition("day"), shadows=False, noise_sigma=0.0)


def make_renderer(condition=CLEAN_DAY, seed=0, lane_index=0):
    scene, incoming = cross_junction()
    lane = incoming[lane_index]
    return Renderer(place_camera(lane), scene, condition, seed=seed), lane


def make_pose(lane, distance_m, vid="v", color=(200, 30, 30), lateral_m=0.0):
    xy = lane_point_from_end(lane, distance_m)
    u = lane.end_direction
    xy = xy + np.array([u[1], -u[0]]) * lateral_m
    heading = float(np.degrees(np.arctan2(u[0], u[1])) % 360.0)
    return VehiclePose(vid, float(xy[0]), float(xy[1]), heading, color_rgb=color)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        pytest.param({"length_m": 0.0}, "length_m", id="zero-length"),
        pytest.param({"width_m": -1.0}, "width_m", id="negative-width"),
        pytest.param({"x_m": float("nan")}, "x_m", id="nan-x"),
        pytest.param({"color_rgb": (300, 0, 0)}, "color_rgb", id="colour-out-of-range"),
    ],
)
def test_bad_pose_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        VehiclePose(**{"vehicle_id": "v", "x_m": 0.0, "y_m": 0.0, "heading_deg": 0.0, **kwargs})


@pytest.mark.parametrize("name", [pytest.param(n, id=n) for n in ("sunny", "", "Night")])
def test_unknown_condition_raises(name):
    with pytest.raises(ValueError, match="unknown condition"):
        get_condition(name)
    with pytest.raises(ValueError, match="unknown condition"):
        make_renderer(condition=name)


def test_box_encloses_the_rendered_vehicle_pixels_on_an_empty_road():
    renderer, lane = make_renderer()
    empty = renderer.render([]).image
    frame = renderer.render([make_pose(lane, 20.0)])
    # the vehicle's pixels differ clearly from the road; the lens blur, anti-aliased edges and
    # the contact shadow change a pixel or two round it
    diff = np.abs(frame.image.astype(int) - empty.astype(int)).sum(axis=2)
    ys, xs = np.nonzero(diff > 24)
    assert len(frame.objects) == 1 and len(xs) > 100
    x1, y1, x2, y2 = frame.objects[0].box_xyxy
    got = np.array([x1, y1, x2, y2])
    want = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
    assert np.abs(got - want).max() <= 3, (got, want)
    assert frame.objects[0].visibility == pytest.approx(1.0)
    inside = (diff[y1:y2, x1:x2] > 24).sum()
    assert frame.objects[0].visible_px == pytest.approx(inside, rel=0.15)


def test_a_near_vehicle_hides_a_far_one():
    renderer, lane = make_renderer()
    far_alone = renderer.render([make_pose(lane, 14.0, "far")]).objects[0]
    frame = renderer.render([make_pose(lane, 14.0, "far"), make_pose(lane, 7.0, "near")])
    by_id = {o.vehicle_id: o for o in frame.objects}
    assert by_id["near"].visibility == pytest.approx(1.0)
    assert by_id["far"].visibility < 0.9 * far_alone.visibility
    assert by_id["far"].visible_px < far_alone.visible_px
    assert by_id["far"].full_box_xyxy == far_alone.full_box_xyxy
    assert [o.vehicle_id for o in frame.objects] == ["near", "far"]  # nearest first


def test_order_of_the_input_does_not_change_the_occlusion():
    renderer, lane = make_renderer()
    a = renderer.render([make_pose(lane, 14.0, "far"), make_pose(lane, 7.0, "near")])
    b = renderer.render([make_pose(lane, 7.0, "near"), make_pose(lane, 14.0, "far")])
    assert np.array_equal(a.image, b.image) and a.objects == b.objects


def test_a_vehicle_out_of_view_has_no_truth():
    renderer, lane = make_renderer()
    behind = make_pose(lane, 0.0, lateral_m=0.0)
    behind = dataclasses.replace(behind, y_m=behind.y_m - 60.0)  # far behind the camera
    assert renderer.render([behind]).objects == ()


@pytest.mark.parametrize(
    ("seed_a", "seed_b", "same"),
    [pytest.param(3, 3, True, id="same-seed"), pytest.param(3, 4, False, id="other-seed")],
)
def test_determinism_by_seed(seed_a, seed_b, same):
    poses = queue_poses(cross_junction()[1][0], 8, prefix="q")
    frames = []
    for seed in (seed_a, seed_b):
        renderer, _ = make_renderer(condition="rain", seed=seed)
        frames.append([renderer.render(poses).image for _ in range(3)])
    assert all(np.array_equal(a, b) for a, b in zip(*frames, strict=True)) is same


def test_reset_repeats_the_noise():
    renderer, lane = make_renderer(condition="day", seed=5)
    first = renderer.render([make_pose(lane, 20.0)]).image
    renderer.render([])
    renderer.reset()
    assert np.array_equal(renderer.render([make_pose(lane, 20.0)]).image, first)


@pytest.mark.parametrize("name", [pytest.param(n, id=n) for n in CONDITIONS])
def test_every_condition_renders_a_frame_with_truth(name):
    renderer, lane = make_renderer(condition=name)
    frame = renderer.render(queue_poses(lane, 6, prefix="q"))
    assert frame.image.shape == (360, 640, 3) and frame.image.dtype == np.uint8
    assert 1 <= len(frame.objects) <= 6


def test_night_is_darker_and_fog_lowers_vehicle_contrast():
    poses = queue_poses(cross_junction()[1][0], 6, first_m=30.0, prefix="q")
    mean, contrast = {}, {}
    for name in ("day", "night", "fog"):
        # no lamps or glare: compare the bodies' contrast against the road only
        quiet = dataclasses.replace(get_condition(name), noise_sigma=0.0, headlights=False)
        renderer = make_renderer(condition=quiet)[0]
        empty = renderer.render([]).image.astype(float)
        frame = renderer.render(poses)
        img = frame.image.astype(float)
        mask = np.zeros(img.shape[:2], bool)
        for o in frame.objects:
            x1, y1, x2, y2 = o.box_xyxy
            mask[y1:y2, x1:x2] = True
        mean[name] = img.mean()
        contrast[name] = np.abs(img - empty)[mask].mean()
    assert mean["night"] < 0.5 * mean["day"]
    assert contrast["fog"] < 0.7 * contrast["day"]


def test_random_condition_is_seeded():
    assert resolve_condition("random", 7) == resolve_condition("random", 7)
    with pytest.raises(ValueError, match="unknown condition"):
        resolve_condition("snow")
