"""The independent check of SUMO's displayed signal states (issue 24, item 6).

Each rule of :func:`~signalsight.sim.tls_check.check_states` has a hand-made sequence that breaks
it (the test fails if the rule is not checked) beside one that keeps it; :func:`agree` and the
``SaveTLSStates`` file are tested on their own; then real runs — the four-arm junction, Ingolstadt
and the paper's rings under several controllers, 300 simulated seconds each — must show zero
problems in what SUMO displayed and agree with the guard's log."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import pytest

from signalsight.cli import main
from signalsight.control.junction import ConflictMatrix
from signalsight.experiments.paper.groups import find_group
from signalsight.sim.controllers import CONTROLLERS
from signalsight.sim.fourarm import build_four_arm
from signalsight.sim.junction import read_junction
from signalsight.sim.netscenario import load_sumocfg
from signalsight.sim.network import sumo_binary
from signalsight.sim.runner import RunConfig, run
from signalsight.sim.scenario import RingScenario
from signalsight.sim.sumo import import_libsumo
from signalsight.sim.tls_check import agree, check_states, read_tls_states, write_save_tls_states

INGOLSTADT = (
    Path(__file__).resolve().parents[3]
    / "shared"
    / "scenarios"
    / "ingolstadt1"
    / "ingolstadt1.sumocfg"
)

# three links: 0 and 1 cross (hard conflict); 2 is a left turn across 0 that gives way to it
# (may show a permitted 'g' beside 0's green) and conflicts with 1
M = ConflictMatrix.from_pairs(3, [(0, 1), (0, 2), (1, 2)], yields=[(2, 0)])
AMBER, ALL_RED = 3.0, 2.0


def problems(states, amber_s=AMBER, all_red_s=ALL_RED):
    return check_states(states, M, amber_s, all_red_s)


def one_problem(states, says, **kw):
    found = problems(states, **kw)
    assert any(says in p for p in found), found
    return found


# -- the rules ----------------------------------------------------------------------------------


def test_a_correct_sequence_has_no_problem():
    good = [
        (0.0, "Grg"),  # 0 protected, the left permitted beside it
        (20.0, "yry"),
        (23.0, "rrr"),
        (25.0, "rGr"),  # 2 s all-red after 0 and 2 turned red
        (45.0, "ryr"),
        (48.0, "rrr"),
        (50.0, "rrG"),  # the protected left alone
        (60.0, "rry"),
        (63.0, "rrr"),
        (65.0, "Grg"),
    ]
    assert problems(good) == []
    assert problems([*good, (65.0, "Grg"), (70.0, "Grg")]) == []  # a repeat is no change


def test_rule_1_only_rygG_and_one_character_per_link():
    one_problem([(0.0, "Grx")], "outside 'rygG'")
    one_problem([(0.0, "GrY")], "outside 'rygG'")  # SUMO's 'Y' (urgent yellow) too
    one_problem([(0.0, "Gr")], "2 links, expected 3")
    one_problem([(0.0, "Grgr")], "4 links, expected 3")


def test_rule_2_conflicting_links_never_green_together():
    one_problem([(0.0, "GGr")], "conflicting links 0 and 1 green together")
    one_problem([(0.0, "GrG")], "conflicting links 0 and 2")  # the left protected beside 0
    one_problem([(0.0, "grG")], "conflicting links 0 and 2")  # 0 does not yield to 2
    one_problem([(0.0, "rGg")], "conflicting links 1 and 2")  # 2 yields to 0 only
    # permitted beside the one it yields to
    assert problems([(0.0, "Grg")]) == problems([(0.0, "grg")]) == []


def test_rule_3_green_to_red_goes_through_amber():
    one_problem([(0.0, "Grg"), (20.0, "rrg")], "link 0 went G -> r without amber")
    one_problem([(0.0, "Grg"), (20.0, "Grr")], "link 2 went g -> r without amber")


def test_rule_4_protected_to_permitted_only_through_amber():
    found = one_problem([(0.0, "rrG"), (20.0, "Grg")], "link 2 went G -> g")
    assert len(found) == 1
    # through amber it is fine: G -> y -> g (and G -> y -> r -> g)
    assert problems([(0.0, "rrG"), (20.0, "rry"), (23.0, "Grg")]) == []
    assert problems([(0.0, "rrG"), (20.0, "rry"), (23.0, "rrr"), (25.0, "Grg")]) == []


def test_rule_5_amber_never_back_to_a_protected_green():
    found = one_problem([(0.0, "Grg"), (20.0, "yry"), (23.0, "Grg")], "link 0 went y -> G")
    assert not any("link 2" in p for p in found)  # y -> g (the permitted display) is allowed


def test_rule_6_red_never_to_amber():
    one_problem([(0.0, "Grg"), (20.0, "Gyg")], "link 1 went r -> y")


def test_rule_7_amber_lasts_at_least_amber_s():
    short = [(0.0, "Grg"), (20.0, "yry"), (22.8, "rrr")]
    found = one_problem(short, "link 0 amber lasted 2.80 s < 3 s")
    assert any("link 2 amber lasted 2.80 s" in p for p in found)
    assert problems(short, amber_s=2.8) == []


def test_rule_8_a_green_starts_only_after_every_foe_was_red_for_the_all_red():
    seq = [(0.0, "Grg"), (20.0, "yry"), (23.0, "rrr"), (24.0, "rGr")]
    one_problem(seq, "link 1 turned green 1.00 s after foe 0 turned red < 2 s all-red")
    # green the moment the foes' amber ends: no all-red at all
    one_problem([(0.0, "Grg"), (20.0, "yry"), (23.0, "rGr")], "after foe 0 turned red")
    assert problems([(0.0, "Grg"), (20.0, "yry"), (23.0, "rGr")], all_red_s=0.0) == []
    # green while a foe still shows amber
    one_problem([(0.0, "Grg"), (20.0, "yry"), (21.0, "yGy")], "while foe 0 shows y", all_red_s=0)
    # a link's own red before its green does not count: only its foes'
    assert problems([(0.0, "rGr"), (20.0, "ryr"), (23.0, "rrr"), (25.0, "Grg")]) == []


def test_time_going_back_is_a_problem():
    one_problem([(10.0, "Grg"), (5.0, "grg")], "time went back")


def test_the_junction_can_stand_for_its_conflicts(tmp_path):
    junction = read_junction(build_four_arm(tmp_path).net_file)
    green = junction.stages[0].green
    assert check_states([(0.0, green)], junction, 3.0, 0.0) == []
    assert check_states([(0.0, "G" * junction.n_links)], junction, 3.0, 0.0)


# -- agreement ----------------------------------------------------------------------------------

SEQ = [(0.0, "Grg"), (20.0, "yry"), (23.0, "rrr"), (25.0, "rGr")]


def test_agree_equal_sequences_and_one_step_late():
    assert agree(SEQ, SEQ, 0.2) == []
    late = [(t + 0.2, s) for t, s in SEQ]  # the guard observes SUMO's logic after the step
    assert agree(SEQ, late, 0.2) == []
    with_repeats = [SEQ[0], (10.0, "Grg"), *SEQ[1:]]
    assert agree(with_repeats, SEQ, 0.2) == []


def test_agree_finds_a_time_off_by_more_than_a_step():
    late = [*SEQ[:3], (25.4, "rGr")]
    found = agree(SEQ, late, 0.2)
    assert len(found) == 1 and "'rGr' at 25 s in SUMO, at 25.4 s" in found[0]


def test_agree_finds_another_string_and_missing_states():
    other = [*SEQ[:2], (23.0, "rrg"), SEQ[3]]
    assert "SUMO showed 'rrr' at 23 s, the guard 'rrg'" in agree(SEQ, other, 0.2)[0]
    assert "SUMO has 'rGr' at 25 s" in agree(SEQ, SEQ[:3], 0.2)[0]
    assert "the guard has 'ryr' at 30 s" in agree(SEQ, [*SEQ, (30.0, "ryr")], 0.2)[0]


def test_agree_ignores_a_guard_state_set_after_sumos_last_step():
    assert agree(SEQ, [*SEQ, (30.0, "ryr")], 0.2, end_s=30.0) == []
    assert agree(SEQ, [*SEQ, (29.8, "ryr")], 0.2, end_s=30.0)  # SUMO would have shown it


# -- SUMO's record ------------------------------------------------------------------------------


def test_write_save_tls_states(tmp_path):
    path = write_save_tls_states("J1", Path("out.xml"), tmp_path / "save.add.xml")
    root = ET.parse(path).getroot()
    assert root.tag == "additional"
    event = root.find("timedEvent")
    assert event is not None and event.get("type") == "SaveTLSStates"
    assert event.get("source") == "J1"
    assert event.get("dest") == str(Path("out.xml").resolve())


def test_read_tls_states_keeps_one_entry_per_change_of_that_light(tmp_path):
    path = tmp_path / "tls.xml"
    path.write_text(
        "<tlsStates>\n"
        '  <tlsState time="0.00" id="A" programID="online" phase="0" state="Gr"/>\n'
        '  <tlsState time="0.00" id="B" programID="0" phase="0" state="rG"/>\n'
        '  <tlsState time="0.20" id="A" programID="online" phase="0" state="Gr"/>\n'
        '  <tlsState time="0.40" id="A" programID="online" phase="0" state="yr"/>\n'
        "</tlsStates>\n"
    )
    assert read_tls_states(path, "A") == [(0.0, "Gr"), (0.4, "yr")]
    assert read_tls_states(path, "B") == [(0.0, "rG")]
    assert read_tls_states(path, "C") == []
    (tmp_path / "other.xml").write_text("<additional/>")
    with pytest.raises(ValueError, match="expected SUMO's <tlsStates>"):
        read_tls_states(tmp_path / "other.xml", "A")
    (tmp_path / "cut.xml").write_text('<tlsStates><tlsState time="0" id="A" state="Gr"/>')
    with pytest.raises(ValueError, match="does not parse"):
        read_tls_states(tmp_path / "cut.xml", "A")
    with pytest.raises(ValueError, match="does not exist"):
        read_tls_states(tmp_path / "none.xml", "A")


# -- real runs ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def four_arm(tmp_path_factory):
    return build_four_arm(tmp_path_factory.mktemp("four_arm_tls"))


@pytest.mark.sumo
def test_sumos_record_shows_a_bad_state_set_behind_the_guards_back(four_arm, tmp_path):
    """The check reads what SUMO displayed, whoever set it: every link green at once, set on
    SUMO directly, is found."""
    sumo = import_libsumo()
    record = tmp_path / "tls.xml"
    add = write_save_tls_states(four_arm.tls_id, record, tmp_path / "save.add.xml")
    args = [sumo_binary("sumo"), "-c", str(four_arm.sumocfg), "--additional-files", str(add)]
    sumo.start([*args, "--end", "10", "--no-step-log", "true", "--no-warnings", "true"])
    try:
        for k in range(10):
            if k == 5:
                sumo.trafficlight.setRedYellowGreenState(four_arm.tls_id, "G" * 12)
            sumo.simulationStep()
    finally:
        sumo.close()
    states = read_tls_states(record, four_arm.tls_id)
    assert [s for _, s in states][-1] == "G" * 12 and states[-1][0] == pytest.approx(5.0)
    found = check_states(states, read_junction(four_arm.net_file), 3.0, 0.0)
    assert any("t=5: conflicting links" in p for p in found), found


SCENARIOS = ["four-arm", "ingolstadt", "80/20", "0.150"]
LISTED = ["fixed", "smart", "max-pressure", "lookahead", "actuated"]
RUNS = [(s, c) for s in SCENARIOS for c in LISTED] + [
    ("four-arm", c) for c in CONTROLLERS if c not in LISTED
]


def _scenario(name, four_arm):
    if name == "four-arm":
        return replace(load_sumocfg(four_arm.sumocfg), end_s=300.0)
    if name == "ingolstadt":
        if not INGOLSTADT.is_file():
            pytest.skip(f"{INGOLSTADT} is not here")
        s = load_sumocfg(INGOLSTADT)
        return replace(s, end_s=s.begin_s + 300.0)
    group = find_group(name)
    return RingScenario(group.left, group.right, label=group.group)


@pytest.mark.sumo
@pytest.mark.parametrize(("scenario", "controller"), RUNS)
def test_what_sumo_displayed_keeps_the_rules_and_agrees_with_the_guard(
    four_arm, scenario, controller
):
    sc = _scenario(scenario, four_arm)
    ring = isinstance(sc, RingScenario)
    config = RunConfig(
        controller=controller,
        sensor="truth",
        duration_s=300.0,
        qmax_veh_h=1679.0 if ring else 1800.0,
        check_tls=True,
    )
    result = run(sc, config)
    check = result.tls_check
    assert check is not None
    # several cycles of at least two stages, each green + amber (+ all-red on the rings)
    assert check["n_states"] >= 12, check
    assert check["problems"] == [] and check["n_problems"] == 0
    assert check["agrees_with_guard"] is True, check["disagreements"]
    assert result.to_dict()["tls_check"] == check


@pytest.mark.sumo
def test_simulate_check_tls_states_prints_one_line_and_keeps_the_record(tmp_path, capsys):
    record = tmp_path / "kept" / "tls.xml"
    argv = ["simulate", "--group", "80/20", "--controller", "smart", "--sensor", "truth"]
    argv += ["--duration", "120", "--tls-states", str(record), "--json"]
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    row = json.loads(captured.out)
    assert row["tls_check"]["n_problems"] == 0 and row["tls_check"]["agrees_with_guard"]
    assert row["tls_check"]["record"] == str(record) and record.is_file()
    lines = [line for line in captured.err.splitlines() if line.startswith("tls-state check:")]
    assert len(lines) == 1
    assert f"{row['tls_check']['n_states']} states SUMO displayed, 0 problems" in lines[0]
    assert "agrees with the guard's log" in lines[0]


@pytest.mark.sumo
def test_simulate_check_tls_states_exits_1_on_a_problem(four_arm, capsys, monkeypatch):
    import signalsight.sim.runner as runner

    monkeypatch.setattr(runner, "check_states", lambda *a, **k: ["t=1: made up"])
    argv = ["simulate", "--sumocfg", str(four_arm.sumocfg), "--duration", "30"]
    argv += ["--controller", "fixed", "--sensor", "truth", "--check-tls-states"]
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == 1
    assert "1 problem (first: t=1: made up)" in captured.err
