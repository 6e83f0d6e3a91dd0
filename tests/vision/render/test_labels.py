import pytest

from signalsight.vision.render import EVAL_SEEDS, TRAIN_SEEDS, ObjectTruth, check_split, is_target


def _obj(box, visibility=1.0):
    return ObjectTruth("v", box, box, visibility, 100, 20.0)


def test_splits_are_disjoint_and_check_split_accepts_its_own_seeds():
    assert TRAIN_SEEDS.start >= EVAL_SEEDS.stop
    assert check_split(EVAL_SEEDS.stop - 1, "eval") == EVAL_SEEDS.stop - 1
    assert check_split(TRAIN_SEEDS.start, "train") == TRAIN_SEEDS.start


@pytest.mark.parametrize(
    ("seed", "split"), [(5, "train"), (999, "train"), (1000, "eval"), (-1, "eval")]
)
def test_check_split_rejects_a_seed_of_the_other_split(seed, split):
    with pytest.raises(ValueError, match=f"{split} seeds are"):
        check_split(seed, split)


def test_check_split_rejects_unknown_split_and_non_integers():
    with pytest.raises(ValueError, match="'train' or 'eval'"):
        check_split(3, "test")
    with pytest.raises(ValueError, match="integer"):
        check_split(3.0, "eval")  # type: ignore[arg-type]


def test_is_target_needs_half_visible_and_a_minimum_height():
    assert is_target(_obj((0, 0, 20, 10), 0.5))
    assert not is_target(_obj((0, 0, 20, 10), 0.49))
    # 8 px is the floor in a 360-row frame, 4 px in a 180-row frame
    assert is_target(_obj((0, 0, 9, 8)), image_height_px=360)
    assert not is_target(_obj((0, 0, 9, 7)), image_height_px=360)
    assert is_target(_obj((0, 0, 5, 4)), image_height_px=180)
    assert not is_target(_obj((0, 0, 5, 3)), image_height_px=180)
