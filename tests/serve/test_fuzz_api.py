"""A property pass over the OpenAPI spec (schemathesis): whatever anyone sends, no 5xx.

Every operation, the event stream included (bounded by ``max_s``), gets generated requests, each
with one of: no token, a wrong one, a non-ASCII one, a read token, the write token — and
arbitrary ``Authorization``, ``Last-Event-ID``, ``Content-Type`` and ``Content-Length`` headers —
against the demo junction with reads guarded (as beyond loopback), stepped between requests. The
same pass against an injected fault shows it would find one."""

from __future__ import annotations

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis.checks import not_a_server_error

from signalsight.serve.api import RateLimit, Tokens, create_app
from signalsight.serve.config import demo_config
from signalsight.serve.engine import LiveJunction
from signalsight.serve.store import SqliteStore

pytestmark = [pytest.mark.sumo, pytest.mark.slow]

WRITE = "Zq8vR2mXc4TnW7pLd9Hs3KfY6bJa1Ue5"
READ = "k3J9wQ2xN7vB5mT8pR4sL6dF1gH0cZyA"
AUTHS = [
    None,
    "Bearer " + "x" * 32,
    "Bearer \u00b2\u00e9\u00df",
    f"Bearer {READ}",
    f"Bearer {WRITE}",
]
_TEXT = st.text(max_size=40)
HEADERS = st.fixed_dictionaries(
    {},
    optional={
        "Authorization": _TEXT,
        "Last-Event-ID": st.one_of(_TEXT, st.just("9" * 5000), st.just("\u00b2")),
        "Content-Type": st.one_of(_TEXT, st.just("application/json; charset=\u00e9")),
        "Content-Length": st.one_of(st.integers(-5, 10**6).map(str), _TEXT),
    },
)


@pytest.fixture(scope="module")
def engine(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz")
    store = SqliteStore(root / "live.db")
    e = LiveJunction(demo_config(interval_s=5.0), store, workdir=root, speed=0)
    e.advance(60)
    yield e
    e.stop()
    store.close()


def _fuzz(op, engine, examples: int) -> None:
    """Generated requests and headers for one operation; fails on a 5xx."""
    stream = op.path == "/api/v1/stream"

    @given(case=op.as_strategy(), auth=st.sampled_from(AUTHS), extra=HEADERS)
    @settings(max_examples=examples, deadline=None, suppress_health_check=list(HealthCheck))
    def check(case, auth, extra):
        if stream:  # the endless stream, bounded: at most 0.3 s, a few events
            case.query = {**(case.query or {}), "max_s": 0.3, "max_events": 3}
        # any UTF-8 on the wire: its bytes, as the latin-1 text HTTP headers are carried in
        wire = dict(extra)
        if auth is not None:
            wire["Authorization"] = auth
        headers = {k: v.encode("utf-8").decode("latin-1") for k, v in wire.items()}
        try:
            response = case.call(headers=headers)
        except (httpx.LocalProtocolError, ValueError, UnicodeError):
            return  # the client would not send it (a malformed Content-Length ...)
        case.validate_response(response, checks=[not_a_server_error])
        engine.advance(1)  # the junction moves on between requests

    check()


def _pass(app, engine, examples: int) -> list[str]:
    """Every operation of the spec fuzzed; the labels it tried."""
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    tried = []
    for result in schema.get_all_operations():
        op = result.ok()
        tried.append(op.label)
        _fuzz(op, engine, examples)
    return tried


def _app(engine):
    tokens = Tokens(frozenset({WRITE}), frozenset({READ}), {WRITE: "fuzz"}, reads_need_token=True)
    # the failed-token limiter off: a 429 would hide the operations behind it
    return create_app(
        engine, tokens=tokens, rate=RateLimit(burst=10**6), fail_limit=RateLimit(burst=10**9)
    )


def test_no_request_makes_a_server_error(engine):
    # operation by operation with hypothesis: schemathesis' pytest plugin (from_fixture) does
    # not run under pytest 9 (it reads a private attribute pytest dropped)
    tried = _pass(_app(engine), engine, examples=25)
    assert len(tried) >= 16 and any("stream" in t for t in tried)  # every operation


def test_the_pass_finds_an_injected_server_error(engine, monkeypatch):
    def broken(cycles: int = 3) -> dict:
        raise RuntimeError("injected")

    monkeypatch.setattr(engine, "timeline", broken)
    app = _app(engine)
    # the app's exception reaches the pass (a 500 would fail not_a_server_error the same way),
    # with the operation that raised it
    with pytest.raises(Exception, match=r"injected[\s\S]*/api/v1/timeline"):
        _pass(app, engine, examples=10)
