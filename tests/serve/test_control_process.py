"""The control loop in its own process (issue 28): a killed API leaves the signal running, a
killed control process is reported by the API, and neither is silent."""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import signal
import socket
import sqlite3
import subprocess
import sys
import time
import urllib.error
import urllib.request

import pytest

pytestmark = [pytest.mark.sumo, pytest.mark.slow]

TOKEN = secrets.token_urlsafe(32)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _call(port: int, path: str, body: dict | None = None) -> tuple[int, dict]:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(f"http://127.0.0.1:{port}{path}", data=data)
    if body is not None:
        req.add_header("Content-Type", "application/json")
        req.add_header("Authorization", f"Bearer {TOKEN}")
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            raw = r.read()
            ctype = r.headers.get("Content-Type", "")
            return r.status, json.loads(raw) if "json" in ctype else {}
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read() or b"{}")


def _start(db, port: int) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "signalsight", "serve", "--demo", "--speed", "0"]
    cmd += ["--interval", "4", "--port", str(port), "--db", str(db)]
    env = {k: v for k, v in os.environ.items() if not k.startswith("SIGNALSIGHT_")}
    env["SIGNALSIGHT_TOKEN"] = TOKEN
    return subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, start_new_session=True
    )


def _until(what, timeout_s: float = 120.0, proc: subprocess.Popen | None = None):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"server exited {proc.returncode}: {proc.stderr.read().decode()[-2000:]}")
        try:
            got = what()
            if got:
                return got
        except (OSError, sqlite3.Error):  # not up yet; the database busy with a write
            pass
        time.sleep(0.3)
    pytest.fail(f"timed out after {timeout_s:g} s")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is not alive: it only waits to be reaped
    with open(f"/proc/{pid}/stat") as f:
        return f.read().split(")")[-1].split()[0] != "Z"


def _cleanup(proc: subprocess.Popen, *pids: int) -> None:
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)


def _intervals(db) -> int:
    con = sqlite3.connect(db)
    try:
        return con.execute("SELECT COUNT(*) FROM intervals").fetchone()[0]
    finally:
        con.close()


def _events(db) -> list[dict]:
    con = sqlite3.connect(db)
    try:
        rows = con.execute("SELECT kind, fields FROM events ORDER BY seq").fetchall()
    finally:
        con.close()
    return [{"kind": k, **json.loads(d)} for k, d in rows]


def test_killed_api_leaves_the_signal_running(tmp_path):
    db = tmp_path / "live.db"
    port = _free_port()
    proc = _start(db, port)
    pid = None
    try:
        state = _until(lambda: _call(port, "/api/v1/state")[1].get("control"), proc=proc)
        pid = state["pid"]
        assert state["process"] == "running" and pid != proc.pid
        _until(lambda: _intervals(db) >= 1)
        os.kill(proc.pid, signal.SIGKILL)  # the API only
        proc.wait(timeout=10)
        n = _intervals(db)
        _until(lambda: _intervals(db) >= n + 2, timeout_s=180)  # the junction goes on
        assert _alive(pid)
        assert any(e.get("action") == "api_lost" for e in _events(db))

        # a second service on the same database would be a second controller: refused
        port2 = _free_port()
        again = _start(db, port2)
        _, err = again.communicate(timeout=120)
        assert again.returncode != 0
        line = err.decode().strip().splitlines()[-1]
        assert f"pid {pid}" in line and "still runs this junction" in line
        assert "Traceback" not in err.decode()

        os.kill(pid, signal.SIGTERM)  # a clean stop: the interval under way is kept
        _until(lambda: not _alive(pid), timeout_s=60)
        assert _events(db)[-1].get("action") == "stop"
    finally:
        _cleanup(proc, *([pid] if pid else []))


def test_killed_control_process_is_reported(tmp_path):
    db = tmp_path / "live.db"
    port = _free_port()
    proc = _start(db, port)
    pid = None
    try:
        state = _until(lambda: _call(port, "/api/v1/state")[1].get("control"), proc=proc)
        pid = state["pid"]
        _until(lambda: _call(port, "/api/v1/cameras/north.jpg")[0] == 200)
        os.kill(pid, signal.SIGKILL)

        def lost():
            s = _call(port, "/api/v1/state")[1]
            return s if s.get("control", {}).get("process") == "lost" else None

        s = _until(lost, timeout_s=60)
        assert "control process ended" in s["error"] and "exit code -9" in s["error"]
        assert "stopped with it" in s["control"]["fallback"]  # the simulated junction
        code, body = _call(port, "/api/v1/plan", {"greens_s": [20.0, 25.0]})
        assert code == 503 and "control process lost" in body["detail"]
        assert _call(port, "/api/v1/cameras/north.jpg")[0] == 503
        events = _call(port, "/api/v1/events?limit=1000")[1]["events"]
        assert any(e.get("action") == "control_lost" for e in events)
        # reads of what is stored still work
        assert _call(port, "/api/v1/counts?limit=5")[0] == 200
        assert proc.poll() is None  # the API lives on
        proc.terminate()
        proc.wait(timeout=30)
    finally:
        _cleanup(proc, *([pid] if pid else []))
