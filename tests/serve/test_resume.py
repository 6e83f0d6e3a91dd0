"""Issue 28, item 6: a restarted simulated site goes on from SUMO's state saved at its last
stored interval; the stored history and the signal continue, the guard clearing what it finds."""

from __future__ import annotations

import json

import pytest

from signalsight.serve.config import demo_config
from signalsight.serve.engine import LiveJunction
from signalsight.serve.store import SqliteStore

pytestmark = pytest.mark.sumo


def _engine(root, db):
    store = SqliteStore(db)
    return LiveJunction(demo_config(interval_s=10.0), store, workdir=root, speed=0), store


def test_a_restart_goes_on_from_the_last_stored_interval(tmp_path):
    db = tmp_path / "live.db"
    first, store = _engine(tmp_path / "a", db)
    assert first.resume is None and first.t_s == 0.0
    first.advance(130)  # 26 s: intervals end at 10 and 20 s
    assert json.loads((tmp_path / "live.db.resume.json").read_text())["t_s"] == 20.0
    vehicles_then = first.site.wiring.sumo.vehicle.getIDCount()
    assert len(list(tmp_path.glob("live.db.sumo-state-*.xml"))) == 1  # the older one removed
    first.stop()  # stores the interval under way (20-26 s) and the state there
    store.close()
    stopped_at = SqliteStore(db).intervals()[-1]["end_s"]
    assert stopped_at == pytest.approx(26.0)

    again, store = _engine(tmp_path / "b", db)
    assert again.resume is not None and again.t_s == pytest.approx(stopped_at)
    again.advance(1)
    sumo = again.site.wiring.sumo
    assert sumo.simulation.getTime() == pytest.approx(26.2)  # SUMO went on from its state
    assert sumo.vehicle.getIDCount() == pytest.approx(vehicles_then, abs=3)
    # the first thing shown is a clearance of what the lights showed, never a cut green
    first_change = again.site.sequencer.transitions[0]
    assert first_change.t_s == pytest.approx(26.0)
    assert first_change.state.interval.value in ("amber", "all_red")
    again.advance(100)  # 20 s more: the history continues where it stopped
    rows = store.intervals()
    spans = [(r["start_s"], r["end_s"]) for r in rows]
    assert spans[:4] == [(0.0, 10.0), (10.0, 20.0), (20.0, 26.0), (26.0, 36.0)]
    assert rows[3]["run_id"] == again.run_id != rows[0]["run_id"]
    assert sum(sum(r["counts"].values()) for r in rows[3:]) > 0  # still counting cars
    assert again.site.sequencer.guard.violations == 0
    run = next(r for r in store.runs() if r["run_id"] == again.run_id)
    assert "26" in json.dumps(run)  # the run says where it resumed
    again.stop()
    store.close()


def test_another_configuration_or_a_finished_run_starts_afresh(tmp_path):
    db = tmp_path / "live.db"
    first, store = _engine(tmp_path / "a", db)
    first.advance(60)
    first.stop()
    store.close()
    note = tmp_path / "live.db.resume.json"
    data = json.loads(note.read_text())
    note.write_text(json.dumps({**data, "site": {**data["site"], "name": "another"}}))
    other, store = _engine(tmp_path / "b", db)
    assert other.resume is None and other.t_s == 0.0
    store.close()
    note.write_text("{ not json")
    broken, store = _engine(tmp_path / "c", db)
    assert broken.resume is None
    store.close()
