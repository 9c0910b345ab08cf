"""The config API's HTTP limits as ASGI middleware and settings (the server-side protocol guards are
attacked on the running API in tests/integration/hostile/test_hostile_http_limits.py)."""

from __future__ import annotations

import asyncio
import json

import pytest
from campus_config_api.adapters.http_server import HttpLimits, HttpLimitStats, LimitedH11Protocol, limited_h11
from campus_config_api.http import BodySizeLimitMiddleware, HeaderCountLimitMiddleware
from campus_config_api.settings import ConfigApiSettings
from pydantic import ValidationError
from starlette.types import Message, Receive, Scope, Send


async def _ok_app(scope: Scope, receive: Receive, send: Send) -> None:
    await receive()
    await send({"type": "http.response.start", "status": 200, "headers": []})
    await send({"type": "http.response.body", "body": b"ok"})


def _scope(headers: int) -> Scope:
    return {
        "type": "http",
        "method": "POST",
        "path": "/api/v1/cameras",
        "headers": [(b"x-h%d" % i, b"v") for i in range(headers)],
    }


async def _call(app: object, scope: Scope, receive: Receive) -> list[Message]:
    sent: list[Message] = []

    async def send(message: Message) -> None:
        sent.append(message)

    await app(scope, receive, send)  # type: ignore[operator]
    return sent


async def _one_body() -> Message:
    return {"type": "http.request", "body": b"{}", "more_body": False}


async def test_too_many_header_fields_are_a_431_problem() -> None:
    app = HeaderCountLimitMiddleware(_ok_app, max_headers=10)
    refused = await _call(app, _scope(11), _one_body)
    assert refused[0]["status"] == 431
    problem = json.loads(refused[1]["body"])
    assert problem["status"] == 431
    assert problem["type"].endswith("too-many-headers")
    assert "10 header fields" in problem["detail"]
    assert (await _call(app, _scope(10), _one_body))[0]["status"] == 200


async def test_a_body_that_does_not_arrive_is_a_408_problem() -> None:
    async def never() -> Message:
        await asyncio.Event().wait()
        raise AssertionError("unreachable")

    app = BodySizeLimitMiddleware(_ok_app, max_bytes=1024, timeout_s=0.05)
    refused = await _call(app, _scope(1), never)
    assert refused[0]["status"] == 408
    assert json.loads(refused[1]["body"])["type"].endswith("body-timeout")
    assert (await _call(app, _scope(1), _one_body))[0]["status"] == 200


def test_the_http_limits_have_sane_defaults_and_bounds() -> None:
    s = ConfigApiSettings()
    assert 4096 <= s.http_max_header_bytes <= 65536
    assert s.http_max_headers == 100
    assert 0 < s.http_header_timeout_s <= 30
    assert 0 < s.http_keep_alive_s <= s.http_header_timeout_s
    with pytest.raises(ValidationError, match="http_max_header_bytes"):
        ConfigApiSettings(http_max_header_bytes=100 * 1024 * 1024)
    with pytest.raises(ValidationError, match="http_header_timeout_s"):
        ConfigApiSettings(http_header_timeout_s=0)


def test_the_protocol_class_carries_its_limits() -> None:
    limits = HttpLimits(max_head_bytes=8192, head_timeout_s=2.0, max_connections=3)
    stats = HttpLimitStats()
    cls = limited_h11(limits, stats)
    assert issubclass(cls, LimitedH11Protocol)
    assert cls.limits is limits
    assert cls.stats is stats
    assert stats.as_stats() == {
        "http_heads_too_large": 0.0,
        "http_head_timeouts": 0.0,
        "http_connections_refused": 0.0,
    }
