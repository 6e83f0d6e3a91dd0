"""The live service's tokens: write and read-only tokens from the environment and a token file,
each named, weak ones refused (:func:`load_tokens`, :func:`token_bits`).

A token must carry at least :data:`MIN_TOKEN_BITS` bits: it is printable ASCII, and its length
times the bits of the smallest character set it is drawn from (hex, digits, letters, letters and
digits, printable) reaches 128, with no short pattern repeated and no character taking more than a
quarter of it. ``python -c "import secrets; print(secrets.token_urlsafe(32))"`` makes one (256
bits).

An operator is named by the token's *name* in the token file (``write TOKEN alice``); events and
plans record that name, never any part of the token.
"""

from __future__ import annotations

import math
import os
import string
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from signalsight.serve.api import Tokens

__all__ = ["DEFAULT_TOKENS", "MIN_TOKEN_BITS", "load_tokens", "token_bits"]

# tokens a service must never run with: placeholders anyone would guess
DEFAULT_TOKENS = frozenset(
    {
        "changeme",
        "change-me",
        "token",
        "secret",
        "password",
        "admin",
        "signalsight",
        "default",
        "test",
        "example",
    }
)
MIN_TOKEN_BITS = 128
_MAKE = 'python -c "import secrets; print(secrets.token_urlsafe(32))"'
_SETS = (
    set(string.hexdigits.lower()),
    set(string.hexdigits.upper()),
    set(string.digits),
    set(string.ascii_lowercase),
    set(string.ascii_uppercase),
    set(string.ascii_letters),
    set(string.ascii_letters + string.digits),
    set(string.ascii_letters + string.digits + "-_"),
    set(string.printable.strip()),
)


def token_bits(token: str) -> float:
    """The bits a token can carry at most: 0 for a non-ASCII, repeated or lopsided one, else its
    length times log2 of the smallest character set that holds it.

    >>> token_bits("a" * 40), token_bits("abcd" * 10), round(token_bits("0123456789abcdef" * 2))
    (0.0, 0.0, 0)
    >>> round(token_bits("Zq8vR2mXc4TnW7pLd9Hs3KfY6bJa1Ue5"))
    191
    """
    if not token or not all(c in string.printable.strip() for c in token):
        return 0.0
    n = len(token)
    for period in range(1, n // 2 + 1):  # a pattern repeated: its own bits only
        if n % period == 0 and token[:period] * (n // period) == token:
            return 0.0
    if max(Counter(token).values()) > max(2, n // 4):
        return 0.0
    chars = set(token)
    size = min(len(s) for s in _SETS if chars <= s)
    return n * math.log2(size)


def _check_token(token: str, where: str) -> str:
    token = token.strip()
    refuse = f"refusing to start with it; make one with {_MAKE}"
    if not token:
        raise ValueError(f"{where}: expected a token, got an empty one; {refuse}")
    if token.lower() in DEFAULT_TOKENS:
        raise ValueError(f"{where}: expected a secret token, got a default one; {refuse}")
    bits = token_bits(token)
    if bits < MIN_TOKEN_BITS:
        raise ValueError(
            f"{where}: expected a random token of >= {MIN_TOKEN_BITS} bits (printable ASCII, "
            f"no repeats), got one of at most {bits:.0f} bits; {refuse}"
        )
    return token


def load_tokens(token_file: Path | None, environ: dict[str, str] | None = None) -> Tokens:
    """Write and read-only tokens from ``SIGNALSIGHT_TOKEN`` / ``SIGNALSIGHT_READ_TOKEN`` and
    the token file (lines ``write TOKEN [NAME]`` or ``read TOKEN [NAME]``; a bare ``TOKEN`` is a
    write token), each with the name the events record (default: where it came from)."""
    from signalsight.serve.api import Tokens

    env = os.environ if environ is None else environ
    write: set[str] = set()
    read: set[str] = set()
    names: dict[str, str] = {}

    def add(role: str, token: str, name: str, where: str) -> None:
        token = _check_token(token, where)
        (write if role == "write" else read).add(token)
        names[token] = name

    for var, role in (("SIGNALSIGHT_TOKEN", "write"), ("SIGNALSIGHT_READ_TOKEN", "read")):
        if var in env:
            add(role, env[var], var, var)
    if token_file is not None:
        if not token_file.is_file():
            raise ValueError(f"--token-file: expected a file, got {str(token_file)!r} (not found)")
        for n, line in enumerate(token_file.read_text(encoding="utf-8").splitlines(), 1):
            parts = line.split()
            if not parts or parts[0].startswith("#"):
                continue
            if len(parts) == 1:
                role, token, name = "write", parts[0], f"token-file line {n}"
            else:
                role, token = parts[0], parts[1]
                name = parts[2] if len(parts) == 3 else f"token-file line {n}"
            if role not in ("write", "read") or len(parts) > 3:
                raise ValueError(
                    f"--token-file line {n}: expected 'write TOKEN [NAME]', 'read TOKEN [NAME]' "
                    "or 'TOKEN'"
                )
            add(role, token, name, f"--token-file line {n}")
    if write & read:
        raise ValueError("a token may not be both a write and a read-only token")
    return Tokens(frozenset(write), frozenset(read), names)
