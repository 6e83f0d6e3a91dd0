"""What signalsight reads from a SUMO traffic light (``signalsight junction show``): stages,
clearances, lanes and conflicts. The four-arm test junction is
:func:`signalsight.sim.fourarm.build_four_arm`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["describe_junction", "junction_info"]


def describe_junction(net_file: Path, tls_id: str | None = None) -> dict[str, Any]:
    """The stages, clearances, lanes and conflicts signalsight reads from a traffic light, and
    the hi-res log's map of it (stages as NEMA phases, lanes as detector channels)."""
    import sumolib

    from signalsight.control.nema import NemaMap
    from signalsight.sim.junction import read_junction

    j = read_junction(net_file, tls_id)
    net = sumolib.net.readNet(str(net_file))
    lengths = {lane: float(net.getLane(lane).getLength()) for lane in j.lanes}
    nema = NemaMap.from_junction(j, lane_lengths_m=lengths)
    return {
        "tls_id": j.name,
        "links": j.n_links,
        "lost_time_s": j.lost_time_s,
        "stages": [
            {
                "green": s.green,
                "green_s": s.green_s,
                "amber_s": s.amber_s,
                "all_red_s": s.all_red_s,
                "lanes": list(j.stage_lanes(k)),
                "critical_lanes": list(j.critical_lanes(k)),
            }
            for k, s in enumerate(j.stages)
        ],
        "link_lanes": [
            {"link": i, "from": a, "to": b}
            for i, (a, b) in enumerate(zip(j.link_lanes, j.link_out_lanes, strict=True))
        ],
        "conflicts": {str(i): sorted(f) for i, f in enumerate(j.conflicts.foes) if f},
        "yields": {str(i): sorted(y) for i, y in enumerate(j.conflicts.yields) if y},
        # the hi-res log's map (NEMA phases, detector channels; truth sensor distances)
        "nema": nema.to_dict(),
    }


def junction_info(
    net: Path | None = None, sumocfg: Path | None = None, tls: str | None = None
) -> dict[str, Any]:
    """:func:`describe_junction` of the traffic light ``tls`` of ``net`` or of ``sumocfg``'s net
    (exactly one of them). Raises ``ValueError`` otherwise or on an unreadable file."""
    from signalsight.sim.netscenario import load_sumocfg

    if net is not None and sumocfg is None:
        return describe_junction(net, tls)
    if sumocfg is not None and net is None:
        return describe_junction(load_sumocfg(sumocfg).net_file, tls)
    raise ValueError("give one of --net FILE or --sumocfg FILE")
