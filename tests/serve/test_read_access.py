"""Issue 28, part 1: reads guarded beyond loopback, guessing costs time, no token material kept,
no camera credentials shown, HTTPS."""

from __future__ import annotations

import shutil
import socket
import ssl
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from signalsight.serve.api import TOKEN_COOKIE, RateLimit, Tokens, create_app
from signalsight.serve.config import demo_config
from signalsight.serve.engine import LiveJunction
from signalsight.serve.launch import _tls, is_loopback, read_access
from signalsight.serve.store import SqliteStore
from signalsight.vision.io import FrameSource, shown_source

WRITE = "Zq8vR2mXc4TnW7pLd9Hs3KfY6bJa1Ue5"
READ = "k3J9wQ2xN7vB5mT8pR4sL6dF1gH0cZyA"


@pytest.fixture(scope="module")
def engine(tmp_path_factory):
    root = tmp_path_factory.mktemp("guarded")
    store = SqliteStore(root / "live.db")
    e = LiveJunction(demo_config(interval_s=10.0), store, workdir=root, speed=0)
    e.advance(100)
    yield e
    e.stop()
    store.close()


def _client(engine, *, fails=None, need=True):
    tokens = Tokens(frozenset({WRITE}), frozenset({READ}), {WRITE: "alice"}, need)
    app = create_app(engine, tokens=tokens, rate=RateLimit(burst=100), fail_limit=fails)
    return TestClient(app)


@pytest.mark.sumo
def test_beyond_loopback_every_read_needs_a_token(engine):
    c = _client(engine, fails=RateLimit(burst=1000))
    for path in ("/api/v1/state", "/api/v1/events", "/api/v1/cameras/north.jpg", "/api/v1/spat"):
        r = c.get(path)
        assert r.status_code == 401 and r.headers["WWW-Authenticate"] == "Bearer", path
    ok = {"Authorization": f"Bearer {READ}"}
    assert c.get("/api/v1/state", headers=ok).status_code == 200
    assert c.get("/", headers={}).status_code == 200  # the page itself holds no data
    # a stranger's headers are a 401, never a 500 (bytes: any UTF-8, as a browser may send)
    for bad in ("Bearer \u00b2\u00b3", "Bearer " + "\u00e9" * 40, "Basic abc", "Bearer "):
        r = c.get("/api/v1/state", headers={"Authorization": bad.encode("utf-8")})
        assert r.status_code == 401, bad
    c.cookies.set(TOKEN_COOKIE, READ)  # the dashboard's prompt
    assert c.get("/api/v1/state").status_code == 200
    # on loopback (the default) reads stay open
    assert _client(engine, need=False).get("/api/v1/state").status_code == 200


@pytest.mark.sumo
def test_failed_tokens_are_rate_limited_per_address_before_they_are_looked_at(engine):
    c = _client(engine, fails=RateLimit(burst=3, per_s=0.01))
    wrong = {"Authorization": "Bearer " + "x" * 32}
    assert [c.get("/api/v1/state", headers=wrong).status_code for _ in range(3)] == [401] * 3
    r = c.get("/api/v1/state", headers={"Authorization": f"Bearer {READ}"})
    assert r.status_code == 429 and int(r.headers["Retry-After"]) >= 1  # even the right one


@pytest.mark.sumo
def test_writes_name_the_operator_and_store_no_token_material(engine):
    c = _client(engine, fails=RateLimit(burst=1000))
    c.cookies.set(TOKEN_COOKIE, WRITE)
    r = c.post("/api/v1/fallback", json={"reason": "test"})
    assert r.status_code == 401  # a cookie reads; a write needs the header
    c.cookies.clear()
    r = c.post(
        "/api/v1/fallback", json={"reason": "test"}, headers={"Authorization": f"Bearer {WRITE}"}
    )
    assert r.status_code == 200, r.text
    events = c.get("/api/v1/events", headers={"Authorization": f"Bearer {READ}"}).text
    assert '"alice"' in events
    for k in range(4, len(WRITE) + 1):  # no run of the token's characters is kept
        assert WRITE[:k] not in events


@pytest.mark.sumo
@pytest.mark.parametrize("last", ["\u00b2", "9" * 5000, "12a", "-1"])
def test_any_last_event_id_resumes_or_starts_afresh_never_a_500(engine, last):
    c = _client(engine, need=False)
    headers = {"Last-Event-ID": last.encode("utf-8")}
    r = c.get("/api/v1/stream", params={"max_events": 1, "max_s": 0.5}, headers=headers)
    assert r.status_code == 200 and "retry:" in r.text


def test_a_bind_beyond_loopback_needs_a_token_to_read_or_public_read():
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5")
    none = Tokens()
    assert read_access(none, "127.0.0.1", False) is none
    with pytest.raises(ValueError, match=r"--host 0.0.0.0 serves beyond.*--public-read"):
        read_access(none, "0.0.0.0", False)
    assert read_access(none, "0.0.0.0", True).reads_need_token is False
    guarded = read_access(Tokens(read=frozenset({READ})), "0.0.0.0", False)
    assert guarded.reads_need_token is True


def test_camera_credentials_are_never_shown():
    url = "rtsp://admin:hunter2@127.0.0.1:9/live?password=pw&ch=1"
    assert "hunter2" not in shown_source(url) and "pw" not in shown_source(url)

    class Closed:
        def isOpened(self):  # OpenCV's name
            return False

        def release(self):
            pass

    with pytest.raises(OSError) as err:
        FrameSource(url, fps=5.0, max_retries=1, backoff_s=0.0, capture_factory=lambda s: Closed())
    assert "hunter2" not in str(err.value) and "***@127.0.0.1" in str(err.value)


def _cert(tmp_path: Path) -> tuple[Path, Path]:
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed")
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    args = ["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1"]
    args += ["-subj", "/CN=127.0.0.1", "-addext", "subjectAltName=IP:127.0.0.1"]
    subprocess.run([*args, "-keyout", str(key), "-out", str(cert)], check=True, capture_output=True)
    return cert, key


def test_tls_options_are_checked_in_one_line(tmp_path):
    cert, key = _cert(tmp_path)
    assert _tls(cert, key) == {"ssl_certfile": str(cert), "ssl_keyfile": str(key)}
    assert _tls(None, None) == {}
    with pytest.raises(ValueError, match="go together"):
        _tls(cert, None)
    with pytest.raises(ValueError, match="not found"):
        _tls(tmp_path / "none.pem", key)
    with pytest.raises(ValueError, match="not a certificate and its key"):
        _tls(key, cert)


@pytest.mark.sumo
@pytest.mark.slow
def test_serve_answers_over_https_with_a_certificate_the_test_made(tmp_path):
    import httpx

    cert, key = _cert(tmp_path)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    argv = [sys.executable, "-m", "signalsight", "serve", "--demo", "--port", str(port)]
    argv += ["--db", str(tmp_path / "live.db"), "--certfile", str(cert), "--keyfile", str(key)]
    proc = subprocess.Popen(argv, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                trust = ssl.create_default_context(cafile=str(cert))
                r = httpx.get(f"https://127.0.0.1:{port}/api/v1/runs", verify=trust)
                break
            except httpx.TransportError:
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise
                time.sleep(0.5)
        assert r.status_code == 200 and r.json()["current"] >= 1
        with pytest.raises(httpx.TransportError):  # plain HTTP is not served there
            httpx.get(f"http://127.0.0.1:{port}/api/v1/runs", timeout=5)
    finally:
        proc.terminate()
        proc.wait(timeout=30)
