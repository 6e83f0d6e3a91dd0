import numpy as np
import pytest

from signalsight.sim.dataset import CAMERA_NAMES, VEHICLES_PER_RING, labelled_frames, scene_spec


def test_scene_spec_is_seeded_and_within_ranges():
    a, b = scene_spec(11), scene_spec(12)
    assert a == scene_spec(11)
    assert a != b
    lo, hi = VEHICLES_PER_RING
    for spec in (a, b):
        assert lo <= spec.left <= hi and lo <= spec.right <= hi
        assert len(spec.placements) == len(CAMERA_NAMES)
        for p, fov in zip(spec.placements, spec.hfov_deg, strict=True):
            assert 6.0 <= p.height_m <= 10.0
            assert 10.0 <= p.setback_m <= 22.0
            assert 2.5 <= p.lateral_m <= 6.0
            assert 50.0 <= fov <= 70.0
    plain = scene_spec(11, pose_jitter=False)
    assert plain.left == a.left and plain.render_seed == a.render_seed
    assert all(p.height_m == 8.0 for p in plain.placements)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"seed": 1000}, "eval seeds are"),
        ({"condition": "snow"}, "condition must be one of"),
        ({"n_frames": 0}, "n_frames"),
        ({"fps": 0.0}, "fps"),
        ({"cameras": ("up",)}, "unknown camera"),
        ({"cameras": ()}, "at least one camera"),
        ({"width": 0}, "width"),
    ],
)
def test_labelled_frames_rejects_bad_arguments_before_running_sumo(kwargs, match):
    args = {"seed": 3, "condition": "day", "split": "eval", "n_frames": 1, **kwargs}
    with pytest.raises(ValueError, match=match):
        labelled_frames(**args)


@pytest.mark.sumo
def test_labelled_frames_from_a_sumo_run_are_ordered_labelled_and_repeatable():
    def take():
        return list(
            labelled_frames(
                3,
                "dusk",
                split="eval",
                n_frames=2,
                fps=2.5,
                width=320,
                height=180,
                cameras=("west", "north"),
                warmup_s=30.0,
            )
        )

    frames = take()
    assert [(f.frame_index, f.camera) for f in frames] == [
        (0, "west"),
        (0, "north"),
        (1, "west"),
        (1, "north"),
    ]
    assert [f.t_s for f in frames] == pytest.approx([30.0, 30.0, 30.4, 30.4])
    assert all(f.condition == "dusk" and f.seed == 3 for f in frames)
    for f in frames:
        assert f.image.shape == (180, 320, 3) and f.image.dtype == np.uint8
        for o in f.objects:
            x1, y1, x2, y2 = o.box_xyxy
            assert 0 <= x1 < x2 <= 320 and 0 <= y1 < y2 <= 180
        assert set(f.targets) | set(f.ignored) == set(f.objects)
    # queues and platoons: a 20-90 vehicle ring shows vehicles on some approach
    assert sum(len(f.targets) for f in frames) > 0
    again = take()
    for f, g in zip(frames, again, strict=True):
        assert np.array_equal(f.image, g.image)
        assert f.objects == g.objects
