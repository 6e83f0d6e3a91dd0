"""The store's hi-res table: written with its interval in one transaction, read by time."""

from __future__ import annotations

import sqlite3

import pytest

from signalsight.serve.store import HiResRow, SqliteStore


def make_rows(start_s: float, n: int) -> list[HiResRow]:
    """``n`` events a second apart from ``start_s`` (07:00:00 + start), detector 1 on/off."""
    rows = []
    for k in range(n):
        t = start_s + k
        stamp = f"2026-01-05 07:{int(t) // 60:02d}:{int(t) % 60:02d}.{round(t * 10) % 10}"
        rows.append(HiResRow(stamp, 1, 82 if k % 2 == 0 else 81, 1, t))
    return rows


@pytest.fixture
def store(tmp_path):
    s = SqliteStore(tmp_path / "live.db")
    yield s
    s.close()


def test_events_are_stored_with_their_interval_and_read_back_in_order(store):
    run = store.start_run({})
    store.add_interval(run, 0.0, 10.0, {"a": 1}, [], hires=make_rows(0.0, 10))
    store.add_interval(run, 10.0, 20.0, {"a": 2}, [], hires=make_rows(10.0, 10))
    rows = store.hires_events()
    assert [r.t_s for r in rows] == [float(k) for k in range(20)]
    assert rows[0] == HiResRow("2026-01-05 07:00:00.0", 1, 82, 1, 0.0)


@pytest.mark.parametrize(
    ("since", "until", "limit", "want"),
    [
        pytest.param(None, None, 100, list(range(20)), id="all"),
        pytest.param("2026-01-05 07:00:05.0", None, 100, list(range(5, 20)), id="since"),
        pytest.param(None, "2026-01-05 07:00:05.0", 100, list(range(5)), id="until-exclusive"),
        pytest.param("2026-01-05 07:00:05.0", "2026-01-05 07:00:07.0", 100, [5, 6], id="both"),
        pytest.param(None, None, 3, [0, 1, 2], id="limit"),
        pytest.param("2026-01-05 07:00:07.0", "2026-01-05 07:00:05.0", 100, [], id="empty"),
    ],
)
def test_events_are_read_by_time(store, since, until, limit, want):
    run = store.start_run({})
    store.add_interval(run, 0.0, 20.0, {}, [], hires=make_rows(0.0, 20))
    rows = store.hires_events(since=since, until=until, limit=limit)
    assert [int(r.t_s) for r in rows] == want


def test_a_failed_write_stores_neither_the_interval_nor_its_events(store):
    run = store.start_run({})
    bad = [*make_rows(0.0, 3), HiResRow(None, 1, 82, 1, 3.0)]  # type: ignore[arg-type]
    with pytest.raises(sqlite3.IntegrityError):
        store.add_interval(run, 0.0, 10.0, {"a": 1}, [], hires=bad)
    assert store.intervals() == [] and store.hires_events() == []
    store.add_interval(run, 0.0, 10.0, {"a": 1}, [], hires=make_rows(0.0, 2))  # usable after
    assert len(store.intervals()) == 1 and len(store.hires_events()) == 2


def test_an_interval_without_events_still_stores(store):
    run = store.start_run({})
    record = store.add_interval(run, 0.0, 10.0, {"a": 1}, [])
    assert record["seq"] == 1 and store.hires_events() == []
