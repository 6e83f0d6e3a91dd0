"""The live service: ``signalsight serve`` — cameras in, timing plans out, over HTTP.

:mod:`~signalsight.serve.config` (the TOML file, checked), :mod:`~signalsight.serve.sites` (a
simulated junction or real cameras, built from the simulation's own classes),
:mod:`~signalsight.serve.engine` (the live loop, snapshots, operator actions),
:mod:`~signalsight.serve.store` (SQLite), :mod:`~signalsight.serve.api` (FastAPI and the
dashboard), :mod:`~signalsight.serve.tokens` (write and read-only tokens),
:mod:`~signalsight.serve.launch` (what the command runs; the command is
:mod:`signalsight.cli.serve`).
"""
