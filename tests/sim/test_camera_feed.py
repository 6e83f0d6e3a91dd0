"""The simulated cameras as a pixel feed: when frames are taken (steady and jittered rates), and
that the sink only ever gets :class:`CameraFrames` — a time, an index, names and pixels."""

import dataclasses
import itertools

import numpy as np
import pytest

from signalsight.sim.camera_feed import SumoCameraFeed
from signalsight.sim.cameras import build_camera_rig
from signalsight.sim.network import JUNCTION_ID, build_two_ring_network
from signalsight.vision.camera import CameraIntrinsics
from signalsight.vision.sensor import CameraFrames

SUMO_YELLOW = (255, 255, 0, 255)  # libsumo's colour of a vehicle that has none


@pytest.fixture(scope="module")
def network(tmp_path_factory):
    return build_two_ring_network(tmp_path_factory.mktemp("net"))


@pytest.fixture(scope="module")
def rig(network):
    names = {a.lane_id: a.name for a in network.approaches}
    return build_camera_rig(
        network.net_file, JUNCTION_ID, lane_names=names, intrinsics=CameraIntrinsics(160, 90)
    )


class Vehicles:
    """libsumo's ``vehicle`` domain for cars placed by hand: ``{id: (x_m, y_m, heading_deg)}``."""

    def __init__(self, cars=None):
        self.cars = dict(cars or {})

    def getIDList(self):
        return tuple(self.cars)

    def getPosition(self, vid):
        return self.cars[vid][:2]

    def getAngle(self, vid):
        return self.cars[vid][2]

    def getColor(self, vid):
        return SUMO_YELLOW

    def getVehicleClass(self, vid):
        return "passenger"

    def getTypeID(self, vid):
        return "car"

    def getLength(self, vid):
        return 4.6

    def getWidth(self, vid):
        return 1.8

    def getHeight(self, vid):
        return 1.5


class Sumo:
    def __init__(self, cars=None):
        self.vehicle = Vehicles(cars)


def drive(feed, steps_s, sumo=None):
    sumo = sumo or Sumo()
    for t in steps_s:
        feed(t, sumo)


def collect(rig, **kwargs):
    got = []
    return SumoCameraFeed(rig, got.append, **kwargs), got


def steps(dt, until_s, start_s=0.0):
    """Simulation step times ``start + dt, start + 2 dt, …, until`` (as the run loop calls)."""
    n = round((until_s - start_s) / dt)
    return [round(start_s + k * dt, 9) for k in range(1, n + 1)]


def test_steady_rate_takes_frame_k_at_the_first_step_after_k_minus_1_over_fps(rig):
    one = rig.select(["north"])
    feed, got = collect(one, fps=5.0)
    drive(feed, steps(0.1, 2.0))
    assert [f.index for f in got] == list(range(1, 12))
    assert [f.t_s for f in got] == pytest.approx([0.1, *(0.2 * k for k in range(1, 11))])

    # 3 frames/s on 0.1 s steps: due at 0, 1/3, 2/3, 1, … and taken at the next step
    feed, got = collect(one, fps=3.0)
    drive(feed, steps(0.1, 2.0))
    assert [f.t_s for f in got] == pytest.approx([0.1, 0.4, 0.7, 1.0, 1.4, 1.7, 2.0])


def test_a_net_begin_time_starts_the_frames(rig):
    feed, got = collect(rig.select(["west"]), fps=5.0, start_s=3600.0)
    assert not feed.due(3599.9)
    drive(feed, steps(0.2, 3601.0, start_s=3599.0))
    assert [f.t_s for f in got] == pytest.approx([3600.0, 3600.2, 3600.4, 3600.6, 3600.8, 3601.0])


def intervals(frames):
    return np.diff([f.t_s for f in frames])


def test_jitter_is_seeded_between_3_and_10_frames_per_second_with_bursts(rig):
    one = rig.select(["north"])
    dt = 0.01
    times = steps(dt, 60.0)
    runs = {}
    for seed in (3, 3, 4):
        feed, got = collect(one, fps=5.0, jitter_seed=seed)
        drive(feed, times)
        runs.setdefault(seed, []).append(intervals(got))
    first, again = runs[3]
    np.testing.assert_array_equal(first, again)  # the same seed, the same frame times
    assert not np.array_equal(first[:50], runs[4][0][:50])
    # each interval drawn in [1/10, 1/3] s, taken at the first step after it
    assert first.min() >= 0.1 - 1e-9 and first.max() <= 1 / 3 + dt + 1e-9
    assert 3.0 < 1 / first.mean() < 10.0
    # a burst: five frames at 1/10 s (rounded up to the step) in a row
    at_tenth = [abs(i - 0.1) < dt / 2 for i in first]
    longest = max(len(list(g)) for k, g in itertools.groupby(at_tenth) if k)
    assert longest >= 5

    steady, got = collect(one, fps=5.0)
    drive(steady, times)
    # steady: frame 1 at the first step (0.01 s), then every 0.2 s on the dot
    assert intervals(got)[1:] == pytest.approx(np.full(len(got) - 2, 0.2))


def test_the_sink_gets_camera_frames_only_pixels_and_no_truth(rig):
    assert [f.name for f in dataclasses.fields(CameraFrames)] == ["t_s", "index", "names", "images"]
    north = rig.select(["north"])
    x, y = north.lanes[0].stop_point_m
    car = {"veh0": (float(x), float(y) + 15.0, 180.0)}  # southbound, 15 m before the stop line

    feed, got = collect(rig, fps=5.0)
    drive(feed, [0.2, 0.4], Sumo(car))
    drive(feed, [0.6], Sumo())
    assert len(got) == 3 and all(type(f) is CameraFrames for f in got)
    for f in got:
        assert f.names == ("north", "south", "east", "west")
        assert all(
            type(image) is np.ndarray and image.dtype == np.uint8 and image.shape == (90, 160, 3)
            for image in f.images
        )
        assert not hasattr(f, "__dict__") or set(vars(f)) == {"t_s", "index", "names", "images"}
    # the car is in the north camera's pixels, and gone once it has left
    with_car, without_car = got[1].images[0], got[2].images[0]
    assert np.abs(with_car.astype(int) - without_car.astype(int)).sum() > 1000
    assert feed.render_s > 0.0


def test_bad_frame_rate(rig):
    for fps in (0.0, -5.0, float("nan")):
        with pytest.raises(ValueError, match="fps"):
            SumoCameraFeed(rig, lambda frames: None, fps=fps)


@pytest.mark.sumo
def test_the_feed_as_on_step_of_a_short_sumo_run(network, rig):
    from signalsight.sim.runner import RunConfig, run_ring
    from signalsight.sim.scenario import RingScenario

    feed, got = collect(rig.select(["north"]), fps=5.0)
    run_ring(RingScenario(20, 20), network, RunConfig(duration_s=4.0), on_step=feed)
    assert [f.index for f in got] == list(range(1, 21))
    assert [f.t_s for f in got] == pytest.approx([0.2 * k for k in range(1, 21)])
    assert all(type(f) is CameraFrames and f.names == ("north",) for f in got)
    assert len({f.images[0].tobytes() for f in got}) > 1  # the cars move
