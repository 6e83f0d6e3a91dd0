"""``signalsight serve``: parse, call :func:`~signalsight.serve.launch.serve_junction`."""

# no `from __future__ import annotations`: typer reads the option annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

__all__ = ["serve"]

Config = Annotated[
    Path | None,
    typer.Option(
        "--config",
        help="The intersection's TOML file (see examples/serve/); a camera's calibration = "
        "FILE (signalsight camera calibrate) gives its lanes' queues.",
    ),
]
Demo = Annotated[
    bool,
    typer.Option(
        "--demo",
        help="The paper's rings (group 80/20) in SUMO with the synthetic cameras, the vision "
        "sensor and the smart controller.",
    ),
]
Host = Annotated[
    str,
    typer.Option(
        help="Address to bind (loopback by default). Beyond loopback every read needs a read "
        "or write token too (it shows the junction and its camera pictures), unless "
        "--public-read."
    ),
]
PublicRead = Annotated[
    bool,
    typer.Option(
        "--public-read",
        help="Bound beyond loopback, let anyone who reaches the port read without a token "
        "(state, events, plans, camera pictures). Writes still need a write token.",
    ),
]
CertFile = Annotated[
    Path | None,
    typer.Option("--certfile", help="TLS: the server's certificate (PEM); with --keyfile."),
]
KeyFile = Annotated[
    Path | None, typer.Option("--keyfile", help="TLS: the certificate's private key (PEM).")
]
Port = Annotated[int, typer.Option(min=0, max=65535, help="Port (0: any free one).")]
Speed = Annotated[
    float,
    typer.Option(
        help="Control seconds per wall second (simulated sites; 0: as fast as it goes). Video "
        "files play at this speed too."
    ),
]
Db = Annotated[Path, typer.Option(help="The SQLite store (counts per interval, plans, events).")]
TokenFile = Annotated[
    Path | None,
    typer.Option(
        "--token-file",
        help="Tokens: lines 'write TOKEN [NAME]' / 'read TOKEN [NAME]' (NAME is what the "
        "events record for its operator). Or set SIGNALSIGHT_TOKEN (write) / "
        'SIGNALSIGHT_READ_TOKEN. A token needs >= 128 bits: python -c "import secrets; '
        'print(secrets.token_urlsafe(32))". Without one, the API is read-only.',
    ),
]
Interval = Annotated[
    float | None,
    typer.Option(
        help="Seconds of control time per stored count interval (default: the config's "
        "interval_s, 60)."
    ),
]
Duration = Annotated[
    float | None, typer.Option(help="Simulated sites: stop after this much control time (s).")
]
Burst = Annotated[int, typer.Option(min=1, help="Writes allowed at once per token.")]
Head = Annotated[
    str | None,
    typer.Option(
        "--head",
        help="What shows the lights at a camera site: dry-run (records what it would switch) or "
        "ntcip (drives an NTCIP 1202 actuated controller: hold, force-off, omit and vehicle "
        "call per phase; reads its phase status back). Default: the config's [head].kind.",
    ),
]
Target = Annotated[
    str | None,
    typer.Option(
        "--target",
        metavar="HOST:PORT",
        help="--head ntcip: the controller's SNMP address (UDP, e.g. 10.0.0.5:161).",
    ),
]
CommunityFile = Annotated[
    Path | None,
    typer.Option(
        "--community-file",
        help="--head ntcip: a file holding the SNMPv2c community with write access, one line "
        "(chmod 600). The controller runs its own timing when signalsight stops talking "
        "([head].backup_time_s, default 5 s).",
    ),
]


def serve(
    config: Config = None,
    demo: Demo = False,
    host: Host = "127.0.0.1",
    port: Port = 8000,
    speed: Speed = 1.0,
    db: Db = Path("signalsight-live.db"),
    token_file: TokenFile = None,
    interval: Interval = None,
    duration: Duration = None,
    burst: Burst = 5,
    head: Head = None,
    target: Target = None,
    community_file: CommunityFile = None,
    public_read: PublicRead = False,
    certfile: CertFile = None,
    keyfile: KeyFile = None,
) -> None:
    """Run a junction live: cameras in, timing plans out, an API and a dashboard.

    Example: signalsight serve --demo --speed 2  (then open http://127.0.0.1:8000/)

    Example: SIGNALSIGHT_TOKEN=$(cat secret) signalsight serve --config intersection.toml

    Example: signalsight serve --config cameras.toml --head ntcip --target 10.0.0.5:161
    --community-file community.txt  (docs/ntcip.md)

    Example: signalsight serve --config site.toml --host 0.0.0.0 --token-file tokens
    --certfile cert.pem --keyfile key.pem  (reads need a token beyond loopback; HTTPS)
    """
    from signalsight.serve.launch import serve_junction

    serve_junction(
        config,
        demo=demo,
        host=host,
        port=port,
        speed=speed,
        db=db,
        token_file=token_file,
        interval=interval,
        duration=duration,
        burst=burst,
        head=head,
        target=target,
        community_file=community_file,
        public_read=public_read,
        certfile=certfile,
        keyfile=keyfile,
        on_start=lambda line: print(line, file=sys.stderr, flush=True),
    )
