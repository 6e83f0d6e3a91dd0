"""The hi-res event log: the NEMA map of a junction, the recorder's events, the files."""

from __future__ import annotations

import datetime as dt

import pandas as pd
import pytest

from signalsight.control.hires import (
    Code,
    HiResRecorder,
    Termination,
    read_hires,
    read_sidecar,
    sidecar_path,
    write_hires,
    write_sidecar,
)
from signalsight.control.junction import ConflictMatrix, Junction, Stage
from signalsight.control.nema import NemaMap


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


def events(rec: HiResRecorder) -> list[tuple[float, int, int]]:
    return [(round(t, 3), int(c), p) for t, c, p in rec.events]


def test_a_cycle_of_phase_events():
    rec = HiResRecorder(NemaMap.from_junction(two_roads()))
    steps = [
        (0.0, "GrGr", None, [(0.0, 1, 2), (0.0, 1, 6)]),
        (10.0, "yryr", Termination.GAP_OUT, [(10.0, c, p) for p in (2, 6) for c in (4, 7, 8)]),
        (14.0, "rrrr", None, [(14.0, c, p) for p in (2, 6) for c in (9, 10)]),
        # the red clearance ends as the next phase goes green
        (16.0, "rGrG", None, [(16.0, 11, 2), (16.0, 11, 6), (16.0, 1, 4), (16.0, 1, 8)]),
        (40.0, "ryry", Termination.MAX_OUT, [(40.0, c, p) for p in (4, 8) for c in (5, 7, 8)]),
        (44.0, "rrrr", None, [(44.0, c, p) for p in (4, 8) for c in (9, 10)]),
    ]
    seen = 0
    for t, links, why, want in steps:
        rec.signal(t, links, why)
        assert sorted(events(rec)[seen:]) == sorted(want), f"at {t} s"
        seen = len(rec.events)
    rec.finish(50.0)  # the 2 s red clearance of phases 4 and 8 ended at 46 s
    assert sorted(events(rec)[seen:]) == [(46.0, 11, 4), (46.0, 11, 8)]


def test_a_green_ending_without_amber_is_a_zero_yellow_and_a_force_off_by_default():
    rec = HiResRecorder(NemaMap.from_junction(two_roads()))
    rec.signal(0.0, "GrGr")
    rec.signal(5.0, "rrrr")
    assert [c for t, c, p in events(rec) if p == 2 and t == 5.0] == [6, 7, 8, 9, 10]


def test_calls_follow_the_phase_detectors():
    nema = NemaMap.from_junction(two_roads())
    rec = HiResRecorder(nema)
    presence, advance = 1, 2  # both on lane n_0, calling phase 2
    steps = [
        (1.0, presence, True, [(1.0, 82, 1), (1.0, 43, 2)]),
        (1.5, advance, True, [(1.5, 82, 2)]),  # the call stands: no second 43
        (1.6, advance, True, []),  # a repeat: nothing
        (2.0, presence, False, [(2.0, 81, 1)]),
        (2.5, advance, False, [(2.5, 81, 2), (2.5, 44, 2)]),
    ]
    seen = 0
    for t, channel, on, want in steps:
        rec.detector(t, channel, on)
        assert events(rec)[seen:] == want, f"at {t} s"
        seen = len(rec.events)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        pytest.param(lambda r: r.detector(1.0, 99, True), "channel 99", id="unknown-channel"),
        pytest.param(
            lambda r: (r.signal(5.0, "GrGr"), r.signal(4.0, "yryr")), "time order", id="backwards"
        ),
    ],
)
def test_recorder_errors(call, match):
    with pytest.raises(ValueError, match=match):
        call(HiResRecorder(NemaMap.from_junction(two_roads())))


def test_a_late_camera_frame_may_follow_the_light():
    """A frame's detector edge may come a step after the light changed: the streams are merged."""
    rec = HiResRecorder(NemaMap.from_junction(two_roads()), start=dt.datetime(2026, 1, 5, 7))
    rec.signal(10.0, "GrGr")
    rec.detector(9.8, 1, True)
    rows = rec.rows()
    assert [r[2] for r in rows] == [82, 43, 1, 1]
    assert rows[0][0] == dt.datetime(2026, 1, 5, 7, 0, 9, 800000)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_a_log_round_trips(tmp_path, suffix):
    rec = HiResRecorder(NemaMap.from_junction(two_roads()), device_id=3)
    rec.signal(0.0, "GrGr")
    rec.detector(1.23, 1, True)
    rec.signal(12.0, "yryr", Termination.FORCE_OFF)
    path = write_hires(tmp_path / f"log{suffix}", rec.frame())
    back = read_hires(path)
    assert list(back.columns) == ["TimeStamp", "DeviceId", "EventId", "Parameter"]
    assert back["DeviceId"].unique().tolist() == [3]
    assert back["EventId"].tolist() == [1, 1, 82, 43, 6, 7, 8, 6, 7, 8]
    assert back["TimeStamp"].iloc[2] == pd.Timestamp("2026-01-05 07:00:01.200")  # tenths


def test_the_map_beside_a_log(tmp_path):
    nema = NemaMap.from_junction(two_roads())
    path = write_sidecar(tmp_path / "run.csv", nema, lane_speed_ms={"n_0": 13.9})
    assert path == sidecar_path(tmp_path / "run.csv") == tmp_path / "run.nema.json"
    doc = read_sidecar(path)
    assert doc["nema"]["stage_phases"] == [[2, 6], [4, 8]]
    assert doc["lane_speed_ms"] == {"n_0": 13.9}


@pytest.mark.parametrize(
    ("text", "name", "match"),
    [
        pytest.param(None, "nothing.csv", "expected a hi-res event log", id="missing"),
        pytest.param("a,b\n1,2\n", "x.csv", "expected the columns", id="columns"),
        pytest.param(
            "TimeStamp,DeviceId,EventId,Parameter\nsoon,1,x,2\n", "x.csv", "integer", id="types"
        ),
    ],
)
def test_bad_logs(tmp_path, text, name, match):
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    with pytest.raises(ValueError, match=match):
        read_hires(path)


def test_a_log_is_csv_or_parquet(tmp_path):
    with pytest.raises(ValueError, match=r"\.csv or \.parquet"):
        write_hires(tmp_path / "log.txt", [])


def test_codes_are_the_indiana_enumerations():
    assert [int(c) for c in Code] == [1, 4, 5, 6, 7, 8, 9, 10, 11, 43, 44, 81, 82]
    assert Termination.GAP_OUT.code is Code.PHASE_GAP_OUT
