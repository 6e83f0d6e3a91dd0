"""``serve --head ntcip``: the [head] table and the command line's options, checked in one line
each; a camera site whose lights are the loopback NTCIP agent, driven by the live engine."""

from __future__ import annotations

import dataclasses
import itertools
import tomllib
from pathlib import Path

import pytest

pytest.importorskip("pysnmp")

from signalsight.cli import main
from signalsight.control.nema import NemaMap
from signalsight.control.ntcip_agent import NtcipAgent
from signalsight.control.ntcip_controller import ControllerConfig, ManualClock
from signalsight.control.ntcip_snmp import NtcipSettings, NtcipTarget
from signalsight.serve.config import ConfigError, config_from_mapping, with_head
from signalsight.serve.engine import LiveJunction
from signalsight.serve.store import SqliteStore

SQ = [[0, 0], [100, 0], [100, 50], [0, 50]]
SQ2 = [[0, 50], [100, 50], [100, 100], [0, 100]]


def camera_site(**over) -> dict:
    """Two cameras at a two-stage junction (their videos absent: the fixed plan runs)."""
    data = {
        "junction": {"stages": ["Gr", "rG"], "links": ["a_0", "b_0"]},
        "timing": {
            "amber_s": 3,
            "all_red_s": 1,
            "min_green_s": 5,
            "max_green_s": 12,
            "max_cycle_s": 60,
            "fixed_greens_s": [8, 6],
        },
        "controller": {"name": "fixed"},
        "vision": {"backend": "bgsub"},
        "cameras": [
            {
                "name": n,
                "source": f"{n}.mp4",
                "width_px": 320,
                "height_px": 180,
                "lanes": [{"lane": f"{n}_0", "sector1": SQ, "sector2": SQ2}],
            }
            for n in ("a", "b")
        ],
    }
    data.update(over)
    return data


@pytest.fixture
def community(tmp_path: Path) -> Path:
    path = tmp_path / "community.txt"
    path.write_text("private\n", encoding="utf-8")
    path.chmod(0o600)
    return path


def _ntcip(**keys) -> dict:
    return {"head": {"kind": "ntcip", "target": "127.0.0.1:16100", **keys}}


def test_the_ntcip_head_is_read_from_its_table(community):
    data = camera_site(**_ntcip(community_file=community.name, backup_time_s=3, timeout_s=0.2))
    cfg = config_from_mapping(data, base=community.parent)
    assert cfg.head == "ntcip" and cfg.ntcip is not None
    assert cfg.ntcip.target == NtcipTarget("127.0.0.1", 16100)
    assert cfg.ntcip.community == "private" and "private" not in repr(cfg)
    assert (cfg.ntcip.backup_time_s, cfg.ntcip.timeout_s) == (3, 0.2)


@pytest.mark.parametrize(
    ("head", "message"),
    [
        pytest.param(
            {"kind": "ntcip", "community_file": "community.txt"},
            "[head].target: kind 'ntcip' needs target",
            id="no target",
        ),
        pytest.param(
            {"kind": "ntcip", "target": "127.0.0.1:16100"},
            "[head].community_file: kind 'ntcip' needs",
            id="no community file",
        ),
        pytest.param(
            {"kind": "ntcip", "target": "cabinet", "community_file": "community.txt"},
            "--target: expected HOST:PORT",
            id="bad target",
        ),
        pytest.param(
            {"kind": "ntcip", "target": "h:161", "community_file": "nope.txt"},
            "nope.txt' (not found)",
            id="community file missing",
        ),
        pytest.param(
            {
                "kind": "ntcip",
                "target": "h:161",
                "community_file": "community.txt",
                "backup_time_s": 0,
            },
            "backup_time_s: expected whole seconds",
            id="backup 0",
        ),
        pytest.param(
            {"kind": "ntcip", "target": "h:161", "community_file": "community.txt", "timeout_s": 0},
            "timeout_s: expected a number > 0",
            id="timeout 0",
        ),
        pytest.param(
            {"kind": "ntcip", "target": "h:161", "community": "private"},
            "[head]: unknown key(s) ['community']",
            id="unknown key",
        ),
        pytest.param(
            {"kind": "dry-run", "target": "h:161"},
            "target go with kind = 'ntcip'",
            id="target with dry-run",
        ),
        pytest.param(
            {"kind": "snmp"}, "[head].kind: expected one of sumo, dry-run, ntcip", id="unknown kind"
        ),
    ],
)
def test_a_bad_head_table_is_one_line(community, head, message):
    with pytest.raises(ConfigError) as err:
        config_from_mapping(camera_site(head=head), base=community.parent)
    text = str(err.value)
    assert message in text and "\n" not in text


def test_a_simulated_site_has_no_ntcip_head(community):
    data = {"sumo": {"rings": "80/20"}, **_ntcip(community_file=str(community))}
    with pytest.raises(ConfigError, match="a \\[sumo\\] site is driven through SUMO"):
        config_from_mapping(data, base=community.parent)


@pytest.mark.parametrize(
    ("kind", "target", "file", "expected"),
    [
        pytest.param("ntcip", "10.0.0.5:161", True, ("ntcip", "10.0.0.5:161"), id="ntcip"),
        pytest.param(None, "10.0.0.5:161", True, ("ntcip", "10.0.0.5:161"), id="target alone"),
        pytest.param("dry-run", None, False, ("dry-run", None), id="dry-run"),
        pytest.param("ntcip", None, True, "expected --target HOST:PORT", id="no target"),
        pytest.param(
            "ntcip", "10.0.0.5:161", False, "expected --community-file FILE", id="no file"
        ),
        pytest.param("ntcip", "10.0.0.5", True, "--target: expected HOST:PORT", id="bad target"),
        pytest.param(
            "dry-run", "10.0.0.5:161", False, "go with --head ntcip", id="target, dry-run"
        ),
        pytest.param("sumo", None, False, "--head sumo needs a [sumo] site", id="sumo"),
        pytest.param("snmp", None, False, "--head: expected one of", id="unknown"),
    ],
)
def test_the_command_line_picks_the_head(community, kind, target, file, expected):
    cfg = config_from_mapping(camera_site(), base=community.parent)
    call = lambda: with_head(  # noqa: E731
        cfg, kind, target=target, community_file=community if file else None
    )
    if isinstance(expected, str):
        with pytest.raises(ConfigError) as err:
            call()
        assert expected in str(err.value)
        return
    got = call()
    assert got.head == expected[0]
    assert (str(got.ntcip.target) if got.ntcip else None) == expected[1]


def test_the_command_line_keeps_the_tables_other_settings(community):
    data = camera_site(**_ntcip(community_file=community.name, backup_time_s=9))
    cfg = config_from_mapping(data, base=community.parent)
    got = with_head(cfg, target="10.0.0.9:1161")
    assert got.ntcip == dataclasses.replace(cfg.ntcip, target=NtcipTarget("10.0.0.9", 1161))


def test_serve_help_names_the_ntcip_options(capsys):
    assert main(["serve", "--help"]) == 0
    out = capsys.readouterr().out
    for option in ("--head", "--target", "--community-file", "NTCIP 1202"):
        assert option in out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        pytest.param(
            ["--head", "ntcip"], "--head ntcip: expected --target HOST:PORT", id="no target"
        ),
        pytest.param(
            ["--head", "ntcip", "--target", "cabinet"],
            "--target: expected HOST:PORT",
            id="bad target",
        ),
        pytest.param(
            ["--head", "ntcip", "--target", "127.0.0.1:9", "--community-file", "none.txt"],
            "not found",
            id="no community file",
        ),
    ],
)
def test_serve_with_a_bad_ntcip_option_is_one_line(tmp_path, capsys, args, message):
    cfg = tmp_path / "site.toml"
    cfg.write_text(SITE_TOML, encoding="utf-8")
    assert tomllib.loads(SITE_TOML)["junction"]["links"] == ["a_0", "b_0"]
    rc = main(["serve", "--config", str(cfg), "--db", str(tmp_path / "live.db"), *args])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and message in err and "\n" not in err


def test_the_demo_has_no_ntcip_head(tmp_path, capsys, community):
    args = ["--head", "ntcip", "--target", "127.0.0.1:9", "--community-file", str(community)]
    rc = main(["serve", "--demo", "--db", str(tmp_path / "live.db"), *args])
    assert rc == 2 and "driven through SUMO" in capsys.readouterr().err


def test_a_cabinet_that_does_not_answer_stops_serve_before_it_serves(tmp_path, capsys, community):
    cfg = tmp_path / "site.toml"
    cfg.write_text(SITE_TOML + HEAD_TOML.format(port=9, file=community), encoding="utf-8")
    rc = main(["serve", "--config", str(cfg), "--db", str(tmp_path / "live.db")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and "ntcip: SET unitBackupTime.0=5 at 127.0.0.1:9" in err[-1]


SITE_TOML = """
[junction]
stages = ["Gr", "rG"]
links = ["a_0", "b_0"]

[timing]
amber_s = 3
all_red_s = 1
min_green_s = 5
max_green_s = 12
max_cycle_s = 60
fixed_greens_s = [8, 6]

[controller]
name = "fixed"

[vision]
backend = "bgsub"

[[cameras]]
name = "a"
source = "a.mp4"
width_px = 320
height_px = 180
[[cameras.lanes]]
lane = "a_0"
sector1 = [[0, 0], [100, 0], [100, 50], [0, 50]]
sector2 = [[0, 50], [100, 50], [100, 100], [0, 100]]

[[cameras]]
name = "b"
source = "b.mp4"
width_px = 320
height_px = 180
[[cameras.lanes]]
lane = "b_0"
sector1 = [[0, 0], [100, 0], [100, 50], [0, 50]]
sector2 = [[0, 50], [100, 50], [100, 100], [0, 100]]
"""
HEAD_TOML = """
[head]
kind = "ntcip"
target = "127.0.0.1:{port}"
community_file = "{file}"
timeout_s = 0.2
"""


# -- the live engine against the agent ----------------------------------------------------------
def _advance(e: LiveJunction, clock: ManualClock, seconds: float) -> None:
    """Tick the engine for ``seconds`` of control time, the agent's clock following it."""
    for _ in range(round(seconds / e.step_s)):
        clock.t = e.t_s
        e.advance(1)


def test_a_camera_site_drives_the_agent_and_a_refused_set_is_the_fallback(tmp_path, community):
    probe = config_from_mapping(camera_site(), base=tmp_path)
    assert probe.junction is not None
    nema = NemaMap.from_junction(probe.junction)
    config = ControllerConfig.from_nema(nema, probe.junction, min_green_s=5, max_green_s=12)
    clock = ManualClock()
    with NtcipAgent(config, clock=clock) as agent:
        head = {
            "kind": "ntcip",
            "target": agent.target,
            "community_file": str(community),
            "backup_time_s": 2,
            "lag_s": 0.0,
        }
        cfg = config_from_mapping(camera_site(head=head), base=tmp_path)
        assert isinstance(cfg.ntcip, NtcipSettings)
        e = LiveJunction(cfg, SqliteStore(tmp_path / "live.db"), workdir=tmp_path, speed=0)
        try:
            _advance(e, clock, 40.0)
            events = e.store.events(limit=5000)
            kinds = [ev["kind"] for ev in events]
            assert "fault" not in kinds and "refusal" not in kinds
            opened = [ev for ev in events if ev["kind"] == "ntcip" and ev["action"] == "open"]
            assert opened and opened[0]["stage"] == 0 and opened[0]["backup_time_s"] == 2
            switches = {ev["links"] for ev in events if ev["kind"] == "switch"}
            assert switches >= {"Gr", "yr", "rr", "rG", "ry"}
            assert agent.controller.mode == "central"
            assert e.site.head.shown() == e.site.sequencer.guard.last_links
            # what the agent showed is what the guard commanded: greens of 8 and 6 s
            greens = [
                (a.t_s, b.t_s - a.t_s)
                for a, b in itertools.pairwise(agent.controller.timeline)
                if a.greens
            ]
            assert {round(g, 1) for t, g in greens if 0 < t < 36} == {8.0, 6.0}
            agent.refuse_sets = "noAccess"
            _advance(e, clock, 10.0)
            events = e.store.events(limit=5000)
            faults = [ev for ev in events if ev["kind"] == "fault"]
            assert faults and "refused: noAccess" in faults[0]["reason"]
            modes = [ev for ev in events if ev["kind"] == "mode"]
            assert any(m["mode"] == "guard_fallback" for m in modes)
            assert e.site.sequencer.guard.in_fallback
        finally:
            agent.refuse_sets = None
            e.stop()
        assert agent.controller.mode == "local"  # released at the stop: its own timing
