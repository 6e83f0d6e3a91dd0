"""The NTCIP 1202 head against the loopback agent (real SNMP on 127.0.0.1).

What the issue asks: the commanded timing is what the agent displays; a signalsight that stops
talking (closed without a goodbye, or a killed process) leaves the agent on its own timing within
the backup time; a refused SET is a fault event and the guard's fallback. Most tests share one
manual clock between the head and the agent, so they are exact and need no sleeps; the killed
process runs on the real clock and polls for what it waits for.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

pytest.importorskip("pysnmp")

from pyasn1.codec.ber import decoder, encoder
from pysnmp.proto import api

from signalsight.control.eventlog import MemoryEventLog
from signalsight.control.guard import GuardConfig
from signalsight.control.junction import ConflictMatrix, Junction
from signalsight.control.nema import NemaMap
from signalsight.control.ntcip import NtcipSignalHead, supervise
from signalsight.control.ntcip_agent import NtcipAgent
from signalsight.control.ntcip_controller import (
    ControllerConfig,
    DualRingController,
    ManualClock,
    PhaseTiming,
)
from signalsight.control.ntcip_loopback import run_loopback
from signalsight.control.ntcip_objects import (
    UNIT_BACKUP_TIME,
    ControlColumn,
    PhaseStatus,
    StatusColumn,
    command_for,
    control_oid,
    mask_phases,
    oid_name,
    phase_mask,
    render_links,
    stage_shown,
    status_oid,
)
from signalsight.control.ntcip_snmp import (
    NtcipError,
    NtcipSettings,
    NtcipTarget,
    parse_target,
    read_community,
)
from signalsight.control.signal import SignalSequencer
from signalsight.control.state import Decision, Interval, SignalState
from signalsight.control.timing import TimingRules
from signalsight.traffic.measurements import Measurements

ROOT = Path(__file__).resolve().parents[2]
RULES = TimingRules(amber_s=3, all_red_s=1, min_green_s=5, max_green_s=12, max_cycle_s=60)


# -- factories ------------------------------------------------------------------------------------
def make_two_stage(amber_s: float = 3, all_red_s: float = 1) -> Junction:
    """North-south (phases 2 / 6), then east-west (4 / 8)."""
    conflicts = ConflictMatrix.from_pairs(4, [(0, 1), (0, 3), (2, 1), (2, 3)])
    return Junction.from_link_stages(
        [0, 1, 0, 1], conflicts, amber_s, all_red_s, link_lanes=["n_0", "e_0", "s_0", "w_0"]
    )


def make_three_stage(amber_s: float = 3, all_red_s: float = 1) -> Junction:
    """Protected lefts north / south (phases 1 / 5), the throughs (2 / 6), east-west (4 / 8)."""
    lanes = ["nl_0", "sl_0", "n_0", "s_0", "e_0", "w_0"]
    pairs = [(0, 3), (1, 2), (0, 4), (0, 5), (1, 4), (1, 5), (2, 4), (2, 5), (3, 4), (3, 5)]
    return Junction.from_link_stages(
        [0, 0, 1, 1, 2, 2],
        ConflictMatrix.from_pairs(6, pairs),
        amber_s,
        all_red_s,
        link_lanes=lanes,
    )


def agent_config(junction: Junction, rules: TimingRules = RULES) -> ControllerConfig:
    return ControllerConfig.from_nema(
        NemaMap.from_junction(junction),
        junction,
        min_green_s=rules.min_green_s,
        max_green_s=rules.max_green_s,
    )


@dataclass
class Loopback:
    """A head and a sequencer (with its guard) in front of a running agent, on one clock."""

    agent: NtcipAgent
    head: NtcipSignalHead
    sequencer: SignalSequencer
    clock: ManualClock
    events: MemoryEventLog

    def run(
        self,
        until_s: float,
        decide: Callable[[float, SignalState], Decision],
        *,
        t0_s: float = 0.0,
        step_s: float = 0.2,
    ) -> list[tuple[float, str, str | None]]:
        """Tick from ``t0_s`` (exclusive) to ``until_s``: step, supervise; (t, commanded, read)."""
        out = []
        seq = self.sequencer
        for k in range(round(t0_s / step_s) + 1, round(until_s / step_s) + 1):
            t = k * step_s
            self.clock.t = t
            seq.step(t, decide(t, seq.state))
            shown = supervise(self.head, seq, t)
            out.append((round(t, 1), self.head.commanded, shown))
        return out


@contextlib.contextmanager
def loopback(
    junction: Junction | None = None,
    *,
    community: str = "private",
    backup_time_s: int = 2,
    timeout_s: float = 0.3,
    lag_s: float = 0.0,
    open_head: bool = True,
    config: ControllerConfig | None = None,
) -> Iterator[Loopback]:
    junction = junction or make_two_stage()
    clock = ManualClock()
    events = MemoryEventLog()
    with NtcipAgent(config or agent_config(junction), clock=clock) as agent:
        settings = NtcipSettings(
            parse_target(agent.target),
            community,
            backup_time_s=backup_time_s,
            timeout_s=timeout_s,
            retries=0,
            lag_s=lag_s,
        )
        head = NtcipSignalHead(settings, junction, log=events, clock=clock)
        fallback = GuardConfig(junction, fallback_greens_s=(6.0,) * junction.n_stages)
        seq = SignalSequencer(head, RULES, fallback, log=events)
        try:
            if open_head:
                seq.start(0.0, head.open(0.0))
            yield Loopback(agent, head, seq, clock, events)
        finally:
            head.close(release=False)


def fixed(greens_s: tuple[float, ...]) -> Callable[[float, SignalState], Decision]:
    def decide(t_s: float, state: SignalState) -> Decision:
        green = state.interval is Interval.GREEN
        return Decision(green and t_s - state.since_s >= greens_s[state.stage] - 1e-9)

    return decide


@dataclass
class StageOrder:
    """A controller that serves stages in a given order (max-pressure's skipping)."""

    order: tuple[int, ...]
    green_s: float
    name: str = "order"

    def decide(self, t_s: float, measurements: Measurements, state: SignalState) -> Decision:
        if state.interval is Interval.GREEN and t_s - state.since_s >= self.green_s - 1e-9:
            at = self.order.index(state.stage) if state.stage in self.order else -1
            return Decision(True, self.order[(at + 1) % len(self.order)])
        return Decision()

    def reset(self) -> None:
        return None


# -- the objects and the bits ---------------------------------------------------------------------
@pytest.mark.parametrize(
    ("oid", "dotted"),
    [
        pytest.param(
            status_oid(StatusColumn.REDS),
            "1.3.6.1.4.1.1206.4.2.1.1.4.1.2.1",
            id="phaseStatusGroupReds.1",
        ),
        pytest.param(
            status_oid(StatusColumn.YELLOWS),
            "1.3.6.1.4.1.1206.4.2.1.1.4.1.3.1",
            id="phaseStatusGroupYellows.1",
        ),
        pytest.param(
            status_oid(StatusColumn.GREENS),
            "1.3.6.1.4.1.1206.4.2.1.1.4.1.4.1",
            id="phaseStatusGroupGreens.1",
        ),
        pytest.param(
            control_oid(ControlColumn.PHASE_OMIT),
            "1.3.6.1.4.1.1206.4.2.1.1.5.1.2.1",
            id="phaseControlGroupPhaseOmit.1",
        ),
        pytest.param(
            control_oid(ControlColumn.PED_OMIT),
            "1.3.6.1.4.1.1206.4.2.1.1.5.1.3.1",
            id="phaseControlGroupPedOmit.1",
        ),
        pytest.param(
            control_oid(ControlColumn.HOLD),
            "1.3.6.1.4.1.1206.4.2.1.1.5.1.4.1",
            id="phaseControlGroupHold.1",
        ),
        pytest.param(
            control_oid(ControlColumn.FORCE_OFF),
            "1.3.6.1.4.1.1206.4.2.1.1.5.1.5.1",
            id="phaseControlGroupForceOff.1",
        ),
        pytest.param(
            control_oid(ControlColumn.VEH_CALL),
            "1.3.6.1.4.1.1206.4.2.1.1.5.1.6.1",
            id="phaseControlGroupVehCall.1",
        ),
        pytest.param(
            control_oid(ControlColumn.PED_CALL),
            "1.3.6.1.4.1.1206.4.2.1.1.5.1.7.1",
            id="phaseControlGroupPedCall.1",
        ),
        pytest.param(UNIT_BACKUP_TIME, "1.3.6.1.4.1.1206.4.2.1.3.3.0", id="unitBackupTime.0"),
    ],
)
def test_the_objects_are_ntcip_1202s(request, oid, dotted):
    assert oid_name(oid) == request.node.callspec.id
    assert ".".join(map(str, oid)) == dotted


@pytest.mark.parametrize(
    ("phases", "mask"),
    [
        pytest.param([], 0, id="none"),
        pytest.param([1], 1, id="phase 1 is bit 0"),
        pytest.param([8], 128, id="phase 8 is bit 7"),
        pytest.param([2, 6], 34, id="2 and 6"),
        pytest.param(range(1, 9), 255, id="all eight"),
        pytest.param([0], ValueError("holds phases 1 … 8, got \\[0\\]"), id="phase 0"),
        pytest.param([9], ValueError("holds phases 1 … 8, got \\[9\\]"), id="phase 9"),
    ],
)
def test_phase_masks(phases, mask):
    if isinstance(mask, Exception):
        with pytest.raises(type(mask), match=str(mask)):
            phase_mask(phases)
        return
    assert phase_mask(phases) == mask
    assert mask_phases(mask) == frozenset(phases)


@pytest.mark.parametrize("mask", [-1, 256, True], ids=["negative", "nine bits", "bool"])
def test_a_bitmask_out_of_range_is_refused(mask):
    with pytest.raises(ValueError, match="bitmask is 0 … 255"):
        mask_phases(mask)


TWO = ((2, 6), (4, 8))
THREE = ((1, 5), (2, 6), (4, 8))


@pytest.mark.parametrize(
    ("stages", "state", "hold", "force_off", "omit", "call"),
    [
        pytest.param(
            TWO, SignalState(0, Interval.GREEN, 0), {2, 6}, set(), set(), {4, 8}, id="green 0"
        ),
        pytest.param(
            TWO, SignalState(0, Interval.AMBER, 8), set(), {2, 6}, {2, 6}, {4, 8}, id="amber 0"
        ),
        pytest.param(
            TWO, SignalState(0, Interval.ALL_RED, 11), set(), {2, 6}, {2, 6}, {4, 8}, id="all-red 0"
        ),
        pytest.param(
            TWO, SignalState(1, Interval.GREEN, 12), {4, 8}, set(), set(), {2, 6}, id="green 1"
        ),
        pytest.param(
            THREE, SignalState(0, Interval.GREEN, 0), {1, 5}, set(), {4, 8}, {2, 6}, id="3: green 0"
        ),
        pytest.param(
            THREE,
            SignalState(0, Interval.AMBER, 8, next_stage=2),
            set(),
            {1, 5},
            {1, 5, 2, 6},
            {4, 8},
            id="3: skip to 2",
        ),
        pytest.param(
            THREE,
            SignalState(2, Interval.ALL_RED, 8),
            set(),
            {4, 8},
            {2, 6, 4, 8},
            {1, 5},
            id="3: wrap to 0",
        ),
    ],
)
def test_command_for_each_state(stages, state, hold, force_off, omit, call):
    cmd = command_for(state, stages)
    assert (cmd.hold, cmd.force_off, cmd.omit, cmd.veh_call) == (hold, force_off, omit, call)


def _permitted() -> Junction:
    """Stage 0: north through G, south's left permitted g; stage 1: east-west."""
    conflicts = ConflictMatrix.from_pairs(3, [(0, 1), (0, 2), (1, 2)], yields=[(1, 0)])
    from signalsight.control.junction import Stage

    stages = (Stage("Ggr", 3, 1), Stage("rrG", 3, 1))
    return Junction(stages, conflicts, ("n_0", "s_0", "e_0"))


@pytest.mark.parametrize(
    ("junction", "status", "links", "stage"),
    [
        pytest.param(
            make_two_stage(), PhaseStatus(greens=frozenset({2, 6})), "GrGr", 0, id="stage 0"
        ),
        pytest.param(
            make_two_stage(), PhaseStatus(greens=frozenset({4, 8})), "rGrG", 1, id="stage 1"
        ),
        pytest.param(
            make_two_stage(), PhaseStatus(yellows=frozenset({2, 6})), "yryr", None, id="yellow"
        ),
        pytest.param(
            make_two_stage(), PhaseStatus(reds=frozenset({2, 4, 6, 8})), "rrrr", None, id="all red"
        ),
        pytest.param(
            make_two_stage(),
            PhaseStatus(greens=frozenset({2}), yellows=frozenset({6})),
            "Gryr",
            None,
            id="rings apart",
        ),
        pytest.param(
            make_two_stage(),
            PhaseStatus(greens=frozenset({2, 6, 4})),
            "GGGr",
            None,
            id="a conflict shows",
        ),
        pytest.param(
            _permitted(), PhaseStatus(greens=frozenset({2, 6})), "Ggr", 0, id="permitted g kept"
        ),
    ],
)
def test_the_status_renders_to_links(junction, status, links, stage):
    nema = NemaMap.from_junction(junction)
    assert render_links(status, nema, junction) == links
    assert stage_shown(status, nema) == stage


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        pytest.param("10.0.0.5:161", NtcipTarget("10.0.0.5", 161), id="address"),
        pytest.param(" cabinet-12.city:1161 ", NtcipTarget("cabinet-12.city", 1161), id="name"),
        pytest.param("10.0.0.5", "expected HOST:PORT", id="no port"),
        pytest.param(":161", "expected HOST:PORT", id="no host"),
        pytest.param("h:0", "expected HOST:PORT", id="port 0"),
        pytest.param("h:70000", "expected HOST:PORT", id="port too big"),
        pytest.param("h:x", "expected HOST:PORT", id="port not a number"),
        pytest.param("::1:161", "expected an IPv4 address or host name", id="IPv6"),
        pytest.param("a b:161", "expected HOST:PORT", id="space"),
    ],
)
def test_parse_target(text, expected):
    if isinstance(expected, str):
        with pytest.raises(ValueError, match=f"--target: {expected}"):
            parse_target(text)
    else:
        assert parse_target(text) == expected


@pytest.mark.parametrize(
    ("content", "mode", "expected"),
    [
        pytest.param("s3cret\n", 0o600, "s3cret", id="one line"),
        pytest.param("\n  s3cret  \n\n", 0o600, "s3cret", id="blank lines around"),
        pytest.param("", 0o600, ValueError("got 0 non-empty lines"), id="empty"),
        pytest.param("a\nb\n", 0o600, ValueError("got 2 non-empty lines"), id="two lines"),
        pytest.param(None, 0o600, ValueError("not found"), id="missing"),
    ],
)
def test_read_community(tmp_path, content, mode, expected):
    path = tmp_path / "community"
    if content is not None:
        path.write_text(content, encoding="utf-8")
        path.chmod(mode)
    if isinstance(expected, Exception):
        with pytest.raises(ValueError, match=str(expected)):
            read_community(path)
    else:
        assert read_community(path) == expected


def test_a_community_file_others_can_read_is_used_with_a_warning(tmp_path, caplog):
    path = tmp_path / "community"
    path.write_text("private\n", encoding="utf-8")
    path.chmod(0o644)
    with caplog.at_level(logging.WARNING, logger="signalsight.control.ntcip"):
        assert read_community(path) == "private"
    assert "chmod 600" in caplog.text


@pytest.mark.parametrize(
    ("change", "message"),
    [
        pytest.param({"backup_time_s": 0}, "backup_time_s: expected whole seconds", id="backup 0"),
        pytest.param(
            {"backup_time_s": 2.5}, "backup_time_s: expected whole seconds", id="backup 2.5"
        ),
        pytest.param(
            {"backup_time_s": 70000}, "backup_time_s: expected whole seconds", id="backup too long"
        ),
        pytest.param({"timeout_s": 0}, "timeout_s: expected", id="timeout 0"),
        pytest.param({"lag_s": -1}, "lag_s: expected", id="lag < 0"),
        pytest.param({"retries": -1}, "retries: expected", id="retries < 0"),
        pytest.param({"community": ""}, "empty", id="no community"),
    ],
)
def test_settings_are_checked(change, message):
    kwargs = {"target": NtcipTarget("h"), "community": "c", **change}
    with pytest.raises(ValueError, match=message):
        NtcipSettings(**kwargs)


def test_the_community_stays_out_of_the_settings_repr():
    assert "s3cret" not in repr(NtcipSettings(NtcipTarget("h"), "s3cret"))


# -- the simulated controller ----------------------------------------------------------------------
def _shows(c: DualRingController, t: float) -> tuple[list[int], list[int], str]:
    s = c.status(t)
    return sorted(s.greens), sorted(s.yellows), c.mode


TIMING = PhaseTiming(min_green_s=5, max_green_s=12, yellow_s=3, red_clear_s=1)
HOLD26 = {"hold": phase_mask([2, 6])}
FORCE26 = {"hold": 0, "force_off": phase_mask([2, 6]), "veh_call": phase_mask([4, 8])}


@pytest.mark.parametrize(
    ("config", "steps"),
    [
        pytest.param(
            ControllerConfig.two_stage(TIMING),
            [
                (0, None, ([2, 6], [], "local")),
                (11.9, None, ([2, 6], [], "local")),
                (12, None, ([], [2, 6], "local")),
                (15, None, ([], [], "local")),
                (16, None, ([4, 8], [], "local")),
                (28, None, ([], [4, 8], "local")),
            ],
            id="own timing: max recall",
        ),
        pytest.param(
            ControllerConfig.two_stage(TIMING),
            [(1, HOLD26, ([2, 6], [], "central")), (40, None, ([2, 6], [], "central"))],
            id="hold keeps a green past its max",
        ),
        pytest.param(
            ControllerConfig.two_stage(TIMING),
            [
                (1, HOLD26, ([2, 6], [], "central")),
                (2, FORCE26, ([2, 6], [], "central")),
                (4.9, None, ([2, 6], [], "central")),
                (5, None, ([], [2, 6], "central")),
                (8, None, ([], [], "central")),
                (9, None, ([4, 8], [], "central")),
            ],
            id="force-off waits for the min green",
        ),
        pytest.param(
            ControllerConfig(
                ((1, 2, 4), (5, 6, 8)),
                (frozenset({1, 2, 5, 6}), frozenset({4, 8})),
                dict.fromkeys((1, 2, 4, 5, 6, 8), TIMING),
            ),
            [
                (
                    6,
                    {
                        "force_off": phase_mask([1, 5]),
                        "omit": phase_mask([1, 5, 2, 6]),
                        "veh_call": phase_mask([4, 8]),
                    },
                    ([], [1, 5], "central"),
                ),
                (9.9, None, ([], [], "central")),
                (10, None, ([4, 8], [], "central")),
            ],
            id="omit skips a stage across the barrier",
        ),
        pytest.param(
            ControllerConfig.two_stage(PhaseTiming(5, 12, 3, 1, recall=False)),
            [
                (30, None, ([2, 6], [], "local")),
                (30.5, {"veh_call": phase_mask([4])}, ([], [2, 6], "central")),
                (34.4, None, ([], [], "central")),
                (34.5, None, ([4], [], "central")),  # ring 2 has no call across the barrier
            ],
            id="without recall a green rests until a call across the barrier",
        ),
        pytest.param(
            ControllerConfig.two_stage(TIMING),
            [
                (1, {**HOLD26}, ([2, 6], [], "central")),
                (1, "backup 2", ([2, 6], [], "central")),
                (2.9, None, ([2, 6], [], "central")),
                (3, None, ([2, 6], [], "backup")),
                (12, None, ([], [2, 6], "backup")),
                (16, None, ([4, 8], [], "backup")),
                (20, {"hold": phase_mask([4, 8])}, ([4, 8], [], "central")),
                (21.9, None, ([4, 8], [], "central")),
                (22, None, ([4, 8], [], "backup")),  # no SET since 20
            ],
            id="the backup timer runs out; a SET takes it back",
        ),
        pytest.param(
            ControllerConfig.two_stage(TIMING),
            [
                (1, HOLD26, ([2, 6], [], "central")),
                (
                    2,
                    dict.fromkeys(("hold", "force_off", "omit", "veh_call"), 0),
                    ([2, 6], [], "local"),
                ),
                (12, None, ([], [2, 6], "local")),
            ],
            id="a SET clearing every bit releases it",
        ),
    ],
)
def test_the_controller_honours_its_commands(config, steps):
    c = DualRingController(config)
    for t, action, expected in steps:
        if isinstance(action, dict):
            c.command(t, **action)
        elif isinstance(action, str):
            c.set_backup_time(t, int(action.split()[1]))
        assert _shows(c, t) == expected, (t, action)


def test_the_backup_timer_clears_the_commands():
    c = DualRingController(ControllerConfig.two_stage(TIMING))
    c.set_backup_time(0.0, 2)
    c.command(1.0, hold=phase_mask([2, 6]), veh_call=phase_mask([4, 8]), omit=phase_mask([4]))
    c.advance(2.9)
    assert c.controls["hold"] == 34 and c.mode == "central" and c.reverted_s == []
    c.advance(3.0)
    assert c.controls == dict.fromkeys(c.controls, 0) and c.reverted_s == [3.0]
    assert c.last_set_s == 1.0


# -- the SNMP side ---------------------------------------------------------------------------------
V1, V2C = api.SNMP_VERSION_1, api.SNMP_VERSION_2C
GREENS, HOLD = status_oid(StatusColumn.GREENS), control_oid(ControlColumn.HOLD)


def _request(version: int, community: str, kind: str, binds: list) -> bytes:
    p = api.PROTOCOL_MODULES[version]
    pdu = {"get": p.GetRequestPDU, "next": p.GetNextRequestPDU, "set": p.SetRequestPDU}[kind]()
    p.apiPDU.set_defaults(pdu)
    p.apiPDU.set_varbinds(
        pdu, [(p.ObjectIdentifier(o), v if v is not None else p.Null("")) for o, v in binds]
    )
    msg = p.Message()
    p.apiMessage.set_defaults(msg)
    p.apiMessage.set_community(msg, community)
    p.apiMessage.set_pdu(msg, pdu)
    return bytes(encoder.encode(msg))


def _answer(version: int, data: bytes | None) -> tuple[int, int, list] | None:
    if data is None:
        return None
    p = api.PROTOCOL_MODULES[version]
    msg, _ = decoder.decode(data, asn1Spec=p.Message())
    pdu = p.apiMessage.get_pdu(msg)
    binds = [(tuple(o), v) for o, v in p.apiPDU.get_varbinds(pdu)]
    return int(p.apiPDU.get_error_status(pdu)), int(p.apiPDU.get_error_index(pdu)), binds


P2 = api.PROTOCOL_MODULES[V2C]


@pytest.mark.parametrize(
    ("version", "community", "kind", "binds", "refuse", "status", "value"),
    [
        pytest.param(V2C, "public", "get", [(GREENS, None)], None, 0, 34, id="get greens"),
        pytest.param(V1, "public", "get", [(GREENS, None)], None, 0, 34, id="v1 get greens"),
        pytest.param(
            V2C,
            "public",
            "get",
            [((1, 3, 6, 1, 9), None)],
            None,
            0,
            "NoSuchObject",
            id="get unknown",
        ),
        pytest.param(
            V1,
            "public",
            "get",
            [((1, 3, 6, 1, 9), None)],
            None,
            2,
            None,
            id="v1 get unknown: noSuchName",
        ),
        pytest.param(
            V2C,
            "public",
            "next",
            [((1, 3, 6, 1, 4, 1, 1206), None)],
            None,
            0,
            8,
            id="get-next: maxPhases",
        ),
        pytest.param(V2C, "private", "set", [(HOLD, P2.Integer(34))], None, 0, 34, id="set hold"),
        pytest.param(
            V2C,
            "private",
            "set",
            [(UNIT_BACKUP_TIME, P2.Integer(5))],
            None,
            0,
            5,
            id="set backup time",
        ),
        pytest.param(
            V2C,
            "public",
            "set",
            [(HOLD, P2.Integer(34))],
            None,
            6,
            None,
            id="read community: noAccess",
        ),
        pytest.param(
            V1, "public", "set", [(HOLD, P2.Integer(34))], None, 2, None, id="v1 read community"
        ),
        pytest.param(
            V2C, "private", "set", [(HOLD, P2.Integer(300))], None, 10, None, id="wrongValue"
        ),
        pytest.param(
            V2C,
            "private",
            "set",
            [(UNIT_BACKUP_TIME, P2.Integer(70000))],
            None,
            10,
            None,
            id="backup too long",
        ),
        pytest.param(
            V2C, "private", "set", [(HOLD, P2.OctetString("x"))], None, 7, None, id="wrongType"
        ),
        pytest.param(
            V2C,
            "private",
            "set",
            [(GREENS, P2.Integer(1))],
            None,
            17,
            None,
            id="read-only: notWritable",
        ),
        pytest.param(
            V2C,
            "private",
            "set",
            [((1, 3, 6, 1, 9), P2.Integer(1))],
            None,
            11,
            None,
            id="unknown: noCreation",
        ),
        pytest.param(
            V2C, "private", "set", [(HOLD, P2.Integer(34))], "genErr", 5, None, id="refused: genErr"
        ),
        pytest.param(
            V2C,
            "private",
            "set",
            [(HOLD, P2.Integer(34))],
            "drop",
            None,
            None,
            id="refused: no answer",
        ),
        pytest.param(
            V2C,
            "guess",
            "get",
            [(GREENS, None)],
            None,
            None,
            None,
            id="unknown community: no answer",
        ),
    ],
)
def test_the_agent_answers(version, community, kind, binds, refuse, status, value):
    agent = NtcipAgent(clock=ManualClock())
    agent.refuse_sets = refuse
    got = _answer(version, agent.handle(_request(version, community, kind, binds)))
    if status is None:
        assert got is None
        return
    assert got is not None
    assert got[0] == status
    if status:
        assert got[1] == 1
        assert agent.controller.controls["hold"] == 0  # nothing applied
    elif isinstance(value, str):
        assert type(got[2][0][1]).__name__ == value
    else:
        assert int(got[2][0][1]) == value


def test_a_set_is_applied_whole_or_not_at_all():
    agent = NtcipAgent(clock=ManualClock())
    data = _request(V2C, "private", "set", [(HOLD, P2.Integer(34)), (GREENS, P2.Integer(1))])
    assert _answer(V2C, agent.handle(data))[:2] == (17, 2)
    assert agent.controller.controls["hold"] == 0


# -- (a) the commanded timing is what the agent displays -------------------------------------------
NO_ALL_RED = TimingRules(amber_s=3, all_red_s=0, min_green_s=5, max_green_s=12, max_cycle_s=60)
# a stage skipped for the whole run: its service bound (the max cycle) must lie beyond it
LONG_CYCLE = TimingRules(amber_s=3, all_red_s=1, min_green_s=5, max_green_s=12, max_cycle_s=120)


@pytest.mark.parametrize(
    ("junction", "rules", "controller", "step_s"),
    [
        pytest.param(make_two_stage(), RULES, None, 0.2, id="two stages, fixed 8 / 6 s"),
        pytest.param(make_two_stage(), RULES, None, 0.1, id="two stages, 0.1 s ticks"),
        pytest.param(make_two_stage(4, 0), NO_ALL_RED, None, 0.2, id="no all-red"),
        pytest.param(make_three_stage(), RULES, None, 0.2, id="three stages, fixed"),
        pytest.param(
            make_three_stage(), LONG_CYCLE, StageOrder((0, 2), 6.0), 0.2, id="skipping stage 1"
        ),
        pytest.param(
            make_three_stage(), RULES, StageOrder((2, 1, 0), 5.0), 0.2, id="backwards in the ring"
        ),
    ],
)
def test_the_commanded_timing_is_what_the_agent_displays(junction, rules, controller, step_s):
    greens = (8.0, 6.0, 7.0)[: junction.n_stages]
    order = controller.order if controller is not None else tuple(range(junction.n_stages))
    run = run_loopback(
        junction=junction,
        rules=rules,
        controller=controller,
        greens_s=greens,
        talk_s=90.0,
        after_s=0.0,
        step_s=step_s,
    )
    talking = [row for row in run.ticks if row.commanded]
    off = [row for row in talking if row.shown != row.commanded]
    assert talking and not off, off[:3]
    assert run.violations == 0
    assert not [e for e in run.events if e["kind"] in ("fault", "refusal")]
    # each stage's green, as the agent timed it, is the one commanded
    nema = NemaMap.from_junction(junction)
    for k, phases in enumerate(nema.stage_phases):
        want = controller.green_s if controller is not None else greens[k]
        lengths = {g for _, g, _ in run.greens_s(phases[0])}
        assert lengths == ({want} if k in order else set()), (k, lengths)
    # and the agent served the stages in the controller's order
    served = [stage_of(row.shown, junction) for row in run.changes()]
    served = [k for i, k in enumerate(served) if k is not None and k not in served[i - 1 : i]]
    assert len(served) >= 2 * len(order)
    for a, b in itertools.pairwise(served[1:]):
        assert b == order[(order.index(a) + 1) % len(order)], served


def stage_of(links: str, junction: Junction) -> int | None:
    return next((k for k, s in enumerate(junction.stages) if s.green == links), None)


def test_the_docs_show_the_loopback_run():
    """docs/ntcip.md's timeline is this run's (``--demo`` prints it)."""
    run = run_loopback()
    assert all(row.shown == row.commanded for row in run.ticks if row.commanded)
    text = (ROOT / "docs" / "ntcip.md").read_text(encoding="utf-8")
    assert run.table() in text


# -- (b) a signalsight that stops talking ----------------------------------------------------------
@pytest.mark.parametrize(
    "talk_s",
    [
        pytest.param(5.0, id="in a held green"),
        pytest.param(8.2, id="just after the force-off"),
        pytest.param(10.0, id="in the yellow"),
        pytest.param(11.4, id="in the all-red"),
        pytest.param(30.0, id="after a cycle"),
    ],
)
def test_the_agent_goes_back_to_its_own_timing_within_the_backup_time(talk_s):
    run = run_loopback(talk_s=talk_s, after_s=45.0, backup_time_s=2)
    assert run.last_set_s is not None and run.reverted_s is not None
    refresh_s = run.backup_time_s / 4
    assert run.stopped_s - refresh_s - 0.2 - 1e-9 <= run.last_set_s <= run.stopped_s
    assert run.reverted_s == pytest.approx(run.last_set_s + run.backup_time_s, abs=1e-9)
    assert run.reverted_s <= run.stopped_s + run.backup_time_s
    modes = [(row.t_s, row.mode) for row in run.ticks if not row.commanded]
    assert all(m == "central" for t, m in modes if t < run.reverted_s - 1e-9)
    assert all(m == "backup" for t, m in modes if t >= run.reverted_s - 1e-9)
    # on its own timing: every green that starts after the revert is its own maximum green
    own = [g for p in (2, 4) for start, g, _ in run.greens_s(p) if start > run.reverted_s]
    assert own and set(own) == {run.own_green_s}


DRIVER = """
import sys, time
from signalsight.control.controllers import FixedTimeController
from signalsight.control.guard import GuardConfig
from signalsight.control.junction import ConflictMatrix, Junction
from signalsight.control.ntcip import NtcipSignalHead, supervise
from signalsight.control.ntcip_snmp import NtcipSettings, parse_target
from signalsight.control.signal import SignalSequencer
from signalsight.control.timing import TimingRules
from signalsight.traffic.measurements import Measurements

rules = TimingRules(amber_s=1, all_red_s=0.5, min_green_s=2, max_green_s=4, max_cycle_s=30)
m = ConflictMatrix.from_pairs(4, [(0, 1), (0, 3), (2, 1), (2, 3)])
lanes = ["n_0", "e_0", "s_0", "w_0"]
junction = Junction.from_link_stages([0, 1, 0, 1], m, 1, 0.5, link_lanes=lanes)
settings = NtcipSettings(parse_target(sys.argv[1]), "private", backup_time_s=2, timeout_s=1.0,
                         retries=2, lag_s=1.0)
head = NtcipSignalHead(settings, junction)
seq = SignalSequencer(head, rules, GuardConfig(junction))
ctl = FixedTimeController([3.0, 3.0], tick_s=0.1)
seq.start(0.0, head.open(0.0))
t0 = time.monotonic()
print("talking", flush=True)
k = 0
while True:
    k += 1
    t = k * 0.1
    time.sleep(max(0.0, t0 + t - time.monotonic()))
    seq.step(t, ctl.decide(t, Measurements(t, t), seq.state))
    supervise(head, seq, t)
"""


def _wait_for(what: Callable[[], object], timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not what():
        if time.monotonic() > deadline:
            raise AssertionError(f"waited {timeout_s} s in vain")
        time.sleep(0.05)


@pytest.mark.slow
def test_a_killed_signalsight_leaves_the_agent_on_its_own_timing():
    timing = PhaseTiming(min_green_s=2, max_green_s=4, yellow_s=1, red_clear_s=0.5)
    with NtcipAgent(ControllerConfig.two_stage(timing)) as agent:
        proc = subprocess.Popen(
            [sys.executable, "-c", DRIVER, agent.target],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            line = proc.stdout.readline() if proc.stdout else ""
            assert line.strip() == "talking", proc.stderr.read() if proc.stderr else ""
            _wait_for(lambda: agent.controller.mode == "central" and agent.requests["set"] >= 10)
            proc.kill()
            proc.wait(timeout=30)
            with agent.lock:
                killed_s = agent.now_s()
            _wait_for(lambda: agent.controller.reverted_s)
            with agent.lock:
                c = agent.controller
                last_set_s, reverted_s = c.last_set_s, c.reverted_s[0]
            assert last_set_s is not None
            assert reverted_s == pytest.approx(last_set_s + 2, abs=0.1 + 1e-9)
            # within the backup time of the kill (a SET in flight may land a little after it)
            assert reverted_s <= killed_s + 2 + 2.0

            # and on its own timing: a green of its own maximum after the revert
            def own_green() -> bool:
                with agent.lock:
                    agent.controller.advance(agent.now_s())
                    rows = [r for r in agent.controller.timeline if r.t_s >= reverted_s]
                starts = [r for r in rows if r.greens]
                ends = [r for r in rows if not r.greens and r.yellows]
                return len(starts) >= 2 and len(ends) >= 2

            _wait_for(own_green)
        finally:
            proc.kill()
            proc.wait(timeout=30)
            for stream in (proc.stdout, proc.stderr):
                if stream is not None:
                    stream.close()


# -- (c) a refused SET: a fault, the fallback ------------------------------------------------------
@pytest.mark.parametrize(
    ("refuse", "message"),
    [
        pytest.param(
            "noAccess", "refused: noAccess at phaseControlGroupPhaseOmit.1", id="noAccess"
        ),
        pytest.param("genErr", "refused: genErr", id="genErr"),
        pytest.param(
            "resourceUnavailable", "refused: resourceUnavailable", id="resourceUnavailable"
        ),
        pytest.param(
            "drop",
            "No SNMP response received before timeout",
            id="no answer",
            marks=pytest.mark.slow,
        ),
    ],
)
def test_a_refused_set_is_a_fault_and_the_fallback(refuse, message):
    with loopback() as lb:
        decide = fixed((8.0, 6.0))
        before = lb.run(10.0, decide)
        assert all(shown == cmd for _, cmd, shown in before)
        guard = lb.sequencer.guard
        assert not guard.in_fallback
        lb.agent.refuse_sets = refuse
        lb.run(20.0, decide, t0_s=10.0)
        failed = [e for e in lb.events.of_kind("ntcip") if e["action"] == "set_failed"]
        assert failed and message in failed[0]["error"]
        faults = lb.events.of_kind("fault")
        assert (
            faults
            and faults[0]["reason"].startswith("ntcip: SET ")
            and message in faults[0]["reason"]
        )
        modes = lb.events.of_kind("mode")
        assert modes and modes[0]["mode"] == "guard_fallback" and modes[0]["t_s"] <= 12.0
        assert guard.in_fallback and guard.faults
        # the controller stops refusing: the head talks again, the two come back in step and
        # the guard hands control back after a cycle of its fallback
        lb.agent.refuse_sets = None
        after = lb.run(90.0, decide, t0_s=20.0)
        assert all(shown == cmd for _, cmd, shown in after[-100:])
        last_fault = max(e["t_s"] for e in lb.events.of_kind("fault"))
        normal = [e for e in lb.events.of_kind("mode") if e["mode"] == "guard_normal"]
        assert normal and normal[-1]["t_s"] > last_fault
        assert not guard.in_fallback


@pytest.mark.parametrize(
    ("community", "message"),
    [
        pytest.param(
            "public",
            "SET unitBackupTime.0=2 at 127.0.0.1:\\d+ refused: noAccess",
            id="read-only community",
        ),
        pytest.param(
            "guess",
            "SET unitBackupTime.0=2 at 127.0.0.1:\\d+: No SNMP response",
            id="unknown community",
        ),
    ],
)
def test_a_head_that_may_not_set_does_not_open(community, message):
    with (
        loopback(community=community, open_head=False) as lb,
        pytest.raises(NtcipError, match=message),
    ):
        lb.head.open(0.0)
    assert not lb.head.is_open
    assert lb.agent.controller.mode == "local"


def test_a_controller_that_shows_no_stage_does_not_open():
    with loopback(open_head=False) as lb:
        lb.clock.t = 13.0  # the agent's own timing: stage 0 in its yellow
        with pytest.raises(NtcipError, match="showed no stage's green within 0 s"):
            lb.head.open(13.0, wait_s=0.0)


def test_a_closed_head_releases_the_controller():
    with loopback() as lb:
        lb.run(3.0, fixed((8.0, 6.0)))
        lb.head.close(release=True)
        c = lb.agent.controller
        assert c.mode == "local" and not any(c.controls.values())
        assert [e["action"] for e in lb.events.of_kind("ntcip")][-2:] == ["release", "close"]


def test_a_head_not_open_says_so():
    with loopback(open_head=False) as lb, pytest.raises(NtcipError, match="not open"):
        lb.head.read(0.0)


def test_a_cabinet_that_keeps_its_green_longer_is_a_fault():
    """A cabinet whose own minimum green (8 s) is longer than signalsight's greens: its green
    outlasts each force-off. Each time the read-back is a mismatch and a fault, and the guard,
    having seen the green go on, keeps its amber until the cabinet's yellow has had its full
    time; the guard stays in its fallback while the fault recurs."""
    slow = PhaseTiming(min_green_s=8, max_green_s=12, yellow_s=3, red_clear_s=1)
    fast = PhaseTiming(min_green_s=5, max_green_s=12, yellow_s=3, red_clear_s=1)
    timing = {2: slow, 6: slow, 4: fast, 8: fast}
    config = ControllerConfig(((2, 4), (6, 8)), (frozenset({2, 6}), frozenset({4, 8})), timing)
    with loopback(config=config) as lb:
        rows = lb.run(60.0, fixed((5.0, 6.0)))
        mismatches = [e for e in lb.events.of_kind("ntcip") if e["action"] == "mismatch"]
        assert mismatches and (mismatches[0]["t_s"], mismatches[0]["shown"]) == (5.2, "GrGr")
        faults = [e["reason"] for e in lb.events.of_kind("fault")]
        assert any("shows other lights than the guard commanded" in r for r in faults)
        by_t = {t: (cmd, shown) for t, cmd, shown in rows}
        assert by_t[7.8] == ("yryr", "GrGr")  # the cabinet's green goes on
        assert by_t[8.0] == ("yryr", "yryr") and by_t[10.8] == ("yryr", "yryr")
        assert by_t[11.0] == ("rrrr", "rrrr")  # a full yellow from when the cabinet showed it
        off = [(cmd, shown) for _, cmd, shown in rows if cmd != shown]
        assert off and all((c, s) == ("yryr", "GrGr") for c, s in off)
        assert lb.sequencer.guard.in_fallback


@pytest.mark.slow
def test_a_cabinet_on_its_own_timing_is_taken_over():
    """Someone switches the cabinet to its own timing (7 s greens; it ignores the commands): its
    green ends while the guard holds it. The mismatch in a green is a fault, and the guard takes
    the lights over from what the cabinet shows (yellow, red, then its fallback); when the
    cabinet obeys again, the two come back in step and the guard hands control back."""
    short = TimingRules(amber_s=3, all_red_s=1, min_green_s=5, max_green_s=7, max_cycle_s=60)
    with loopback(config=agent_config(make_two_stage(), short)) as lb:
        decide = fixed((10.0, 10.0))
        assert all(cmd == shown for _, cmd, shown in lb.run(25.0, decide))
        lb.agent.controller.override = True  # in stage 1's amber; its own green 2 / 6 from 28 s
        rows = lb.run(60.0, decide, t0_s=25.0)
        by_t = {t: (cmd, shown) for t, cmd, shown in rows}
        assert by_t[34.8] == ("GrGr", "GrGr") and by_t[35.0] == ("yryr", "yryr")  # taken over
        faults = [e for e in lb.events.of_kind("fault") if "shows other lights" in e["reason"]]
        assert faults and faults[0]["t_s"] == pytest.approx(35.0)
        assert by_t[38.0] == ("rrrr", "rrrr") and by_t[39.0] == ("rGrG", "rGrG")
        lb.agent.controller.override = False
        rows = lb.run(150.0, decide, t0_s=60.0)
        assert all(cmd == shown for _, cmd, shown in rows[-100:])
        normal = [e for e in lb.events.of_kind("mode") if e["mode"] == "guard_normal"]
        assert normal and normal[-1]["t_s"] > max(e["t_s"] for e in lb.events.of_kind("fault"))


def test_a_controller_held_by_a_lost_head_is_released_from_a_new_session():
    # what the API does when the control process that held the head is gone (issue 28)
    from signalsight.control.ntcip import release_controller

    with loopback() as lb:
        lb.run(3.0, fixed((8.0, 6.0)))
        c = lb.agent.controller
        assert c.mode != "local" and any(c.controls.values())  # held by the head
        release_controller(lb.head.settings)  # the head itself is never told
        assert c.mode == "local" and not any(c.controls.values())
