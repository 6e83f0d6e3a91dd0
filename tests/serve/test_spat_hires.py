"""SPaT and the hi-res log of the live service, on the demo junction (the paper's rings in SUMO,
the synthetic cameras, the vision sensor, the smart controller) stepped by the test: ``GET
/api/v1/spat`` at every tick held against the changes that came (a recorded live run), the
``spat`` updates on the stream, ``GET /api/v1/nema``, and ``GET /api/v1/events.csv`` read back by
``read_hires`` and run through ``atspm``."""

from __future__ import annotations

import datetime as dt
import json

import pytest
from fastapi.testclient import TestClient

from signalsight.control.hires import Code, read_hires, read_sidecar
from signalsight.control.spat import time_mark
from signalsight.serve.api import create_app
from signalsight.serve.config import demo_config
from signalsight.serve.engine import LiveJunction
from signalsight.serve.store import SqliteStore

pytestmark = [pytest.mark.sumo, pytest.mark.slow]

START = dt.datetime(2026, 1, 5, 7, 0, 0, tzinfo=dt.UTC)
TICKS = 650  # 130 s of control time at 0.2 s


class Recorded:
    """Each tick's SPaT as the API serves it, checked against the changes that came."""

    def __init__(self) -> None:
        self.links = ""
        self.pending: list[list[dict]] = []
        self.changes = self.checks = 0
        self.violations: list[str] = []

    def tick(self, t_s: float, links: str, message: dict) -> None:
        if not self.pending:
            self.pending = [[] for _ in links]
        for i, (a, b) in enumerate(zip(self.links, links, strict=False)):
            if a == b:
                continue
            self.changes += 1
            for g in self.pending[i]:
                lo, hi = g["min_end_time_s"], g["max_end_time_s"]
                self.checks += 1 + (hi is not None)
                if lo is None or t_s < lo - 1e-6 or (hi is not None and t_s > hi + 1e-6):
                    self.violations.append(f"group {i + 1} {a}->{b} at {t_s}: {lo} .. {hi}")
            self.pending[i] = []
        self.links = links
        for i, g in enumerate(message["groups"]):
            self.pending[i].append(g)


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    root = tmp_path_factory.mktemp("spat")
    store = SqliteStore(root / "live.db")
    e = LiveJunction(demo_config(interval_s=30.0), store, workdir=root, speed=0, start_utc=START)
    recorded = Recorded()
    e.open()
    for _ in range(TICKS):
        # the light changes at the step's time; the SPaT served after it holds from then on
        t_step = e.t_s
        e.advance(1)
        recorded.tick(t_step, e.site.sequencer.guard.last_links, e.spat)
    yield e, recorded
    e.stop()
    store.close()


@pytest.fixture(scope="module")
def client(live):
    return TestClient(create_app(live[0]))


def test_spat_answers_every_signal_group(client, live):
    engine, _ = live
    msg = client.get("/api/v1/spat").json()
    state = client.get("/api/v1/state").json()
    assert msg["t_s"] == pytest.approx(engine.t_s)
    assert msg["utc"] == (START + dt.timedelta(seconds=engine.t_s)).isoformat(
        timespec="milliseconds"
    )
    groups = msg["groups"]
    links = state["signal"]["links"]
    assert [g["signal_group"] for g in groups] == [1, 2, 3, 4]
    assert "".join(g["link_state"] for g in groups) == links
    want = {"G": 6, "g": 5, "r": 3}
    now = START + dt.timedelta(seconds=engine.t_s)
    for g in groups:
        if g["link_state"] != "y":
            assert g["event_state"] == want[g["link_state"]]
        assert g["nema_phase"] in (2, 4, 6, 8)
        assert g["min_end_time_s"] <= g["likely_time_s"] <= g["max_end_time_s"]
        for key in ("min_end_time", "max_end_time", "likely_time"):
            at = START + dt.timedelta(seconds=g[f"{key}_s"])
            assert g[key] == time_mark(at, now), key


def test_a_recorded_live_run_changes_within_its_windows(live):
    _, recorded = live
    print(
        f"SPaT live demo: {TICKS} ticks, {recorded.changes} changes, {recorded.checks} checks, "
        f"{len(recorded.violations)} violations"
    )
    assert recorded.violations == []
    assert recorded.changes >= 8 and recorded.checks > 1000


def test_the_stream_carries_spat_updates(client, live):
    kept = len(live[0].broadcaster.since(0))  # the stream ends after those (the engine stands)
    with client.stream("GET", "/api/v1/stream", params={"after": 0, "max_events": kept}) as r:
        text = "".join(r.iter_text())
    events, kind = [], None
    for line in text.splitlines():
        if line.startswith("event: "):
            kind = line[7:]
        elif line.startswith("data: ") and kind == "spat":
            events.append(json.loads(line[6:]))
    assert len(events) >= 4
    states = {"".join(g["link_state"] for g in e["groups"]) for e in events}
    assert {"GrGr", "rGrG"} <= states  # both greens, at least
    assert all(len(e["groups"]) == 4 and "moy" in e for e in events)


def test_the_nema_map_gives_atspms_detector_configuration(client, tmp_path):
    doc = client.get("/api/v1/nema").json()
    nema = doc["nema"]
    assert nema["stage_phases"] == [[2, 6], [4, 8]]
    assert [g["nema_phase"] for g in doc["signal_groups"]] == nema["link_phase"]
    cfg = doc["detector_config"]
    assert {"Presence", "Advance"} <= {c["Function"] for c in cfg}
    assert {c["Phase"] for c in cfg} == {2, 4, 6, 8}
    assert {c["Parameter"] for c in cfg} == {d["channel"] for d in nema["detectors"]}
    assert set(doc["lane_speed_ms"]) == {d["lane"] for d in nema["detectors"]}
    path = tmp_path / "live.nema.json"  # the map a log carries beside it
    path.write_text(json.dumps(doc))
    assert read_sidecar(path)["detector_config"] == cfg


def test_events_csv_is_a_hires_log(client, live, tmp_path):
    engine, _ = live
    r = client.get("/api/v1/events.csv", params={"format": "indiana"})
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert r.text.splitlines()[0] == "TimeStamp,DeviceId,EventId,Parameter"
    path = tmp_path / "live.csv"
    path.write_text(r.text)
    df = read_hires(path)
    assert df["TimeStamp"].is_monotonic_increasing
    assert df["TimeStamp"].min() == dt.datetime(2026, 1, 5, 7, 0, 0)
    assert df["TimeStamp"].max() <= dt.datetime(2026, 1, 5, 7, 0, 0) + dt.timedelta(
        seconds=engine.t_s
    )
    codes = set(df["EventId"])
    for code in (Code.PHASE_BEGIN_GREEN, Code.PHASE_BEGIN_YELLOW, Code.PHASE_END_RED_CLEARANCE):
        assert code in codes, code
    assert {Code.DETECTOR_ON, Code.DETECTOR_OFF} <= codes  # the cameras' detector zones
    # the stored intervals hold all but the interval under way; the answer has both
    stored = engine.store.hires_events()
    assert 0 < len(stored) < len(df)
    # each phase's greens alternate with its yellows
    for phase in (2, 4, 6, 8):
        seq = [c for c, p in zip(df["EventId"], df["Parameter"], strict=True) if p == phase]
        seq = [c for c in seq if c in (Code.PHASE_BEGIN_GREEN, Code.PHASE_BEGIN_YELLOW)]
        assert seq == [Code.PHASE_BEGIN_GREEN, Code.PHASE_BEGIN_YELLOW] * (len(seq) // 2) + (
            [Code.PHASE_BEGIN_GREEN] if len(seq) % 2 else []
        ), phase


@pytest.mark.parametrize(
    ("params", "status", "match"),
    [
        pytest.param({"format": "indiana"}, 200, None, id="indiana"),
        pytest.param({}, 200, None, id="default-format"),
        pytest.param(
            {"format": "csv"}, 422, "format: expected one of indiana, got 'csv'", id="fmt"
        ),
        pytest.param({"since": "yesterday"}, 422, "since: expected an ISO 8601 time", id="since"),
        pytest.param({"until": "2026-13-01"}, 422, "until: expected an ISO 8601 time", id="until"),
        pytest.param({"limit": 0}, 422, None, id="limit"),
    ],
)
def test_events_csv_refuses_bad_queries_in_one_line(client, params, status, match):
    r = client.get("/api/v1/events.csv", params=params)
    assert r.status_code == status
    if match is not None:
        detail = r.json()["detail"]
        assert isinstance(detail, str) and "\n" not in detail and detail.startswith(match)


@pytest.mark.parametrize(
    ("since", "until", "empty"),
    [
        pytest.param("2026-01-05T07:00:30", "2026-01-05T07:01:00", False, id="naive-utc"),
        pytest.param("2026-01-05T09:00:30+02:00", "2026-01-05T07:01:00Z", False, id="offsets"),
        pytest.param("2026-01-05T07:01:00", "2026-01-05T07:00:30", True, id="empty"),
    ],
)
def test_events_csv_since_until(client, since, until, empty, tmp_path):
    r = client.get("/api/v1/events.csv", params={"since": since, "until": until})
    path = tmp_path / "part.csv"
    path.write_text(r.text)
    df = read_hires(path)
    lo, hi = dt.datetime(2026, 1, 5, 7, 0, 30), dt.datetime(2026, 1, 5, 7, 1, 0)
    if empty:
        assert df.empty
    else:
        assert not df.empty
        assert df["TimeStamp"].min() >= lo and df["TimeStamp"].max() < hi
    limited = client.get("/api/v1/events.csv", params={"limit": 5})
    assert len(limited.text.splitlines()) == 6 and limited.headers["X-Truncated"] == "true"


def test_atspm_reads_the_live_log(client, tmp_path):
    atspm = pytest.importorskip("atspm", reason="the ATSPM cross-check needs signalsight[atspm]")
    import pandas as pd

    path = tmp_path / "live.csv"
    path.write_text(client.get("/api/v1/events.csv").text)
    raw = read_hires(path)
    config = pd.DataFrame(client.get("/api/v1/nema").json()["detector_config"])
    params = {
        "raw_data": raw,
        "detector_config": config,
        "bin_size": 1,
        "remove_incomplete": False,
        "verbose": 0,
        "aggregations": [
            {"name": "actuations", "params": {}},
            {"name": "terminations", "params": {}},
            {"name": "arrival_on_green", "params": {"latency_offset_seconds": 0}},
        ],
    }
    with atspm.SignalDataProcessor(**params) as proc:
        proc.load()
        proc.aggregate()
        actuations = proc.conn.query("SELECT * FROM actuations").df()
        terminations = proc.conn.query("SELECT * FROM terminations").df()
    # atspm counts what the log says: every detector on (82), every gap-out / max-out /
    # force-off (4 / 5 / 6), phase by phase (it drops duplicate rows on load)
    events = raw.drop_duplicates()
    assert int(actuations["Total"].sum()) == int((events["EventId"] == Code.DETECTOR_ON).sum())
    own = events[events["EventId"].isin([4, 5, 6])]
    assert len(own) > 0 and int(terminations["Total"].sum()) == len(own)
    # and the command's way: the map from GET /api/v1/nema beside the log
    from signalsight.experiments.evaluate.atspm_measures import compute

    (tmp_path / "live.nema.json").write_text(client.get("/api/v1/nema").text)
    assert set(compute(path).summary) == {"2", "4", "6", "8"}
