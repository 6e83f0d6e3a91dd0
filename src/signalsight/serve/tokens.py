"""The live service's tokens: write and read-only tokens from the environment and a token file,
defaults and short ones refused (:func:`load_tokens`)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from signalsight.serve.api import Tokens

__all__ = ["DEFAULT_TOKENS", "MIN_TOKEN_CHARS", "load_tokens"]

# tokens a service must never run with: empty, placeholders, too short to be secret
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
MIN_TOKEN_CHARS = 16


def _check_token(token: str, where: str) -> str:
    token = token.strip()
    if not token or token.lower() in DEFAULT_TOKENS or len(token) < MIN_TOKEN_CHARS:
        shown = "empty" if not token else "a default or short one"
        raise ValueError(
            f"{where}: expected a secret token of >= {MIN_TOKEN_CHARS} characters for writes, "
            f"got {shown}; refusing to start with writes enabled"
        )
    return token


def load_tokens(token_file: Path | None, environ: dict[str, str] | None = None) -> Tokens:
    """Write and read-only tokens from ``SIGNALSIGHT_TOKEN`` / ``SIGNALSIGHT_READ_TOKEN`` and
    the token file (lines ``write TOKEN`` or ``read TOKEN``; a bare line is a write token)."""
    from signalsight.serve.api import Tokens

    env = os.environ if environ is None else environ
    write: set[str] = set()
    read: set[str] = set()
    if "SIGNALSIGHT_TOKEN" in env:
        write.add(_check_token(env["SIGNALSIGHT_TOKEN"], "SIGNALSIGHT_TOKEN"))
    if "SIGNALSIGHT_READ_TOKEN" in env:
        read.add(_check_token(env["SIGNALSIGHT_READ_TOKEN"], "SIGNALSIGHT_READ_TOKEN"))
    if token_file is not None:
        if not token_file.is_file():
            raise ValueError(f"--token-file: expected a file, got {str(token_file)!r} (not found)")
        for n, line in enumerate(token_file.read_text(encoding="utf-8").splitlines(), 1):
            parts = line.split()
            if not parts or parts[0].startswith("#"):
                continue
            role, token = ("write", parts[0]) if len(parts) == 1 else (parts[0], parts[1])
            if role not in ("write", "read") or len(parts) > 2:
                raise ValueError(
                    f"--token-file line {n}: expected 'write TOKEN', 'read TOKEN' or 'TOKEN'"
                )
            (write if role == "write" else read).add(_check_token(token, f"--token-file line {n}"))
    if write & read:
        raise ValueError("a token may not be both a write and a read-only token")
    return Tokens(frozenset(write), frozenset(read))
