"""What ``signalsight serve`` runs: a junction live (:func:`serve_junction`) — its configuration
(a TOML file or the demo), the SQLite store, the engine, the API on uvicorn until stopped."""

from __future__ import annotations

import contextlib
import dataclasses
import ipaddress
import logging
import signal
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from signalsight.serve.api import Tokens

__all__ = ["is_loopback", "read_access", "serve_junction"]


def is_loopback(host: str) -> bool:
    """Whether ``host`` binds this machine only (127.0.0.0/8, ::1, ``localhost``).

    >>> is_loopback("127.0.0.1"), is_loopback("::1"), is_loopback("0.0.0.0"), is_loopback("pi")
    (True, True, False, False)
    """
    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False  # a host name: not known to stay on this machine


def read_access(tokens: Tokens, host: str, public_read: bool) -> Tokens:
    """``tokens`` with reads guarded where ``host`` is beyond loopback; a one-line ``ValueError``
    there when no token could read and ``public_read`` was not given."""
    if is_loopback(host) or public_read:
        return tokens
    if not (tokens.read or tokens.write):
        raise ValueError(
            f"--host {host} serves beyond this machine and reads would be open to anyone who "
            "reaches the port (state, events, camera pictures): give a read token "
            "(SIGNALSIGHT_READ_TOKEN or --token-file 'read TOKEN NAME'), or --public-read"
        )
    return dataclasses.replace(tokens, reads_need_token=True)


def _tls(certfile: Path | None, keyfile: Path | None) -> dict[str, Any]:
    if (certfile is None) != (keyfile is None):
        raise ValueError("--certfile and --keyfile go together: give both for HTTPS, or neither")
    if certfile is None or keyfile is None:
        return {}
    for flag, path in (("--certfile", certfile), ("--keyfile", keyfile)):
        if not path.is_file():
            raise ValueError(f"{flag}: expected a PEM file, got {str(path)!r} (not found)")
    import ssl

    try:  # a bad pair is one line here, not a traceback from the server
        ssl.create_default_context(ssl.Purpose.CLIENT_AUTH).load_cert_chain(certfile, keyfile)
    except (ssl.SSLError, OSError) as exc:
        raise ValueError(
            f"--certfile {certfile} / --keyfile {keyfile}: not a certificate and its key ({exc})"
        ) from None
    return {"ssl_certfile": str(certfile), "ssl_keyfile": str(keyfile)}


def _server_class() -> type:
    import uvicorn

    class Server(uvicorn.Server):
        """uvicorn's server, which re-raises a SIGTERM / SIGINT it caught once it has stopped,
        killing the process before the control process is told to stop: here the signals are
        held (``held_signals``) and raised after :meth:`ControlProcess.stop`."""

        held_signals: tuple[int, ...] = ()

        @contextlib.contextmanager
        def capture_signals(self) -> Any:
            with super().capture_signals():
                try:
                    yield
                finally:
                    captured = getattr(self, "_captured_signals", [])
                    self.held_signals = tuple(captured)
                    captured.clear()

    return Server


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
    public_read: bool = False,
    certfile: Path | None = None,
    keyfile: Path | None = None,
    on_start: Callable[[str], None] | None = None,
) -> None:
    """Run the junction of ``config`` (or the demo) and serve its API on ``host:port`` until
    the server stops; ``on_start(line)`` says what runs, once it runs. ``head``, ``target``,
    ``community_file``: the signal head instead of the configuration's (``--head ntcip``).
    Bound beyond loopback, reads need a token unless ``public_read``; ``certfile`` and
    ``keyfile`` serve HTTPS.

    Raises:
        ValueError: both or neither of ``config`` and ``demo``, a bad token, configuration,
            interval or duration; a bind beyond loopback with no token to read with and no
            ``public_read``; one of ``certfile`` / ``keyfile`` without the other, or a missing
            one.
    """
    import uvicorn

    from signalsight.serve.api import RateLimit, create_app
    from signalsight.serve.config import demo_config, load_config, with_head
    from signalsight.serve.process import ControlProcess
    from signalsight.serve.tokens import load_tokens

    if demo == (config is not None):
        raise ValueError("expected exactly one of --config FILE or --demo")
    tokens = load_tokens(token_file)
    tokens = read_access(tokens, host, public_read)
    tls = _tls(certfile, keyfile)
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
    if not (speed >= 0 and speed < float("inf")):
        raise ValueError(f"--speed must be >= 0 (0: as fast as possible), got {speed}")
    workdir = Path(tempfile.mkdtemp(prefix="signalsight-serve-"))
    # the junction in a process of its own: no request can slow its ticks, and a crashed API
    # leaves the signal running (signalsight.serve.process)
    engine = ControlProcess(cfg, db, workdir=workdir, speed=speed, open_first=cfg.head == "ntcip")
    engine.start()  # a cabinet that does not answer, a db another junction holds: one line here
    app = create_app(engine, tokens=tokens, rate=RateLimit(burst=burst))
    if on_start is not None:
        writes = "writes enabled" if tokens.writes_enabled else "read-only (no token)"
        reads = "reads need a token" if tokens.reads_need_token else "reads open"
        if public_read and not is_loopback(host):
            reads = "reads open to anyone who reaches the port (--public-read)"
        scheme = "https" if tls else "http"
        on_start(
            f"signalsight serve: {cfg.name} ({engine.site.kind}), run {engine.run_id}, "
            f"db {db}, control process {engine.pid}, {writes}, {reads}; "
            f"{scheme}://{host}:{port}/"
        )
    logging.getLogger("uvicorn.access").setLevel(logging.WARNING)
    server = _server_class()(
        uvicorn.Config(app, host=host, port=port, log_level="warning", lifespan="off", **tls)
    )
    try:
        server.run()
    finally:
        engine.stop()  # the control process closes its interval and its site
    for sig in server.held_signals:  # then die of the signal, as uvicorn would have
        signal.raise_signal(sig)
