import json
import logging
import math

import pytest

from signalsight.control.eventlog import (
    EVENTS_FILE,
    JsonlEventLog,
    MemoryEventLog,
    find_log,
    read_events,
)


def write_some(path, n=3, **kwargs):
    with JsonlEventLog(path, **kwargs) as events:
        for k in range(n):
            events.write("plan" if k % 2 == 0 else "fault", float(k), k=k, greens_s=(1.5, 2.5))
    return path


@pytest.mark.parametrize("fsync", [False, True], ids=["flush", "fsync"])
def test_events_round_trip_in_order(tmp_path, fsync):
    path = write_some(tmp_path / "run" / EVENTS_FILE, n=5, fsync=fsync)
    read = read_events(path)
    assert [e["seq"] for e in read.events] == [0, 1, 2, 3, 4]
    assert [e["kind"] for e in read.events] == ["plan", "fault", "plan", "fault", "plan"]
    assert read.events[3]["t_s"] == 3.0 and read.events[3]["greens_s"] == [1.5, 2.5]
    assert read.skipped == [] and read.kinds() == {"plan": 3, "fault": 2}
    assert [e["k"] for e in read_events(path, kinds=["fault"]).events] == [1, 3]


def test_each_event_is_on_disk_before_write_returns(tmp_path):
    path = tmp_path / "e.jsonl"
    events = JsonlEventLog(path)
    events.write("count", 1.0, counts={"a": 1})
    # read by another handle while the log is still open: nothing is left in a buffer
    assert json.loads(path.read_text().splitlines()[0])["counts"] == {"a": 1}
    events.close()
    with pytest.raises(RuntimeError, match="closed"):
        events.write("count", 2.0)


def test_a_truncated_last_line_is_skipped_with_a_warning(tmp_path, caplog):
    path = write_some(tmp_path / "e.jsonl", n=3)
    with path.open("a") as f:
        f.write('{"seq": 3, "t_s": 3.0, "kind": "pl')  # the process died mid-write
    with caplog.at_level(logging.WARNING):
        read = read_events(path)
    assert len(read.events) == 3
    assert read.skipped == [(4, "truncated last line")]
    assert "truncated last line" in caplog.text


def test_appending_after_a_crash_keeps_the_fragment_on_its_own_line(tmp_path):
    path = write_some(tmp_path / "e.jsonl", n=2)
    with path.open("a") as f:
        f.write('{"seq": 2, "ki')
    write_some(path, n=2)
    read = read_events(path)
    assert [e["k"] for e in read.events] == [0, 1, 0, 1]
    assert read.skipped == [(3, "unreadable line")]


def test_values_are_plain_json(tmp_path):
    path = tmp_path / "e.jsonl"
    with JsonlEventLog(path) as events:
        events.write("plan", 0.0, ideal=math.inf, lanes={"b", "a"}, nested={"x": math.nan})
    line = path.read_text()
    assert "NaN" not in line and "Infinity" not in line
    e = read_events(path).events[0]
    assert e["ideal"] is None and e["lanes"] == ["a", "b"] and e["nested"] == {"x": None}


def test_reserved_and_bad_names_are_refused():
    events = MemoryEventLog()
    with pytest.raises(ValueError, match="reserved"):
        events.write("plan", 0.0, seq=3)
    with pytest.raises(ValueError, match="non-empty string"):
        events.write("", 0.0)


def test_find_log(tmp_path):
    write_some(tmp_path / "a" / EVENTS_FILE)
    write_some(tmp_path / "b" / "x.jsonl")
    write_some(tmp_path / "c" / "x.jsonl")
    write_some(tmp_path / "c" / "y.jsonl")
    assert find_log(tmp_path / "a") == tmp_path / "a" / EVENTS_FILE
    assert find_log(tmp_path / "b") == tmp_path / "b" / "x.jsonl"
    with pytest.raises(ValueError, match="exactly one"):
        find_log(tmp_path / "c")
    with pytest.raises(ValueError, match="not found"):
        find_log(tmp_path / "missing")


def test_log_show_cli_prints_table_and_json(tmp_path, capsys):
    from signalsight.cli import main

    path = write_some(tmp_path / EVENTS_FILE, n=4)
    with path.open("a") as f:
        f.write('{"seq": 4, "ki')
    assert main(["log", "show", str(tmp_path)]) == 0
    out = capsys.readouterr()
    assert "plan" in out.out and "fault" in out.out and "skipped" in out.err
    assert main(["log", "show", str(path), "--kind", "fault", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [e["k"] for e in doc["events"]] == [1, 3]
    assert doc["skipped_lines"] == [5]
    assert main(["log", "show", str(tmp_path / "nope")]) == 2
    assert "not found" in capsys.readouterr().err
    assert main(["log", "show", str(path), "--kind", ","]) == 2
