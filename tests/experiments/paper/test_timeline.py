"""The signal timeline figure."""

from __future__ import annotations

from signalsight.experiments.paper.timeline import _intervals, timeline_figure


def test_intervals_colour_each_road_from_the_transitions():
    tr = [(0.0, 0, "green"), (20.0, 0, "amber"), (24.0, 0, "all_red"), (26.0, 1, "green")]
    spans = _intervals(tr, 40.0, 2)
    assert spans[0] == [
        (0.0, 20.0, "green"),
        (20.0, 4.0, "amber"),
        (24.0, 2.0, "red"),
        (26.0, 14.0, "red"),
    ]
    assert [c for _, _, c in spans[1]] == ["red", "red", "red", "green"]
    assert sum(d for _, d, _ in spans[1]) == 40.0


def test_timeline_figure_writes_a_png(tmp_path):
    run = {
        "duration_s": 60.0,
        "transitions": [
            (0.0, 0, "green"),
            (20.0, 0, "amber"),
            (24.0, 0, "all_red"),
            (26.0, 1, "green"),
            (44.0, 1, "amber"),
            (48.0, 1, "all_red"),
            (50.0, 0, "green"),
        ],
        "cycles": [{"start_s": 0.0, "greens_s": [20.0, 18.0], "cycle_s": 50.0}],
        "plans": [{"t_s": 44.0, "flows_veh_h": [300.0, None]}],
    }
    path = timeline_figure(run, tmp_path / "t.png", title="test")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
