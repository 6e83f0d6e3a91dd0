"""Command-line text turned into values: ``KEY=VALUE`` pairs, seed lists, comma lists, greens.

The command bodies parse here and hand typed values (tuples, dicts) to the library, which never
sees command-line text. Each parser raises ``ValueError`` naming the option, so that a bad value
is one line on stderr (``signalsight.cli.main``) and never a traceback.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

__all__ = [
    "parse_amounts",
    "parse_floats",
    "parse_greens",
    "parse_ints",
    "parse_named_pairs",
    "parse_pairs",
    "parse_seeds",
    "parse_settings",
    "parse_size",
    "parse_words",
    "split_names",
]


def parse_pairs(items: Sequence[str] | None, flag: str) -> tuple[tuple[str, Any], ...]:
    """``KEY=VALUE`` options; values as JSON (numbers, booleans, lists), else text (paths).

    >>> parse_pairs(["hold_s=8", "cfg=a.cfg"], "--x")
    (('hold_s', 8), ('cfg', 'a.cfg'))
    """
    pairs = []
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep or not key.strip().isidentifier():
            raise ValueError(f"{flag} expects KEY=VALUE, got {item!r}")
        try:
            parsed: Any = json.loads(value)
        except json.JSONDecodeError:
            parsed = value.strip()
        pairs.append((key.strip(), parsed))
    return tuple(pairs)


def parse_named_pairs(
    items: Sequence[str] | None, flag: str, hint: str = ""
) -> tuple[tuple[str, str, Any], ...]:
    """``NAME:KEY=VALUE`` options as ``(name, key, value)``; values as in :func:`parse_pairs`;
    ``hint`` follows the expected form in the error (" with NAME one of --controllers").

    >>> parse_named_pairs(["sotl:theta=6"], "--controller-option")
    (('sotl', 'theta', 6),)
    """
    out = []
    for item in items or ():
        name, sep, pair = item.partition(":")
        key, eq, _ = pair.partition("=")
        if not sep or not name.strip() or not eq or not key.strip().isidentifier():
            raise ValueError(f"{flag} expects NAME:KEY=VALUE{hint}, got {item!r}")
        ((key, value),) = parse_pairs([pair], flag)
        out.append((name.strip(), key, value))
    return tuple(out)


def parse_settings(items: Sequence[str]) -> dict[str, Any]:
    """``["warmup_s=30", "method=knn"]`` -> ``{"warmup_s": 30, "method": "knn"}`` (JSON values
    where they parse, else strings).

    >>> parse_settings(["warmup_s=30", "method=knn", "letterbox=true"])
    {'warmup_s': 30, 'method': 'knn', 'letterbox': True}
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip().isidentifier():
            raise ValueError(f"--set expects KEY=VALUE, got {item!r}")
        try:
            out[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            out[key.strip()] = value
    return out


def parse_greens(text: str | None) -> tuple[float, ...] | None:
    """``--greens 'A,B[,C...]'``: green times > 0 s, one per stage (``None``: not given).

    >>> parse_greens("25.3,25.4")
    (25.3, 25.4)
    """
    if text is None:
        return None
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise ValueError(
            f"--greens expects numbers, one per stage, like '25.3,25.4', got {text!r}"
        ) from None
    if len(values) < 2 or not all(math.isfinite(v) and v > 0 for v in values):
        raise ValueError(
            f"--greens expects green times > 0 s, one per stage, like '25.3,25.4', got {text!r}"
        )
    return values


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0-3"`` -> ``(0, 1, 2, 3)``; ``"0,5,7"``; mixes like ``"0-1,9"``.

    >>> parse_seeds("0-2,7")
    (0, 1, 2, 7)
    """
    out: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
                if b < a:
                    raise ValueError
                out.extend(range(a, b + 1))
            elif part:
                out.append(int(part))
    except ValueError:
        raise ValueError(f"--seeds expects e.g. '0-3' or '0,2,5', got {text!r}") from None
    if not out:
        raise ValueError(f"--seeds expects at least one seed, got {text!r}")
    return tuple(dict.fromkeys(out))


def parse_size(text: str, option: str) -> tuple[int, int]:
    """``"448x256"`` -> ``(448, 256)``: a width and a height in pixels, both > 0.

    >>> parse_size("640X352", "--input")
    (640, 352)
    """
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() and int(p) > 0 for p in parts):
        raise ValueError(f"{option} expects WIDTHxHEIGHT in pixels, like '448x256', got {text!r}")
    return int(parts[0]), int(parts[1])


def parse_floats(text: str, option: str) -> tuple[float, ...]:
    """``"2,5,10"`` -> ``(2.0, 5.0, 10.0)``."""
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ValueError(f"{option} expects comma-separated numbers, got {text!r}") from None


def parse_ints(text: str, option: str) -> tuple[int, ...]:
    """``"0,1,2"`` or ``"0-4"`` -> integers (repeats kept, an empty list allowed).

    >>> parse_ints("0-2,5", "--seeds")
    (0, 1, 2, 5)
    """
    out: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part[1:]:
                a, b = part.split("-", 1)
                out.extend(range(int(a), int(b) + 1))
            elif part:
                out.append(int(part))
    except ValueError:
        raise ValueError(f"{option} expects integers like '0,1,2' or '0-4', got {text!r}") from None
    return tuple(out)


def parse_words(text: str) -> tuple[str, ...]:
    """``"day, night,"`` -> ``("day", "night")``."""
    return tuple(x.strip() for x in text.split(",") if x.strip())


def split_names(text: str, known: Sequence[str] | None, option: str) -> tuple[str, ...]:
    """A non-empty comma list of names, each one of ``known`` (``None``: checked later, by the
    library that knows them)."""
    from signalsight.experiments.names import check_names

    names = parse_words(text)
    if not names:
        raise ValueError(f"{option} expects a comma-separated list, got {text!r}")
    return names if known is None else check_names(names, known, option)


def parse_amounts(text: str) -> tuple[int, ...]:
    """``--amounts 20,100,300``: whole vehicle amounts on the calibration ring."""
    try:
        amounts = tuple(int(part) for part in text.replace(" ", "").split(",") if part)
    except ValueError as exc:
        raise ValueError(
            f"--amounts expects comma-separated whole vehicle amounts like 20,100,300, got {text!r}"
        ) from exc
    if not amounts:
        raise ValueError(f"--amounts expects at least one vehicle amount, got {text!r}")
    return amounts
