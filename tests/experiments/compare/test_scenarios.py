"""Scenario specs for compare: paper, four-arm, group names, TOML files."""

import pytest

from signalsight.experiments.compare.scenarios import parse_scenarios


def test_paper_means_the_eight_groups_and_names_can_be_mixed():
    names = [s.name for s in parse_scenarios("paper")]
    assert names == ["0.100", "0.125", "0.150", "0.175", "50/50", "60/40", "70/30", "80/20"]
    mixed = parse_scenarios("80/20, four-arm, four-arm-peak, four-arm-balanced")
    assert [s.name for s in mixed] == ["80/20", "four-arm", "four-arm-peak", "four-arm-balanced"]
    assert mixed[0].is_ring and not mixed[1].is_ring
    keys = {s.builtin for s in mixed[1:]}
    assert keys == {"four-arm", "four-arm-peak", "four-arm-balanced"}


def test_toml_paths_are_relative_to_the_file(tmp_path):
    (tmp_path / "nets").mkdir()
    (tmp_path / "nets" / "x.sumocfg").write_text("<configuration/>")
    f = tmp_path / "s.toml"
    f.write_text(
        '[[scenario]]\nname = "x"\nsumocfg = "nets/x.sumocfg"\nwarmup = 60\n\n'
        '[[scenario]]\nname = "r"\nleft = 30\nright = 20\ndrivers = "sumo"\n'
    )
    a, b = parse_scenarios(str(f))
    assert a.sumocfg == tmp_path / "nets" / "x.sumocfg" and a.warmup == 60.0
    assert (b.left, b.right, b.drivers) == (30, 20, "sumo")


@pytest.mark.parametrize(
    ("toml", "match"),
    [
        pytest.param("[[scenario]]\nleft = 3\nright = 4\n", "has no 'name'", id="no-name"),
        pytest.param('[[scenario]]\nname = "a"\n', "exactly one of", id="no-kind"),
        pytest.param('[[scenario]]\nname = "a"\nleft = 3\n', "both left and right", id="half-ring"),
        pytest.param(
            '[[scenario]]\nname = "a"\nsumocfg = "none.sumocfg"\n',
            "does not exist",
            id="missing-file",
        ),
        pytest.param(
            '[[scenario]]\nname = "a"\ngroup = "80/20"\nspeed = 3\n',
            "unknown key",
            id="unknown-key",
        ),
        pytest.param('[[scenario]]\nname = "a"\ngroup = "9/1"\n', "unknown group", id="bad-group"),
        pytest.param("[[scenario]\n", "does not parse", id="bad-toml"),
        pytest.param('title = "x"\n', r"expected \[\[scenario\]\] tables", id="no-tables"),
        pytest.param(
            '[[scenario]]\nname = "a"\ngroup = "80/20"\n[[scenario]]\nname = "a"\n'
            'group = "60/40"\n',
            "distinct",
            id="duplicate-names",
        ),
    ],
)
def test_bad_scenario_files_are_one_line_errors(tmp_path, toml, match):
    f = tmp_path / "bad.toml"
    f.write_text(toml)
    with pytest.raises(ValueError, match=match):
        parse_scenarios(str(f))


def test_unknown_scenario_and_missing_file():
    with pytest.raises(ValueError, match="unknown scenario 'moon'"):
        parse_scenarios("moon")
    with pytest.raises(ValueError, match="does not exist"):
        parse_scenarios("nowhere.toml")
