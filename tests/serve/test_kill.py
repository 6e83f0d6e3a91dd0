"""The server killed with SIGKILL mid-run (its API and its control process: the machine lost)
and started again loses no stored interval."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
import urllib.request

import pytest

pytestmark = [pytest.mark.sumo, pytest.mark.slow]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _get(port: int, path: str) -> dict:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=10) as r:
        return json.loads(r.read())


def _start(db, port: int) -> subprocess.Popen:
    cmd = [
        sys.executable,
        "-m",
        "signalsight",
        "serve",
        "--demo",
        "--speed",
        "0",
        "--interval",
        "4",
        "--port",
        str(port),
        "--db",
        str(db),
    ]
    env = {k: v for k, v in os.environ.items() if not k.startswith("SIGNALSIGHT_")}
    # a session of its own: the API and the control process die together, as in a power cut
    return subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, start_new_session=True
    )


def _kill_all(proc: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)


def _wait(proc: subprocess.Popen, port: int, ready, timeout_s: float = 120.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"server exited {proc.returncode}: {proc.stderr.read().decode()[-2000:]}")
        try:
            got = ready()
            if got:
                return got
        except OSError:
            pass
        time.sleep(0.3)
    pytest.fail("the server did not get ready in time")


def test_sigkill_loses_no_stored_interval(tmp_path):
    db = tmp_path / "live.db"
    port = _free_port()
    proc = _start(db, port)
    try:

        def three_intervals():
            rows = _get(port, "/api/v1/counts?limit=1000")["intervals"]
            return rows if len(rows) >= 3 else None

        seen = _wait(proc, port, three_intervals)
        events = _get(port, "/api/v1/events?limit=1000")["events"]
        _kill_all(proc)  # mid-run: the engine is ticking
    finally:
        if proc.poll() is None:
            _kill_all(proc)
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    stored = con.execute("SELECT seq FROM intervals").fetchall()
    last_end = con.execute("SELECT MAX(end_s) FROM intervals").fetchone()[0]
    con.close()
    assert len(stored) >= len(seen)

    port = _free_port()
    proc = _start(db, port)
    try:
        state = _wait(proc, port, lambda: _get(port, "/api/v1/state"))
        assert state["run_id"] == 2
        after = _get(port, "/api/v1/counts?limit=1000")["intervals"]
        kept = {r["seq"]: r for r in after if r["run_id"] == 1}
        for row in seen:  # every interval the API had answered before the kill, unchanged
            assert kept[row["seq"]] == row
        runs = _get(port, "/api/v1/runs")["runs"]
        assert [r["run_id"] for r in runs] == [1, 2]
        # issue 28: the restarted site goes on from SUMO's state at the last stored interval,
        # not from its begin time, and the signal starts with the guard's clearance
        assert state["t_s"] >= last_end - 1e-6
        service = [e for e in _get(port, "/api/v1/events?limit=1000")["events"]
                   if e.get("kind") == "service" and e.get("run_id") == 2]  # fmt: skip
        assert service and service[0].get("resumed_from_s") == pytest.approx(last_end)
        old = {e["seq"] for e in _get(port, "/api/v1/events?limit=1000")["events"]}
        assert {e["seq"] for e in events} <= old
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            _kill_all(proc)
