"""What a camera sees of an approach beyond the counting line: distance, speed and arrival of each
tracked vehicle, the queue, and how often the zone before the stop line is occupied.

A detector misses a vehicle in some frames. A tracked vehicle missing from the latest frame but
seen within ``FORGET_S`` is still read: a halted one where it stood, a moving one where its speed
has taken it since (gone if that is past the stop line), unless a vehicle seen in the latest frame
is within ``SAME_VEHICLE_M`` of it (the same vehicle under a new track id) or it was last seen in
the stop zone and the lane has counted a crossing since (it is the vehicle that crossed: a box past
the stop line reads 0 m and no speed). Without this hold the view drops, in every frame, the
vehicles the detector missed in that frame.

A lane's :class:`LaneRuler` is the camera's calibration of that lane: image points of its centre
line (at the height of box centres) with their distance to the stop line, as a surveyor marks a
lane in the image. A box centre's distance to the stop line is read off the ruler (projection onto
the image polyline, interpolated), then shifted from the vehicle's middle to its front. Speeds
come from each track's distances over the last second. Pixels in, metres and seconds out: nothing
here reads the simulator.

>>> ruler = LaneRuler(((0.0, 100.0), (0.0, 0.0)), (0.0, 50.0))
>>> ruler.distance_m(np.array([[3.0, 50.0], [0.0, 120.0]])).tolist()
[25.0, 0.0]
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from signalsight.traffic.measurements import (
    HALT_SPEED_M_S,
    STOP_ZONE_M,
    Approaching,
    LaneApproach,
)
from signalsight.vision.camera import Camera, LaneGeometry, lane_point_from_end, project_points

__all__ = ["CENTRE_TO_FRONT_M", "ApproachEstimator", "LaneRuler", "lane_ruler"]

CENTRE_TO_FRONT_M = 2.4  # a box centre is the middle of a car; the stop line is met by its front
SPEED_WINDOW_S = 1.0  # speeds from the distances of the last second
NEW_TRACK_SPEED_M_S = 10.0  # a vehicle seen once has no speed yet: taken as moving
FORGET_S = 1.5  # a track unseen this long is gone; until then it is held where it was
SAME_VEHICLE_M = 3.0  # a held vehicle this near one seen now is that one (two queued cars: >= 6 m)


@dataclass(frozen=True)
class LaneRuler:
    """Image points along a lane (``points_px``, from far to the stop line or the other way) and
    their distance to the stop line in metres (``distances_m``, same order)."""

    points_px: tuple[tuple[float, float], ...]
    distances_m: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.points_px) < 2 or len(self.points_px) != len(self.distances_m):
            raise ValueError(
                f"a lane ruler needs >= 2 image points with one distance each, got "
                f"{len(self.points_px)} points and {len(self.distances_m)} distances"
            )
        object.__setattr__(self, "_p", np.asarray(self.points_px, dtype=np.float64))
        object.__setattr__(self, "_d", np.asarray(self.distances_m, dtype=np.float64))

    def distance_m(self, uv_px: np.ndarray) -> np.ndarray:
        """Distance to the stop line of image points ``(N, 2)`` (clipped to the ruler's range)."""
        p: np.ndarray = self._p  # type: ignore[attr-defined]
        d: np.ndarray = self._d  # type: ignore[attr-defined]
        uv = np.asarray(uv_px, dtype=np.float64).reshape(-1, 2)
        a, b = p[:-1], p[1:]
        ab = b - a
        ab2 = np.maximum((ab**2).sum(1), 1e-12)
        t = np.clip(((uv[:, None, :] - a[None]) * ab[None]).sum(2) / ab2[None], 0.0, 1.0)
        nearest = a[None] + t[..., None] * ab[None]
        dist2 = ((uv[:, None, :] - nearest) ** 2).sum(2)
        k = dist2.argmin(1)
        rows = np.arange(len(uv))
        tk = t[rows, k]
        return d[k] + tk * (d[k + 1] - d[k])


def lane_ruler(
    camera: Camera, lane: LaneGeometry, far_m: float, *, step_m: float = 2.0, height_m: float = 0.7
) -> LaneRuler:
    """The ruler of ``lane`` in ``camera``'s image from the stop line to ``far_m`` upstream, at
    the height of box centres (the calibration a surveyor would mark).

    Raises:
        ValueError: part of the stretch is behind the camera.
    """
    n = max(math.ceil(far_m / step_m) + 1, 2)
    ds = np.linspace(0.0, far_m, n)
    xy = np.array([lane_point_from_end(lane, float(d)) for d in ds])
    uv, depth = project_points(camera, np.column_stack([xy, np.full(n, height_m)]))
    if np.any(depth <= 0.1):
        raise ValueError(f"camera {camera.name!r}: lane {lane.name!r} is partly behind it")
    return LaneRuler(
        tuple((round(float(u), 2), round(float(v), 2)) for u, v in uv),
        tuple(float(d) for d in ds),
    )


@dataclass
class _Track:
    samples: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=12))


class ApproachEstimator:
    """One lane's view over frames: update with each frame's tracked boxes on the lane, read a
    :class:`~signalsight.traffic.measurements.LaneApproach`."""

    def __init__(self, ruler: LaneRuler) -> None:
        self.ruler = ruler
        self.reset()

    def reset(self) -> None:
        self._tracks: dict[int, _Track] = {}
        self._untracked: list[float] = []
        self._frames = 0
        self._occupied = 0
        self._last_crossing_s: float | None = None
        self._t: float | None = None

    def crossed(self, t_s: float) -> None:
        """A vehicle of this lane was counted across the stop line at ``t_s``."""
        self._last_crossing_s = t_s

    def update(self, t_s: float, centres_px: np.ndarray, track_ids: np.ndarray) -> None:
        """The box centres on the lane in one frame and their track ids (``-1``: unconfirmed)."""
        self._t = t_s
        self._frames += 1
        front = np.maximum(self.ruler.distance_m(centres_px) - CENTRE_TO_FRONT_M, 0.0)
        if len(front) and float(front.min()) <= STOP_ZONE_M:
            self._occupied += 1
        self._untracked = []
        for d, tid in zip(front.tolist(), np.asarray(track_ids).tolist(), strict=True):
            if tid < 0:
                self._untracked.append(d)
                continue
            track = self._tracks.setdefault(int(tid), _Track())
            track.samples.append((t_s, d))
        for tid in [k for k, tr in self._tracks.items() if t_s - tr.samples[-1][0] > FORGET_S]:
            del self._tracks[tid]

    def read(self, t_s: float) -> LaneApproach:
        """The lane as last seen (vehicles missed in the latest frame held, see the module), and
        the occupancy since the previous read."""
        halted: list[float] = []
        moving: list[Approaching] = []
        held: list[tuple[float, float | None]] = []  # (distance now, speed; None: halted)
        now, crossed_s = self._t, self._last_crossing_s
        for tr in self._tracks.values():
            t_last, d = tr.samples[-1]
            speed = _speed(tr.samples)
            if now is None or t_last >= now:
                if speed is not None and speed < HALT_SPEED_M_S:
                    halted.append(d)
                else:
                    moving.append(Approaching(d, NEW_TRACK_SPEED_M_S if speed is None else speed))
            elif crossed_s is not None and crossed_s >= t_last and d <= STOP_ZONE_M:
                continue  # the vehicle the lane counted across the line
            elif speed is not None and speed < HALT_SPEED_M_S:
                held.append((d, None))
            elif speed is not None and d - speed * (now - t_last) > 0.0:
                held.append((d - speed * (now - t_last), speed))
        moving += [Approaching(d, NEW_TRACK_SPEED_M_S) for d in self._untracked]
        seen = np.array(halted + [a.distance_m for a in moving], dtype=np.float64)
        for d, speed in held:
            if len(seen) and float(np.abs(seen - d).min()) < SAME_VEHICLE_M:
                continue
            if speed is None:
                halted.append(d)
            else:
                moving.append(Approaching(d, speed))
        occupancy = self._occupied / self._frames if self._frames else 0.0
        self._frames = self._occupied = 0
        return LaneApproach(
            halted_veh=len(halted),
            queue_m=max(halted) + 2 * CENTRE_TO_FRONT_M if halted else 0.0,
            approaching=tuple(sorted(moving, key=lambda a: a.distance_m)),
            occupancy=min(occupancy, 1.0),
            since_crossing_s=math.inf if crossed_s is None else max(t_s - crossed_s, 0.0),
        )


def _speed(samples: deque[tuple[float, float]]) -> float | None:
    """Speed towards the stop line from the samples of the last ``SPEED_WINDOW_S`` (``None``
    with less than 0.3 s of them)."""
    t1, d1 = samples[-1]
    t0, d0 = t1, d1
    for t, d in samples:
        if t1 - t <= SPEED_WINDOW_S:
            t0, d0 = t, d
            break
    if t1 - t0 < 0.3:
        return None
    return max((d0 - d1) / (t1 - t0), 0.0)
