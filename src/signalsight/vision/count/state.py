"""What the two-sector counter remembers, and how it books a count.

- :class:`TrackState`: the counter's record of one tracked id (where and when it was last seen,
  its velocity in pixels and on the road plane, its sector, its sector-1 sighting).
- :class:`ExtentModel`: running median box extents along the lane, for ``merged_boxes``.
- :class:`CounterState`: the state of one lane's counter (the tracks, the counted-id memory, the
  recent counts, the id switches waiting a frame) with the bookkeeping every counting rule
  shares: booking a count (:meth:`~CounterState._count`, which applies ``dedupe`` and
  ``merged_boxes``), the counted-id memory, where a track is predicted to be, and forgetting.

The rules for tracks that go missing build on it (:mod:`signalsight.vision.count.lost_tracks`), and
:class:`~signalsight.vision.count.lane_counter.LaneCounter` on those.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from signalsight.vision.count.crossing import Crossing
from signalsight.vision.count.options import CounterOptions
from signalsight.vision.count.road_border import RoadBorder
from signalsight.vision.count.sectors import LaneSectors

__all__ = ["CounterState", "ExtentModel", "TrackState"]


@dataclass
class TrackState:
    """The counter's record of one tracked id (times in seconds, positions in pixels unless
    ``road``)."""

    first_seen_s: float
    last_seen_s: float
    centre: np.ndarray
    velocity_px_s: np.ndarray = field(default_factory=lambda: np.zeros(2))
    zone: str | None = None  # "entry", "exit" or None (outside both)
    last_entry_s: float | None = None
    ever_entry: bool = False
    sightings: int = 1
    box: np.ndarray = field(default_factory=lambda: np.zeros(4))
    road: np.ndarray = field(default_factory=lambda: np.zeros(2))  # centre on the road plane
    road_velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))
    in_lane_step: bool = False  # the last step (road_velocity) ran along the lane
    step_px: float = 0.0  # length of the last step in pixels
    twins: frozenset[int] = frozenset()  # tracks seen with it last, at the same place


class ExtentModel:
    """Running median of box extents along the lane, in bins along the lane's image axis."""

    def __init__(self, sectors: LaneSectors, n_bins: int = 12, per_bin: int = 64) -> None:
        pts = np.array([*sectors.sector1_px, *sectors.sector2_px])
        axis = np.mean(sectors.exit_px, axis=0) - np.mean(sectors.entry_px, axis=0)
        self.axis = axis / max(float(np.hypot(*axis)), 1e-9)
        proj = pts @ self.axis
        self.lo, self.hi = float(proj.min()), float(proj.max())
        self.n_bins = n_bins
        self.per_bin = per_bin
        self.samples: list[list[float]] = [[] for _ in range(n_bins)]

    def _bin(self, centre: np.ndarray) -> int:
        f = (float(centre @ self.axis) - self.lo) / max(self.hi - self.lo, 1e-9)
        return int(np.clip(f * self.n_bins, 0, self.n_bins - 1))

    def extent(self, box: np.ndarray) -> float:
        w, h = box[2] - box[0], box[3] - box[1]
        return float(abs(w * self.axis[0]) + abs(h * self.axis[1]))

    def add(self, box: np.ndarray, centre: np.ndarray) -> None:
        s = self.samples[self._bin(centre)]
        s.append(self.extent(box))
        if len(s) > self.per_bin:
            del s[0]

    def vehicles(self, box: np.ndarray, centre: np.ndarray, merge_ratio: float) -> int:
        s = self.samples[self._bin(centre)]
        if len(s) < 8:
            return 1  # too few boxes seen here yet to know what one vehicle looks like
        ratio = self.extent(box) / max(float(np.median(s)), 1e-9)
        if ratio < merge_ratio:
            return 1
        return int(min(3, max(2, round(ratio))))


class CounterState:
    """One lane's counter state and the bookkeeping of a count (see the module docstring).

    Args:
        sectors: the lane's two sectors and direction.
        options: grace time, memory and robustness options (default: the paper's counter).
    """

    def __init__(self, sectors: LaneSectors, options: CounterOptions | None = None) -> None:
        self.sectors = sectors
        self.options = options or CounterOptions()
        self._entry = np.array(sectors.entry_px, dtype=np.float32)
        self._exit = np.array(sectors.exit_px, dtype=np.float32)
        # ``predict`` needs the road plane: user-drawn sectors without it count as before
        self._predicting = self.options.predict and sectors.px_to_road is not None
        # the border on the road plane (in pixels without ``px_to_road``), for ``predict``
        self._border = RoadBorder(sectors, self._entry, self._exit)
        self.reset()

    @property
    def name(self) -> str:
        """The lane's name (the crossings' ``lane``)."""
        return self.sectors.name

    @property
    def total(self) -> int:
        """Vehicles counted since the last reset."""
        return self._total

    def reset(self) -> None:
        """Forget every track and count (the total starts again at 0)."""
        self._tracks: dict[int, TrackState] = {}
        self._counted: dict[int, float] = {}  # id -> time counted (the counted-id memory)
        self._t_prev: float | None = None
        self._total = 0
        self._extent = ExtentModel(self.sectors)
        self._recent: list[tuple[float, int]] = []  # (time counted, id), for ``dedupe``
        # id switches waiting one frame: (new id, vanished id, box, centre, time)
        self._pending: list[tuple[int, int, np.ndarray, np.ndarray, float]] = []

    def _remembered(self, tid: int, t_s: float) -> bool:
        """Whether ``tid`` was counted within ``count_memory_s`` (it never counts again)."""
        t_counted = self._counted.get(tid)
        return t_counted is not None and t_s - t_counted <= self.options.count_memory_s

    def _count(
        self,
        tid: int,
        t_s: float,
        box: np.ndarray,
        centre: np.ndarray,
        reason: str,
        *,
        merged: bool = True,
    ) -> Crossing | None:
        """Count ``tid`` now; ``None`` where ``dedupe`` finds it is a vehicle just counted."""
        if self.options.count_memory_s > 0:
            self._counted[tid] = t_s
        if self.options.dedupe_s > 0 and self._is_duplicate(tid, t_s, box, centre):
            return None
        n = 1
        if self.options.merged_boxes and merged:
            n = self._extent.vehicles(box, centre, self.options.merge_ratio)
        self._total += n
        self._recent.append((t_s, tid))
        return Crossing(
            self.name, int(tid), float(t_s), n, reason, (float(centre[0]), float(centre[1]))
        )

    def _is_duplicate(self, tid: int, t_s: float, box: np.ndarray, centre: np.ndarray) -> bool:
        """Whether a track counted within ``dedupe_s`` is (predicted) where ``centre`` is."""
        return self._near_counted(tid, t_s, box, centre, window_s=self.options.dedupe_s)

    def _where_px(self, tr: TrackState, t_s: float) -> np.ndarray:
        """Where ``tr`` is (predicted) at ``t_s``, in pixels: at constant velocity on the road
        plane with ``predict``, else in the image; far away where that is behind the camera."""
        dt = t_s - tr.last_seen_s
        if not self._predicting or dt <= 0:
            return tr.centre + tr.velocity_px_s * dt
        return self._border.to_px(tr.road + tr.road_velocity * dt)

    def _near_counted(
        self, tid: int, t_s: float, box: np.ndarray, centre: np.ndarray, *, window_s: float
    ) -> bool:
        """Whether a track counted within ``window_s`` is (predicted) near ``centre``."""
        size = max(float(box[2] - box[0]), float(box[3] - box[1]), 1.0)
        for t_counted, other in self._recent:
            tr = self._tracks.get(other)
            if other == tid or tr is None or t_s - t_counted > window_s:
                continue
            where = self._where_px(tr, t_s)
            if float(np.hypot(*(where - centre))) <= self.options.dedupe_radius * size:
                return True
        return False

    def _forget(self, t_s: float) -> None:
        """Drop tracks unseen for ``grace_s`` + 5 s, recent counts older than the ``dedupe``
        and grace windows, and counted ids older than ``count_memory_s``."""
        horizon = self.options.grace_s + 5.0
        keep_s = max(self.options.grace_s, self.options.dedupe_s)
        self._recent = [(t, k) for t, k in self._recent if t_s - t <= keep_s]
        for tid in [k for k, tr in self._tracks.items() if t_s - tr.last_seen_s > horizon]:
            del self._tracks[tid]
        if math.isfinite(self.options.count_memory_s):
            for tid in [
                k for k, tc in self._counted.items() if t_s - tc > self.options.count_memory_s
            ]:
                del self._counted[tid]
