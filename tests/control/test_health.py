import math
from dataclasses import dataclass, field

import pytest

from signalsight.control.eventlog import MemoryEventLog
from signalsight.control.health import (
    CheckedMeasurements,
    FrameStatus,
    HealthConfig,
    HealthMonitor,
    LaneFault,
    check_count,
)
from signalsight.traffic.measurements import Measurements, Sensor

LANES = ("a", "b", "c")


@dataclass
class RawReading:
    """What a sensor may hand over before any validation."""

    t_s: float
    counts: dict = field(default_factory=dict)


class ScriptedSensor:
    """Returns ``script(k, t)`` at its k-th read; counts pending across skipped reads add up."""

    def __init__(self, script, lanes=LANES, frames=None, clock=None):
        self.script = script
        self.lanes = lanes
        self.k = 0
        self.frames = frames
        self.clock = clock or (lambda t: t)
        if frames is not None:
            self.frame_status = lambda t: frames(t)

    def read(self, t_s):
        counts = self.script(self.k, t_s)
        self.k += 1
        if isinstance(counts, Exception):
            raise counts
        return RawReading(self.clock(t_s), counts)

    def reset(self):
        self.k = 0


def run(monitor, n, dt=1.0, t0=0.0):
    return [monitor.read(t0 + k * dt) for k in range(n)]


def steady(k, t):
    return {"a": 1 if k % 4 == 0 else 0, "b": 1 if k % 5 == 0 else 0, "c": 1 if k % 6 == 0 else 0}


def test_monitor_is_a_sensor_and_passes_healthy_data():
    events = MemoryEventLog()
    mon = HealthMonitor(ScriptedSensor(steady), log=events)
    assert isinstance(mon, Sensor)
    out = run(mon, 200)
    assert all(isinstance(m, CheckedMeasurements) and not m.excluded for m in out)
    assert sum(m.total for m in out) == sum(sum(steady(k, 0).values()) for k in range(200))
    assert mon.healthy_lanes == set(LANES)
    assert events.events == []
    assert out[0].since_s == out[0].t_s == 0.0 and out[5].since_s == 4.0


@pytest.mark.parametrize(
    ("value", "expected", "match"),
    [
        pytest.param(3, 3, None, id="int"),
        pytest.param(0, 0, None, id="zero"),
        pytest.param(2.0, 2, None, id="integral-float"),
        pytest.param(2.5, None, "integer count", id="fraction"),
        pytest.param(math.nan, None, "integer count", id="nan"),
        pytest.param(math.inf, None, "integer count", id="inf"),
        pytest.param(-1, None, ">= 0", id="negative"),
        pytest.param("3", None, "integer count", id="string"),
        pytest.param(None, None, "integer count", id="none"),
        pytest.param(True, None, "integer count", id="bool"),
        pytest.param(11, None, "above saturation", id="huge"),
        pytest.param(10, 10, None, id="at-the-ceiling"),
    ],
)
def test_check_count(value, expected, match):
    count, why = check_count(value, 10.0)
    assert count == expected
    if match is None:
        assert why is None
    else:
        assert match in why


def test_a_bad_count_excludes_the_lane_until_it_recovers():
    def script(k, t):
        c = steady(k, t)
        if k == 10:
            c["a"] = "lots"
        return c

    events = MemoryEventLog()
    mon = HealthMonitor(ScriptedSensor(script), config=HealthConfig(recover_s=5.0), log=events)
    out = run(mon, 30)
    assert "a" in out[10].excluded and "a" not in out[10].counts
    assert all("a" in m.excluded for m in out[10:16])  # 5 s of recovery
    assert "a" not in out[16].excluded
    faults = events.of_kind("fault")
    assert faults[0]["lane"] == "a" and faults[0]["problem"] == "bad_count"
    assert [e["healthy"] for e in events.of_kind("sensor")] == [False, True]


def test_a_failing_read_marks_every_lane_missing():
    mon = HealthMonitor(
        ScriptedSensor(lambda k, t: OSError("camera gone") if k == 3 else steady(k, t)),
        config=HealthConfig(recover_s=0.0),
    )
    out = run(mon, 6)
    assert out[3].excluded == set(LANES) and out[3].counts == {}
    assert out[4].excluded == frozenset()


def test_stuck_sensor_repeating_a_count_is_flagged():
    def script(k, t):
        c = steady(k, t)
        c["b"] = 1  # one vehicle at every 0.2 s read: 5 veh/s, a stuck counter
        return c

    mon = HealthMonitor(ScriptedSensor(script))
    out = run(mon, 60, dt=0.2)
    flagged = next(k for k, m in enumerate(out) if "b" in m.excluded)
    assert 0.2 * flagged <= HealthConfig().stuck_s  # the rate check may see it first
    assert all("b" in m.excluded for m in out[flagged:])
    assert LaneFault.STUCK in mon.lane_status["b"].faults
    assert mon.lane_status["a"].healthy


def test_chattering_sensor_is_flagged_erratic():
    # 2 counts every 2 s on lane c: 3600 veh/h, twice saturation flow, never the same read twice
    mon = HealthMonitor(ScriptedSensor(lambda k, t: {**steady(k, t), "c": 2 if k % 2 else 0}))
    run(mon, 40)
    status = mon.lane_status["c"]
    assert LaneFault.ERRATIC in status.faults and LaneFault.STUCK not in status.faults
    assert mon.lane_status["a"].healthy and mon.lane_status["b"].healthy


def test_dead_lane_is_flagged_only_while_others_flow():
    cfg = HealthConfig(no_activity_s=60.0, others_min_veh=10)
    mon = HealthMonitor(ScriptedSensor(lambda k, t: {**steady(k, t), "a": 0}), config=cfg)
    out = run(mon, 100)
    assert "a" not in out[59].excluded and "a" in out[61].excluded
    assert LaneFault.NO_ACTIVITY in mon.lane_status["a"].faults
    quiet = HealthMonitor(ScriptedSensor(lambda k, t: {}), config=cfg)
    run(quiet, 200)  # nothing anywhere: an empty junction, not a dead sensor
    assert quiet.healthy_lanes == set(LANES)


def test_stale_and_frozen_frames():
    def frames(t):
        return {
            "a": FrameStatus(last_frame_s=min(t, 5.0), last_change_s=min(t, 5.0)),  # dies at 5 s
            "b": FrameStatus(last_frame_s=t, last_change_s=min(t, 3.0)),  # frozen picture
            "c": FrameStatus(last_frame_s=t, last_change_s=t),
        }

    cfg = HealthConfig(stale_s=2.0, frozen_s=10.0)
    mon = HealthMonitor(ScriptedSensor(steady, frames=frames), config=cfg)
    out = run(mon, 20)
    assert "a" not in out[7].excluded and "a" in out[8].excluded
    assert LaneFault.STALE in mon.lane_status["a"].faults
    assert "b" not in out[13].excluded and "b" in out[14].excluded
    assert LaneFault.FROZEN in mon.lane_status["b"].faults
    assert mon.lane_status["c"].healthy


def test_a_camera_without_any_frame_goes_stale():
    mon = HealthMonitor(ScriptedSensor(steady, frames=lambda t: {}), config=HealthConfig())
    out = run(mon, 5)
    assert out[1].excluded == frozenset() and out[3].excluded == set(LANES)


def test_read_times_that_do_not_advance_give_empty_intervals_and_keep_counts_pending():
    reads = []

    class Pending:
        lanes = ("a",)

        def __init__(self):
            self.pending = 0

        def read(self, t):
            reads.append(t)
            m = Measurements(t, t, {"a": self.pending})
            self.pending = 0
            return m

        def reset(self):
            pass

    inner = Pending()
    events = MemoryEventLog()
    mon = HealthMonitor(inner, config=HealthConfig(burst_veh=5), log=events)
    got = []
    for t in (0.0, 1.0, 2.0, 2.0, 1.5, 3.0):
        inner.pending += 1
        m = mon.read(t)
        assert m.t_s >= m.since_s
        got.append((m.since_s, m.t_s, m.total))
    assert got == [(0, 0, 1), (0, 1, 1), (1, 2, 1), (2, 2, 0), (2, 2, 0), (2, 3, 3)]
    assert reads == [0.0, 1.0, 2.0, 3.0]
    assert "went back" in events.of_kind("fault")[0]["detail"]


def test_a_long_gap_excludes_that_interval_only():
    mon = HealthMonitor(ScriptedSensor(steady), config=HealthConfig(max_interval_s=5.0))
    a = mon.read(0.0)
    b = mon.read(1.0)
    c = mon.read(100.0)
    d = mon.read(101.0)
    assert not a.excluded and not b.excluded
    assert c.excluded == set(LANES) and not d.excluded


def test_sensor_clock_steps_are_logged_and_ignored():
    offsets = {10: 3600.0, 20: -3600.0}

    def clock(t):
        return t + sum(v for k, v in offsets.items() if t >= k)

    events = MemoryEventLog()
    mon = HealthMonitor(ScriptedSensor(steady, clock=clock), log=events)
    out = run(mon, 30)
    assert [(m.since_s, m.t_s) for m in out[1:]] == [(k - 1.0, float(k)) for k in range(1, 30)]
    details = [e["detail"] for e in events.of_kind("fault")]
    assert any("stepped by +3600.0" in d for d in details)
    assert any("went back" in d for d in details)
    assert mon.healthy_lanes == set(LANES)


def test_monitor_validates():
    with pytest.raises(ValueError, match="lanes to check"):
        HealthMonitor(object())
    with pytest.raises(ValueError, match="stale_s"):
        HealthConfig(stale_s=0.0)
    with pytest.raises(ValueError, match="finite read time"):
        HealthMonitor(ScriptedSensor(steady)).read(math.nan)
