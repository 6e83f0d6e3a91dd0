"""The paper's map, generated in code: two rectangular rings crossing at one signalised junction.

The paper (Sec. IV-A) builds two perpendicular rectangular rings, 3.04 km and 3.20 km long, one lane
each way, that meet at one signalised intersection; the second place where the rings cross is a
bridge, so there is only one junction. We write SUMO plain-XML nodes, edges and connections and call
``netconvert``; nothing is hand-edited.

Layout (metres), left ring a 760 m square, right ring an 800 m square::

    Rnw(380,1180) ─────────────── Rne(1180,1180)
      │                                  │
    Lnw(0,760) ──┼(bridge)── Lne(760,760)│
      │          │              │        │
      │        Rsw(380,380) ─── J ─────── Rse(1180,380)
      │                         │
    Lsw(0,0) ──────────────── Lse(760,0)

The left ring's east side runs north–south through ``J``; the right ring's south side runs
west–east through ``J``. Where the left ring's north side meets the right ring's west side
(380, 760) there is no node: in SUMO two edges that cross without a shared node do not interact,
which is exactly a bridge.
"""

from __future__ import annotations

import functools
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

__all__ = [
    "JUNCTION_ID",
    "LEFT_RING",
    "RIGHT_RING",
    "Approach",
    "RingSpec",
    "TwoRingNetwork",
    "build_two_ring_network",
    "sumo_binary",
]

JUNCTION_ID = "J"
SPEED_LIMIT_MS = 60 / 3.6  # paper Sec. IV-A: drivers never exceed 60 km/h


@dataclass(frozen=True)
class RingSpec:
    """One rectangular ring: its name and corner nodes in driving order (counter-clockwise).

    ``corners`` lists ``(node_id, x_m, y_m)``; the junction node appears in the list.
    """

    name: str
    corners: tuple[tuple[str, float, float], ...]

    @property
    def nominal_length_m(self) -> float:
        pts = [(x, y) for _, x, y in self.corners]
        return sum(
            abs(pts[i][0] - pts[i - 1][0]) + abs(pts[i][1] - pts[i - 1][1]) for i in range(len(pts))
        )


# Counter-clockwise order. Road A (phase 0) is the left ring, road B (phase 1) the right ring.
LEFT_RING = RingSpec(
    "left",
    (
        ("Lsw", 0.0, 0.0),
        ("Lse", 760.0, 0.0),
        (JUNCTION_ID, 760.0, 380.0),
        ("Lne", 760.0, 760.0),
        ("Lnw", 0.0, 760.0),
    ),
)
RIGHT_RING = RingSpec(
    "right",
    (
        ("Rsw", 380.0, 380.0),
        (JUNCTION_ID, 760.0, 380.0),
        ("Rse", 1180.0, 380.0),
        ("Rne", 1180.0, 1180.0),
        ("Rnw", 380.0, 1180.0),
    ),
)


@dataclass(frozen=True)
class Approach:
    """One approach lane of the signalised junction.

    Attributes:
        name: compass side the traffic comes *from* (``north`` = southbound traffic).
        lane_id: SUMO id of the incoming lane (its end is the stop line).
        road: index of the road (= signal phase) the lane belongs to: 0 left ring, 1 right ring.
    """

    name: str
    lane_id: str
    road: int


@dataclass(frozen=True)
class TwoRingNetwork:
    """A built network: the ``.net.xml`` path and the facts the scenario needs about it."""

    net_file: Path
    rings: tuple[RingSpec, RingSpec]
    approaches: tuple[Approach, ...]
    loops: tuple[tuple[tuple[str, ...], tuple[float, ...]], ...] = ()

    @property
    def loop_lengths_m(self) -> tuple[float, ...]:
        """Driven length of each lane loop (ring 0 ccw, ring 0 cw, ring 1 ccw, ring 1 cw)."""
        return tuple(sum(lengths) for _, lengths in self.loops)

    def ring_routes(self, ring: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """Edge loops of ring ``ring`` (0 left, 1 right): (counter-clockwise, clockwise)."""
        names = [c[0] for c in self.rings[ring].corners]
        ccw = tuple(_edge_id(names[i], names[(i + 1) % len(names)]) for i in range(len(names)))
        rev = names[::-1]
        cw = tuple(_edge_id(rev[i], rev[(i + 1) % len(rev)]) for i in range(len(rev)))
        return ccw, cw


def _edge_id(a: str, b: str) -> str:
    return f"{a}_{b}"


def sumo_binary(name: str) -> str:
    """Path of a SUMO executable (``sumo``, ``netconvert``) from the eclipse-sumo wheel or PATH."""
    try:
        import sumo  # the eclipse-sumo wheel

        candidate = Path(sumo.SUMO_HOME) / "bin" / name
        if candidate.exists():
            return str(candidate)
    except ImportError:
        pass
    home = os.environ.get("SUMO_HOME")
    if home and (Path(home) / "bin" / name).exists():
        return str(Path(home) / "bin" / name)
    found = shutil.which(name)
    if found is None:
        raise RuntimeError(
            f"SUMO's {name!r} was not found: expected the eclipse-sumo package "
            "(pip install eclipse-sumo) or SUMO_HOME/bin on PATH"
        )
    return found


@functools.cache
def sumo_writes_undeparted() -> bool:
    """Whether this SUMO takes ``--tripinfo-output.write-undeparted`` beside ``write-unfinished``.

    SUMO 1.9.2, the version RESCO's figures came from, refuses the two together ("a value for
    the option 'tripinfo-output.write-unfinished' was already set"), so it is asked: the two
    options on an empty configuration, and its answer read."""
    with tempfile.TemporaryDirectory(prefix="signalsight-sumo-") as tmp:
        cfg = Path(tmp) / "probe.sumocfg"
        cfg.write_text("<configuration/>\n", encoding="utf-8")
        args = [sumo_binary("sumo"), "-c", str(cfg)]
        args += ["--tripinfo-output.write-unfinished", "true"]
        args += ["--tripinfo-output.write-undeparted", "true"]
        try:
            done = subprocess.run(args, capture_output=True, text=True, timeout=60)
        except (OSError, subprocess.SubprocessError):
            return False
    return "already set" not in done.stdout + done.stderr


def _write_plain_xml(directory: Path, rings: tuple[RingSpec, RingSpec]) -> tuple[Path, Path, Path]:
    nodes: dict[str, tuple[float, float]] = {}
    for ring in rings:
        for node_id, x, y in ring.corners:
            nodes[node_id] = (x, y)
    nod = ["<nodes>"]
    for node_id, (x, y) in nodes.items():
        kind = "traffic_light" if node_id == JUNCTION_ID else "priority"
        nod.append(f'  <node id={quoteattr(node_id)} x="{x}" y="{y}" type="{kind}"/>')
    nod.append("</nodes>")

    edg = ["<edges>"]
    con = ["<connections>"]
    for ring in rings:
        names = [c[0] for c in ring.corners]
        n = len(names)
        for i in range(n):
            a, b = names[i], names[(i + 1) % n]
            for frm, to in ((a, b), (b, a)):
                edg.append(
                    f'  <edge id="{_edge_id(frm, to)}" from="{frm}" to="{to}" numLanes="1" '
                    f'speed="{SPEED_LIMIT_MS:.4f}" priority="1"/>'
                )
        # straight on at every node of the ring, in both directions: the only connections
        for i in range(n):
            prev, here, nxt = names[i - 1], names[i], names[(i + 1) % n]
            con.append(f'  <connection from="{_edge_id(prev, here)}" to="{_edge_id(here, nxt)}"/>')
            con.append(f'  <connection from="{_edge_id(nxt, here)}" to="{_edge_id(here, prev)}"/>')
    edg.append("</edges>")
    con.append("</connections>")

    paths = directory / "rings.nod.xml", directory / "rings.edg.xml", directory / "rings.con.xml"
    for path, lines in zip(paths, (nod, edg, con), strict=True):
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return paths


def build_two_ring_network(directory: Path | None = None) -> TwoRingNetwork:
    """Generate the paper's two-ring map with netconvert and return it.

    Args:
        directory: where to write the plain XML and ``rings.net.xml``; a fresh temporary folder
            when omitted.

    Raises:
        RuntimeError: netconvert is missing or fails (its message is included).
    """
    out = (
        Path(directory) if directory is not None else Path(tempfile.mkdtemp(prefix="signalsight-"))
    )
    out.mkdir(parents=True, exist_ok=True)
    rings = (LEFT_RING, RIGHT_RING)
    nod, edg, con = _write_plain_xml(out, rings)
    net = out / "rings.net.xml"
    cmd = [
        sumo_binary("netconvert"),
        "--node-files",
        str(nod),
        "--edge-files",
        str(edg),
        "--connection-files",
        str(con),
        "--output-file",
        str(net),
        "--no-turnarounds",
        "true",
        # the paper's drivers "do not slow down in turns": no curve speed limit at the corners
        "--junctions.limit-turn-speed",
        "-1",
        "--tls.default-type",
        "static",
        "--precision",
        "4",  # the default 2 digits would round 16.6667 m/s up to 60.01 km/h
        "--no-warnings",
        "true",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"netconvert failed ({proc.returncode}): {proc.stderr.strip()[:500]}")

    approaches = (
        Approach("south", f"{_edge_id('Lse', JUNCTION_ID)}_0", 0),  # northbound, left ring
        Approach("north", f"{_edge_id('Lne', JUNCTION_ID)}_0", 0),  # southbound, left ring
        Approach("west", f"{_edge_id('Rsw', JUNCTION_ID)}_0", 1),  # eastbound, right ring
        Approach("east", f"{_edge_id('Rse', JUNCTION_ID)}_0", 1),  # westbound, right ring
    )
    partial = TwoRingNetwork(net_file=net, rings=rings, approaches=approaches)
    return TwoRingNetwork(net, rings, approaches, _measure_loops(partial))


def _measure_loops(
    network: TwoRingNetwork,
) -> tuple[tuple[tuple[str, ...], tuple[float, ...]], ...]:
    """Each lane loop's edges, starting just after the junction, with each edge's length plus the
    length of the junction-internal lane that follows it (what a vehicle actually drives)."""
    import sumolib

    net = sumolib.net.readNet(str(network.net_file), withInternal=True)
    loops = []
    for ring in (0, 1):
        for route in network.ring_routes(ring):
            first = next(k for k, e in enumerate(route) if e.startswith(f"{JUNCTION_ID}_"))
            edges = route[first:] + route[:first]
            lengths = []
            for a, b in zip(edges, edges[1:] + edges[:1], strict=True):
                edge = net.getEdge(a)
                length = edge.getLength()
                for conn in edge.getConnections(net.getEdge(b)):
                    if conn.getViaLaneID():
                        length += net.getLane(conn.getViaLaneID()).getLength()
                lengths.append(length)
            loops.append((edges, tuple(lengths)))
    return tuple(loops)
