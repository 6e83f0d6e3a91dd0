"""The NEMA map of a junction: its stages as phases in two rings, its lanes as detector channels."""

from __future__ import annotations

import pytest

from signalsight.control.junction import ConflictMatrix, Junction, Stage
from signalsight.control.nema import DetectorChannel, NemaMap


def two_roads(lanes=("n_0", "e_0", "s_0", "w_0")) -> Junction:
    m = ConflictMatrix.from_pairs(4, [(0, 1), (0, 3), (2, 1), (2, 3)])
    return Junction.from_link_stages([0, 1, 0, 1], m, 4, 2, link_lanes=list(lanes))


def four_stage() -> Junction:
    """Through (3 links per approach: right, through, permitted left) then a protected left,
    per road: the four-arm junction's program."""
    stages = tuple(
        Stage(g, 3.0, 1.0) for g in ("GGgrrrGGgrrr", "rrGrrrrrGrrr", "rrrGGgrrrGGg", "rrrrrGrrrrrG")
    )
    foes = ConflictMatrix.from_pairs(
        12, [(i, j) for i in range(12) for j in range(12) if i < j and (i // 3) % 2 != (j // 3) % 2]
    )
    lanes = ("N_0", "N_0", "N_1", "E_0", "E_0", "E_1", "S_0", "S_0", "S_1", "W_0", "W_0", "W_1")
    return Junction(stages, foes, lanes)


@pytest.mark.parametrize(
    ("junction", "stage_phases", "link_phase", "barriers"),
    [
        pytest.param(two_roads(), ((2, 6), (4, 8)), (2, 4, 6, 8), ({2, 6}, {4, 8}), id="two-roads"),
        pytest.param(
            four_stage(),
            ((2, 6), (1, 5), (4, 8), (3, 7)),
            (2, 2, 1, 4, 4, 3, 6, 6, 5, 8, 8, 7),
            ({1, 2, 5, 6}, {3, 4, 7, 8}),
            id="four-stage-lagging-lefts",
        ),
        pytest.param(
            two_roads(("a_0", "b_0", "a_1", "b_1")),
            ((2,), (4,)),
            (2, 4, 2, 4),
            ({2}, {4}),
            id="one-approach-per-stage",
        ),
        pytest.param(
            Junction.stages_only(5, 4, 2),
            ((1,), (2,), (3,), (4,), (5,)),
            (1, 2, 3, 4, 5),
            ({1}, {2}, {3}, {4}, {5}),
            id="five-stages-no-rings",
        ),
    ],
)
def test_nema_map_of_a_junction(junction, stage_phases, link_phase, barriers):
    nema = NemaMap.from_junction(junction)
    assert nema.stage_phases == stage_phases
    assert nema.link_phase == link_phase
    assert [set(b) for b in nema.barriers] == [set(b) for b in barriers]
    assert all(nema.rings[p] in (1, 2) for p in nema.phases)


def test_detectors_are_a_presence_and_an_advance_zone_per_lane():
    nema = NemaMap.from_junction(two_roads(), advance_m=60, lane_lengths_m={"e_0": 40.0})
    by = {(d.lane, d.function): d for d in nema.detectors}
    assert (by["n_0", "Presence"].near_m, by["n_0", "Presence"].far_m) == (0.0, 12.0)
    assert (by["n_0", "Advance"].near_m, by["n_0", "Advance"].far_m) == (60.0, 62.0)
    assert by["e_0", "Advance"].far_m == pytest.approx(32.0)  # pulled in to 80 % of 40 m
    assert {d.phase for d in nema.detectors if d.lane == "s_0"} == {6}
    rows = nema.detector_config(7)
    assert {r["Function"] for r in rows} == {"Presence", "Advance", "Yellow_Red"}
    assert all(r["DeviceId"] == 7 for r in rows)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        pytest.param({"channel": 0}, "channel is 1", id="channel-0"),
        pytest.param({"channel": 129}, "channel is 1", id="channel-129"),
        pytest.param({"function": "Stop"}, "function", id="function"),
        pytest.param({"near_m": 5.0, "far_m": 5.0}, "near_m < far_m", id="empty-zone"),
    ],
)
def test_bad_detector_channels(kwargs, match):
    base = {"channel": 1, "lane": "a", "phase": 2, "function": "Advance", "near_m": 0, "far_m": 2}
    with pytest.raises(ValueError, match=match):
        DetectorChannel(**{**base, **kwargs})


def test_a_map_refuses_duplicate_channels_and_stray_phases():
    d = DetectorChannel(1, "a", 2, "Presence", 0, 12)
    with pytest.raises(ValueError, match="distinct"):
        NemaMap(((2,), (4,)), (2, 4), {2: 1, 4: 1}, (), (d, d))
    with pytest.raises(ValueError, match="no stage times"):
        NemaMap(((2,), (4,)), (2, 6), {2: 1, 4: 1}, ())
