"""Camera faults (vision/render/faults.py) and the ``hard`` condition."""

import dataclasses
import sys

import cv2
import numpy as np
import pytest

from signalsight.vision.camera import CameraIntrinsics, place_camera
from signalsight.vision.render import (
    CONDITION_NAMES,
    CONDITIONS,
    FAULT_NAMES,
    FaultConfig,
    Faults,
    ObjectTruth,
    RenderedFrame,
    Renderer,
    cross_junction,
    get_condition,
    hard_faults,
    queue_poses,
    resolve_condition,
)

W, H = 320, 180
SCENE, INCOMING = cross_junction()
CAMERA = place_camera(INCOMING[0], CameraIntrinsics(W, H))
POSES = queue_poses(INCOMING[0], 6, prefix="q")


def truth(box, vid="a"):
    return ObjectTruth(vid, box, box, 1.0, (box[2] - box[0]) * (box[3] - box[1]), 20.0)


def square_frame(box=(150, 100, 170, 120), level=255, background=30):
    img = np.full((H, W, 3), background, np.uint8)
    x1, y1, x2, y2 = box
    img[y1:y2, x1:x2] = level
    return RenderedFrame(img, (truth(box),))


def textured(seed=0):
    rng = np.random.default_rng(seed)
    img = rng.integers(40, 200, (H // 4, W // 4, 3), dtype=np.uint8)
    img = cv2.resize(img, (W, H), interpolation=cv2.INTER_NEAREST)
    return RenderedFrame(img, (truth((100, 80, 140, 120)),))


def copy(frame):
    return dataclasses.replace(frame, image=frame.image.copy())


def sharpness(img):
    return float(cv2.Laplacian(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), cv2.CV_64F).var())


# --- the config ---------------------------------------------------------------------------------


def test_default_config_is_all_off_and_leaves_frames_alone():
    assert FaultConfig().active == ()
    assert get_condition("day").faults == FaultConfig()
    frame = square_frame()
    assert Faults(FaultConfig(), CAMERA).apply(frame) is frame


def test_no_fault_renders_exactly_the_clean_frame():
    r = Renderer(CAMERA, SCENE, "rain", seed=3)
    a = [r.render(POSES) for _ in range(3)]
    r.reset()
    b = [r._render(POSES) for _ in range(3)]
    for fa, fb in zip(a, b, strict=True):
        assert np.array_equal(fa.image, fb.image) and fa.objects == fb.objects
        assert not fa.dropped


@pytest.mark.parametrize(
    "bad",
    [
        {"shake_px": -1.0},
        {"glare": 1.5},
        {"drop": 0.7, "duplicate": 0.5},
        {"resolution": 0.0},
        {"fps": 0.0},
        {"h264_kbps": float("nan")},
    ],
)
def test_bad_config_raises(bad):
    with pytest.raises(ValueError):
        FaultConfig(**bad)


def test_every_fault_has_a_name_and_a_description():
    on = FaultConfig(
        shake_px=1,
        exposure_step=0.2,
        glare=0.5,
        wet=0.5,
        dirt=0.5,
        blur_px=1,
        resolution=0.5,
        h264_kbps=800,
        drop=0.1,
    )
    assert on.active == FAULT_NAMES
    assert on.describe().count(",") == len(FAULT_NAMES) - 1


# --- each fault does what it says ---------------------------------------------------------------


def test_shake_moves_a_bright_square_and_its_box_by_the_same_offset():
    faults = Faults(FaultConfig(shake_px=3.0), CAMERA, seed=5)
    frame = square_frame()
    ys, xs = np.nonzero(frame.image[..., 0] > 128)
    moved_any = False
    for k in range(12):
        out = faults.apply(copy(frame), t_s=k * 0.2)
        # brightness-weighted centroid (sub-pixel) of the square, before and after
        g = out.image[..., 0].astype(float) - 30
        yy, xx = np.mgrid[0:H, 0:W]
        cx, cy = (g * xx).sum() / g.sum() - xs.mean(), (g * yy).sum() / g.sum() - ys.mean()
        (bx1, by1, bx2, by2), (ox1, oy1, ox2, oy2) = out.objects[0].box_xyxy, (150, 100, 170, 120)
        bcx, bcy = (bx1 + bx2 - ox1 - ox2) / 2, (by1 + by2 - oy1 - oy2) / 2
        assert abs(bcx - cx) <= 1.0 and abs(bcy - cy) <= 1.0
        assert out.objects[0].full_box_xyxy == out.objects[0].box_xyxy
        assert abs(cx) <= 3.5 and abs(cy) <= 3.5  # sub-pixel to a few pixels
        moved_any |= abs(cx) > 0.5 or abs(cy) > 0.5
    assert moved_any


def test_shake_drops_a_box_shaken_out_of_the_picture_and_clips_the_rest():
    faults = Faults(FaultConfig(shake_px=3.0), CAMERA, seed=1)
    frame = RenderedFrame(
        np.zeros((H, W, 3), np.uint8), (truth((0, 0, 1, 1), "edge"), truth((0, 50, 40, 90)))
    )
    for k in range(10):
        out = faults.apply(copy(frame), t_s=k * 0.3)
        for o in out.objects:
            x1, y1, x2, y2 = o.box_xyxy
            assert 0 <= x1 < x2 <= W and 0 <= y1 < y2 <= H


def test_exposure_steps_are_sudden_and_settle_within_about_a_second():
    cfg = FaultConfig(exposure_step=0.4, exposure_every_s=2.0, fps=10.0)
    faults = Faults(cfg, CAMERA, seed=2)
    grey = RenderedFrame(np.full((H, W, 3), 100, np.uint8), ())
    means = np.array([faults.apply(copy(grey)).image.mean() for _ in range(300)]) / 100.0
    jumps = np.flatnonzero(np.abs(np.diff(means)) > 0.15) + 1
    assert len(jumps) >= 5  # about one step every 2 s over 30 s
    for k in jumps:
        later = jumps[(jumps > k) & (jumps <= k + 11)]
        if not len(later) and k + 11 < len(means):
            assert abs(means[k + 11] - 1.0) < 0.04  # settled 1.1 s later


def test_glare_takes_contrast_away_and_brightens_towards_the_sun():
    frame = textured()
    out = Faults(FaultConfig(glare=0.7), CAMERA, seed=0).apply(copy(frame))

    def local_contrast(img):  # the texture, without the veil's own slow gradient
        f = img.astype(np.float32)
        return float((f - cv2.GaussianBlur(f, (0, 0), 6)).std())

    assert local_contrast(out.image) < 0.8 * local_contrast(frame.image)
    top = out.image[: H // 6].mean() - frame.image[: H // 6].mean()
    bottom = out.image[-H // 6 :].mean() - frame.image[-H // 6 :].mean()
    assert top > bottom > 0


def test_wet_road_is_darker_and_reflects_a_vehicle_below_it():
    bg = np.full((H, W, 3), 110, np.uint8)
    faults = Faults(FaultConfig(wet=1.0), CAMERA, seed=0)
    wet_bg = faults.prepare_background(bg)
    assert wet_bg[-20:].mean() < 100  # near road: darker
    assert wet_bg[-20:].mean() < wet_bg[H // 3].mean()  # far road: the sky's sheen
    img = wet_bg.copy()
    box = (140, 90, 180, 120)
    img[90:120, 140:180] = (30, 30, 230)  # a red car
    out = faults.apply(RenderedFrame(img, (truth(box),)))
    below = out.image[121:130, 145:175].astype(int)
    road = wet_bg[121:130, 145:175].astype(int)
    assert (below[..., 2] - below[..., 1]).mean() > 25  # red mirrored onto the road
    assert (road[..., 2] - road[..., 1]).mean() < 5
    assert np.array_equal(out.image[90:120, 140:180], img[90:120, 140:180])  # car untouched
    assert np.array_equal(out.image[:89], img[:89])


def test_wet_road_streaks_below_headlights():
    bg = np.full((H, W, 3), 40, np.uint8)
    faults = Faults(FaultConfig(wet=1.0), CAMERA, seed=0)
    wet_bg = faults.prepare_background(bg)
    img = wet_bg.copy()
    img[100:110, 150:170] = 60
    img[106:109, 152:156] = 255  # a headlight
    out = faults.apply(RenderedFrame(img, (truth((150, 100, 170, 110)),)))
    streak = out.image[111:125, 150:160].astype(int) - wet_bg[111:125, 150:160]
    assert streak.mean() > 5


def test_lens_dirt_is_a_fixed_seeded_pattern():
    frame = textured()
    a = Faults(FaultConfig(dirt=0.8), CAMERA, seed=4)
    d1 = a.apply(copy(frame)).image.astype(int) - frame.image
    d2 = a.apply(copy(frame)).image.astype(int) - frame.image
    assert np.array_equal(d1, d2)  # the same blotches every frame
    changed = np.any(d1 != 0, axis=2).mean()
    assert 0.02 < changed < 0.9
    other = Faults(FaultConfig(dirt=0.8), CAMERA, seed=5).apply(copy(frame)).image
    assert not np.array_equal(other, frame.image + d1)


def test_defocus_and_low_resolution_lose_detail_keep_size_and_boxes():
    frame = textured()
    base = sharpness(frame.image)
    for cfg in (FaultConfig(blur_px=1.5), FaultConfig(resolution=0.5)):
        out = Faults(cfg, CAMERA).apply(copy(frame))
        assert out.image.shape == frame.image.shape
        assert out.objects == frame.objects
        assert sharpness(out.image) < 0.7 * base


@pytest.mark.parametrize("pyav", [True, False], ids=["h264", "jpeg-fallback"])
def test_h264_leaves_artefacts_and_keeps_its_state(pyav, monkeypatch):
    if not pyav:
        monkeypatch.setitem(sys.modules, "av", None)
    else:
        pytest.importorskip("av")
    r = Renderer(CAMERA, SCENE, "day", seed=0)
    clean = [r.render(queue_poses(INCOMING[0], 6, first_m=0.5 + 2 * k)) for k in range(12)]
    faults = Faults(FaultConfig(h264_kbps=300), CAMERA, seed=0)
    out = [faults.apply(copy(f)) for f in clean]
    psnr = [cv2.PSNR(f.image, o.image) for f, o in zip(clean, out, strict=True)]
    assert all(22 < p < 45 for p in psnr), psnr
    assert faults._encoder is not None and faults._encoder.uses_h264 == pyav
    faults.reset()
    again = [faults.apply(copy(f)) for f in clean]
    if pyav:  # a fresh encoder after the reset: the same stream again
        assert all(np.array_equal(a.image, b.image) for a, b in zip(out, again, strict=True))


def test_dropped_and_duplicated_fractions_are_close_to_the_config():
    faults = Faults(FaultConfig(drop=0.1, duplicate=0.05), CAMERA, seed=9)
    n, dropped, duplicated = 3000, 0, 0
    previous = None
    for k in range(n):
        frame = RenderedFrame(np.full((4, 4, 3), k % 256, np.uint8), (truth((0, 0, k + 1, 1)),))
        faults._shape = (4, 4)  # tiny frames: only the transport fault works on them
        out = faults.apply(frame)
        if out.dropped:
            dropped += 1
            assert previous is not None and np.array_equal(out.image, previous.image)
            assert out.objects == previous.objects
        elif out.objects != frame.objects:
            duplicated += 1
            assert previous is not None and out.objects == previous.objects
            assert np.array_equal(out.image, previous.image)
        previous = out
    assert abs(dropped / n - 0.1) < 0.02
    assert abs(duplicated / n - 0.05) < 0.015


# --- determinism, reset, the hard condition -----------------------------------------------------

ALL_BUT_H264 = FaultConfig(
    shake_px=2.0,
    exposure_step=0.3,
    exposure_every_s=1.0,
    glare=0.5,
    wet=0.6,
    dirt=0.6,
    blur_px=0.8,
    resolution=0.7,
    drop=0.1,
    duplicate=0.1,
)


def stream(faults, n=10):
    r = Renderer(CAMERA, SCENE, "dusk", seed=1)
    return [faults.apply(r.render(POSES), t_s=k * 0.2) for k in range(n)]


def test_faults_are_deterministic_per_seed():
    a = stream(Faults(ALL_BUT_H264, CAMERA, seed=3))
    b = stream(Faults(ALL_BUT_H264, CAMERA, seed=3))
    c = stream(Faults(ALL_BUT_H264, CAMERA, seed=4))
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.image, y.image) and x.objects == y.objects
    assert not all(np.array_equal(x.image, y.image) for x, y in zip(a, c, strict=True))


def test_renderer_reset_restarts_the_faults():
    cond = dataclasses.replace(get_condition("night"), faults=ALL_BUT_H264)
    r = Renderer(CAMERA, SCENE, cond, seed=2)
    first = [r.render(POSES) for _ in range(8)]
    r.reset()
    again = [r.render(POSES) for _ in range(8)]
    for x, y in zip(first, again, strict=True):
        assert np.array_equal(x.image, y.image) and x.objects == y.objects
        assert x.dropped == y.dropped


def test_hard_condition_is_reproducible_per_seed_and_differs_across_seeds():
    assert "hard" in CONDITION_NAMES and "hard" not in CONDITIONS
    conds = [resolve_condition("hard", s) for s in range(40)]
    assert conds == [resolve_condition("hard", s) for s in range(40)]
    assert len({c.faults for c in conds}) == 40
    assert all(c.name == "hard" for c in conds)
    skies = {c.sky_top_rgb for c in conds}
    assert skies == {c.sky_top_rgb for c in CONDITIONS.values()}  # every light and weather
    for c in conds:
        groups = set(c.faults.active) - {"blur"}  # blur comes with dirt
        assert 2 <= len(groups) <= 4
        if c.faults.glare > 0:
            assert c.sun > 0.1 and c.sun_elevation_deg <= 12.0  # a low sun, in daylight
    assert resolve_condition("hard", 3).faults == hard_faults(
        3, next(n for n, c in CONDITIONS.items() if c.sky_top_rgb == conds[3].sky_top_rgb)
    )


def test_hard_renders_reproducibly_by_name_and_by_condition():
    a = Renderer(CAMERA, SCENE, "hard", seed=6)
    b = Renderer(CAMERA, SCENE, resolve_condition("hard", 6), seed=6)
    assert a.condition == b.condition
    for _ in range(4):
        fa, fb = a.render(POSES), b.render(POSES)
        assert np.array_equal(fa.image, fb.image) and fa.objects == fb.objects


def test_wet_road_with_a_vehicle_at_the_top_edge():
    # a box starting at row 0 once made the mirror slice negative (and OpenCV raise)
    from signalsight.vision.camera import CameraIntrinsics, place_camera
    from signalsight.vision.render import (
        FaultConfig,
        Faults,
        ObjectTruth,
        RenderedFrame,
        cross_junction,
    )

    _, incoming = cross_junction()
    cam = place_camera(incoming[0], CameraIntrinsics(640, 360))
    faults = Faults(FaultConfig(wet=0.8), cam, seed=0)
    img = np.full((360, 640, 3), 90, np.uint8)
    objects = (
        ObjectTruth("a", (100, 0, 160, 10), (100, 0, 160, 10), 1.0, 600, 50.0),
        ObjectTruth("b", (200, 2, 260, 40), (200, 2, 260, 40), 1.0, 600, 50.0),
    )
    out = faults.apply(RenderedFrame(img, objects), 0.0)
    assert out.image.shape == (360, 640, 3)
