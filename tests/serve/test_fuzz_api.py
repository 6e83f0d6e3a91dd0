"""A property pass over the OpenAPI spec (schemathesis): whatever it sends, no 500.

Every operation but the endless event stream (its bounded form, ``max_events``, is in
``test_api``) gets generated requests, writes with a valid write token so that they reach the
guard and the engine, against the demo junction stepped between operations."""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.checks import not_a_server_error

from signalsight.serve.api import RateLimit, Tokens, create_app
from signalsight.serve.config import demo_config
from signalsight.serve.engine import LiveJunction
from signalsight.serve.store import SqliteStore

pytestmark = [pytest.mark.sumo, pytest.mark.slow]

TOKEN = "f" * 24


@pytest.fixture(scope="module")
def engine(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz")
    store = SqliteStore(root / "live.db")
    e = LiveJunction(demo_config(interval_s=5.0), store, workdir=root, speed=0)
    e.advance(60)
    yield e
    e.stop()
    store.close()


def test_no_request_makes_a_server_error(engine):
    # operation by operation with hypothesis: schemathesis' pytest plugin (from_fixture) does
    # not run under pytest 9 (it reads a private attribute pytest dropped)
    app = create_app(engine, tokens=Tokens(frozenset({TOKEN})), rate=RateLimit(burst=10**6))
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    tried = []
    for result in schema.get_all_operations():
        op = result.ok()
        if op.path == "/api/v1/stream":
            continue
        tried.append(op.label)

        @given(case=op.as_strategy())
        @settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck))
        def check(case):
            response = case.call(headers={"Authorization": f"Bearer {TOKEN}"})
            case.validate_response(response, checks=[not_a_server_error])
            engine.advance(1)  # the junction moves on between requests

        check()
    assert len(tried) >= 12  # every read and write operation was exercised
