"""An independent check of the signal states SUMO displayed.

The guard (:mod:`signalsight.control.guard`) checks every state string before the head shows it,
with its :class:`~signalsight.control.monitor.LinkMonitor`. This module checks again, from the
other end and with code of its own: SUMO writes what its traffic light actually displayed, step by
step (its ``SaveTLSStates`` output), and

* :func:`check_states` judges that sequence against the signal rules, written here from scratch
  (it shares only the junction's conflict data with the guard, never its logic);
* :func:`agree` holds it against what the guard says it showed or observed (its ``shown_log``):
  the same strings in the same order, at the same times within one simulation step.

:func:`write_save_tls_states` writes the additional file that asks SUMO for the record and
:func:`read_tls_states` reads it. The runner does all of this with ``RunConfig(check_tls=True)``
(``signalsight simulate ... --check-tls-states``).

The rules, per link, on SUMO's characters ``r`` (red), ``y`` (amber), ``g`` (permitted green: it
gives way) and ``G`` (protected green):

1. only ``r``, ``y``, ``g``, ``G``, and one character per link;
2. no two conflicting links green together, except a permitted ``g`` beside a foe it yields to;
3. a green (``G``/``g``) never goes straight to red: amber comes between;
4. ``G`` → ``g`` (a protected movement losing its protection) only through amber;
5. amber never returns to a protected ``G``;
6. red never goes to amber (amber follows a green only);
7. an amber lasts at least ``amber_s``;
8. a link turns green only when every conflicting link has been red for at least
   ``all_red_s`` (a foe green beside it is rule 2's business).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

from signalsight.control.junction import ConflictMatrix, Junction

__all__ = [
    "CHARS",
    "agree",
    "check_states",
    "read_tls_states",
    "summarize",
    "write_save_tls_states",
]

CHARS = frozenset("rygG")
_GREEN = frozenset("gG")
# SaveTLSStates writes times to 0.01 s; a rule is met within a millisecond
_EPS = 1e-3
_MAX_LISTED = 20  # problems or disagreements listed one by one; the rest are counted


def write_save_tls_states(tls_id: str, out_xml: Path, path: Path) -> Path:
    """Write the additional file ``path`` asking SUMO to record traffic light ``tls_id``'s
    displayed state to ``out_xml`` (SUMO's ``SaveTLSStates``: one ``<tlsState>`` per simulation
    step). ``out_xml`` is made absolute, since SUMO reads it relative to ``path``."""
    path = Path(path)
    out = Path(out_xml).resolve()
    path.write_text(
        "<additional>\n"
        f'    <timedEvent type="SaveTLSStates" source={quoteattr(tls_id)} '
        f"dest={quoteattr(str(out))}/>\n"
        "</additional>\n",
        encoding="utf-8",
    )
    return path


def read_tls_states(path: Path, tls_id: str) -> list[tuple[float, str]]:
    """``(time, state)`` of traffic light ``tls_id`` from a ``SaveTLSStates`` file, one entry per
    change (SUMO writes every step; a state repeated in the next step is the same display).

    Raises:
        ValueError: the file is missing, is not XML, or is not a ``<tlsStates>`` record.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"SUMO's signal-state record {path} does not exist")
    out: list[tuple[float, str]] = []
    root_seen = False
    try:
        for event, el in ET.iterparse(path, events=("start", "end")):
            if event == "start":
                if not root_seen:
                    root_seen = True
                    if el.tag != "tlsStates":
                        raise ValueError(
                            f"{path} has root <{el.tag}>, expected SUMO's <tlsStates> record"
                        )
                continue
            if el.tag == "tlsState":
                if el.get("id") == tls_id:
                    t = float(el.get("time", "nan"))
                    state = el.get("state", "")
                    if not out or out[-1][1] != state:
                        out.append((t, state))
                el.clear()
    except ET.ParseError as exc:
        raise ValueError(f"{path} does not parse as XML: {exc}") from None
    return out


def _matrix(conflicts: ConflictMatrix | Junction) -> ConflictMatrix:
    return conflicts.conflicts if isinstance(conflicts, Junction) else conflicts


def _permitted(
    foes: Sequence[frozenset[int]], yields: Sequence[frozenset[int]], links: str, i: int, j: int
) -> bool:
    """Links ``i`` and ``j`` are both green in ``links``: may they be?"""
    if j not in foes[i]:
        return True
    return (links[i] == "g" and j in yields[i]) or (links[j] == "g" and i in yields[j])


def check_states(
    states: Iterable[tuple[float, str]],
    conflicts: ConflictMatrix | Junction,
    amber_s: float,
    all_red_s: float,
) -> list[str]:
    """Every breach of the module's rules in a sequence of displayed states, as one line each
    (empty: none). ``states`` are ``(time, state string)`` in time order, each holding from its
    time until the next; a repeated string is no change. The first state has no history: it is
    judged by rules 1 and 2 only."""
    m = _matrix(conflicts)
    foes, yields = m.foes, m.yields
    n = len(foes)
    problems: list[str] = []
    prev: str | None = None
    prev_t = -math.inf
    since = [-math.inf] * n  # when each link's present character began
    for t, links in states:
        if not math.isfinite(t):
            problems.append(f"t={t}: time is not a number")
            continue
        if t < prev_t - _EPS:
            problems.append(f"t={t:g}: time went back from {prev_t:g} s")
        bad = sorted({c for c in links if c not in CHARS})
        if len(links) != n or bad:
            what = f"characters {''.join(bad)!r} outside 'rygG'" if bad else f"{len(links)} links"
            problems.append(f"t={t:g}: {links!r} has {what}, expected {n} of 'rygG'")
            continue  # nothing more to judge in this string; the next is held against the last
        for i in range(n):
            if links[i] not in _GREEN:
                continue
            for j in foes[i]:
                if j > i and links[j] in _GREEN and not _permitted(foes, yields, links, i, j):
                    problems.append(
                        f"t={t:g}: conflicting links {i} and {j} green together "
                        f"({links[i]}{links[j]} in {links!r})"
                    )
        if prev is not None and links != prev:
            for i, (a, b) in enumerate(zip(prev, links, strict=True)):
                if a == b:
                    continue
                if a in _GREEN and b == "r":
                    problems.append(f"t={t:g}: link {i} went {a} -> r without amber")
                if a == "G" and b == "g":
                    problems.append(
                        f"t={t:g}: link {i} went G -> g (protection lost) with no amber"
                    )
                if a == "y" and b == "G":
                    problems.append(f"t={t:g}: link {i} went y -> G")
                if a == "r" and b == "y":
                    problems.append(f"t={t:g}: link {i} went r -> y (amber without a green)")
                if a == "y":
                    held = t - since[i]
                    if held < amber_s - _EPS:
                        problems.append(
                            f"t={t:g}: link {i} amber lasted {held:.2f} s < {amber_s:g} s"
                        )
                if b in _GREEN and a not in _GREEN:
                    for j in sorted(foes[i]):
                        if links[j] in _GREEN:
                            continue  # rule 2 judges foes green beside it
                        red = t - since[j] if prev[j] == "r" else 0.0
                        if links[j] != "r":
                            problems.append(
                                f"t={t:g}: link {i} turned green while foe {j} shows {links[j]}"
                            )
                        elif red < all_red_s - _EPS:
                            problems.append(
                                f"t={t:g}: link {i} turned green {red:.2f} s after foe {j} "
                                f"turned red < {all_red_s:g} s all-red"
                            )
            for i in range(n):
                if links[i] != prev[i]:
                    since[i] = t
        prev, prev_t = links, max(prev_t, t)
    return problems


def agree(
    sumo_states: Sequence[tuple[float, str]],
    guard_states: Sequence[tuple[float, str]],
    step_s: float,
    *,
    end_s: float | None = None,
) -> list[str]:
    """Where the sequence SUMO displayed and the one the guard showed or observed differ (empty:
    they agree): the same strings in the same order, each pair's times within one step
    (``step_s``; the guard observes SUMO's own logic after the step it switched in). Repeats in a
    row are one state on both sides. Guard entries left over at the end from ``end_s`` on were set
    after SUMO's last step, so SUMO never displayed them: they are no disagreement."""
    a = _changes(sumo_states)
    b = _changes(guard_states)
    out: list[str] = []
    for k, ((ta, sa), (tb, sb)) in enumerate(zip(a, b, strict=False)):
        if sa != sb:
            out.append(f"change {k}: SUMO showed {sa!r} at {ta:g} s, the guard {sb!r} at {tb:g} s")
            return out  # one side has a state the other lacks: the rest would all differ
        if abs(ta - tb) > step_s + _EPS:
            out.append(f"change {k}: {sa!r} at {ta:g} s in SUMO, at {tb:g} s in the guard's log")
    extra = b[len(a) :]
    if end_s is not None:
        extra = [(t, s) for t, s in extra if t < end_s - _EPS]
    if len(a) > len(b) or extra:
        side, (t, s) = ("SUMO", a[len(b)]) if len(a) > len(b) else ("the guard", extra[0])
        out.append(
            f"SUMO displayed {len(a)} states, the guard logged {len(b)}: {side} has {s!r} at "
            f"{t:g} s and the other not"
        )
    return out


def _changes(states: Sequence[tuple[float, str]]) -> list[tuple[float, str]]:
    out: list[tuple[float, str]] = []
    for t, s in states:
        if not out or out[-1][1] != s:
            out.append((float(t), s))
    return out


def summarize(
    n_states: int,
    problems: list[str],
    disagreements: list[str] | None,
    *,
    record: Path | None = None,
) -> dict[str, Any]:
    """The run's ``tls_check`` entry: counts and the first problems and disagreements
    (``disagreements`` ``None``: the guard kept no log to compare with)."""
    out: dict[str, Any] = {
        "n_states": n_states,
        "n_problems": len(problems),
        "problems": problems[:_MAX_LISTED],
        "agrees_with_guard": None if disagreements is None else not disagreements,
        "n_disagreements": None if disagreements is None else len(disagreements),
        "disagreements": None if disagreements is None else disagreements[:_MAX_LISTED],
    }
    if record is not None:
        out["record"] = str(record)
    return out
