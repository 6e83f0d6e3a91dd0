"""A junction's stages as NEMA phases and its lanes as detector channels: the map the hi-res log,
the NTCIP head and SPaT share.

signalsight runs *stages* (a junction's green phases of the program); a controller cabinet, a
hi-res log and ATSPM speak NEMA *phases*: two rings of phases with a barrier between the groups
that may run together (NEMA TS 2). :class:`NemaMap` states the mapping — stage → phases, link →
phase, lane → detector channels (a stop-bar presence zone and an advance zone at a stated
distance per approach lane) — and :func:`phase_colour` reads a phase's colour off a displayed
per-link string. Nothing here knows SUMO or the cameras.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from signalsight.control.junction import GREEN_CHARS, Junction

__all__ = [
    "DEFAULT_ADVANCE_M",
    "DEFAULT_PRESENCE_M",
    "FUNCTIONS",
    "DetectorChannel",
    "NemaMap",
    "phase_colour",
]

DEFAULT_ADVANCE_M = 100.0  # advance detector this far upstream of the stop line
DEFAULT_PRESENCE_M = 12.0  # stop-bar presence zone length (about 40 ft, a common loop zone)


FUNCTIONS = ("Presence", "Advance")  # the atspm detector-config functions we write


@dataclass(frozen=True)
class DetectorChannel:
    """One detector: a zone on an approach lane and the phase it calls.

    Attributes:
        channel: the channel number in the log (1 … 128).
        lane: the approach lane id.
        phase: the NEMA phase it calls.
        function: ``"Presence"`` (stop-bar zone, for split failures) or ``"Advance"`` (upstream
            zone, for arrivals on green), as in ``atspm``'s detector configuration.
        near_m: the zone's end nearest the stop line, metres upstream of it.
        far_m: its far end (``far_m > near_m``).
    """

    channel: int
    lane: str
    phase: int
    function: str
    near_m: float
    far_m: float

    def __post_init__(self) -> None:
        if isinstance(self.channel, bool) or not 1 <= int(self.channel) <= 128:
            raise ValueError(f"a detector channel is 1 … 128, got {self.channel!r}")
        if self.function not in FUNCTIONS:
            raise ValueError(f"a detector function is one of {FUNCTIONS}, got {self.function!r}")
        if not (0 <= self.near_m < self.far_m and math.isfinite(self.far_m)):
            raise ValueError(
                f"detector {self.channel}: expected 0 <= near_m < far_m metres, "
                f"got {self.near_m} and {self.far_m}"
            )

    @property
    def length_m(self) -> float:
        return self.far_m - self.near_m


# stage count -> (ring 1, ring 2) phase of each stage; NEMA's dual ring, through phases 2/6 and
# 4/8 either side of the barrier, leading phases 1/5 and 3/7 (NEMA TS 2, section 3.5)
_DUAL_RING = {
    2: ((2, 6), (4, 8)),
    3: ((1, 5), (2, 6), (4, 8)),
    4: ((1, 5), (2, 6), (3, 7), (4, 8)),
}


def _edge(lane: str) -> str:
    """SUMO's lane id is ``<edge>_<index>``; a camera site's lanes are their own approach."""
    head, sep, tail = lane.rpartition("_")
    return head if sep and tail.isdigit() else lane


@dataclass(frozen=True)
class NemaMap:
    """A junction's stages as NEMA phases, and its lanes as detector channels.

    Attributes:
        stage_phases: per stage, the phases it times (two, one per ring, where the program has
            two to four stages; one otherwise).
        link_phase: per signal link, the phase it belongs to (``0``: a link in no phase).
        rings: phase → ring (1 or 2).
        barriers: the phases of each barrier group (concurrency groups), in order.
        detectors: the detector channels.
        red_clearance_s: phase → its red clearance (the all-red after its stage).
        protected: the links some stage shows protected (``G``): their permitted ``g`` is not
            their phase's green (:func:`phase_colour`).
    """

    stage_phases: tuple[tuple[int, ...], ...]
    link_phase: tuple[int, ...]
    rings: Mapping[int, int]
    barriers: tuple[frozenset[int], ...]
    detectors: tuple[DetectorChannel, ...] = ()
    red_clearance_s: Mapping[int, float] = field(default_factory=dict)
    protected: frozenset[int] = frozenset()

    def __post_init__(self) -> None:
        phases = {p for ps in self.stage_phases for p in ps}
        for p in phases:
            if isinstance(p, bool) or not 1 <= p <= 16:
                raise ValueError(f"a NEMA phase is 1 … 16, got {p!r}")
        stray = sorted({p for p in self.link_phase if p} - phases)
        if stray:
            raise ValueError(f"links name phases {stray} that no stage times")
        channels = [d.channel for d in self.detectors]
        if len(set(channels)) != len(channels):
            raise ValueError(f"detector channels must be distinct, got {sorted(channels)}")
        bad = sorted({d.phase for d in self.detectors} - phases)
        if bad:
            raise ValueError(f"detectors call phases {bad} that no stage times")

    @property
    def phases(self) -> tuple[int, ...]:
        return tuple(sorted({p for ps in self.stage_phases for p in ps}))

    def phase_links(self, phase: int) -> tuple[int, ...]:
        return tuple(i for i, p in enumerate(self.link_phase) if p == phase)

    def detector_config(self, device_id: int = 1) -> list[dict[str, Any]]:
        """``atspm``'s detector configuration: ``DeviceId, Phase, Parameter, Function``; the
        stop-bar zones are also the ``Yellow_Red`` detectors (vehicles entering on yellow / red)."""
        functions = [(d, d.function) for d in self.detectors]
        functions += [(d, "Yellow_Red") for d in self.detectors if d.function == "Presence"]
        return [
            {"DeviceId": device_id, "Phase": d.phase, "Parameter": d.channel, "Function": f}
            for d, f in functions
        ]

    def to_dict(self) -> dict[str, Any]:
        return {
            "stage_phases": [list(p) for p in self.stage_phases],
            "link_phase": list(self.link_phase),
            "rings": {str(p): r for p, r in sorted(self.rings.items())},
            "barriers": [sorted(b) for b in self.barriers],
            "red_clearance_s": {str(p): s for p, s in sorted(self.red_clearance_s.items())},
            "protected": sorted(self.protected),
            "detectors": [asdict(d) for d in self.detectors],
        }

    @classmethod
    def from_junction(
        cls,
        junction: Junction,
        *,
        advance_m: float = DEFAULT_ADVANCE_M,
        presence_m: float = DEFAULT_PRESENCE_M,
        lane_lengths_m: Mapping[str, float] | None = None,
    ) -> NemaMap:
        """The default mapping of ``junction``.

        Two to four stages become NEMA's dual ring (:data:`_DUAL_RING`): in each stage the links
        of its first approach (incoming edge) are the ring-1 phase and the other approaches' the
        ring-2 phase; a stage with one approach times its ring-1 phase only. Of four stages, the
        first two share a barrier and so do the last two; in each barrier the stage with fewer
        green links is the leading left turn (phases 1 / 5, 3 / 7), the other the through
        movement (2 / 6, 4 / 8). Five or more stages
        have no ring structure here: stage ``k`` is phase ``k + 1`` in ring 1. A link belongs to
        the phase of the first stage that shows it protected (``G``), else permitted (``g``).

        Each approach lane ``i`` (in the junction's lane order) gets a stop-bar presence zone
        ``0 … presence_m`` on channel ``2i + 1`` and an advance zone ``advance_m … advance_m + 2``
        on channel ``2i + 2`` (the advance zone is pulled in to 80 % of a lane shorter than
        ``lane_lengths_m`` says), both calling the lane's phase.

        >>> from signalsight.control.junction import ConflictMatrix
        >>> m = ConflictMatrix.from_pairs(4, [(0, 1), (0, 3), (2, 1), (2, 3)])
        >>> j = Junction.from_link_stages([0, 1, 0, 1], m, 4, 2, link_lanes=["n_0", "e_0", "s_0",
        ...     "w_0"])
        >>> nema = NemaMap.from_junction(j)
        >>> nema.stage_phases, nema.link_phase
        (((2, 6), (4, 8)), (2, 4, 6, 8))
        >>> [(d.channel, d.lane, d.phase, d.function) for d in nema.detectors[:2]]
        [(1, 'n_0', 2, 'Presence'), (2, 'n_0', 2, 'Advance')]
        """
        if not (math.isfinite(advance_m) and advance_m > presence_m > 0):
            raise ValueError(
                f"expected 0 < presence_m < advance_m, got presence {presence_m} m and "
                f"advance {advance_m} m"
            )
        n = junction.n_stages
        pairs = _DUAL_RING.get(n)
        if n == 4:  # a leading left stage times the odd phases: the one with fewer links
            sizes = [len(s.green_links) for s in junction.stages]
            order = [
                (0, 1) if sizes[0] <= sizes[1] else (1, 0),
                (2, 3) if sizes[2] <= sizes[3] else (3, 2),
            ]
            base = _DUAL_RING[4]
            placed = [base[0]] * 4
            for (left, through), (p_left, p_through) in zip(
                order, (base[:2], base[2:]), strict=True
            ):
                placed[left], placed[through] = p_left, p_through
            pairs = tuple(placed)
        owner: list[int | None] = [None] * junction.n_links
        for want in ("G", "g"):
            for k, stage in enumerate(junction.stages):
                for i, c in enumerate(stage.green):
                    if owner[i] is None and c == want:
                        owner[i] = k
        link_phase = [0] * junction.n_links
        stage_phases: list[tuple[int, ...]] = []
        rings: dict[int, int] = {}
        for k in range(n):
            links = [i for i, s in enumerate(owner) if s == k]
            if pairs is None:
                stage_phases.append((k + 1,))
                rings[k + 1] = 1
                for i in links:
                    link_phase[i] = k + 1
                continue
            edges = list(dict.fromkeys(_edge(junction.link_lanes[i]) for i in links))
            first = set(edges[: max(1, len(edges) // 2)])
            ring1, ring2 = pairs[k]
            used = {ring1}
            for i in links:
                ring2_link = len(edges) > 1 and _edge(junction.link_lanes[i]) not in first
                link_phase[i] = ring2 if ring2_link else ring1
                if ring2_link:
                    used.add(ring2)
            stage_phases.append(tuple(p for p in (ring1, ring2) if p in used))
            rings[ring1], rings[ring2] = 1, 2
        rings = {p: r for p, r in rings.items() if any(p in ps for ps in stage_phases)}
        if pairs is None:
            barriers: tuple[frozenset[int], ...] = tuple(frozenset(ps) for ps in stage_phases)
        else:
            half = {2: 1, 3: 2, 4: 2}[n]
            barriers = (
                frozenset(p for ps in stage_phases[:half] for p in ps),
                frozenset(p for ps in stage_phases[half:] for p in ps),
            )
        red = {p: junction.stages[k].all_red_s for k, ps in enumerate(stage_phases) for p in ps}
        detectors = []
        for i, lane in enumerate(junction.lanes):
            phases = [link_phase[j] for j, ln in enumerate(junction.link_lanes) if ln == lane]
            phase = next((p for p in phases if p), 0)
            if not phase:
                continue
            length = (lane_lengths_m or {}).get(lane, math.inf)
            far_adv = min(advance_m + 2.0, 0.8 * length)
            near_adv = max(far_adv - 2.0, presence_m)
            detectors.append(
                DetectorChannel(2 * i + 1, lane, phase, "Presence", 0.0, min(presence_m, length))
            )
            if far_adv > near_adv:
                detectors.append(
                    DetectorChannel(2 * i + 2, lane, phase, "Advance", near_adv, far_adv)
                )
        protected = frozenset(
            i for st in junction.stages for i, c in enumerate(st.green) if c == "G"
        )
        return cls(
            tuple(stage_phases),
            tuple(link_phase),
            rings,
            barriers,
            tuple(detectors),
            red,
            protected,
        )


def phase_colour(links: str, idx: Sequence[int], protected: Collection[int] = ()) -> str:
    """``G`` if a link of the phase shows green, ``y`` if one shows amber, else ``r``.

    A link that some stage protects (``protected``) is green for its phase only while protected:
    a protected-permitted left's permitted time (``g``) is not its phase's green, as a NEMA
    controller shows it on an overlap, not on the phase.

    >>> phase_colour("gGr", [0], protected={0}), phase_colour("gGr", [0]), phase_colour("yr", [0])
    ('r', 'G', 'y')
    """
    chars = {links[i] for i in idx if i < len(links) and (links[i] != "g" or i not in protected)}
    if chars & GREEN_CHARS:
        return "G"
    if chars & set("yYuo"):
        return "y"
    return "r"
