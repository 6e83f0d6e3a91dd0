"""The ``signalsight`` command: :data:`app` (typer) and :func:`main` (the console script).

One module per command group (``reproduce``, ``simulate``, ``evaluate`` ...), each command thin:
parse, call one library function, print; the shared options in :mod:`.options`.
"""

from signalsight.cli.app import app, main

__all__ = ["app", "main"]
