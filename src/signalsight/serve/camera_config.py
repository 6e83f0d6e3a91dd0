"""The real-camera part of a service configuration: the junction's stages, each camera's source,
image size and lane sectors (checked: degenerate, overlapping, outside the image), and the TOML a
rendered run writes for its videos (:func:`cameras_config_toml`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from signalsight.control.junction import ConflictMatrix, Junction, Stage
from signalsight.serve.tables import ConfigError, _rel, _table, _unknown
from signalsight.vision.count import LaneSectors, lane_sectors_from_mapping
from signalsight.vision.polygons import overlap_px2

__all__ = ["CameraConfig", "cameras_config_toml", "parse_camera", "parse_junction"]


@dataclass(frozen=True)
class CameraConfig:
    """One approach camera of a real junction."""

    name: str
    source: str
    width_px: int
    height_px: int
    lanes: tuple[LaneSectors, ...]
    lane_ids: tuple[str, ...]  # the junction lane each of ``lanes`` counts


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
    _unknown(where, item, {"name", "source", "width_px", "height_px", "lanes"})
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
    from signalsight.vision.stream import is_stream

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
    raw = item.get("lanes")
    if not isinstance(raw, list) or not raw:
        raise ConfigError(
            f"{where}.lanes: camera {name!r} counts no lane; expected [[cameras.lanes]] tables"
        )
    sectors, ids = [], []
    for k, lane in enumerate(raw):
        lw = f"{where}.lanes[{k}]"
        lane = _table(lw, lane)
        lane_id = lane.get("lane")
        if not isinstance(lane_id, str) or (lanes and lane_id not in lanes):
            raise ConfigError(
                f"{lw}.lane: expected one of the junction's lanes {sorted(lanes)}, got {lane_id!r}"
            )
        spec = {k2: v for k2, v in lane.items() if k2 != "lane"}
        spec.setdefault("name", lane_id)
        try:
            s = lane_sectors_from_mapping(spec, lane_id)
        except ValueError as exc:
            raise ConfigError(f"{lw}: {exc}") from None
        for label, poly in (("sector1", s.sector1_px), ("sector2", s.sector2_px)):
            outside = [p for p in poly if not (0 <= p[0] <= size[0] and 0 <= p[1] <= size[1])]
            if outside:
                raise ConfigError(
                    f"{lw}.{label}: point {outside[0]} lies outside the {size[0]}x{size[1]} image"
                )
        sectors.append(s)
        ids.append(lane_id)
    _check_overlaps(where, sectors)
    return CameraConfig(name, source, size[0], size[1], tuple(sectors), tuple(ids))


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


def _toml_points(points: tuple[tuple[float, float], ...]) -> str:
    return "[" + ", ".join(f"[{x:.1f}, {y:.1f}]" for x, y in points) + "]"


def cameras_config_toml(
    name: str,
    junction: Junction,
    cameras: list[tuple[str, str, int, int, list[tuple[str, LaneSectors]]]],
    *,
    fixed_greens_s: tuple[float, ...] | None = None,
    controller: str = "smart",
) -> str:
    """A real-camera service configuration (TOML text) for ``cameras``: per camera its name,
    source, width, height and ``(lane id, sectors)`` of each lane it counts. ``signalsight
    render --camera all`` writes one beside its videos, so that they can be served as if they
    came from cameras at a real junction.

    >>> from signalsight.control.junction import ConflictMatrix, Junction
    >>> from signalsight.vision.count import LaneSectors
    >>> j = Junction.from_link_stages([0, 1], ConflictMatrix.from_pairs(2, [(0, 1)]), 4, 2,
    ...                               link_lanes=("a_0", "b_0"))
    >>> sq = lambda y: ((0, y), (100, y), (100, y + 50), (0, y + 50))
    >>> text = cameras_config_toml("x", j, [("a", "a.mp4", 320, 180, [("a_0",
    ...     LaneSectors("a_0", sq(0), sq(50)))]), ("b", "b.mp4", 320, 180, [("b_0",
    ...     LaneSectors("b_0", sq(0), sq(50)))])])
    >>> import tomllib
    >>> from signalsight.serve.config import config_from_mapping
    >>> config_from_mapping(tomllib.loads(text), base=Path(".")).junction.lanes
    ('a_0', 'b_0')
    """
    lines = [
        f"# signalsight serve --config {name}.toml: recorded videos served as live cameras",
        f'name = "{name}"',
        "interval_s = 60",
        "",
        "[junction]",
        f'name = "{junction.name}"',
        "stages = [" + ", ".join(f'"{s.green}"' for s in junction.stages) + "]",
        "links = [" + ", ".join(f'"{lane}"' for lane in junction.link_lanes) + "]",
        "conflicts = ["
        + ", ".join(
            f"[{i}, {j}]"
            for i in range(junction.n_links)
            for j in range(i + 1, junction.n_links)
            if junction.conflicts.conflict(i, j)
        )
        + "]",
        "",
        "[timing]",
        f"amber_s = {junction.stages[0].amber_s:g}",
        f"all_red_s = {junction.stages[0].all_red_s:g}",
    ]
    if fixed_greens_s is not None:
        lines.append("fixed_greens_s = [" + ", ".join(f"{g:g}" for g in fixed_greens_s) + "]")
    lines += ["", "[controller]", f'name = "{controller}"', "", "[head]", 'kind = "dry-run"']
    lines += ["", "[vision]", 'counter = "robust"']
    for cam, source, w, h, lanes in cameras:
        lines += ["", "[[cameras]]", f'name = "{cam}"', f'source = "{source}"']
        lines += [f"width_px = {w}", f"height_px = {h}"]
        for lane_id, s in lanes:
            lines += [
                "",
                "[[cameras.lanes]]",
                f'lane = "{lane_id}"',
                f"sector1 = {_toml_points(s.sector1_px)}",
                f"sector2 = {_toml_points(s.sector2_px)}",
                f'direction = "{s.direction}"',
            ]
    return "\n".join(lines) + "\n"
