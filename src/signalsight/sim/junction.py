"""A SUMO traffic light as a :class:`~signalsight.control.junction.Junction`, and its signal head.

:func:`read_junction` reads, with no hand mapping:

* the links: SUMO's ``tlLogic`` link indices, each with its incoming and outgoing lane;
* the conflict matrix: two links conflict when any of their connections are foes in the
  junction's ``<request foes=...>`` rows, and a link gives way to a foe when the ``response``
  row says so (SUMO's own right-of-way data);
* the stages: every phase of the program with a green link and no amber is a stage (``G``
  protected, ``g`` permitted); the ``y`` phases after it are its amber, the phases with neither
  green nor amber its all-red. A program that starts inside a clearance is read from its first
  stage on.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from signalsight.control.junction import MAX_STAGES, ConflictMatrix, Junction, Stage
from signalsight.control.state import SignalState

__all__ = ["SumoSignalHead", "read_junction", "read_net"]


@functools.lru_cache(maxsize=4)
def _parse_net(path: str, mtime_ns: int) -> Any:
    import sumolib

    try:
        return sumolib.net.readNet(path, withInternal=True, withPrograms=True)
    except Exception as exc:  # sumolib raises whatever its XML parser raised
        raise ValueError(f"{path}: not a SUMO network ({type(exc).__name__}: {exc})") from None


def read_net(net_file: Path) -> Any:
    """A SUMO network as sumolib reads it (internal lanes and programs included), parsed once
    per process while the file is unchanged; callers only read it."""
    path = Path(net_file)
    if not path.is_file():
        raise ValueError(f"network {path} does not exist")
    return _parse_net(str(path.resolve()), path.stat().st_mtime_ns)


def _pick_tls(net, net_file: Path, tls_id: str | None) -> str:
    ids = sorted(t.getID() for t in net.getTrafficLights())
    if tls_id is None:
        if len(ids) == 1:
            return ids[0]
        if not ids:
            raise ValueError(f"{Path(net_file).name} has no traffic light: expected one to control")
        raise ValueError(
            f"{Path(net_file).name} has {len(ids)} traffic lights: choose one with --tls "
            f"({', '.join(ids)})"
        )
    if tls_id not in ids:
        raise ValueError(
            f"{Path(net_file).name} has no traffic light {tls_id!r}: expected one of "
            f"{', '.join(ids) or 'none'}"
        )
    return tls_id


@dataclass(frozen=True)
class _Phase:
    state: str
    duration_s: float
    name: str


def _stages(phases: list[_Phase], tls_id: str, program_id: str, min_amber_s: float) -> list[Stage]:
    def is_green(p: _Phase) -> bool:
        return any(c in "Gg" for c in p.state) and not any(c in "yYu" for c in p.state)

    first = next((k for k, p in enumerate(phases) if is_green(p)), None)
    if first is None:
        raise ValueError(
            f"program {program_id!r} of traffic light {tls_id!r} has no green phase: expected at "
            "least two phases with 'G' or 'g' and no 'y'"
        )
    ordered = phases[first:] + phases[:first]
    out: list[tuple[_Phase, float, float]] = []
    for p in ordered:
        if is_green(p):
            out.append((p, 0.0, 0.0))
            continue
        green, amber, red = out[-1]
        if any(c in "yY" for c in p.state):
            out[-1] = (green, amber + p.duration_s, red)
        else:
            out[-1] = (green, amber, red + p.duration_s)
    stages = []
    for green, amber, red in out:
        bad = sorted(set(green.state) - set("Ggr"))
        if bad:
            raise ValueError(
                f"traffic light {tls_id!r} phase {green.state!r}: link states {bad} are not "
                "supported (expected G, g, r in green phases)"
            )
        stages.append(
            Stage(
                green.state,
                amber_s=max(amber, min_amber_s),
                all_red_s=red,
                green_s=green.duration_s,
                name=green.name,
            )
        )
    return stages


def read_junction(
    net_file: Path,
    tls_id: str | None = None,
    *,
    program_id: str | None = None,
    min_amber_s: float = 3.0,
    min_all_red_s: float = 0.0,
) -> Junction:
    """The :class:`Junction` of traffic light ``tls_id`` in a SUMO ``.net.xml``.

    Args:
        net_file: the network.
        tls_id: the traffic light; optional when the network has exactly one.
        program_id: which of its programs gives the stages (default: the first).
        min_amber_s: the rule's shortest amber; a program's shorter amber is lengthened to it.
        min_all_red_s: the rule's shortest all-red, likewise.

    Raises:
        ValueError: no such traffic light (the message lists the ids), a program with no green
            phase or more than eight stages, unsupported link states, a phase plan that shows
            conflicting links green together.
    """
    net_file = Path(net_file)
    net = read_net(net_file)
    tls_id = _pick_tls(net, net_file, tls_id)
    tls = net.getTLS(tls_id)
    n = max((c[2] for c in tls.getConnections()), default=-1) + 1
    if n == 0:
        raise ValueError(f"traffic light {tls_id!r} controls no connection")
    link_lanes = [""] * n
    link_out = [""] * n
    for lane_in, lane_out, index in tls.getConnections():
        if not link_lanes[index]:
            link_lanes[index], link_out[index] = lane_in.getID(), lane_out.getID()
    conns: dict[int, list] = {}
    for node_id in {c[0].getEdge().getToNode().getID() for c in tls.getConnections()}:
        node = net.getNode(node_id)
        for conn in node.getConnections():
            if conn.getTLSID() == tls_id and conn.getTLLinkIndex() >= 0:
                conns.setdefault(conn.getTLLinkIndex(), []).append((node, conn))
    pairs, yields = [], []
    for i, j in itertools.combinations(range(n), 2):
        for (na, a), (nb, b) in itertools.product(conns.get(i, []), conns.get(j, [])):
            if na is not nb:
                continue
            if na.areFoes(na.getLinkIndex(a), na.getLinkIndex(b)):
                pairs.append((i, j))
                if na.forbids(b, a):
                    yields.append((i, j))
                if na.forbids(a, b):
                    yields.append((j, i))
                break
    conflicts = ConflictMatrix.from_pairs(n, pairs, yields=yields)
    programs = tls.getPrograms()
    if not programs:
        raise ValueError(f"traffic light {tls_id!r} has no program: expected its phases")
    if program_id is None:
        program_id = next(iter(programs))
    if program_id not in programs:
        raise ValueError(
            f"traffic light {tls_id!r} has no program {program_id!r}: expected one of "
            f"{', '.join(programs)}"
        )
    phases = [
        _Phase(p.state, float(p.duration), str(getattr(p, "name", "") or ""))
        for p in programs[program_id].getPhases()
    ]
    for p in phases:
        if len(p.state) != n:
            raise ValueError(
                f"traffic light {tls_id!r} phase {p.state!r} has {len(p.state)} link states, "
                f"expected {n}"
            )
    stages = _stages(phases, tls_id, program_id, min_amber_s)
    if len(stages) > MAX_STAGES or len(stages) < 2:
        raise ValueError(
            f"traffic light {tls_id!r} program {program_id!r} has {len(stages)} green stages, "
            f"expected 2 to {MAX_STAGES}"
        )
    junction = Junction(tuple(stages), conflicts, tuple(link_lanes), tuple(link_out), name=tls_id)
    return junction.with_minimum_clearances(min_amber_s, min_all_red_s)


class SumoSignalHead:
    """Shows the guard's link string on SUMO's traffic light ``tls_id``.

    The guard hands every state with the exact string it checked; the head sets it and keeps it.
    """

    def __init__(self, sumo: ModuleType, tls_id: str) -> None:
        self._sumo = sumo
        self._tls = tls_id
        self.last_state = ""

    def apply(self, state: SignalState, links: str) -> None:
        self._sumo.trafficlight.setRedYellowGreenState(self._tls, links)
        self.last_state = links

    def shown(self) -> str:
        """What SUMO shows now (for a program SUMO runs itself)."""
        return str(self._sumo.trafficlight.getRedYellowGreenState(self._tls))
