"""Lane geometry of a SUMO junction for the cameras: approach lanes as plain
:class:`~signalsight.vision.camera.LaneGeometry` (joined upstream where shorter than the view),
an approach's centre line, and the road scene the renderer draws."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from signalsight.sim.junction import read_net
from signalsight.vision.camera import LaneGeometry, lane_point_from_end, polyline_length_m
from signalsight.vision.render import RoadScene

__all__ = [
    "approach_lanes",
    "centre_line",
    "compass_side",
    "lane_geometries",
    "road_scene",
]


def compass_side(direction_xy: Sequence[float]) -> str:
    """The compass side traffic driving along ``direction_xy`` comes FROM.

    >>> compass_side((0.0, -1.0)), compass_side((1.0, 0.1))
    ('north', 'west')
    """
    dx, dy = -float(direction_xy[0]), -float(direction_xy[1])
    bearing = math.degrees(math.atan2(dx, dy)) % 360.0
    return ("north", "east", "south", "west")[int(((bearing + 45.0) % 360.0) // 90.0)]


def _shape(lane) -> list[tuple[float, float]]:
    return [(float(x), float(y)) for x, y, *_ in lane.getShape()]


def _joined_shape(lane, need_m: float) -> list[tuple[float, float]]:
    """``lane``'s centre line, extended upstream through its straightest predecessors (and the
    junction lanes between) until it is ``need_m`` long or has no predecessor."""
    shape = _shape(lane)
    seen = {lane.getID()}
    current = lane
    while polyline_length_m(shape) < need_m:
        preds = [p for p in current.getIncoming() if p.getID() not in seen]
        if not preds:
            break
        end_dir = np.subtract(shape[1], shape[0])

        def straightness(p, d=end_dir):
            ps = _shape(p)
            v = np.subtract(ps[-1], ps[-2])
            return float(np.dot(v, d) / max(np.hypot(*v) * np.hypot(*d), 1e-9))

        current = max(preds, key=straightness)
        seen.add(current.getID())
        prev = _shape(current)
        if np.hypot(*np.subtract(prev[-1], shape[0])) < 1e-6:
            prev = prev[:-1]
        shape = prev + shape
    return shape


def _resample(shape: Sequence[tuple[float, float]], n: int) -> np.ndarray:
    pts = np.asarray(shape, dtype=float)
    seg = np.hypot(*np.diff(pts, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    at = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(at, s, pts[:, 0]), np.interp(at, s, pts[:, 1])])


def centre_line(
    shapes: Sequence[Sequence[tuple[float, float]]],
) -> tuple[tuple[float, float], ...]:
    """The centre line between the outermost of parallel lane shapes, sampled every few metres
    back from their stop lines."""
    if len(shapes) == 1:
        return tuple(shapes[0])
    outer = [LaneGeometry("outer", tuple(s)) for s in (shapes[0], shapes[-1])]
    length = min(g.length_m for g in outer) * (1 - 1e-9)
    ds = np.linspace(length, 0.0, max(int(length // 5.0), 2))
    a = np.array([lane_point_from_end(outer[0], d) for d in ds])
    b = np.array([lane_point_from_end(outer[1], d) for d in ds])
    return tuple((float(x), float(y)) for x, y in (a + b) / 2.0)


def lane_geometries(
    net_file: Path,
    lane_ids: Sequence[str],
    lane_names: dict[str, str] | None = None,
    *,
    need_m: float = 0.0,
) -> list[LaneGeometry]:
    """The given approach lanes as geometry, named like :func:`approach_lanes`, each extended
    upstream to ``need_m`` where it is shorter (an approach shorter than the camera's view joins
    its upstream lanes).

    Raises:
        ValueError: a lane id the network does not have.
    """
    net = read_net(Path(net_file))
    out = []
    for lane_id in lane_ids:
        try:
            lane = net.getLane(lane_id)
        except KeyError:
            raise ValueError(f"{Path(net_file).name} has no lane {lane_id!r}") from None
        edge = lane.getEdge()
        shape = _joined_shape(lane, need_m)
        end = np.subtract(shape[-1], shape[-2])
        n_lanes = len(edge.getLanes())
        name = (lane_names or {}).get(lane_id) or (
            compass_side((float(end[0]), float(end[1])))
            + (f"_{lane.getIndex()}" if n_lanes > 1 else "")
        )
        out.append(LaneGeometry(name, tuple(shape), float(lane.getWidth()), lane_id))
    return out


def approach_lanes(
    net_file: Path, junction_id: str, lane_names: dict[str, str] | None = None
) -> list[LaneGeometry]:
    """Incoming lanes of node ``junction_id`` as geometry.

    Args:
        net_file: the SUMO network.
        junction_id: the junction's node id.
        lane_names: optional lane id -> name (e.g. from ``TwoRingNetwork.approaches``); by default
            lanes are named by the compass side their traffic comes from, with ``_<index>`` where
            an approach has several lanes.

    Raises:
        ValueError: unknown junction or no incoming lanes.
    """
    net = read_net(Path(net_file))
    if not net.hasNode(junction_id):
        raise ValueError(f"expected a junction id of {Path(net_file).name}, got {junction_id!r}")
    node = net.getNode(junction_id)
    ids = sorted(
        lane.getID()
        for edge in node.getIncoming()
        if edge.getFunction() != "internal" and not edge.getID().startswith(":")
        for lane in edge.getLanes()
    )
    if not ids:
        raise ValueError(f"junction {junction_id!r} has no incoming lanes")
    return lane_geometries(net_file, ids, lane_names)


def road_scene(
    net_file: Path,
    junction_id: str | None = None,
    *,
    stop_lanes: Sequence[LaneGeometry] = (),
    radius_m: float = 400.0,
    lamps_xy_m: Sequence[tuple[float, float]] = (),
    centre_xy_m: tuple[float, float] | None = None,
) -> RoadScene:
    """All normal lanes within ``radius_m`` of the junction, its outline, stop lines and lamps."""
    net = read_net(Path(net_file))
    outline: tuple[tuple[float, float], ...] = ()
    if centre_xy_m is None:
        if junction_id is None:
            raise ValueError("road_scene needs a junction id or a centre point")
        node = net.getNode(junction_id)
        cx, cy = node.getCoord()[:2]
        outline = tuple((float(x), float(y)) for x, y, *_ in node.getShape())
    else:
        cx, cy = centre_xy_m
    lanes = []
    for edge in net.getEdges(withInternal=False):
        for lane in edge.getLanes():
            shape = np.array(lane.getShape())[:, :2]
            if np.min(np.hypot(shape[:, 0] - cx, shape[:, 1] - cy)) <= radius_m or _near_segment(
                shape, (cx, cy), radius_m
            ):
                lanes.append(
                    LaneGeometry(
                        lane.getID(), tuple(map(tuple, shape)), float(lane.getWidth()), lane.getID()
                    )
                )
    return RoadScene(
        lanes=tuple(lanes),
        stop_lines=tuple(stop_lanes),
        junction_xy_m=outline if len(outline) >= 3 else (),
        lamp_xy_m=tuple(lamps_xy_m),
    )


def _near_segment(shape: np.ndarray, c: tuple[float, float], r: float) -> bool:
    p = np.asarray(c)
    for a, b in itertools.pairwise(shape):
        d = b - a
        t = np.clip(np.dot(p - a, d) / max(np.dot(d, d), 1e-12), 0, 1)
        if np.hypot(*(a + t * d - p)) <= r:
            return True
    return False
