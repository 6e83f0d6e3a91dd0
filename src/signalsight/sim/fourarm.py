"""A four-arm test junction, generated in code: two lanes per approach, a protected left phase.

Each arm is ``arm_m`` long, two lanes each way, 50 km/h. On every approach lane 0 carries the
through and right-turn movements (a shared lane), lane 1 is a left-turn lane. netconvert's own
program gives four stages: north–south through with permitted (``g``) lefts, the north–south
protected lefts, then the same for east–west; amber 3 s, no all-red (netconvert's defaults).
Demand is Poisson (``period="exp(rate)"``), so SUMO's seed draws the arrivals; the main road
(north–south) carries more than the side road.
"""

from __future__ import annotations

import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from signalsight.sim.network import sumo_binary

__all__ = [
    "BALANCED_DEMAND_VEH_H",
    "DEFAULT_DEMAND_VEH_H",
    "PEAK_PROFILE",
    "FourArmJunction",
    "build_four_arm",
]

TLS_ID = "C"
ARMS = {"N": (0.0, 1.0), "E": (1.0, 0.0), "S": (0.0, -1.0), "W": (-1.0, 0.0)}
# driving from arm X: which arm is straight on, to the left and to the right
_STRAIGHT = {"N": "S", "S": "N", "E": "W", "W": "E"}
_LEFT = {"N": "E", "E": "S", "S": "W", "W": "N"}
_RIGHT = {"N": "W", "W": "S", "S": "E", "E": "N"}

# veh/h per movement (from arm, to arm): main road N-S, side road E-W
DEFAULT_DEMAND_VEH_H: dict[tuple[str, str], float] = {
    **{(a, _STRAIGHT[a]): (520.0 if a in "NS" else 300.0) for a in ARMS},
    **{(a, _LEFT[a]): (110.0 if a in "NS" else 70.0) for a in ARMS},
    **{(a, _RIGHT[a]): (90.0 if a in "NS" else 60.0) for a in ARMS},
}

# a junction the controllers were not tuned on: both roads alike, more turning
BALANCED_DEMAND_VEH_H: dict[tuple[str, str], float] = {
    **{(a, _STRAIGHT[a]): 400.0 for a in ARMS},
    **{(a, _LEFT[a]): 120.0 for a in ARMS},
    **{(a, _RIGHT[a]): 80.0 for a in ARMS},
}
# a peak that rises and falls: demand multipliers over equal slices of the period (mean 1)
PEAK_PROFILE = (0.5, 0.8, 1.2, 1.5, 1.2, 0.8)


@dataclass(frozen=True)
class FourArmJunction:
    """The files of a built four-arm junction."""

    directory: Path
    net_file: Path
    route_file: Path
    sumocfg: Path
    tls_id: str = TLS_ID
    demand_veh_h: dict[tuple[str, str], float] = field(default_factory=dict)


def _write(path: Path, lines: list[str]) -> Path:
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def build_four_arm(
    directory: Path | None = None,
    *,
    arm_m: float = 300.0,
    demand_veh_h: dict[tuple[str, str], float] | None = None,
    end_s: float = 3600.0,
    profile: tuple[float, ...] = (1.0,),
) -> FourArmJunction:
    """Write and build the junction (netconvert) with its Poisson demand and a ``.sumocfg``.

    ``profile`` multiplies the demand over equal slices of the period (``PEAK_PROFILE``: a peak
    that rises and falls).

    Raises:
        RuntimeError: netconvert is missing or fails.
    """
    out = Path(directory) if directory else Path(tempfile.mkdtemp(prefix="signalsight-4arm-"))
    out.mkdir(parents=True, exist_ok=True)
    demand = dict(DEFAULT_DEMAND_VEH_H if demand_veh_h is None else demand_veh_h)
    nod = ["<nodes>", f'  <node id="{TLS_ID}" x="0" y="0" type="traffic_light"/>']
    for arm, (dx, dy) in ARMS.items():
        nod.append(f'  <node id="{arm}" x="{dx * arm_m:g}" y="{dy * arm_m:g}" type="priority"/>')
    nod.append("</nodes>")
    edg = ["<edges>"]
    for arm in ARMS:
        for frm, to in ((arm, TLS_ID), (TLS_ID, arm)):
            edg.append(
                f'  <edge id="{frm}{to}" from="{frm}" to="{to}" numLanes="2" speed="13.89" '
                'priority="2"/>'
            )
    edg.append("</edges>")
    con = ["<connections>"]
    for arm in ARMS:
        into = f"{arm}{TLS_ID}"
        con.append(
            f'  <connection from="{into}" to="{TLS_ID}{_RIGHT[arm]}" fromLane="0" toLane="0"/>'
        )
        con.append(
            f'  <connection from="{into}" to="{TLS_ID}{_STRAIGHT[arm]}" fromLane="0" toLane="0"/>'
        )
        con.append(
            f'  <connection from="{into}" to="{TLS_ID}{_LEFT[arm]}" fromLane="1" toLane="1"/>'
        )
    con.append("</connections>")
    paths = [
        _write(out / "four_arm.nod.xml", nod),
        _write(out / "four_arm.edg.xml", edg),
        _write(out / "four_arm.con.xml", con),
    ]
    net = out / "four_arm.net.xml"
    cmd = [
        sumo_binary("netconvert"),
        "--node-files",
        str(paths[0]),
        "--edge-files",
        str(paths[1]),
        "--connection-files",
        str(paths[2]),
        "--output-file",
        str(net),
        "--no-turnarounds",
        "true",
        "--tls.default-type",
        "static",
        "--tls.left-green.time",
        "8",
        "--no-warnings",
        "true",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"netconvert failed ({proc.returncode}): {proc.stderr.strip()[:500]}")
    rou = ["<routes>", '  <vType id="car" vClass="passenger"/>']
    if not profile or any(not m >= 0 for m in profile):
        raise ValueError(f"expected demand multipliers >= 0, got {profile}")
    slice_s = end_s / len(profile)
    flows = []
    for i, m in enumerate(profile):
        for (frm, to), rate in sorted(demand.items()):
            if rate * m <= 0:
                continue
            suffix = "" if len(profile) == 1 else f"_{i}"
            flows.append(
                (
                    i * slice_s,
                    f'  <flow id="{frm}{to}{suffix}" type="car" begin="{i * slice_s:g}" '
                    f'end="{(i + 1) * slice_s:g}" period="exp({rate * m / 3600.0:.6f})" '
                    f'from="{frm}{TLS_ID}" to="{TLS_ID}{to}" departLane="best" '
                    'departSpeed="max"/>',
                )
            )
    rou += [line for _, line in sorted(flows, key=lambda f: f[0])]
    rou.append("</routes>")
    route_file = _write(out / "four_arm.rou.xml", rou)
    cfg = _write(
        out / "four_arm.sumocfg",
        [
            "<configuration>",
            "  <input>",
            f'    <net-file value="{net.name}"/>',
            f'    <route-files value="{route_file.name}"/>',
            "  </input>",
            "  <time>",
            '    <begin value="0"/>',
            f'    <end value="{end_s:g}"/>',
            "  </time>",
            "</configuration>",
        ],
    )
    return FourArmJunction(out, net, route_file, cfg, TLS_ID, demand)
