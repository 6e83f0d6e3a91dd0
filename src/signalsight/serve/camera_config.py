"""The real-camera part of a service configuration: the junction's stages, each camera's source,
image size, calibration (``signalsight camera calibrate``) and lane sectors (checked: degenerate,
overlapping, outside the image), what a controller needs of the cameras
(:func:`missing_camera_input`), and the TOML a rendered run writes for its videos
(:mod:`signalsight.experiments.commands.camera_toml` writes one for recorded videos)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from signalsight.control.junction import ConflictMatrix, Junction, Stage
from signalsight.serve.tables import ConfigError, _rel, _table, _unknown
from signalsight.vision.count import (
    LaneSectors,
    clip_to_image,
    lane_sectors_from_mapping,
    overlap_px2,
)

if TYPE_CHECKING:
    from signalsight.vision.calibration import CalibratedLane, CameraCalibration

__all__ = [
    "CameraConfig",
    "missing_camera_input",
    "parse_camera",
    "parse_junction",
]

_CAMERA_KEYS = {"name", "source", "width_px", "height_px", "lanes", "calibration"}
_LANE_KEYS = {"lane", "name", "sector1", "sector2", "direction", "px_to_road", "calibrated"}


@dataclass(frozen=True)
class CameraConfig:
    """One approach camera of a real junction.

    Attributes:
        lanes: the counter's sectors of each lane it counts (pixels, or from the calibration).
        lane_ids: the junction lane each of ``lanes`` counts.
        calibration: the camera's calibration, if it has one (``calibration = "north.toml"``).
        calibration_file: that file as the configuration names it (for messages).
        calibrated: per lane, its lane in the calibration (its queue zone and ruler: the
            approach view), or ``None``.
    """

    name: str
    source: str
    width_px: int
    height_px: int
    lanes: tuple[LaneSectors, ...]
    lane_ids: tuple[str, ...]
    calibration: CameraCalibration | None = field(default=None, compare=False)
    calibration_file: str = ""
    calibrated: tuple[CalibratedLane | None, ...] = field(default=(), compare=False)

    @property
    def lateral_margin_m(self) -> float:
        """Metres the sectors and queue zones reach beyond a lane's sides: 0.6 where the camera
        counts one lane, 0 where it counts several (neighbouring lanes' sectors must not
        overlap; the simulation's rule, ``sim.vision_loop.build_vision``)."""
        return 0.6 if len(self.lanes) == 1 else 0.0

    def calibrated_lanes(self) -> list[tuple[str, CalibratedLane]]:
        """``(junction lane id, calibrated lane)`` of each lane with calibrated geometry."""
        return [
            (lane_id, c)
            for lane_id, c in zip(self.lane_ids, self.calibrated, strict=False)
            if c is not None
        ]


def parse_junction(where: str, table: dict[str, Any], amber_s: float, all_red_s: float) -> Junction:
    stages = table.get("stages")
    if (
        not isinstance(stages, list)
        or len(stages) < 2
        or not all(isinstance(s, str) for s in stages)
    ):
        raise ConfigError(
            f"{where}.stages: expected two or more per-link green strings like ['GGrr', 'rrGG'], "
            f"got {stages!r}"
        )
    n = len(stages[0])
    links = table.get("links")
    if (
        not isinstance(links, list)
        or len(links) != n
        or not all(isinstance(x, str) and x for x in links)
    ):
        raise ConfigError(
            f"{where}.links: expected {n} approach lane ids (one per link), got {links!r}"
        )
    if "conflicts" in table:
        pairs = table["conflicts"]
        if not isinstance(pairs, list) or not all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(i, int) for i in p)
            for p in pairs
        ):
            raise ConfigError(
                f"{where}.conflicts: expected link pairs like [[0, 2], [1, 3]], got {pairs!r}"
            )
        pair_list = [(int(a), int(b)) for a, b in pairs]
    else:  # links never green together conflict
        pair_list = [
            (i, j)
            for i in range(n)
            for j in range(i + 1, n)
            if not any(s[i] in "Gg" and s[j] in "Gg" for s in stages if len(s) == n)
        ]
    try:
        conflicts = ConflictMatrix.from_pairs(n, pair_list)
        return Junction(
            tuple(
                Stage(g, amber_s, all_red_s, name=chr(ord("A") + k)) for k, g in enumerate(stages)
            ),
            conflicts,
            tuple(links),
            name=str(table.get("name", "")),
        )
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def parse_camera(base: Path, where: str, item: Any, lanes: set[str]) -> CameraConfig:
    item = _table(where, item)
    _unknown(where, item, _CAMERA_KEYS)
    name = item.get("name")
    if not isinstance(name, str) or not name.isidentifier():
        raise ConfigError(f"{where}.name: expected a camera name like 'north', got {name!r}")
    if "source" not in item:
        raise ConfigError(
            f"{where}: camera {name!r} has no source (a video file, a stream URL or a camera index)"
        )
    source = item["source"]
    if isinstance(source, int) and not isinstance(source, bool):
        source = str(source)
    if not isinstance(source, str) or not source:
        raise ConfigError(
            f"{where}.source: expected a video file, stream URL or camera index, got {source!r}"
        )
    from signalsight.vision.io import is_stream

    if not is_stream(source):
        source = str(_rel(base, source, f"{where}.source"))
    size = []
    for key in ("width_px", "height_px"):
        v = item.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < 32:
            raise ConfigError(
                f"{where}.{key}: expected the camera's image size in pixels (>= 32), got {v!r}"
            )
        size.append(v)
    cal, cal_file = None, ""
    if "calibration" in item:
        cal_file = str(item["calibration"])
        cal = _load_calibration(base, f"{where}.calibration", item["calibration"], size)
    raw = item.get("lanes")
    if not isinstance(raw, list) or not raw:
        raise ConfigError(
            f"{where}.lanes: camera {name!r} counts no lane; expected [[cameras.lanes]] tables"
        )
    margin = 0.6 if len(raw) == 1 else 0.0  # CameraConfig.lateral_margin_m
    sectors, ids, calibrated = [], [], []
    for k, lane in enumerate(raw):
        lw = f"{where}.lanes[{k}]"
        lane = _table(lw, lane)
        _unknown(lw, lane, _LANE_KEYS)
        lane_id = lane.get("lane")
        if not isinstance(lane_id, str) or (lanes and lane_id not in lanes):
            raise ConfigError(
                f"{lw}.lane: expected one of the junction's lanes {sorted(lanes)}, got {lane_id!r}"
            )
        c = _calibrated_lane(lw, lane, lane_id, name, cal, cal_file)
        if "sector1" in lane or "sector2" in lane or c is None:
            s = _pixel_sectors(lw, lane, lane_id, size)
        else:
            s = _calibrated_sectors(lw, lane, lane_id, cal, c, margin, size)  # type: ignore[arg-type]
        sectors.append(s)
        ids.append(lane_id)
        calibrated.append(c)
    _check_overlaps(where, sectors)
    return CameraConfig(
        name, source, size[0], size[1], tuple(sectors), tuple(ids), cal, cal_file, tuple(calibrated)
    )


def _load_calibration(base: Path, where: str, value: Any, size: list[int]) -> CameraCalibration:
    from signalsight.vision.calibration import load_calibration

    path = _rel(base, value, where)
    try:
        cal = load_calibration(path)
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    k = cal.camera.intrinsics
    if (k.width_px, k.height_px) != tuple(size):
        raise ConfigError(
            f"{where}: {value} calibrates a {k.width_px}x{k.height_px} picture, but width_px and "
            f"height_px say {size[0]}x{size[1]}; expected the calibration of this camera's "
            "picture (calibrate a frame of this size: signalsight camera calibrate)"
        )
    return cal


def _calibrated_lane(
    where: str,
    lane: dict[str, Any],
    lane_id: str,
    camera: str,
    cal: CameraCalibration | None,
    cal_file: str,
) -> CalibratedLane | None:
    """The lane's lane in the camera's calibration: ``calibrated = "<name>"``, else the one whose
    junction lane id or name is ``lane_id``; ``None`` without a calibration, or where pixel
    sectors are given and no calibrated lane matches."""
    if "calibrated" in lane:
        wanted = lane["calibrated"]
        if cal is None:
            raise ConfigError(
                f"{where}.calibrated: camera {camera!r} has no calibration to take lane "
                f'{wanted!r} from; add calibration = "{camera}.toml" (signalsight camera '
                "calibrate) to its [[cameras]] table"
            )
        known = [x.name for x in cal.lanes]
        if not isinstance(wanted, str) or wanted not in known:
            raise ConfigError(
                f"{where}.calibrated: expected a lane of {cal_file} {known}, got {wanted!r}"
            )
        return cal.lane(wanted)
    if cal is None:
        return None
    matches = [x for x in cal.lanes if x.geometry.lane_id == lane_id] or [
        x for x in cal.lanes if x.name == lane_id
    ]
    if len(matches) == 1:
        return matches[0]
    if "sector1" in lane or "sector2" in lane:
        return None
    raise ConfigError(
        f"{where}: lane {lane_id!r} has no sectors and {cal_file} no lane for it "
        f'(lanes {[x.name for x in cal.lanes]}); expected calibrated = "<lane name>" or '
        "sector1 and sector2 in pixels"
    )


def _pixel_sectors(where: str, lane: dict[str, Any], lane_id: str, size: list[int]) -> LaneSectors:
    spec = {k: v for k, v in lane.items() if k not in ("lane", "calibrated")}
    spec.setdefault("name", lane_id)
    try:
        s = lane_sectors_from_mapping(spec, lane_id)
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    for label, poly in (("sector1", s.sector1_px), ("sector2", s.sector2_px)):
        outside = [p for p in poly if not (0 <= p[0] <= size[0] and 0 <= p[1] <= size[1])]
        if outside:
            raise ConfigError(
                f"{where}.{label}: point {outside[0]} lies outside the {size[0]}x{size[1]} image"
            )
    return s


def _calibrated_sectors(
    where: str,
    lane: dict[str, Any],
    lane_id: str,
    cal: CameraCalibration,
    calibrated: CalibratedLane,
    margin_m: float,
    size: list[int],
) -> LaneSectors:
    """The calibration's sectors of the lane (named like pixel sectors: ``name``, else the
    junction lane id), cut to the image."""
    try:
        s = cal.sectors(calibrated, lateral_margin_m=margin_m)
        return dataclasses.replace(
            s,
            name=str(lane.get("name", lane_id)),
            sector1_px=clip_to_image(s.sector1_px, size[0], size[1]),
            sector2_px=clip_to_image(s.sector2_px, size[0], size[1]),
            direction=str(lane.get("direction", s.direction)),
        )
    except ValueError as exc:
        raise ConfigError(f"{where}.calibrated: lane {calibrated.name!r}: {exc}") from None


def missing_camera_input(controller: str, cameras: Sequence[CameraConfig]) -> str | None:
    """Why ``controller`` cannot run on ``cameras`` (one line), or ``None`` where it can.

    A controller of the registry that reads queues (``needs_queues``) needs every counted lane's
    approach view, which only a calibrated lane gives (its queue zone and ruler); without it the
    controller would see no queue and run its greens to their maximum. The configuration check
    and an operator's switch (``POST /api/v1/controller``) both refuse with this line.
    """
    from signalsight.sim.controllers import get_controller

    spec = get_controller(controller)
    if not spec.needs_queues:
        return None
    missing = [
        (cam, lane_id)
        for cam in cameras
        for lane_id, c in zip(
            cam.lane_ids, cam.calibrated or (None,) * len(cam.lane_ids), strict=True
        )
        if c is None
    ]
    if not missing:
        return None
    cam, lane_id = missing[0]
    if cam.calibration is None:
        what = (
            f'has no calibration: add calibration = "{cam.name}.toml" (signalsight camera '
            "calibrate) to its [[cameras]] table"
        )
    else:
        known = [x.name for x in cam.calibration.lanes]
        what = (
            f"is not a lane of its calibration {cam.calibration_file} {known}: add calibrated = "
            '"<lane name>" to its [[cameras.lanes]] table'
        )
    more = f" (and {len(missing) - 1} more lane(s) like it)" if len(missing) > 1 else ""
    return (
        f"{controller!r} reads {spec.camera_input} (camera_input in the registry) but camera "
        f"{cam.name!r} lane {lane_id!r} {what}{more}"
    )


def _check_overlaps(where: str, sectors: list[LaneSectors]) -> None:
    """Two lanes of one camera whose sectors overlap would count one vehicle twice (a shared
    border is fine: the same rule as a lane's own two sectors)."""
    for i, a in enumerate(sectors):
        for b in sectors[i + 1 :]:
            for pa in (a.sector1_px, a.sector2_px):
                for pb in (b.sector1_px, b.sector2_px):
                    if overlap_px2(pa, pb) > 0:
                        raise ConfigError(
                            f"{where}: lanes {a.name!r} and {b.name!r} have overlapping sectors "
                            "(a vehicle in both would be counted twice)"
                        )
