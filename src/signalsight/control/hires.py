"""The controller's high-resolution event log, in the Indiana / Purdue enumerations.

Traffic engineers read a signal's behaviour from its *hi-res log*: one row per event, a timestamp
to the tenth of a second, an event code and a parameter (a phase or a detector channel), as in
"Indiana Traffic Signal Hi Resolution Data Logger Enumerations" (Sturdevant et al., INDOT / Purdue,
2012, doi:10.4231/K4RN35SH). The columns are those the ``atspm`` package reads:
``TimeStamp, DeviceId, EventId, Parameter``.

A log speaks NEMA phases: :class:`~signalsight.control.nema.NemaMap` states the junction's
mapping, and :class:`HiResRecorder` turns what the head displayed (the per-link string) and what
the detectors saw (on / off) into the log's events. Nothing here knows SUMO or the cameras;
:mod:`signalsight.sim.hires` feeds it from a run, the live engine from the service.
"""

from __future__ import annotations

import csv
import datetime as dt
import math
from collections.abc import Iterable, Mapping, Sequence
from enum import IntEnum, StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any

from signalsight.control.nema import NemaMap, phase_colour
from signalsight.control.state import Interval, SignalState

if TYPE_CHECKING:
    import pandas as pd

    from signalsight.control.guard import SignalGuard

__all__ = [
    "COLUMNS",
    "DEFAULT_START",
    "SIDECAR_FORMAT",
    "Code",
    "HiResRecorder",
    "Termination",
    "green_termination",
    "read_hires",
    "read_sidecar",
    "sidecar_doc",
    "sidecar_path",
    "write_hires",
    "write_sidecar",
]

COLUMNS = ("TimeStamp", "DeviceId", "EventId", "Parameter")
SIDECAR_FORMAT = "signalsight hi-res map 1"  # the map beside a log (and on /api/v1/nema)
DEFAULT_START = dt.datetime(2026, 1, 5, 7, 0, 0)  # a Monday, 07:00: t = 0 s of a simulated run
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


def green_termination(
    before: SignalState, after: SignalState, t_s: float, guard: SignalGuard, *, planned: bool
) -> Termination | None:
    """Why the green of ``before`` ended at ``t_s`` (``None`` if it did not: ``after`` is still
    that green, or ``before`` was no green): at ``guard``'s deadline for it (its maximum) a
    max-out; earlier, by a timing plan (``planned``) a force-off, else on demand a gap-out."""
    if before.interval is not Interval.GREEN or after.is_green(before.stage):
        return None
    if (
        t_s >= guard.green_deadline_s(before) - 1e-6
    ):  # the sequencer ends a green at its deadline, to the step
        return Termination.MAX_OUT
    return Termination.FORCE_OFF if planned else Termination.GAP_OUT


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

    >>> from signalsight.control.junction import ConflictMatrix, Junction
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


def sidecar_doc(
    nema: NemaMap,
    *,
    device_id: int = 1,
    start: dt.datetime = DEFAULT_START,
    lane_speed_ms: Mapping[str, float] | None = None,
    source: str = "",
    truth: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """A log's map: the phases and detector channels, ``atspm``'s detector config, each detector
    lane's speed limit (the advance detector's travel time to the stop line) and, for a
    simulated run, the simulator's truth of the measures (``signalsight atspm`` then prints the
    cross-check)."""
    doc: dict[str, Any] = {
        "format": SIDECAR_FORMAT,
        "source": source,
        "device_id": device_id,
        "start": start.isoformat(),
        "nema": nema.to_dict(),
        "detector_config": nema.detector_config(device_id),
        "lane_speed_ms": dict(lane_speed_ms or {}),
    }
    if truth is not None:
        doc["truth"] = dict(truth)
    return doc


def write_sidecar(log: str | Path, nema: NemaMap, **doc: Any) -> Path:
    """Write :func:`sidecar_doc` (its keyword arguments) beside ``log``."""
    import json

    path = sidecar_path(log)
    path.write_text(json.dumps(sidecar_doc(nema, **doc), indent=1) + "\n", encoding="utf-8")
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
