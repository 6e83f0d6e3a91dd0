"""Vehicle classes: meshes, their truth, occlusion by a bus, SUMO's classes and the mixes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from signalsight.sim.scenario import VEHICLE_MIXES, mix_types_xml, vehicle_type_for
from signalsight.vision.camera import CameraIntrinsics, lane_point_from_end, place_camera
from signalsight.vision.render import (
    KIND_SIZES_M,
    VEHICLE_KINDS,
    Renderer,
    VehiclePose,
    cross_junction,
    kind_for_vclass,
    mesh_for,
)


def _scene():
    scene, incoming = cross_junction()
    lane = incoming[0]
    camera = place_camera(lane, CameraIntrinsics(640, 360))
    u = lane.end_direction
    heading = math.degrees(math.atan2(u[0], u[1])) % 360.0
    return scene, lane, camera, heading


def _pose(lane, heading, kind, back_m, vid):
    length, width, height = KIND_SIZES_M[kind]
    xy = lane_point_from_end(lane, back_m)
    return VehiclePose(vid, float(xy[0]), float(xy[1]), heading, length, width, height,
                       (180, 30, 30), kind=kind)  # fmt: skip


@pytest.mark.parametrize("kind", VEHICLE_KINDS)
def test_every_kind_has_a_closed_mesh_of_convex_faces(kind):
    mesh = mesh_for(kind, "v1")
    assert mesh.points.shape[1] == 3 and len(mesh.faces) >= 10
    assert np.allclose(np.linalg.norm(mesh.normal, axis=1), 1.0)
    assert mesh.points[:, 0].max() <= 0.01 and mesh.points[:, 0].min() >= -1.01
    assert mesh.points[:, 2].min() >= 0.0


@pytest.mark.parametrize("kind", VEHICLE_KINDS)
def test_every_kind_renders_with_its_class_in_the_truth(kind):
    scene, lane, camera, heading = _scene()
    frame = Renderer(camera, scene, "day", seed=0).render([_pose(lane, heading, kind, 12.0, "a")])
    assert [o.kind for o in frame.objects] == [kind]
    x1, y1, x2, y2 = frame.objects[0].box_xyxy
    assert x2 - x1 > 8 and y2 - y1 > 8


def test_sizes_order_the_boxes():
    scene, lane, camera, heading = _scene()
    heights = {}
    for kind in VEHICLE_KINDS:
        frame = Renderer(camera, scene, "day", seed=0).render(
            [_pose(lane, heading, kind, 15.0, "a")]
        )
        x1, y1, x2, y2 = frame.objects[0].full_box_xyxy
        heights[kind] = (y2 - y1, x2 - x1)
    assert heights["bus"][0] > heights["car"][0] and heights["truck"][0] > heights["van"][0]
    assert heights["motorbike"][1] < heights["car"][1] / 1.5


def test_a_bus_hides_the_car_behind_it():
    scene, lane, camera, heading = _scene()
    bus = _pose(lane, heading, "bus", 1.0, "bus")
    car = _pose(lane, heading, "car", 1.0 + KIND_SIZES_M["bus"][0] + 2.0, "car")
    frame = Renderer(camera, scene, "day", seed=0).render([car, bus])
    vis = {o.vehicle_id: o.visibility for o in frame.objects}
    assert vis.get("car", 0.0) < 0.2 and vis["bus"] == pytest.approx(1.0)
    # and a car in front of the bus is fully seen
    front_car = _pose(lane, heading, "car", 1.0, "car")
    bus_behind = _pose(lane, heading, "bus", 8.0, "bus")
    frame = Renderer(camera, scene, "day", seed=0).render([bus_behind, front_car])
    vis = {o.vehicle_id: o.visibility for o in frame.objects}
    assert vis["car"] == pytest.approx(1.0) and 0.0 < vis["bus"] < 1.0


def test_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="kind must be one of"):
        VehiclePose("v", 0.0, 0.0, 0.0, kind="tank")
    with pytest.raises(ValueError, match="kind must be one of"):
        mesh_for("tank")


@pytest.mark.parametrize(
    ("vclass", "type_id", "kind"),
    [
        ("passenger", "giulia", "car"),
        ("delivery", "x", "van"),
        ("truck", "t", "truck"),
        ("trailer", "t", "truck"),
        ("bus", "b", "bus"),
        ("coach", "b", "bus"),
        ("motorcycle", "m", "motorbike"),
        ("passenger", "van", "van"),
        ("pedestrian", "p", "car"),
    ],
)
def test_sumo_classes_map_to_kinds(vclass, type_id, kind):
    assert kind_for_vclass(vclass, type_id) == kind


def test_urban_mix_shares_and_seeding():
    ids = [f"r0d0v{i:03d}" for i in range(4000)]
    types = [vehicle_type_for(i, "urban", seed=3) for i in ids]
    assert types == [vehicle_type_for(i, "urban", seed=3) for i in ids]
    share = {t: types.count(t) / len(types) for t in set(types)}
    for kind, want in VEHICLE_MIXES["urban"].items():
        got = share.get("giulia" if kind == "car" else kind, 0.0)
        assert abs(got - want) < 0.02, (kind, got, want)
    assert {vehicle_type_for(i, "cars") for i in ids} == {"giulia"}
    assert len(mix_types_xml("urban")) == 5
    with pytest.raises(ValueError, match="vehicle mix"):
        mix_types_xml("rural")
