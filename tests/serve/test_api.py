"""The live API on the demo junction (the paper's rings in SUMO, the synthetic cameras, the vision
sensor), stepped by the test — no thread, no wall clock — through FastAPI's test client."""

from __future__ import annotations

import itertools
import json

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient

from signalsight.serve.api import RateLimit, Tokens, create_app
from signalsight.serve.config import demo_config
from signalsight.serve.engine import LiveJunction
from signalsight.serve.store import SqliteStore

pytestmark = [pytest.mark.sumo, pytest.mark.slow]

WRITE = "w" * 20
READ = "r" * 20
AUTH = {"Authorization": f"Bearer {WRITE}"}


@pytest.fixture(scope="module")
def engine(tmp_path_factory):
    root = tmp_path_factory.mktemp("serve")
    store = SqliteStore(root / "live.db")
    e = LiveJunction(demo_config(interval_s=10.0), store, workdir=root, speed=0)
    e.advance(250)  # 50 s: a green, its clearance, five intervals
    yield e
    e.stop()
    store.close()


@pytest.fixture(scope="module")
def client(engine):
    app = create_app(
        engine, tokens=Tokens(frozenset({WRITE}), frozenset({READ})), rate=RateLimit(burst=100)
    )
    return TestClient(app)


def test_state_answers_the_signal_controller_health_and_cameras(client, engine):
    s = client.get("/api/v1/state").json()
    assert s["t_s"] == pytest.approx(engine.t_s)
    assert s["mode"] == "sumo"
    assert s["signal"]["interval"] in ("green", "amber", "all_red")
    assert len(s["signal"]["links"]) == 4
    assert s["controller"] == {"name": "smart", "kind": "paper", "mode": "adaptive"}
    assert s["cameras"] == ["north", "south", "east", "west"]
    assert set(s["health"]["lanes"]) == set(s["junction"]["lanes"])
    assert all(c["ok"] for c in s["health"]["cameras"].values())
    assert s["writes_enabled"] is True
    assert sum(s["counts_since_start"].values()) > 0  # the cameras counted cars


def test_counts_are_stored_per_interval_and_page(client):
    page = client.get("/api/v1/counts", params={"limit": 2}).json()
    assert [r["end_s"] - r["start_s"] for r in page["intervals"]] == pytest.approx([10.0, 10.0])
    older = client.get("/api/v1/counts", params={"before": page["next_before"]}).json()
    seqs = [r["seq"] for r in older["intervals"] + page["intervals"]]
    assert seqs == sorted(seqs) and len(seqs) == len(set(seqs)) == 5
    row = page["intervals"][-1]
    lane, n = next(iter(row["counts"].items()))
    assert row["flows_veh_h"][lane] == pytest.approx(n * 360.0)
    assert page["current"]["start_s"] == pytest.approx(50.0)


def test_events_page_newest_last(client):
    first = client.get("/api/v1/events", params={"limit": 1, "after": 0}).json()
    assert first["events"][0]["kind"] == "service"
    newest = client.get("/api/v1/events", params={"limit": 3}).json()["events"]
    assert [e["seq"] for e in newest] == sorted(e["seq"] for e in newest)
    assert newest[-1]["seq"] >= first["events"][0]["seq"]


def test_timeline_plans_runs_and_openapi(client):
    tl = client.get("/api/v1/timeline", params={"cycles": 2}).json()
    assert tl["transitions"][0] == {"t_s": 0.0, "stage": 0, "interval": "green"}
    assert [t["t_s"] for t in tl["transitions"]] == sorted(t["t_s"] for t in tl["transitions"])
    assert client.get("/api/v1/plans").status_code == 200
    assert client.get("/api/v1/runs").json()["current"] == 1
    paths = client.get("/openapi.json").json()["paths"]
    for p in (
        "state",
        "counts",
        "events",
        "cameras/{name}.jpg",
        "stream",
        "plan",
        "controller",
        "fallback",
    ):
        assert f"/api/v1/{p}" in paths


def test_camera_jpeg_is_the_latest_annotated_frame(client, engine):
    r = client.get("/api/v1/cameras/north.jpg")
    assert r.status_code == 200 and r.headers["content-type"] == "image/jpeg"
    image = cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_COLOR)
    assert image.shape == (360, 640, 3)
    assert int(r.headers["X-Frame-Index"]) == engine.site.cameras["north"].index
    assert client.get("/api/v1/cameras/nowhere.jpg").status_code == 404


def test_stream_sends_numbered_updates(client):
    with client.stream("GET", "/api/v1/stream", params={"after": 0, "max_events": 4}) as r:
        assert r.headers["content-type"].startswith("text/event-stream")
        text = "".join(r.iter_text())
    ids = [int(line[4:]) for line in text.splitlines() if line.startswith("id: ")]
    kinds = [line[7:] for line in text.splitlines() if line.startswith("event: ")]
    assert len(ids) == 4 and ids == sorted(ids)
    assert set(kinds) <= {"state", "spat", "interval", "event", "gap"}
    data = [json.loads(line[6:]) for line in text.splitlines() if line.startswith("data: ")]
    assert any("signal" in d or "kind" in d or "counts" in d for d in data)


@pytest.mark.parametrize(
    ("headers", "status"),
    [
        ({}, 401),
        ({"Authorization": "Bearer nope-nope-nope-nope"}, 401),
        ({"Authorization": f"Bearer {READ}"}, 403),
        ({"Authorization": WRITE}, 401),
    ],
)
def test_a_write_needs_a_write_token(client, headers, status):
    r = client.post("/api/v1/fallback", json={}, headers=headers)
    assert r.status_code == status


def test_an_unsafe_plan_is_refused_and_not_applied(client, engine):
    before = client.get("/api/v1/state").json()
    r = client.post("/api/v1/plan", json={"greens_s": [2.0, 30.0]}, headers=AUTH)
    assert r.status_code == 422 and "min green" in r.json()["detail"]
    r = client.post("/api/v1/plan", json={"greens_s": [60.0, 60.0]}, headers=AUTH)
    assert r.status_code == 422 and "max cycle" in r.json()["detail"]
    r = client.post("/api/v1/plan", json={"greens_s": [20.0]}, headers=AUTH)
    assert r.status_code == 422 and "2 greens" in r.json()["detail"]
    engine.advance(5)
    after = client.get("/api/v1/state").json()
    assert after["controller"] == before["controller"] and after["plan"]["source"] == "controller"
    refused = [e for e in client.get("/api/v1/events").json()["events"] if e["kind"] == "operator"]
    assert refused and not any(e["accepted"] for e in refused)


def test_a_malformed_body_names_the_field(client):
    r = client.post("/api/v1/plan", json={"greens": [20, 30]}, headers=AUTH)
    assert r.status_code == 422
    assert ["body", "greens_s"] in [d["loc"] for d in r.json()["detail"]]
    r = client.post(
        "/api/v1/plan", content=b"{not json", headers={**AUTH, "content-type": "application/json"}
    )
    assert r.status_code == 422
    r = client.post("/api/v1/plan", json={"greens_s": ["x", 30]}, headers=AUTH)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"][:2] == ["body", "greens_s"]


def test_an_oversized_body_is_413(client):
    r = client.post(
        "/api/v1/plan",
        content=b"[" + b"1," * 20000 + b"1]",
        headers={**AUTH, "content-type": "application/json"},
    )
    assert r.status_code == 413


def test_a_fixed_plan_is_held_until_changed(client, engine):
    r = client.post("/api/v1/plan", json={"greens_s": [20.0, 25.0]}, headers=AUTH)
    assert r.status_code == 200 and r.json()["accepted"]
    t0 = engine.t_s
    engine.advance(600)  # two cycles of 57 s
    s = client.get("/api/v1/state").json()
    assert s["plan"] == {
        "current_greens_s": [20.0, 25.0],
        "next_greens_s": [20.0, 25.0],
        "source": "operator",
    }
    tr = engine.timeline(10)["transitions"]
    greens = [
        (a["stage"], round(b["t_s"] - a["t_s"], 1))
        for a, b in itertools.pairwise(tr)
        if a["interval"] == "green" and a["t_s"] > t0 + 60
    ]
    assert greens and all(g == (20.0 if stage == 0 else 25.0) for stage, g in greens)
    plans = client.get("/api/v1/plans").json()["plans"]
    assert plans[-1]["greens_s"] == [20.0, 25.0] and plans[-1]["source"].startswith("operator")


def test_controller_switch_fallback_and_ack(client, engine):
    r = client.post("/api/v1/controller", json={"name": "actuated"}, headers=AUTH)
    assert r.status_code == 422  # SUMO's own logic cannot be switched to live
    r = client.post("/api/v1/controller", json={"name": "max-pressure"}, headers=AUTH)
    assert r.status_code == 200
    r = client.post(
        "/api/v1/controller", json={"name": "smart", "options": {"bogus": 1}}, headers=AUTH
    )
    assert r.status_code == 422 and "bogus" in r.json()["detail"]
    assert client.get("/api/v1/state").json()["controller"]["name"] == "max-pressure"
    r = client.post("/api/v1/fallback", json={"reason": "test"}, headers=AUTH)
    assert r.status_code == 200 and client.get("/api/v1/state").json()["fallback"] is True
    engine.advance(5)
    fault = [e for e in client.get("/api/v1/events").json()["events"] if e["kind"] == "fault"][-1]
    r = client.post("/api/v1/ack", json={"event_seq": fault["seq"], "note": "seen"}, headers=AUTH)
    assert r.status_code == 200
    assert client.post("/api/v1/ack", json={"event_seq": 10**9}, headers=AUTH).status_code == 404
    assert engine.site.sequencer.guard.violations >= 1  # the forced fallback went through it


def test_a_burst_of_writes_is_429(engine):
    now = [0.0]
    app = create_app(
        engine,
        tokens=Tokens(frozenset({WRITE})),
        rate=RateLimit(burst=2, per_s=0.5, clock=lambda: now[0]),
    )
    c = TestClient(app)
    codes = [
        c.post("/api/v1/ack", json={"event_seq": 1}, headers=AUTH).status_code for _ in range(3)
    ]
    assert codes[:2] == [200, 200] and codes[2] == 429
    r = c.post("/api/v1/ack", json={"event_seq": 1}, headers=AUTH)
    assert r.status_code == 429 and r.headers["Retry-After"] == "2"
    now[0] = 2.0
    assert c.post("/api/v1/ack", json={"event_seq": 1}, headers=AUTH).status_code == 200


def test_writes_are_off_without_a_token(engine):
    c = TestClient(create_app(engine))
    assert c.get("/api/v1/state").json()["writes_enabled"] is False
    r = c.post("/api/v1/plan", json={"greens_s": [20, 20]}, headers=AUTH)
    assert r.status_code == 403 and "SIGNALSIGHT_TOKEN" in r.json()["detail"]
