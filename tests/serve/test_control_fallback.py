"""What the API does with the head when the control process is lost (issue 28), per head."""

from __future__ import annotations

import dataclasses

import pytest

from signalsight.serve.config import demo_config
from signalsight.serve.engine import ControlLost
from signalsight.serve.process import ControlProcess, lock_path


def _proc(tmp_path, **over) -> ControlProcess:
    cfg = dataclasses.replace(demo_config(), **over)
    return ControlProcess(cfg, tmp_path / "live.db", workdir=tmp_path)


def test_a_lost_simulated_junction_stopped_with_its_process(tmp_path):
    p = _proc(tmp_path)
    p._lose("the control process ended (exit code -9)")
    snap = p.snapshot
    assert snap["control"]["process"] == "lost" and snap["error"].endswith("(exit code -9)")
    assert "stopped with it" in snap["control"]["fallback"]
    events = p.store.events(limit=10)
    assert [e["action"] for e in events] == ["control_lost"]
    last = p.broadcaster.since(0)
    assert [k for _, k, _ in last] == ["event", "state"]
    with pytest.raises(ControlLost, match="exit code -9"):
        p.set_plan([20.0, 20.0], "op")  # 503 in the API
    p.store.close()


def test_a_lost_ntcip_head_is_released(tmp_path, monkeypatch):
    released = []
    monkeypatch.setattr(
        "signalsight.control.ntcip.release_controller", lambda settings: released.append(settings)
    )
    settings = object()
    p = _proc(tmp_path, head="ntcip", ntcip=settings)
    p._lose("the control process ended (exit code 1)")
    assert released == [settings]
    assert p.snapshot["control"]["fallback"] == (
        "the NTCIP controller was released: it runs its own timing"
    )
    p.store.close()


def test_a_release_that_fails_names_the_backup_timer(tmp_path, monkeypatch):
    def refuse(settings):
        raise OSError("no answer")

    monkeypatch.setattr("signalsight.control.ntcip.release_controller", refuse)
    settings = dataclasses.make_dataclass("S", [("backup_time_s", int)])(7)
    p = _proc(tmp_path, head="ntcip", ntcip=settings)
    p._lose("gone")
    fb = p.snapshot["control"]["fallback"]
    assert "could not be released (no answer)" in fb and "backup time (7 s)" in fb
    p.store.close()


def test_the_lock_names_the_process_that_holds_it(tmp_path):
    from signalsight.serve.process import _take_lock

    db = str(tmp_path / "live.db")
    held = _take_lock(db)
    try:
        with pytest.raises(ValueError, match=r"pid \d+\) still runs this junction") as err:
            _take_lock(db)
        assert "\n" not in str(err.value) and "kill -TERM" in str(err.value)
    finally:
        held.close()
    _take_lock(db).close()  # free again once its holder is gone
    assert lock_path(db).exists()
