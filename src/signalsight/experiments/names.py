"""A check of chosen names against the known ones, for the library's option values."""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["check_names"]


def check_names(names: Sequence[str], known: Sequence[str], option: str) -> tuple[str, ...]:
    """``names`` as a tuple, each one of ``known``; ``ValueError`` naming ``option`` otherwise.

    >>> check_names(["day"], ("day", "night"), "--conditions")
    ('day',)
    """
    for n in names:
        if n not in known:
            raise ValueError(f"{option}: unknown name {n!r}, expected some of {', '.join(known)}")
    return tuple(names)
