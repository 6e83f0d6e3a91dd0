"""``signalsight serve``: the command line of the live service."""

import os
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    from signalsight.serve.api import Tokens

__all__ = ["load_tokens", "register"]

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


def load_tokens(token_file: Path | None, environ: dict[str, str] | None = None) -> "Tokens":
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


def register(*, app: typer.Typer) -> None:
    @app.command()
    def serve(
        config: Annotated[
            Path | None,
            typer.Option("--config", help="The intersection's TOML file (see examples/serve/)."),
        ] = None,
        demo: Annotated[
            bool,
            typer.Option(
                "--demo",
                help="The paper's rings (group 80/20) in SUMO with the "
                "synthetic cameras, the vision sensor and the smart controller.",
            ),
        ] = False,
        host: Annotated[
            str, typer.Option(help="Address to bind (loopback by default).")
        ] = "127.0.0.1",
        port: Annotated[int, typer.Option(min=0, max=65535, help="Port (0: any free one).")] = 8000,
        speed: Annotated[
            float,
            typer.Option(
                help="Control seconds per wall second (simulated sites; 0: as fast as "
                "it goes). Video files play at this speed too."
            ),
        ] = 1.0,
        db: Annotated[
            Path, typer.Option(help="The SQLite store (counts per interval, plans, events).")
        ] = Path("signalsight-live.db"),
        token_file: Annotated[
            Path | None,
            typer.Option(
                "--token-file",
                help="Tokens: lines 'write TOKEN' / 'read TOKEN'. Or "
                "set SIGNALSIGHT_TOKEN (write) / SIGNALSIGHT_READ_TOKEN. Without one, "
                "the API is read-only.",
            ),
        ] = None,
        interval: Annotated[
            float | None,
            typer.Option(
                help="Seconds of control time per stored count interval (default: "
                "the config's interval_s, 60)."
            ),
        ] = None,
        duration: Annotated[
            float | None,
            typer.Option(help="Simulated sites: stop after this much control time (s)."),
        ] = None,
        burst: Annotated[int, typer.Option(min=1, help="Writes allowed at once per token.")] = 5,
    ) -> None:
        """Run a junction live: cameras in, timing plans out, an API and a dashboard.

        Example: signalsight serve --demo --speed 2  (then open http://127.0.0.1:8000/)

        Example: SIGNALSIGHT_TOKEN=$(cat secret) signalsight serve --config intersection.toml
        """
        import dataclasses
        import logging

        import uvicorn

        from signalsight.serve.api import RateLimit, create_app
        from signalsight.serve.config import demo_config, load_config
        from signalsight.serve.engine import LiveJunction
        from signalsight.serve.store import SqliteStore

        if demo == (config is not None):
            raise ValueError("expected exactly one of --config FILE or --demo")
        tokens = load_tokens(token_file)
        cfg = demo_config() if demo else load_config(config)  # type: ignore[arg-type]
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
        app_ = create_app(engine, tokens=tokens, rate=RateLimit(burst=burst))
        engine.start()
        writes = "writes enabled" if tokens.writes_enabled else "read-only (no token)"
        print(
            f"signalsight serve: {cfg.name} ({engine.site.kind}), run {engine.run_id}, "
            f"db {db}, {writes}; http://{host}:{port}/",
            file=sys.stderr,
            flush=True,
        )
        logging.getLogger("uvicorn.access").setLevel(logging.WARNING)
        server = uvicorn.Server(
            uvicorn.Config(app_, host=host, port=port, log_level="warning", lifespan="off")
        )
        try:
            server.run()
        finally:
            engine.stop()
            store.close()
