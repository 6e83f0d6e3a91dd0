"""docs/results.md and the README's headline table come from results.json, never by hand: the
page from known rows, the README block swapped between its markers, --check failing on a stale
page, and the truth rows of two runs held against each other."""

import copy
import json

import pytest

from signalsight.experiments.paper import results_page as rpage


def row(group, controller, sensor, loss, experiment=2, accuracy=None, left=35, right=37):
    vision = None
    if sensor == "vision":
        vision = {
            "counted": {"a": 9, "b": 10},
            "true": {"a": 10, "b": 10},
            "timings_s": {"frames": 400, "render_s": 2.0, "detect_s": 8.0, "track_s": 0.4,
                          "count_s": 0.1, "sumo_s": 0.2, "control_s": 0.3},
        }  # fmt: skip
    return {
        "experiment": experiment, "group": group, "left": left, "right": right,
        "controller": controller, "sensor": sensor, "seed": 0,
        "avg_speed_kmh": 50.0, "time_lost_per_pass_s": loss + 1, "sumo_time_loss_per_pass_s": loss,
        "paper_avg_speed_kmh": None, "paper_time_lost_per_pass_s": None, "passes": 40,
        "counting_accuracy": accuracy, "guard_violations": 0, "service_overrides": 1,
        "vision": vision, "wall_s": 12.0,
    }  # fmt: skip


@pytest.fixture
def data():
    rows = [
        row("50/50", "fixed", None, 9.5),
        row("50/50", "smart", "truth", 11.25),
        row("50/50", "smart", "vision", 11.0, accuracy=0.95),
        row("80/20", "fixed", None, 8.0, left=63, right=14),
        row("80/20", "smart", "truth", 8.5, left=63, right=14),
        row("80/20", "smart", "vision", 8.75, accuracy=0.95, left=63, right=14),
    ]
    return {
        "seed": 0, "duration_s": 900.0, "wall_s": 100.0, "rows": rows,
        "provenance": {"command": "signalsight reproduce --out results", "python": "3.11",
                       "versions": {"signalsight": "9.9", "eclipse-sumo": "1.0", "libsumo": "1.0"}},
    }  # fmt: skip


def test_the_headline_has_every_controller_and_the_counting_accuracy(data):
    text = rpage.headline_markdown(data)
    lines = text.splitlines()
    assert lines[0] == (
        "| flow ratio | fixed | smart (truth) | smart (vision) | counted, smart (vision) |"
    )
    assert lines[2] == "| 50/50 | 9.50 | 11.25 | 11.00 | 95.0 % |"
    assert lines[3] == "| 80/20 | 8.00 | 8.50 | 8.75 | 95.0 % |"
    assert "`signalsight reproduce --out results`" in text and "signalsight 9.9" in text


def test_the_page_holds_the_tables_the_counts_and_the_cost(data):
    page = rpage.results_markdown(data)
    assert page.startswith("# Results\n")
    assert "SUMO time loss per junction pass, experiment 2" in page
    assert "| 50/50 | smart | 19 | 20 | 95.0 % |" in page  # counted / crossed
    assert "| detect | 8.0 | 16 | 20.00 |" in page  # median, sum, ms per frame (800 frames)
    assert "refused over all runs: 0" in page and "max-cycle bound: 6" in page  # 1 per run, 6 runs


def test_the_readme_block_is_replaced_between_its_markers(data):
    readme = f"intro\n{rpage.README_BEGIN}\nold table\n{rpage.README_END}\nrest\n"
    new = rpage.replace_readme_block(readme, rpage.headline_markdown(data))
    assert new.startswith("intro\n") and new.endswith(f"{rpage.README_END}\nrest\n")
    assert "old table" not in new and "| 50/50 | 9.50 |" in new
    with pytest.raises(ValueError, match="markers"):
        rpage.replace_readme_block("no markers", "x")


def test_check_fails_on_a_stale_page_and_writing_fixes_it(data, tmp_path, capsys):
    results = tmp_path / "results.json"
    results.write_text(json.dumps(data))
    page = tmp_path / "results.md"
    page.write_text("# Results\n\nedited by hand\n")
    assert rpage.main([str(results), "--page", str(page), "--check"]) == 1
    assert "differs" in capsys.readouterr().out
    assert rpage.main([str(results), "--page", str(page)]) == 0
    assert rpage.main([str(results), "--page", str(page), "--check"]) == 0


def test_truth_rows_that_moved_are_named(data, tmp_path, capsys):
    fresh = copy.deepcopy(data)
    fresh["rows"] = [r for r in fresh["rows"] if r["sensor"] != "vision"]  # a --sensor truth run
    assert rpage.compare_truth_rows(data, fresh) == []
    fresh["rows"][1]["sumo_time_loss_per_pass_s"] += 0.01
    problems = rpage.compare_truth_rows(data, fresh)
    assert len(problems) == 1 and "sumo_time_loss_per_pass_s" in problems[0]
    stored, now = tmp_path / "stored.json", tmp_path / "now.json"
    stored.write_text(json.dumps(data))
    now.write_text(json.dumps(fresh))
    assert rpage.main([str(stored), "--truth", str(now)]) == 1
    assert "stale:" in capsys.readouterr().out
    fresh["provenance"]["versions"]["eclipse-sumo"] = "2.0"  # another SUMO: not comparable
    now.write_text(json.dumps(fresh))
    assert rpage.main([str(stored), "--truth", str(now)]) == 0
    assert "not compared" in capsys.readouterr().out


def test_a_file_that_is_not_results_is_one_line(tmp_path, capsys):
    bad = tmp_path / "x.json"
    bad.write_text("{}")
    assert rpage.main([str(bad), "--page", str(tmp_path / "p.md")]) == 2
    assert len(capsys.readouterr().out.strip().splitlines()) == 1
