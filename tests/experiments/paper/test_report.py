"""The reports: Tables V–VIII (paper beside ours) and the controller table, from known rows."""

import pytest

from signalsight.experiments.paper.report import (
    change_pct,
    controller_table,
    markdown_tables,
    performance_figures,
    rich_tables,
)


def row(group, controller, sensor=None, experiment=1, **values):
    """One results row as ``reproduce`` writes it (only the fields the report reads)."""
    base = {
        "experiment": experiment,
        "group": group,
        "controller": controller,
        "sensor": sensor,
        "avg_speed_kmh": None,
        "time_lost_per_pass_s": None,
        "sumo_time_loss_per_pass_s": None,
        "paper_avg_speed_kmh": None,
        "paper_time_lost_per_pass_s": None,
        "counting_accuracy": None,
    }
    return {**base, **values}


def paper_row(group, controller, sensor, speed, lost, sumo, paper_speed, paper_lost, **more):
    return row(
        group,
        controller,
        sensor,
        avg_speed_kmh=speed,
        time_lost_per_pass_s=lost,
        sumo_time_loss_per_pass_s=sumo,
        paper_avg_speed_kmh=paper_speed,
        paper_time_lost_per_pass_s=paper_lost,
        **more,
    )


ROWS = [
    paper_row("0.100", "fixed", None, 50.0, 20.0, 15.0, 48.0, 22.0),
    paper_row("0.100", "smart", "truth", 55.0, 10.0, 8.0, 52.0, 12.0),
    paper_row("0.100", "smart", "vision", 54.0, 12.0, 9.0, 52.0, 12.0, counting_accuracy=0.975),
    paper_row("0.125", "fixed", None, 40.0, 30.0, 25.0, 40.0, 25.0),
    paper_row("0.125", "smart", "truth", 44.0, 24.0, 20.0, 42.0, 20.0),
    # no vision run for 0.125: its cells are dashes
    # a group without a fixed-time run is left out of Tables V–VIII
    paper_row("0.150", "smart", "truth", 50.0, 10.0, 10.0, 50.0, 10.0),
    # another registry controller (not ours, not the paper's): not in Tables V–VIII
    paper_row("0.100", "actuated", "truth", 70.0, 1.0, 1.0, None, None),
]


def test_change_pct():
    assert change_pct(20.0, 10.0) == pytest.approx(-50.0)
    assert change_pct(48.0, 52.0) == pytest.approx(100 * 4 / 48)
    assert change_pct(0.0, 1.0) is None and change_pct(None, 1.0) is None
    assert change_pct(1.0, None) is None


def test_markdown_tables_from_known_rows():
    assert markdown_tables(ROWS) == "\n".join(
        [
            "**Table V — average speed, experiment 1 (km/h)**\n",
            "| flow (veh/s) | paper fixed | paper smart | paper change | ours fixed "
            "| ours smart (truth) | ours smart (vision) | change truth | change vision |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
            "| 0.100 | 48.000 | 52.000 | +8.3% | 50.000 | 55.000 | 54.000 | +10.0% | +8.0% |",
            "| 0.125 | 40.000 | 42.000 | +5.0% | 40.000 | 44.000 | — | +10.0% | — |",
            "",
            "**Table VII — average time lost per pass, experiment 1 (s)**\n",
            "| flow (veh/s) | paper fixed | paper smart | paper change | ours fixed "
            "| ours smart (truth) | ours smart (vision) | change truth | change vision |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
            "| 0.100 | 22.000 | 12.000 | -45.5% | 20.000 | 10.000 | 12.000 | -50.0% | -40.0% |",
            "| 0.125 | 25.000 | 20.000 | -20.0% | 30.000 | 24.000 | — | -20.0% | — |",
            "",
            "**SUMO time loss per junction pass, experiment 1 (s), and vision counting "
            "accuracy**\n",
            "| flow (veh/s) | ours fixed | ours smart (truth) | ours smart (vision) "
            "| change truth | change vision | counting accuracy |",
            "|---|---:|---:|---:|---:|---:|---:|",
            "| 0.100 | 15.000 | 8.000 | 9.000 | -46.7% | -40.0% | 97.5% |",
            "| 0.125 | 25.000 | 20.000 | — | -20.0% | — | — |",
            "",
        ]
    )


def test_our_controller_gets_its_own_columns_and_experiment_2_its_own_tables():
    rows = [
        {**paper_row("80/20", "fixed", None, 41.0, 84.0, 80.0, 40.953, 83.716), "experiment": 2},
        {**paper_row("80/20", "smart", "truth", 48.0, 45.0, 40.0, 48.007, 44.982), "experiment": 2},
        {
            **paper_row("80/20", "max-pressure", "truth", 50.0, 42.0, 30.0, None, None),
            "experiment": 2,
            "role": "ours",
        },
    ]
    text = markdown_tables(rows)
    assert "Table VI — average speed, experiment 2" in text and "Table V " not in text
    assert "Table VIII — average time lost per pass, experiment 2" in text
    header = (
        "| flow ratio | ours fixed | ours smart (truth) | change truth "
        "| ours max-pressure (truth) | change max-pressure (truth) |"
    )
    assert header in text  # the SUMO table: no paper columns, no counting accuracy
    assert "| 80/20 | 80.000 | 40.000 | -50.0% | 30.000 | -62.5% |" in text


def test_rich_tables_hold_the_same_cells():
    tables = rich_tables(ROWS)
    assert [t.title for t in tables] == [
        "Table V — average speed, experiment 1 (km/h)",
        "Table VII — average time lost per pass, experiment 1 (s)",
        "SUMO time loss per junction pass, experiment 1 (s), and vision counting accuracy",
    ]
    speed = tables[0]
    assert [c.header for c in speed.columns][:5] == [
        "flow (veh/s)",
        "paper fixed",
        "paper smart",
        "paper change",
        "ours fixed",
    ]
    assert speed.row_count == 2
    assert list(speed.columns[4].cells) == ["50.000", "40.000"]
    assert rich_tables([]) == []


def test_controller_table_bolds_the_best_of_each_group():
    rows = [
        row("0.100", "fixed", sumo_time_loss_per_pass_s=15.0),
        row("0.100", "smart", "truth", sumo_time_loss_per_pass_s=8.0),
        row("0.100", "smart", "vision", sumo_time_loss_per_pass_s=9.25),
        row("0.100", "actuated", "truth", sumo_time_loss_per_pass_s=8.5),
        row("0.125", "fixed", sumo_time_loss_per_pass_s=25.0),
        row("0.125", "actuated", "truth", sumo_time_loss_per_pass_s=19.999),
    ]
    header, body = controller_table(rows)
    assert header == ["group", "fixed", "smart (truth)", "smart (vision)", "actuated"]
    assert body == [
        ["0.100", "15.00", "**8.00**", "9.25", "8.50"],
        ["0.125", "25.00", "—", "—", "**20.00**"],
    ]
    waits = [{**r, "waiting_time_per_pass_s": 30.0 - r["sumo_time_loss_per_pass_s"]} for r in rows]
    _, by_wait = controller_table(waits, field="waiting_time_per_pass_s")
    assert by_wait[1] == ["0.125", "**5.00**", "—", "—", "10.00"]  # another field: least is best


def test_performance_figures_one_png_per_experiment_with_rows(tmp_path):
    written = performance_figures(ROWS, tmp_path)
    assert written == [tmp_path / "performance_experiment1.png"]
    assert written[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert performance_figures([], tmp_path) == []
