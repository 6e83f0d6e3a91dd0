"""The controller's high-resolution event log, in the Indiana / Purdue enumerations.

Traffic engineers read a signal's behaviour from its *hi-res log*: one row per event, a timestamp
to the tenth of a second, an event code and a parameter (a phase or a detector channel), as in
"Indiana Traffic Signal Hi Resolution Data Logger Enumerations" (Sturdevant et al., INDOT / Purdue,
2012, doi:10.4231/K4RN35SH). The columns are those the ``atspm`` package reads:
``TimeStamp, DeviceId, EventId, Parameter``.

signalsight runs *stages* (a junction's green phases of the program); a log speaks NEMA *phases*.
:class:`NemaMap` states the junction's mapping — stage → phases (in two rings, with the barrier,
where the program allows), link → phase, lane → detector channels (a stop-bar presence zone and
an advance zone at a stated distance per approach lane) — and :class:`HiResRecorder` turns what the
head displayed (the per-link string) and what the detectors saw (on / off) into the log's events.
Nothing here knows SUMO or the cameras; :mod:`signalsight.sim.hires` feeds it from a run.
"""

from __future__ import annotations

import csv
import datetime as dt
import math
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from enum import IntEnum, StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any

from signalsight.control.junction import GREEN_CHARS, Junction

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "COLUMNS",
    "DEFAULT_ADVANCE_M",
    "DEFAULT_PRESENCE_M",
    "DEFAULT_START",
    "Code",
    "DetectorChannel",
    "HiResRecorder",
    "NemaMap",
    "Termination",
    "phase_colour",
    "read_hires",
    "read_sidecar",
    "sidecar_path",
    "write_hires",
    "write_sidecar",
]

COLUMNS = ("TimeStamp", "DeviceId", "EventId", "Parameter")
DEFAULT_START = dt.datetime(2026, 1, 5, 7, 0, 0)  # a Monday, 07:00: t = 0 s of a simulated run
DEFAULT_ADVANCE_M = 100.0  # advance detector this far upstream of the stop line
DEFAULT_PRESENCE_M = 12.0  # stop-bar presence zone length (about 40 ft, a common loop zone)
_EPS = 1e-9


class Code(IntEnum):
    """The Indiana enumerations signalsight writes (the parameter in brackets)."""

    PHASE_BEGIN_GREEN = 1  # [phase]
    PHASE_GAP_OUT = 4  # [phase]
    PHASE_MAX_OUT = 5  # [phase]
    PHASE_FORCE_OFF = 6  # [phase]
    PHASE_GREEN_TERMINATION = 7  # [phase]
    PHASE_BEGIN_YELLOW = 8  # [phase]
    PHASE_END_YELLOW = 9  # [phase]
    PHASE_BEGIN_RED_CLEARANCE = 10  # [phase]
    PHASE_END_RED_CLEARANCE = 11  # [phase]
    PHASE_CALL_REGISTERED = 43  # [phase]
    PHASE_CALL_DROPPED = 44  # [phase]
    DETECTOR_OFF = 81  # [detector channel]
    DETECTOR_ON = 82  # [detector channel]


class Termination(StrEnum):
    """Why a green ended: the extension ran out, the maximum green, or the plan's split."""

    GAP_OUT = "gap-out"
    MAX_OUT = "max-out"
    FORCE_OFF = "force-off"

    @property
    def code(self) -> Code:
        return {
            Termination.GAP_OUT: Code.PHASE_GAP_OUT,
            Termination.MAX_OUT: Code.PHASE_MAX_OUT,
            Termination.FORCE_OFF: Code.PHASE_FORCE_OFF,
        }[self]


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

    def lane_phase(self, lane: str) -> int | None:
        for d in self.detectors:
            if d.lane == lane:
                return d.phase
        return None

    def detector_config(self, device_id: int = 1) -> list[dict[str, Any]]:
        """``atspm``'s detector configuration: ``DeviceId, Phase, Parameter, Function``; the
        stop-bar zones are also the ``Yellow_Red`` detectors (vehicles entering on yellow / red)."""
        rows = [
            {
                "DeviceId": device_id,
                "Phase": d.phase,
                "Parameter": d.channel,
                "Function": d.function,
            }
            for d in self.detectors
        ]
        rows += [
            {
                "DeviceId": device_id,
                "Phase": d.phase,
                "Parameter": d.channel,
                "Function": "Yellow_Red",
            }
            for d in self.detectors
            if d.function == "Presence"
        ]
        return rows

    def to_dict(self) -> dict[str, Any]:
        return {
            "stage_phases": [list(p) for p in self.stage_phases],
            "link_phase": list(self.link_phase),
            "rings": {str(p): r for p, r in sorted(self.rings.items())},
            "barriers": [sorted(b) for b in self.barriers],
            "red_clearance_s": {str(p): s for p, s in sorted(self.red_clearance_s.items())},
            "protected": sorted(self.protected),
            "detectors": [
                {
                    "channel": d.channel,
                    "lane": d.lane,
                    "phase": d.phase,
                    "function": d.function,
                    "near_m": d.near_m,
                    "far_m": d.far_m,
                }
                for d in self.detectors
            ],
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


class HiResRecorder:
    """Turns displayed link strings and detector edges into Indiana events.

    Feed it, in time order, :meth:`signal` with each displayed per-link string (every step, or at
    each change) and the reason a green ends, and :meth:`detector` with each detector edge.

    * A phase going green: ``11`` (end of its red clearance, if one was open) then ``1``.
    * A green ending: ``4`` / ``5`` / ``6`` (gap-out, max-out, force-off), ``7``, ``8``.
    * An amber ending: ``9``, ``10``; the red clearance ends (``11``) after the phase's red
      clearance time, or when another phase turns green, whichever is first.
    * Detector on / off: ``82`` / ``81`` with the channel. A phase's call follows its detectors
      (a non-locking call): ``43`` when the first of them turns on, ``44`` when the last turns off.

    Args:
        nema: the junction's phase and detector map.
        device_id: the log's ``DeviceId``.
        start: the wall-clock time of ``t_s = 0``.

    >>> from signalsight.control.junction import ConflictMatrix
    >>> m = ConflictMatrix.from_pairs(2, [(0, 1)])
    >>> nema = NemaMap.from_junction(Junction.from_link_stages([0, 1], m, 4, 2))
    >>> rec = HiResRecorder(nema)
    >>> rec.signal(0.0, "Gr"); rec.signal(20.0, "yr", Termination.MAX_OUT)
    >>> rec.signal(24.0, "rr"); rec.signal(26.0, "rG")
    >>> [(t, int(c), p) for t, c, p in rec.events]  # doctest: +NORMALIZE_WHITESPACE
    [(0.0, 1, 2), (20.0, 5, 2), (20.0, 7, 2), (20.0, 8, 2), (24.0, 9, 2), (24.0, 10, 2),
     (26.0, 11, 2), (26.0, 1, 4)]
    """

    def __init__(
        self, nema: NemaMap, *, device_id: int = 1, start: dt.datetime = DEFAULT_START
    ) -> None:
        self.nema = nema
        self.device_id = int(device_id)
        self.start = start
        self.events: list[tuple[float, Code, int]] = []
        self._links = {p: nema.phase_links(p) for p in nema.phases}
        self._colour: dict[int, str] = {}
        self._red_clear_until: dict[int, float] = {}
        self._on: dict[int, bool] = {}
        self._by_channel = {d.channel: d for d in nema.detectors}
        self._phase_on: dict[int, int] = {}
        self._last_t = {"signal": -math.inf, "detector": -math.inf}

    def _emit(self, t_s: float, code: Code, param: int) -> None:
        self.events.append((t_s, code, int(param)))

    def _close_red_clearances(self, t_s: float, *, all_: bool = False) -> None:
        for p, until in list(self._red_clear_until.items()):
            if all_ or until <= t_s + _EPS:
                self._emit(min(until, t_s), Code.PHASE_END_RED_CLEARANCE, p)
                del self._red_clear_until[p]

    def signal(self, t_s: float, links: str, termination: Termination | None = None) -> None:
        """The head shows ``links`` from ``t_s``; ``termination``: why a green ending now ended
        (a force-off when not said)."""
        self._check_time(t_s, "signal")
        self._close_red_clearances(t_s)
        protected = self.nema.protected
        colours = {p: phase_colour(links, idx, protected) for p, idx in self._links.items()}
        starting = [p for p in self.nema.phases if colours[p] == "G" and self._colour.get(p) != "G"]
        if starting:
            self._close_red_clearances(t_s, all_=True)
        why = termination or Termination.FORCE_OFF
        for p in self.nema.phases:
            old, new = self._colour.get(p), colours[p]
            if old == new:
                continue
            if new == "G":
                self._emit(t_s, Code.PHASE_BEGIN_GREEN, p)
            elif old == "G":
                self._emit(t_s, why.code, p)
                self._emit(t_s, Code.PHASE_GREEN_TERMINATION, p)
                self._emit(t_s, Code.PHASE_BEGIN_YELLOW, p)
                if new == "r":  # no amber shown: a zero-length yellow
                    self._end_yellow(t_s, p)
            elif old == "y" and new == "r":
                self._end_yellow(t_s, p)
            self._colour[p] = new

    def _end_yellow(self, t_s: float, p: int) -> None:
        self._emit(t_s, Code.PHASE_END_YELLOW, p)
        self._emit(t_s, Code.PHASE_BEGIN_RED_CLEARANCE, p)
        self._red_clear_until[p] = t_s + self.nema.red_clearance_s.get(p, 0.0)

    def detector(self, t_s: float, channel: int, on: bool) -> None:
        """Detector ``channel`` turned on (``True``) or off at ``t_s``; repeats are ignored."""
        self._check_time(t_s, "detector")
        d = self._by_channel.get(channel)
        if d is None:
            raise ValueError(
                f"detector channel {channel} is not in the map (channels "
                f"{sorted(self._by_channel)})"
            )
        if self._on.get(channel, False) == bool(on):
            return
        self._on[channel] = bool(on)
        self._emit(t_s, Code.DETECTOR_ON if on else Code.DETECTOR_OFF, channel)
        n = self._phase_on.get(d.phase, 0) + (1 if on else -1)
        self._phase_on[d.phase] = n
        if on and n == 1:
            self._emit(t_s, Code.PHASE_CALL_REGISTERED, d.phase)
        elif not on and n == 0:
            self._emit(t_s, Code.PHASE_CALL_DROPPED, d.phase)

    def _check_time(self, t_s: float, what: str) -> None:
        """Signal and detector events each come in time order (a camera's frame may be a step
        behind the light, so the two streams are merged when the rows are written)."""
        last = self._last_t[what]
        if not math.isfinite(t_s) or t_s < last - _EPS:
            raise ValueError(f"{what} events must come in time order, got {t_s} s after {last} s")
        self._last_t[what] = max(last, t_s)

    def finish(self, t_s: float) -> None:
        """Close what ends by ``t_s`` (the red clearances due by then)."""
        self._close_red_clearances(t_s)

    def rows(self) -> list[tuple[dt.datetime, int, int, int]]:
        """The log's rows, in time order (stable within a tenth of a second)."""
        order = sorted(range(len(self.events)), key=lambda k: (round(self.events[k][0], 1), k))
        return [
            (
                self.start + dt.timedelta(seconds=round(self.events[k][0], 1)),
                self.device_id,
                int(self.events[k][1]),
                self.events[k][2],
            )
            for k in order
        ]

    def frame(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame(self.rows(), columns=list(COLUMNS))


def write_hires(path: str | Path, rows: Iterable[Sequence[Any]] | pd.DataFrame) -> Path:
    """Write a hi-res log: CSV (``.csv``) or Parquet (``.parquet``, needs ``pyarrow``)."""
    import pandas as pd

    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise ValueError(f"a hi-res log is written as .csv or .parquet, got {p.name!r}")
    df = rows if isinstance(rows, pd.DataFrame) else pd.DataFrame(list(rows), columns=list(COLUMNS))
    p.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".parquet":
        try:
            df.to_parquet(p, index=False)
        except ImportError as exc:
            raise ValueError(
                "writing Parquet needs pyarrow: pip install 'signalsight[atspm]', or name a .csv"
            ) from exc
    else:
        out = df.copy()
        out["TimeStamp"] = pd.to_datetime(out["TimeStamp"]).dt.strftime("%Y-%m-%d %H:%M:%S.%f")
        out["TimeStamp"] = out["TimeStamp"].str[:-5]  # tenths of a second, as controllers log
        out.to_csv(p, index=False, quoting=csv.QUOTE_MINIMAL)
    return p


def read_hires(path: str | Path) -> pd.DataFrame:
    """Read a hi-res log (CSV or Parquet) and check its columns and types."""
    import pandas as pd

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"expected a hi-res event log file (.csv or .parquet), got {str(p)!r}")
    try:
        df = pd.read_parquet(p) if p.suffix.lower() == ".parquet" else pd.read_csv(p)
    except (ImportError, ValueError, OSError) as exc:
        raise ValueError(f"{p}: not a readable hi-res log ({exc})") from exc
    missing = [c for c in COLUMNS if c not in df.columns]
    if missing:
        raise ValueError(
            f"{p}: expected the columns {', '.join(COLUMNS)}, got {', '.join(map(str, df.columns))}"
        )
    df = df[list(COLUMNS)].copy()
    try:
        df["TimeStamp"] = pd.to_datetime(df["TimeStamp"])
        for c in COLUMNS[1:]:
            df[c] = df[c].astype("int64")
    except (ValueError, TypeError) as exc:
        raise ValueError(
            f"{p}: expected timestamps and integer DeviceId, EventId, Parameter ({exc})"
        ) from exc
    return df


def sidecar_path(log: str | Path) -> Path:
    """The map beside a log: ``run.csv`` → ``run.nema.json``."""
    p = Path(log)
    return p.with_name(p.stem + ".nema.json")


def write_sidecar(
    log: str | Path,
    nema: NemaMap,
    *,
    device_id: int = 1,
    start: dt.datetime = DEFAULT_START,
    lane_speed_ms: Mapping[str, float] | None = None,
    source: str = "",
    truth: Mapping[str, Any] | None = None,
) -> Path:
    """Write the log's map: the phases and detector channels, ``atspm``'s detector config, each
    detector lane's speed limit (the advance detector's travel time to the stop line) and, for a
    simulated run, the simulator's truth of the measures (``signalsight atspm`` then prints the
    cross-check)."""
    import json

    path = sidecar_path(log)
    doc = {
        "format": "signalsight hi-res map 1",
        "source": source,
        "device_id": device_id,
        "start": start.isoformat(),
        "nema": nema.to_dict(),
        "detector_config": nema.detector_config(device_id),
        "lane_speed_ms": dict(lane_speed_ms or {}),
    }
    if truth is not None:
        doc["truth"] = dict(truth)
    path.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    return path


def read_sidecar(path: str | Path) -> dict[str, Any]:
    """Read a log's map (see :func:`write_sidecar`), with one-line errors."""
    import json

    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{p}: expected a signalsight hi-res map (JSON), got {exc}") from exc
    if not isinstance(doc, dict) or "detector_config" not in doc:
        raise ValueError(f"{p}: expected a signalsight hi-res map with 'detector_config'")
    return doc
