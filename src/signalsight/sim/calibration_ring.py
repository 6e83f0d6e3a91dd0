"""The calibration's road: one uninterrupted one-lane square loop (the left ring's geometry), built
with netconvert, and its edges and lane lengths in driving order (see :mod:`signalsight.sim.
calibration` for why a loop of its own)."""

from __future__ import annotations

import subprocess
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from signalsight.sim.network import SPEED_LIMIT_MS, sumo_binary
from signalsight.sim.scenario import VEHICLE_LENGTH_M, VEHICLE_MIN_GAP_M

__all__ = ["CalibrationRing", "build_calibration_ring"]

_CORNERS = (("c0", 0.0, 0.0), ("c1", 1.0, 0.0), ("c2", 1.0, 1.0), ("c3", 0.0, 1.0))


@dataclass(frozen=True)
class CalibrationRing:
    """A built calibration loop: the net file, its edges in driving order and the lane lengths.

    Attributes:
        net_file: the ``.net.xml``.
        edges: edge ids in driving order.
        edge_lengths_m: each edge's lane length.
        junction_lengths_m: the corner's internal lane after each edge.
    """

    net_file: Path
    edges: tuple[str, ...]
    edge_lengths_m: tuple[float, ...]
    junction_lengths_m: tuple[float, ...]

    @property
    def loop_length_m(self) -> float:
        """One lap along the lane, corners included."""
        return sum(self.edge_lengths_m) + sum(self.junction_lengths_m)

    @property
    def jam_capacity_veh(self) -> int:
        """Vehicles that fit bumper to bumper (length + minGap each)."""
        return int(self.loop_length_m // (VEHICLE_LENGTH_M + VEHICLE_MIN_GAP_M))


def _write_ring_xml(directory: Path, side_m: float) -> tuple[Path, Path, tuple[str, ...]]:
    names = [c[0] for c in _CORNERS]
    nod = ["<nodes>"]
    for node_id, x, y in _CORNERS:
        nod.append(f'  <node id="{node_id}" x="{x * side_m}" y="{y * side_m}" type="priority"/>')
    nod.append("</nodes>")
    edg = ["<edges>"]
    edges = []
    for i, a in enumerate(names):
        b = names[(i + 1) % len(names)]
        edges.append(f"{a}_{b}")
        edg.append(
            f'  <edge id="{a}_{b}" from="{a}" to="{b}" numLanes="1" '
            f'speed="{SPEED_LIMIT_MS:.4f}" priority="1"/>'
        )
    edg.append("</edges>")
    nod_path, edg_path = directory / "calib.nod.xml", directory / "calib.edg.xml"
    nod_path.write_text("\n".join(nod) + "\n", encoding="utf-8")
    edg_path.write_text("\n".join(edg) + "\n", encoding="utf-8")
    return nod_path, edg_path, tuple(edges)


def build_calibration_ring(directory: Path, side_m: float = 760.0) -> CalibrationRing:
    """Generate a one-lane, one-way square loop without signals and read its lane lengths.

    Args:
        directory: where the plain XML and ``calib.net.xml`` are written.
        side_m: side of the square, metres.

    Raises:
        RuntimeError: netconvert is missing or fails.
    """
    directory.mkdir(parents=True, exist_ok=True)
    nod, edg, edges = _write_ring_xml(directory, side_m)
    net = directory / "calib.net.xml"
    cmd = [
        sumo_binary("netconvert"),
        "--node-files", str(nod),
        "--edge-files", str(edg),
        "--output-file", str(net),
        "--no-turnarounds", "true",
        # as in the two-ring map: drivers do not slow in the corners
        "--junctions.limit-turn-speed", "-1",
        "--no-warnings", "true",
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"netconvert failed ({proc.returncode}): {proc.stderr.strip()[:500]}")

    lane_length: dict[str, float] = {}
    internal_after: dict[str, float] = {}
    root = ET.parse(net).getroot()
    for edge in root.iter("edge"):
        lane = edge.find("lane")
        if lane is None:
            continue
        if edge.get("function") == "internal":
            internal_after[edge.get("id", "")] = float(lane.get("length", "0"))
        else:
            lane_length[edge.get("id", "")] = float(lane.get("length", "0"))
    # internal edge ids are ":<node>_<index>"; the corner after edge "a_b" is node b
    junctions = tuple(
        sum(v for k, v in internal_after.items() if k.startswith(f":{e.split('_')[1]}_"))
        for e in edges
    )
    return CalibrationRing(
        net_file=net,
        edges=edges,
        edge_lengths_m=tuple(lane_length[e] for e in edges),
        junction_lengths_m=junctions,
    )
