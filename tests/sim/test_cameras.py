import numpy as np
import pytest

from signalsight.sim.cameras import CameraRecorder, approach_lanes, build_camera_rig, compass_side
from signalsight.sim.network import JUNCTION_ID, build_two_ring_network
from signalsight.vision.render import VehiclePose


@pytest.fixture(scope="module")
def network(tmp_path_factory):
    return build_two_ring_network(tmp_path_factory.mktemp("net"))


@pytest.fixture(scope="module")
def rig(network):
    names = {a.lane_id: a.name for a in network.approaches}
    return build_camera_rig(network.net_file, JUNCTION_ID, lane_names=names)


@pytest.mark.parametrize(
    ("direction", "side"),
    [
        pytest.param((0.0, -1.0), "north", id="southbound"),
        pytest.param((0.0, 1.0), "south", id="northbound"),
        pytest.param((-1.0, 0.0), "east", id="westbound"),
        pytest.param((1.0, 0.0), "west", id="eastbound"),
        pytest.param((0.7, -0.6), "west", id="diagonal"),
    ],
)
def test_compass_side(direction, side):
    assert compass_side(direction) == side


def test_approach_lanes_are_named_like_the_network(network):
    lanes = approach_lanes(network.net_file, JUNCTION_ID)
    assert {lane.lane_id: lane.name for lane in lanes} == {
        a.lane_id: a.name for a in network.approaches
    }
    assert all(lane.width_m == pytest.approx(3.2) for lane in lanes)


def test_unknown_junction_raises(network):
    with pytest.raises(ValueError, match="junction id"):
        approach_lanes(network.net_file, "nope")


def test_rig_has_four_cameras_and_select(rig):
    assert sorted(c.name for c in rig.cameras) == ["east", "north", "south", "west"]
    assert [c.name for c in rig.select(["west"]).cameras] == ["west"]
    with pytest.raises(ValueError, match="unknown camera"):
        rig.select(["up"])


def test_recorder_renders_at_the_camera_rate_from_recorded_poses(rig):
    one = rig.select(["north"])
    lane = one.lanes[0]
    frames = []
    recorder = CameraRecorder(
        one, "day", fps=2.5, on_frame=lambda cam, i, t, f: frames.append((i, t, len(f.objects)))
    )
    x, y_stop = lane.stop_point_m
    for k in range(1, 11):  # a car drives through the stop line at 10 m/s, steps of 0.2 s
        t = 0.2 * k
        recorder.observe(
            t, [VehiclePose("car", float(x), float(y_stop + 10.0 - 10.0 * (t - 0.2)), 180.0)]
        )
    log = recorder.logs["north"]
    # frame k is due at (k - 1) / fps and taken at the first step at or after it
    assert [f.frame_index for f in log.frames] == [1, 2, 3, 4, 5, 6]
    assert np.allclose([f.t_s for f in log.frames], [0.2, 0.4, 0.8, 1.2, 1.6, 2.0])
    assert [(e.vehicle_id, round(e.t_s, 6)) for e in log.crossings] == [("car", 1.2)]
    assert all(n == 1 for _, _, n in frames[:3])


@pytest.mark.sumo
def test_recorder_as_on_step_of_a_short_sumo_run(network, rig):
    from signalsight.sim.runner import RunConfig, run_ring
    from signalsight.sim.scenario import RingScenario

    one = rig.select(["north"])
    recorder = CameraRecorder(one, "day", fps=5.0)
    run_ring(RingScenario(20, 20), network, RunConfig(duration_s=6.0), on_step=recorder)
    log = recorder.logs["north"]
    assert len(log.frames) == 30
    assert any(f.objects for f in log.frames)


# -- any junction: one camera per approach edge, every lane in view ------------------------------


@pytest.fixture(scope="module")
def four_arm(tmp_path_factory):
    from signalsight.sim.fourarm import build_four_arm

    return build_four_arm(tmp_path_factory.mktemp("four_arm"))


@pytest.mark.sumo
def test_a_camera_per_approach_sees_both_lanes_with_separate_sectors(four_arm):
    from signalsight.sim.junction import read_junction
    from signalsight.vision.count import polygon_area_px2, sectors_for_lane
    from signalsight.vision.count.polygons import overlap_px2 as _overlap_px2

    j = read_junction(four_arm.net_file)
    rig = build_camera_rig(four_arm.net_file, lanes=j.lanes)
    assert [c.name for c in rig.cameras] == ["north", "east", "south", "west"]
    for i, camera in enumerate(rig.cameras):
        lanes = rig.lanes_of(i)
        assert [lane.lane_id[-1] for lane in lanes] == ["0", "1"]
        a, b = (sectors_for_lane(camera, lane, lateral_margin_m=0.0) for lane in lanes)
        # neighbouring lanes' sectors touch but do not overlap: a car is counted in one lane
        overlap = _overlap_px2(a.sector1_px, b.sector1_px)
        assert overlap < 0.05 * polygon_area_px2(a.sector1_px)


@pytest.mark.sumo
def test_an_approach_shorter_than_the_view_joins_its_upstream_lanes(tmp_path):
    import subprocess

    from signalsight.sim.cameras import lane_geometries
    from signalsight.sim.network import sumo_binary

    nod = tmp_path / "short.nod.xml"
    nod.write_text(
        '<nodes><node id="S" x="0" y="-300"/><node id="M" x="0" y="-20"/>'
        '<node id="C" x="0" y="0" type="traffic_light"/><node id="N" x="0" y="300"/>'
        '<node id="W" x="-300" y="0"/><node id="E" x="300" y="0"/></nodes>'
    )
    edg = tmp_path / "short.edg.xml"
    edges = [("S", "M"), ("M", "C"), ("C", "N"), ("W", "C"), ("C", "E")]
    edg.write_text(
        "<edges>"
        + "".join(f'<edge id="{a}{b}" from="{a}" to="{b}" numLanes="1"/>' for a, b in edges)
        + "</edges>"
    )
    net = tmp_path / "short.net.xml"
    subprocess.run(
        [sumo_binary("netconvert"), "-n", str(nod), "-e", str(edg), "-o", str(net)],
        check=True,
        capture_output=True,
    )
    (lane,) = lane_geometries(net, ["MC_0"], need_m=81.0)
    assert lane.length_m >= 81.0
    assert lane.name == "south"
    rig = build_camera_rig(net, lanes=["MC_0", "WC_0"])
    assert [c.name for c in rig.cameras] == ["south", "west"]
