"""Ring scenarios: the vehicle type and the even placement of the paper's vehicle amounts.

Vehicle type, one for all vehicles as in the paper (Sec. IV-A, "Alfa Romeo Giulia", all drivers
identical, legal, never above 60 km/h, no overtaking, slowing only at the junction). SUMO's Krauss
model with these choices:

* ``length = 4.643 m`` — the paper's car.
* ``minGap = 2.5 m`` — SUMO's passenger default (standstill gap in a queue).
* ``accel = 2.6 m/s², decel = 4.5 m/s²`` — SUMO's passenger defaults; the paper gives none.
* ``sigma = 0`` — no random dawdling: identical, deterministic drivers.
* ``tau = 1.0 s`` — SUMO's default desired time headway.
* ``speedFactor = 1, speedDev = 0`` — every driver's desired speed is exactly the 60 km/h limit, so
  free driving is at the limit (the lane speed caps it; ``maxSpeed`` is left high).
* single lane each way, so no overtaking is possible; teleports are disabled so no vehicle ever
  jumps a queue.
"""

from __future__ import annotations

import math
import random
import zlib
from bisect import bisect_right
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "DRIVERS",
    "VEHICLE_LENGTH_M",
    "VEHICLE_MIN_GAP_M",
    "VEHICLE_MIXES",
    "RingScenario",
    "VehiclePlacement",
    "max_vehicles_per_lane",
    "mix_types_xml",
    "split_even",
    "vehicle_type_for",
    "vtype_xml",
]

VEHICLE_LENGTH_M = 4.643  # paper Sec. IV-A, Alfa Romeo Giulia
VEHICLE_MIN_GAP_M = 2.5  # SUMO default minGap for passenger cars
VEHICLE_TYPE_ID = "giulia"

# driver variants: (sigma, speedDev). "paper": identical, deterministic drivers (paper Sec. IV-A);
# "sumo": SUMO's passenger defaults — random dawdling and a spread of desired speeds
DRIVERS: dict[str, tuple[float, float]] = {"paper": (0.0, 0.0), "sumo": (0.5, 0.1)}


def vtype_xml(drivers: str = "paper") -> str:
    """The ring vehicle type for a driver variant (``paper`` or ``sumo``).

    >>> 'sigma="0.5"' in vtype_xml("sumo"), 'speedDev="0"' in vtype_xml()
    (True, True)
    """
    if drivers not in DRIVERS:
        raise ValueError(f"--drivers must be one of {', '.join(DRIVERS)}, got {drivers!r}")
    sigma, dev = DRIVERS[drivers]
    return (
        f'<vType id="{VEHICLE_TYPE_ID}" vClass="passenger" carFollowModel="Krauss" '
        f'length="{VEHICLE_LENGTH_M}" minGap="{VEHICLE_MIN_GAP_M}" accel="2.6" decel="4.5" '
        f'emergencyDecel="9.0" sigma="{sigma:g}" tau="1.0" speedFactor="1" speedDev="{dev:g}" '
        'maxSpeed="50"/>'
    )


VTYPE_XML = vtype_xml("paper")

# Vehicle mixes: kind -> share. "cars" is the paper's (every vehicle a Giulia); "urban" a
# city-street mix for the cameras (detection and counting data): 82 % cars, 8 % vans, 4 % trucks,
# 3 % buses, 3 % motorbikes (shares of vehicles, roughly a European urban count).
VEHICLE_MIXES: dict[str, dict[str, float]] = {
    "cars": {"car": 1.0},
    "urban": {"car": 0.82, "van": 0.08, "truck": 0.04, "bus": 0.03, "motorbike": 0.03},
}
# SUMO vTypes of the other kinds (SUMO's vehicle classes, so ``kind_for_vclass`` maps them back)
_KIND_VTYPES = {
    "van": 'vClass="delivery" length="5.3" width="2.0" height="2.45" accel="2.0" decel="4.5"',
    "truck": 'vClass="truck" length="8.5" width="2.5" height="3.4" accel="1.3" decel="4.0"',
    "bus": 'vClass="bus" length="12.0" width="2.55" height="3.1" accel="1.2" decel="4.0"',
    "motorbike": (
        'vClass="motorcycle" length="2.1" width="0.8" height="1.45" accel="3.5" decel="6.0"'
    ),
}


def mix_types_xml(mix: str, drivers: str = "paper") -> list[str]:
    """The vTypes of a vehicle mix (the car type first).

    >>> [t.split('"')[1] for t in mix_types_xml("urban")]
    ['giulia', 'van', 'truck', 'bus', 'motorbike']
    """
    if mix not in VEHICLE_MIXES:
        raise ValueError(f"vehicle mix must be one of {', '.join(VEHICLE_MIXES)}, got {mix!r}")
    sigma, dev = DRIVERS[drivers]
    out = [vtype_xml(drivers)]
    for kind in VEHICLE_MIXES[mix]:
        if kind != "car":
            out.append(
                f'<vType id="{kind}" {_KIND_VTYPES[kind]} minGap="{VEHICLE_MIN_GAP_M}" '
                f'carFollowModel="Krauss" sigma="{sigma:g}" tau="1.0" speedDev="{dev:g}" '
                'maxSpeed="50"/>'
            )
    return out


def vehicle_type_for(vehicle_id: str, mix: str, seed: int = 0) -> str:
    """The vType id a vehicle gets in ``mix``: a seeded, per-id draw (the same in every process).

    >>> vehicle_type_for("v1", "cars")
    'giulia'
    >>> {vehicle_type_for(f"v{i}", "urban") for i in range(400)} >= {"giulia", "bus"}
    True
    """
    shares = VEHICLE_MIXES[mix]
    if len(shares) == 1:
        return VEHICLE_TYPE_ID
    u = (zlib.crc32(f"{seed}:{vehicle_id}".encode()) % 1_000_003) / 1_000_003
    acc = 0.0
    for kind, share in shares.items():
        acc += share
        if u < acc:
            return VEHICLE_TYPE_ID if kind == "car" else kind
    return VEHICLE_TYPE_ID


def split_even(n: int) -> tuple[int, int]:
    """Split a ring's vehicle amount between its two directions (first gets the smaller half).

    >>> split_even(35)
    (17, 18)
    """
    return n // 2, n - n // 2


def max_vehicles_per_lane(lane_length_m: float) -> int:
    """How many vehicles fit bumper to bumper (length + minGap each) in a lane loop."""
    return int(lane_length_m // (VEHICLE_LENGTH_M + VEHICLE_MIN_GAP_M))


@dataclass(frozen=True)
class VehiclePlacement:
    """Where one vehicle starts: its id, the edge and position, and its looping route."""

    vehicle_id: str
    ring: int
    direction: int
    edge_id: str
    pos_m: float
    route: tuple[str, ...]


@dataclass(frozen=True)
class RingScenario:
    """A number of vehicles on each ring, placed evenly at t = 0.

    Attributes:
        left: vehicles on the left ring (road A), split evenly between its two directions.
        right: vehicles on the right ring (road B).
        label: the group's name where it is one of the paper's ("0.150", "80/20"), else ``""``.
    """

    left: int
    right: int
    label: str = ""

    def __post_init__(self) -> None:
        for name, value in (("left", self.left), ("right", self.right)):
            if not isinstance(value, int) or isinstance(value, bool):
                raise ValueError(f"{name} vehicle amount must be an integer, got {value!r}")
            if value < 0:
                raise ValueError(f"{name} vehicle amount must be >= 0, got {value}")
        if self.left + self.right == 0:
            raise ValueError("a scenario needs at least one vehicle, got left=0 and right=0")

    @property
    def amounts(self) -> tuple[int, int]:
        return self.left, self.right


def place_vehicles(
    scenario: RingScenario,
    loops: tuple[tuple[tuple[str, ...], tuple[float, ...]], ...],
    *,
    laps: int,
    seed: int,
) -> list[VehiclePlacement]:
    """Place each ring's vehicles evenly around each of its two direction loops.

    Args:
        scenario: the amounts.
        loops: for ring 0 direction 0, ring 0 direction 1, ring 1 direction 0, ring 1 direction 1:
            the loop's edge ids (starting just after the signalised junction) and each edge's
            length plus the internal junction lane after it, in metres.
        laps: how many times each route repeats the loop (enough for the simulation).
        seed: picks the common phase of the even spacing on each loop (``seed`` 0: the first
            vehicle half a spacing after the junction).

    Raises:
        ValueError: more vehicles than fit on a lane loop.
    """
    rng = random.Random(seed)
    placements: list[VehiclePlacement] = []
    for index, (edges, lengths) in enumerate(loops):
        ring, direction = divmod(index, 2)
        count = split_even(scenario.amounts[ring])[direction]
        if count == 0:
            continue
        loop_m = sum(lengths)
        fit = max_vehicles_per_lane(loop_m)
        if count > fit:
            side = "left" if ring == 0 else "right"
            raise ValueError(
                f"{count} vehicles do not fit in one direction of the {side} ring "
                f"({loop_m:.0f} m holds at most {fit} at "
                f"{VEHICLE_LENGTH_M + VEHICLE_MIN_GAP_M:.3f} m "
                f"each); {side} amount {scenario.amounts[ring]} is too many"
            )
        spacing = loop_m / count
        phase = 0.5 if seed == 0 else rng.random()
        starts = [0.0]
        for length in lengths[:-1]:
            starts.append(starts[-1] + length)
        for k in range(count):
            s = (k + phase) * spacing
            e = bisect_right(starts, s) - 1
            pos = s - starts[e]
            edge_len = lengths[e]
            # lengths[e] includes the junction lane after the edge; never start inside a junction
            pos = min(pos, edge_len - 0.1)
            route = edges[e:] + edges[:e]
            placements.append(
                VehiclePlacement(
                    vehicle_id=f"r{ring}d{direction}v{k:03d}",
                    ring=ring,
                    direction=direction,
                    edge_id=edges[e],
                    pos_m=pos,
                    route=route * laps,
                )
            )
    return placements


def write_routes(
    placements: list[VehiclePlacement],
    path: Path,
    drivers: str = "paper",
    *,
    mix: str = "cars",
    seed: int = 0,
) -> Path:
    """Write the vehicle types and the vehicles (each with its own looping route) as SUMO XML.

    ``mix`` (:data:`VEHICLE_MIXES`) picks each vehicle's type by a seeded draw per id."""
    lines = ["<routes>", *(f"  {t}" for t in mix_types_xml(mix, drivers))]
    for p in sorted(placements, key=lambda p: p.vehicle_id):
        vtype = vehicle_type_for(p.vehicle_id, mix, seed)
        lines.append(
            f'  <vehicle id="{p.vehicle_id}" type="{vtype}" depart="0" '
            f'departPos="{p.pos_m:.3f}" departSpeed="max" departLane="0">'
        )
        lines.append(f'    <route edges="{" ".join(p.route)}"/>')
        lines.append("  </vehicle>")
    lines.append("</routes>")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def laps_needed(duration_s: float, loop_m: float, speed_ms: float) -> int:
    """Route repetitions that outlast ``duration_s`` with a wide margin for waiting at red."""
    return max(2, math.ceil(duration_s * speed_ms / loop_m) + 2)
