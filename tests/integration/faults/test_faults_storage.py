"""Storage servers failing under running services (processes): Redis restarted (reid galleries, the config
service's status table) and PostgreSQL unreachable for a while (config service writes refused with a clear
503 problem, then accepted again; no config change lost or published twice under a wrong revision).

The InfluxDB-protocol outage is tested with the ingest service (tests/integration/ingest/).
"""

from __future__ import annotations

import asyncio
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, TypeVar

import httpx
import pytest

from tests.integration.faults import feeds
from tests.integration.faults.procs import (
    START_S,
    Observer,
    Processes,
    ServiceProcess,
    observing,
    online_since,
    service_env,
    start_config_api,
    wait_http,
)
from tests.support.eventually import eventually_async
from tests.support.servers import Mosquitto, OidcProvider, Postgres, Redis

pytestmark = pytest.mark.integration

ServerT = TypeVar("ServerT", Mosquitto, Redis, Postgres)


class StartServer(Protocol):
    """The ``start_server`` fixture: starts a private server and returns it (stopped after the test)."""

    def __call__(self, server: ServerT) -> ServerT: ...


API = "/api/v1"
#: Seconds an outage lasts in these tests (long enough for every service to notice).
OUTAGE_S = 3.0


def start_reid(processes: Processes, broker: Mosquitto, root: str, redis_url: str) -> ServiceProcess:
    instance = f"reid-{uuid.uuid4().hex[:6]}"
    env = service_env(
        "reid",
        port=broker.port,
        topic_root=root,
        instance=instance,
        REDIS_URL=redis_url,
        REDIS_PREFIX=f"t{instance[-6:]}",
        REDIS_TIMEOUT_S="1",
        SHARE_GROUP=f"g{instance[-6:]}",
        MQTT__CLIENT_ID=f"campus-{instance}",
        MQTT__SESSION_EXPIRY_S="600",
    )
    return processes.start("reid", env, instance)


async def exit_then_entry(
    obs: Observer, pair: int, reid: ServiceProcess | None = None, between: Callable[[], Any] | None = None
) -> None:
    """Publish pair ``pair``'s exit; with ``reid``, wait until it stored it, then run ``between``; then
    publish the entry."""
    await obs.bus.publish(obs.topics.handoffs("west"), feeds.handoff("exit", pair))
    if reid is not None:
        for _ in range(100):
            if (await obs.ping("reid", reid.instance)).stats["exits"] >= 1:
                break
        else:
            raise AssertionError(f"the exit was not stored\n{reid.log_tail()}")
    if between is not None:
        await asyncio.to_thread(between)
    await obs.bus.publish(obs.topics.handoffs("east"), feeds.handoff("entry", pair))


async def test_redis_restart_reid_keeps_matching_and_config_api_keeps_status(
    start_server: StartServer,
    mosquitto: Mosquitto,
    topic_prefix: str,
    processes: Processes,
    oidc: OidcProvider,
    tmp_path: Path,
) -> None:
    redis = start_server(Redis())
    reid = start_reid(processes, mosquitto, topic_prefix, redis.url(1))
    api, base = start_config_api(
        processes, mosquitto, topic_prefix, f"sqlite+aiosqlite:///{tmp_path / 'cfg.db'}", redis.url(2), oidc
    )
    async with observing(mosquitto.port, topic_prefix) as obs:
        await obs.until(lambda s: online_since(s, "reid", reid.instance, None), START_S, reid.log_tail())
        await wait_http(base, api)
        # an exit stored before the restart is matched by an entry after it (Redis saved and reloaded it)
        await exit_then_entry(obs, 0, reid, between=redis.restart)
        await obs.until(lambda s: len(s.identities) >= 1, 20.0, f"identity after restart\n{reid.log_tail()}")
        assert obs.seen.identities[0].matched, obs.seen.identities[0]
        # the config service's status table (in Redis) is written again by the next heartbeats
        redis.restart(keep_data=False)
        headers = {"Authorization": f"Bearer {oidc.token('campus-viewer')}"}
        async with httpx.AsyncClient(base_url=base, timeout=5.0) as http:

            async def listed_online() -> None:
                answer = await http.get(f"{API}/services", headers=headers)
                assert answer.status_code == 200, answer.text[:500]
                rows = _rows(answer.json())
                assert any(row.get("instance") == reid.instance and row.get("online") for row in rows), rows

            await eventually_async(
                listed_online, what="reid listed online after the Redis restart", timeout_s=20, interval_s=0.2
            )
        ping = await obs.ping("reid", reid.instance)
    assert reid.alive, reid.log_tail()
    assert api.alive, api.log_tail()
    assert ping.stats["matched"] == 1


def _rows(body: Any) -> list[dict[str, Any]]:
    if isinstance(body, dict):
        for key in ("services", "items"):
            if isinstance(body.get(key), list):
                return list(body[key])
    return list(body) if isinstance(body, list) else []


async def test_handoffs_during_a_redis_outage_are_answered_after_it(
    start_server: StartServer,
    mosquitto: Mosquitto,
    topic_prefix: str,
    processes: Processes,
) -> None:
    redis = start_server(Redis())
    reid = start_reid(processes, mosquitto, topic_prefix, redis.url(1))
    async with observing(mosquitto.port, topic_prefix) as obs:
        await obs.until(lambda s: online_since(s, "reid", reid.instance, None), START_S, reid.log_tail())
        await asyncio.to_thread(redis.stop_process)
        await exit_then_entry(obs, 1)
        await asyncio.sleep(OUTAGE_S)  # the scenario: Redis stays away while the handoffs come
        await asyncio.to_thread(redis.start)
        try:
            await obs.until(lambda s: len(s.identities) >= 1, 20.0, "an identity for the entry")
        finally:
            assert reid.alive, reid.log_tail()
    assert obs.seen.identities[0].track_id == 1


async def test_postgres_outage_refuses_writes_with_503_then_recovers(
    start_server: StartServer,
    mosquitto: Mosquitto,
    redis_db_url: str,
    topic_prefix: str,
    processes: Processes,
    oidc: OidcProvider,
) -> None:
    postgres = start_server(Postgres())
    database = postgres.create_database("faults")
    api, base = start_config_api(
        processes, mosquitto, topic_prefix, database.sqlalchemy_url, redis_db_url, oidc
    )
    camera = f"pg{uuid.uuid4().hex[:6]}"
    document = {"camera_id": camera, "name": "Gate"}
    async with observing(mosquitto.port, topic_prefix) as obs:
        await wait_http(base, api)
        headers = {"Authorization": f"Bearer {oidc.token('campus-admin')}"}
        # a new connection per request: stopping PostgreSQL can take longer than the API's keep-alive
        # timeout, and a pooled connection the server has just closed would fail the next request
        no_reuse = httpx.Limits(max_keepalive_connections=0)
        async with httpx.AsyncClient(base_url=base, timeout=15.0, headers=headers, limits=no_reuse) as http:
            created = await http.post(f"{API}/cameras", json=document)
            assert created.status_code == 201, created.text
            await asyncio.to_thread(postgres.stop_process)
            try:
                refused = await http.put(
                    f"{API}/cameras/{camera}/config", json={**document, "name": "Gate 2"}
                )
                read = await http.get(f"{API}/cameras/{camera}/config")
            except httpx.TransportError as exc:
                pytest.fail(f"no answer during the outage ({exc!r}):\n{processes.logs()}")
            await asyncio.to_thread(postgres.start)

            async def not_refused() -> httpx.Response:
                answer = await http.put(f"{API}/cameras/{camera}/config", json={**document, "name": "Gate 3"})
                assert answer.status_code != 503, answer.text[:300]
                return answer

            # the API's database pool may hand out a dead connection once more before it reconnects
            accepted = await eventually_async(
                not_refused, what="a write accepted after the outage", timeout_s=10, interval_s=0.2
            )
            assert accepted is not None
            head = await http.get(f"{API}/cameras/{camera}/config")
        await obs.until(lambda s: 2 in s.config_revisions(camera), 20.0, "revision 2 published")
        await obs.settled(("config-api", api.instance))  # a config published twice would be in by now
        revisions = obs.seen.config_revisions(camera)
    assert refused.status_code == 503, (refused.status_code, refused.text[:300])
    assert refused.headers["content-type"].startswith("application/problem+json")
    assert refused.json()["type"].endswith(":unavailable"), refused.json()
    assert read.status_code == 503, (read.status_code, read.text[:300])
    assert accepted.status_code == 200, accepted.text
    assert head.json()["name"] == "Gate 3"
    assert head.json()["revision"] == 2
    # published in order, each revision at most once, ending on the head; a revision still unpublished when
    # the database went away may be superseded by the head (the retained config is the full document)
    assert revisions[-1] == 2, revisions
    assert revisions == sorted(set(revisions)), revisions
    assert set(revisions) <= {1, 2}, revisions
    assert api.alive, api.log_tail()
