"""The command line's text parsers (``cli/parsing.py``): the library never sees this text."""

import pytest

from signalsight.cli.compare import CONTROLLERS
from signalsight.cli.parsing import (
    parse_named_pairs,
    parse_pairs,
    parse_seeds,
    parse_settings,
    split_names,
)
from signalsight.experiments.compare.options import DEFAULT_CONTROLLERS


def test_parse_seeds():
    assert parse_seeds("0-3") == (0, 1, 2, 3)
    assert parse_seeds("5, 2,5") == (5, 2)
    with pytest.raises(ValueError, match="--seeds"):
        parse_seeds("a-b")


def test_pairs_read_json_values_and_name_their_flag():
    assert parse_pairs(["a=1", "b=[1, 2]", "c=x.cfg"], "--x") == (
        ("a", 1),
        ("b", [1, 2]),
        ("c", "x.cfg"),
    )
    assert parse_settings(["letterbox=true"]) == {"letterbox": True}
    with pytest.raises(ValueError, match="--x expects KEY=VALUE, got 'a'"):
        parse_pairs(["a"], "--x")


@pytest.mark.parametrize("item", ["theta=6", ":theta=6", "sotl:theta", "sotl:=6"])
def test_named_pairs_refuse_what_is_not_name_key_value(item):
    with pytest.raises(ValueError, match="--controller-option expects NAME:KEY=VALUE"):
        parse_named_pairs([item], "--controller-option")


def test_named_pairs():
    got = parse_named_pairs(["sotl:theta=6", "lookahead:horizon_s=30.5"], "--co")
    assert got == (("sotl", "theta", 6), ("lookahead", "horizon_s", 30.5))


def test_split_names_checks_known_names_or_leaves_them_to_the_library():
    assert split_names("day, night", ("day", "night"), "--c") == ("day", "night")
    assert split_names("a,b", None, "--scenes") == ("a", "b")
    with pytest.raises(ValueError, match="unknown name 'snow'"):
        split_names("snow", ("day",), "--c")
    with pytest.raises(ValueError, match="expects a comma-separated list"):
        split_names(" , ", None, "--scenes")


def test_the_compare_default_is_the_librarys():
    assert tuple(CONTROLLERS.split(",")) == DEFAULT_CONTROLLERS
