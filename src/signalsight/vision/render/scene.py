"""The static road around a junction as plain geometry: :class:`RoadScene`, :func:`cross_junction`.

A scene is lane polylines (:class:`~signalsight.vision.camera.LaneGeometry`), the lanes whose end
carries a stop line, the junction's outline and the street lamps. How it looks from a camera is
:func:`signalsight.vision.render.background.render_background`.
"""

from __future__ import annotations

from dataclasses import dataclass

from signalsight.vision.camera import LaneGeometry

__all__ = ["RoadScene", "cross_junction"]


@dataclass(frozen=True)
class RoadScene:
    """The static road around a junction, as plain geometry.

    Attributes:
        lanes: every lane to draw (incoming and outgoing), each in its own driving order.
        stop_lines: lanes whose END carries a stop line (the signalised incoming lanes).
        junction_xy_m: the junction's outline polygon (drawn as asphalt), may be empty.
        lamp_xy_m: street lamps (lit at night), e.g. the camera lampposts.
    """

    lanes: tuple[LaneGeometry, ...]
    stop_lines: tuple[LaneGeometry, ...] = ()
    junction_xy_m: tuple[tuple[float, float], ...] = ()
    lamp_xy_m: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if not self.lanes:
            raise ValueError("a road scene needs at least one lane, got none")
        if self.junction_xy_m and len(self.junction_xy_m) < 3:
            raise ValueError(
                f"junction_xy_m must be a polygon of >= 3 points, got {len(self.junction_xy_m)}"
            )


def cross_junction(
    centre_xy_m: tuple[float, float] = (0.0, 0.0),
    arm_length_m: float = 380.0,
    lane_width_m: float = 3.2,
    half_size_m: float = 7.2,
) -> tuple[RoadScene, tuple[LaneGeometry, ...]]:
    """A four-arm junction, one lane each way (right-hand traffic), as plain geometry.

    The shape of the paper's junction without SUMO: for tests, benchmarks and demos.

    Returns:
        ``(scene, incoming)``: the scene and the four incoming lanes named by the side their
        traffic comes from (north, south, east, west).

    >>> scene, incoming = cross_junction()
    >>> [lane.name for lane in incoming], len(scene.lanes)
    (['north', 'south', 'east', 'west'], 8)
    """
    cx, cy = centre_xy_m
    o, e, a = lane_width_m / 2.0, half_size_m, half_size_m + arm_length_m
    incoming = (
        LaneGeometry("north", ((cx - o, cy + a), (cx - o, cy + e)), lane_width_m),
        LaneGeometry("south", ((cx + o, cy - a), (cx + o, cy - e)), lane_width_m),
        LaneGeometry("east", ((cx + a, cy + o), (cx + e, cy + o)), lane_width_m),
        LaneGeometry("west", ((cx - a, cy - o), (cx - e, cy - o)), lane_width_m),
    )
    outgoing = (
        LaneGeometry("to_north", ((cx + o, cy + e), (cx + o, cy + a)), lane_width_m),
        LaneGeometry("to_south", ((cx - o, cy - e), (cx - o, cy - a)), lane_width_m),
        LaneGeometry("to_east", ((cx + e, cy - o), (cx + a, cy - o)), lane_width_m),
        LaneGeometry("to_west", ((cx - e, cy + o), (cx - a, cy + o)), lane_width_m),
    )
    w = 2 * o
    junction = (
        (cx - w, cy + e),
        (cx + w, cy + e),
        (cx + e, cy + w),
        (cx + e, cy - w),
        (cx + w, cy - e),
        (cx - w, cy - e),
        (cx - e, cy - w),
        (cx - e, cy + w),
    )
    return RoadScene(incoming + outgoing, incoming, junction), incoming
