"""The service's configuration, tokens and store: bad input is one clear line, nothing is lost."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from signalsight.serve.config import ConfigError, config_from_mapping, demo_config, load_config
from signalsight.serve.store import SqliteStore
from signalsight.serve.tokens import load_tokens

SQ = [[0, 0], [100, 0], [100, 50], [0, 50]]
SQ2 = [[0, 50], [100, 50], [100, 100], [0, 100]]


def cameras_site(**over):
    """Two cameras at a two-stage junction, one lane each, as a parsed TOML mapping."""
    data = {
        "junction": {"stages": ["Gr", "rG"], "links": ["a_0", "b_0"]},
        "controller": {"name": "smart"},
        "cameras": [
            {
                "name": "a",
                "source": "a.mp4",
                "width_px": 320,
                "height_px": 180,
                "lanes": [{"lane": "a_0", "sector1": SQ, "sector2": SQ2}],
            },
            {
                "name": "b",
                "source": "b.mp4",
                "width_px": 320,
                "height_px": 180,
                "lanes": [{"lane": "b_0", "sector1": SQ, "sector2": SQ2}],
            },
        ],
    }
    for key, value in over.items():
        data[key] = value
    return data


def test_a_camera_site_reads_its_junction_and_lanes():
    cfg = config_from_mapping(cameras_site(), base=Path("/x"))
    assert cfg.junction is not None and cfg.junction.lanes == ("a_0", "b_0")
    assert [s.green for s in cfg.junction.stages] == ["Gr", "rG"]
    assert cfg.junction.conflicts.conflict(0, 1)  # never green together: conflicting
    assert cfg.head == "dry-run" and not cfg.simulated
    assert cfg.cameras[0].source == "/x/a.mp4"
    assert demo_config().simulated and demo_config().head == "sumo"


def _without_camera_b(d):
    d["cameras"] = d["cameras"][:1]
    return d


def _lane(d, **kw):
    d["cameras"][0]["lanes"][0].update(kw)
    return d


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (_without_camera_b, "no camera counts approach lane(s) ['b_0']"),
        (lambda d: d["cameras"][1].pop("source") and d, "camera 'b' has no source"),
        (lambda d: {**d, "controller": {"name": "nope"}}, "[controller].name: expected one of"),
        (lambda d: {**d, "controller": {"name": "actuated"}}, "SUMO's own logic"),
        (lambda d: _lane(d, sector2=SQ), "overlap"),
        (lambda d: _lane(d, sector1=[[0, 0], [10, 10], [20, 20]]), "sector 1"),
        (lambda d: _lane(d, sector2=[[0, 50], [100, 50], [100, 400], [0, 400]]), "outside"),
        (lambda d: _lane(d, lane="c_0"), "expected one of the junction's lanes"),
        (lambda d: {**d, "head": {"kind": "sumo"}}, "needs a [sumo] site"),
        (lambda d: {**d, "timing": {"min_green_s": -1}}, "min_green_s"),
        (
            lambda d: {**d, "junction": {"stages": ["GG", "GG"]}, "cameras": d["cameras"]},
            "[junction].links: expected 2 approach lane ids",
        ),
        (lambda d: {**d, "colour": 1}, "unknown key(s) ['colour']"),
    ],
)
def test_a_bad_config_is_one_line_naming_the_key(change, message):
    with pytest.raises(ConfigError) as info:
        config_from_mapping(change(cameras_site()), base=Path("."), source="x.toml")
    text = str(info.value)
    assert message in text and "\n" not in text


def test_two_lanes_of_one_camera_must_not_overlap():
    d = cameras_site()
    d["cameras"][0]["lanes"].append({"lane": "b_0", "sector1": SQ, "sector2": SQ2})
    d["cameras"] = d["cameras"][:1]
    with pytest.raises(ConfigError, match="overlapping sectors"):
        config_from_mapping(d, base=Path("."))


def test_load_config_refuses_missing_and_broken_files(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [", encoding="utf-8")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)


STRONG_W = "Zq8vR2mXc4TnW7pLd9Hs3KfY6bJa1Ue5"  # 32 letters and digits: 191 bits
STRONG_R = "k3J9wQ2xN7vB5mT8pR4sL6dF1gH0cZyA"
STRONG_E = "5f0c3e9a1b7d2c8e4a6f0b3d9c1e7a2b"  # 32 hex digits: 128 bits


@pytest.mark.parametrize(
    "token",
    [
        "",
        "changeme",
        "short",
        "a" * 16,  # the review's: 16 characters, no entropy
        "a" * 64,
        "abcd1234" * 5,  # a pattern repeated
        "0123456789abcdef",  # 64 bits of hex
        "Zq8vR2mXc4TnW7pLd9H\u00e9",  # not ASCII
    ],
)
def test_writes_never_start_with_a_weak_or_default_token(token):
    with pytest.raises(ValueError, match="refusing to start with it") as err:
        load_tokens(None, {"SIGNALSIGHT_TOKEN": token})
    assert "\n" not in str(err.value) and "secrets.token_urlsafe" in str(err.value)


def test_tokens_from_the_environment_and_a_file_with_their_names(tmp_path):
    f = tmp_path / "tokens"
    f.write_text(f"# operators\nwrite {STRONG_W} alice\nread {STRONG_R}\n", encoding="utf-8")
    t = load_tokens(f, {"SIGNALSIGHT_TOKEN": STRONG_E})
    assert t.role(STRONG_W) == "write" and t.role(STRONG_E) == "write"
    assert t.role(STRONG_R) == "read" and t.role("x" * 20) is None
    assert t.role("Bearer-\u00b2-\u00e9") is None  # any characters: unknown, never an error
    assert t.name(STRONG_W) == "alice" and t.name(STRONG_E) == "SIGNALSIGHT_TOKEN"
    assert t.name(STRONG_R) == "token-file line 3"
    assert not load_tokens(None, {}).writes_enabled


def test_serve_refuses_bad_input_in_one_line(tmp_path):
    def serve(*args, env=None):
        return subprocess.run(
            [sys.executable, "-m", "signalsight", "serve", *args],
            capture_output=True,
            text=True,
            env=env,
            timeout=120,
        )

    r = serve()
    assert r.returncode == 2 and "exactly one of --config FILE or --demo" in r.stderr
    r = serve("--config", str(tmp_path / "x.toml"))
    assert r.returncode == 2 and "not found" in r.stderr and "Traceback" not in r.stderr
    import os

    r = serve("--demo", env={**os.environ, "SIGNALSIGHT_TOKEN": "changeme"})
    assert r.returncode == 2 and "refusing to start" in r.stderr and "Traceback" not in r.stderr


def test_the_store_keeps_what_it_wrote_across_a_reopen(tmp_path):
    path = tmp_path / "live.db"
    s = SqliteStore(path)
    run = s.start_run({"name": "x"})
    rows = [s.add_interval(run, 10.0 * k, 10.0 * (k + 1), {"a": k}, []) for k in range(5)]
    s.add_plan(run, 3.0, [20.0, 30.0], "operator:t", {})
    s.add_event(run, "fault", 4.0, {"reason": "r", "inf": float("inf")})
    s.close()
    s = SqliteStore(path)
    assert [r["counts"] for r in s.intervals()] == [r["counts"] for r in rows]
    assert [r["seq"] for r in s.intervals(limit=2)] == [4, 5]
    assert [r["seq"] for r in s.intervals(before=3)] == [1, 2]
    assert rows[1]["flows_veh_h"] == {"a": 360.0}
    assert s.plans()[0]["greens_s"] == [20.0, 30.0]
    event = s.events()[0]
    assert event["kind"] == "fault" and event["inf"] is None
    assert s.start_run({}) == 2
    mode = sqlite3.connect(path).execute("PRAGMA journal_mode").fetchone()[0]
    assert mode == "wal"
    with pytest.raises(ValueError, match="an interval must end after it starts"):
        s.add_interval(run, 5.0, 5.0, {}, [])


def test_a_file_that_is_not_a_database_is_refused(tmp_path):
    path = tmp_path / "x.db"
    path.write_bytes(b"this is not sqlite" * 100)
    with pytest.raises(ValueError, match="expected a SQLite database"):
        SqliteStore(path)
