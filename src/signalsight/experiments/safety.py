"""CLI commands of this area (placeholder until its issue lands)."""

from __future__ import annotations

import typer


def register(*, log_app: typer.Typer) -> None:
    """Add this area's commands to the given typer apps."""
