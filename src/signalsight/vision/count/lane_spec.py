"""Counting sectors from a user's text: a ``--lane`` spec or one entry of a lanes file.

- :func:`parse_lane_spec` reads ``[NAME=]x1,y1 x2,y2 ...;x1,y1 ...`` (sector 1; sector 2, in
  pixels), what ``signalsight count --lane`` takes.
- :func:`lane_sectors_from_mapping` reads ``{"name", "sector1", "sector2", "direction",
  "px_to_road"}`` (a lanes JSON file, a site's camera config).

Both return a validated :class:`~signalsight.vision.count.sectors.LaneSectors`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from signalsight.vision.count.sectors import LaneSectors

__all__ = ["lane_sectors_from_mapping", "parse_lane_spec"]


def lane_sectors_from_mapping(item: Mapping[str, Any], default_name: str) -> LaneSectors:
    """A :class:`LaneSectors` from ``{"name", "sector1": [[x, y], ...], "sector2", ...}``."""
    for key in ("sector1", "sector2"):
        if key not in item:
            raise ValueError(f"lane {item.get('name', default_name)!r}: expected a {key!r} polygon")
    return LaneSectors(
        str(item.get("name", default_name)),
        tuple(tuple(p) for p in item["sector1"]),
        tuple(tuple(p) for p in item["sector2"]),
        str(item.get("direction", "forward")),
        tuple(tuple(r) for r in item["px_to_road"]) if item.get("px_to_road") else None,
    )


def parse_lane_spec(spec: str, default_name: str) -> LaneSectors:
    """``[NAME=]x1,y1 x2,y2 ...;x1,y1 ...`` (sector 1; sector 2) into :class:`LaneSectors`.

    >>> parse_lane_spec("a=0,0 10,0 10,10 0,10;0,10 10,10 10,20 0,20", "lane0").name
    'a'
    """
    name = default_name
    text = spec.strip()
    if "=" in text:
        name, text = (s.strip() for s in text.split("=", 1))
    parts = [p.strip() for p in text.split(";")]
    if len(parts) != 2:
        raise ValueError(
            f"--lane expects two polygons 'x1,y1 x2,y2 ...;x1,y1 ...' (sector 1; sector 2), "
            f"got {spec!r}"
        )
    polys = []
    for part in parts:
        try:
            polys.append(tuple(tuple(float(v) for v in pt.split(",")) for pt in part.split()))
        except ValueError:
            raise ValueError(f"--lane: expected 'x,y' number pairs, got {part!r}") from None
        if any(len(p) != 2 for p in polys[-1]):
            raise ValueError(f"--lane: expected 'x,y' number pairs, got {part!r}")
    return LaneSectors(name, polys[0], polys[1])  # type: ignore[arg-type]
