"""A batch of runs stopped by Ctrl-C or SIGTERM, and what was kept of it."""

from __future__ import annotations

from pathlib import Path

__all__ = ["Interrupted"]


class Interrupted(KeyboardInterrupt):
    """The runs were stopped (Ctrl-C or SIGTERM); the finished ones are kept in ``kept_in``.

    ``Interrupted.last`` is the latest one, for the command line's last words (typer turns any
    ``KeyboardInterrupt`` into exit status 130 and drops the exception).
    """

    last: Interrupted | None = None

    def __init__(self, done: int, total: int, kept_in: Path | None) -> None:
        if kept_in is not None:
            tail = f" (kept in {kept_in}); run the same command again to resume"
        else:
            tail = "; with --out DIR the finished runs are kept and a rerun resumes"
        super().__init__(f"interrupted after {done} of {total} runs{tail}")
        self.done = done
        self.total = total
        self.kept_in = kept_in
        Interrupted.last = self
