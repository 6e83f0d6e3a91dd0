"""What ``signalsight serve`` runs: a junction live (:func:`serve_junction`) — its configuration
(a TOML file or the demo), the SQLite store, the engine, the API on uvicorn until stopped."""

from __future__ import annotations

import dataclasses
import logging
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["serve_junction"]


def serve_junction(
    config: Path | None = None,
    *,
    demo: bool = False,
    host: str = "127.0.0.1",
    port: int = 8000,
    speed: float = 1.0,
    db: Path = Path("signalsight-live.db"),
    token_file: Path | None = None,
    interval: float | None = None,
    duration: float | None = None,
    burst: int = 5,
    head: str | None = None,
    target: str | None = None,
    community_file: Path | None = None,
    on_start: Callable[[str], None] | None = None,
) -> None:
    """Run the junction of ``config`` (or the demo) and serve its API on ``host:port`` until
    the server stops; ``on_start(line)`` says what runs, once it runs. ``head``, ``target``,
    ``community_file``: the signal head instead of the configuration's (``--head ntcip``).

    Raises:
        ValueError: both or neither of ``config`` and ``demo``, a bad token, configuration,
            interval or duration.
    """
    import uvicorn

    from signalsight.serve.api import RateLimit, create_app
    from signalsight.serve.config import demo_config, load_config, with_head
    from signalsight.serve.engine import LiveJunction
    from signalsight.serve.store import SqliteStore
    from signalsight.serve.tokens import load_tokens

    if demo == (config is not None):
        raise ValueError("expected exactly one of --config FILE or --demo")
    tokens = load_tokens(token_file)
    cfg = demo_config() if demo or config is None else load_config(config)
    cfg = with_head(cfg, head, target=target, community_file=community_file)
    if interval is not None:
        if not interval > 0:
            raise ValueError(f"--interval must be > 0 s, got {interval}")
        cfg = dataclasses.replace(cfg, interval_s=interval)
    if duration is not None:
        if cfg.sumo is None or not duration > 0:
            raise ValueError("--duration takes a time > 0 s and a simulated site")
        cfg = dataclasses.replace(cfg, sumo=dataclasses.replace(cfg.sumo, end_s=duration))
    store = SqliteStore(db)
    workdir = Path(tempfile.mkdtemp(prefix="signalsight-serve-"))
    engine = LiveJunction(cfg, store, workdir=workdir, speed=speed)
    app = create_app(engine, tokens=tokens, rate=RateLimit(burst=burst))
    if cfg.head == "ntcip":
        engine.open()  # a cabinet that does not answer is one line here, before serving
    engine.start()
    if on_start is not None:
        writes = "writes enabled" if tokens.writes_enabled else "read-only (no token)"
        on_start(
            f"signalsight serve: {cfg.name} ({engine.site.kind}), run {engine.run_id}, "
            f"db {db}, {writes}; http://{host}:{port}/"
        )
    logging.getLogger("uvicorn.access").setLevel(logging.WARNING)
    server = uvicorn.Server(
        uvicorn.Config(app, host=host, port=port, log_level="warning", lifespan="off")
    )
    try:
        server.run()
    finally:
        engine.stop()
        store.close()
