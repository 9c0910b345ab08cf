"""A stolen edge box's MQTT credentials against the generated production ACL (deploy/mosquitto), by delivery.

tests/integration/deploy/test_deploy_mqtt_acl.py covers the basics (a detector cannot write another camera's
detections or heartbeat, a tracker cannot read another camera's detections, shared subscriptions, health
listener). This module covers what an attacker with one camera's credentials would try next: read other
cameras' configs, tracks and events, subscribe to everything, write a config (its own or another's),
write another camera's results, forge identities, or command other services.

Mosquitto grants a subscription to a denied topic and then delivers nothing, and silently drops a denied
publication: each check sends a denied message, then an allowed "marker" that must arrive, and then asserts
the denied one never did.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Iterator

import pytest

from tests.integration.deploy.conftest import DeployedMosquitto, deployed_broker, mqtt_auth
from tests.support.mqtt_client import TestClient

pytestmark = pytest.mark.integration

#: Seconds to wait for a message that must arrive (a generous bound, not a speed requirement).
ARRIVE_S = 10.0
#: Seconds a denied message gets to show up after the marker has arrived.
DENIED_GRACE_S = 0.5


@pytest.fixture(scope="module")
def production_broker() -> Iterator[DeployedMosquitto]:
    """deploy/mosquitto/mosquitto.conf with the generated users and ACL (cameras cam1, cam2)."""
    yield from deployed_broker()


@contextlib.asynccontextmanager
async def connect(broker: DeployedMosquitto, user: str) -> AsyncIterator[TestClient]:
    client = TestClient(
        "127.0.0.1",
        broker.port,
        username=user,
        password=broker.password(user),
        v5=True,
        tls_context=broker.tls(),
        timeout=ARRIVE_S,
        client_id=mqtt_auth.client_id(user),  # the broker refuses any other id for this user
    )
    async with client:
        yield client


async def topics_until(client: TestClient, marker: str) -> list[str]:
    """Topics received up to the marker topic, plus whatever arrives in a short grace after it."""
    seen: list[str] = []
    async with asyncio.timeout(ARRIVE_S):
        async for message in client.messages:
            seen.append(str(message.topic))
            if str(message.topic) == marker:
                break
    with contextlib.suppress(TimeoutError):
        async with asyncio.timeout(DENIED_GRACE_S):
            async for message in client.messages:
                seen.append(str(message.topic))  # noqa: PERF401 - keep what arrived before the timeout
    return seen


async def test_camera_credentials_read_no_other_cameras_data(production_broker: DeployedMosquitto) -> None:
    """tracker-cam1 subscribes to cam2's config, tracks, events and to everything (``#``): only its own
    camera's config (the marker) is delivered."""
    root = production_broker.topic_root
    async with connect(production_broker, "tracker-cam1") as thief:
        for leaf in ("config", "tracks", "events", "occupancy", "identity"):
            await thief.subscribe(f"{root}/cameras/cam2/{leaf}", qos=1)
        await thief.subscribe(f"{root}/#", qos=1)
        await thief.subscribe("#", qos=1)
        await thief.subscribe(f"{root}/cameras/cam1/config", qos=1)
        async with (
            connect(production_broker, "config-api") as api,
            connect(production_broker, "tracker-cam2") as tracker2,
        ):
            await api.publish(f"{root}/cameras/cam2/config", b'{"cam2": "secret"}', qos=1)
            for leaf in ("tracks", "events", "occupancy"):
                await tracker2.publish(f"{root}/cameras/cam2/{leaf}", b"cam2 data", qos=1)
            await api.publish(f"{root}/cameras/cam1/config", b'{"cam1": "marker"}', qos=1)
            seen = await topics_until(thief, f"{root}/cameras/cam1/config")
    assert [t for t in seen if "/cam2/" in t] == [], seen


async def test_camera_credentials_cannot_write_configs_results_or_identities_of_others(
    production_broker: DeployedMosquitto,
) -> None:
    """A stolen cam1 box (tracker and detector credentials) tries to push configs (to cam1 and cam2), write
    cam2's tracks, events and occupancy, forge identities and command other services; the legitimate
    subscribers see only the marker."""
    root = production_broker.topic_root
    denied = {
        ("tracker-cam1", f"{root}/cameras/cam1/config"),
        ("tracker-cam1", f"{root}/cameras/cam2/config"),
        ("detector-cam1", f"{root}/cameras/cam2/config"),
        ("tracker-cam1", f"{root}/cameras/cam2/tracks"),
        ("tracker-cam1", f"{root}/cameras/cam2/events"),
        ("tracker-cam1", f"{root}/cameras/cam2/occupancy"),
        ("tracker-cam1", f"{root}/cameras/cam1/identity"),
        ("tracker-cam1", f"{root}/cameras/cam2/identity"),
        ("tracker-cam1", f"{root}/cameras/cam2/handoffs"),
        ("detector-cam1", f"{root}/cameras/cam1/handoffs"),
        ("detector-cam1", f"{root}/cameras/cam2/snapshot"),
        ("tracker-cam1", f"{root}/commands/tracker/cam2"),
        ("tracker-cam1", f"{root}/commands/config-api/config-api-1"),
        ("detector-cam1", f"{root}/commands/detector/all"),
        ("tracker-cam1", f"{root}/status/reid/reid-1"),
    }
    async with (
        connect(production_broker, "ingest") as watcher,
        connect(production_broker, "config-api") as api,
    ):
        # ingest reads every camera's results, identities and configs; config-api reads snapshots, status
        for leaf in ("config", "tracks", "events", "occupancy", "identity", "handoffs"):
            await watcher.subscribe(f"{root}/cameras/+/{leaf}", qos=1)
        await watcher.subscribe(f"{root}/status/#", qos=1)
        await api.subscribe(f"{root}/cameras/+/snapshot", qos=1)
        async with (
            connect(production_broker, "tracker-cam2") as tracker2,
            connect(production_broker, "detector-cam2") as detector2,
            connect(production_broker, "reid") as reid,
        ):
            await tracker2.subscribe(f"{root}/commands/tracker/cam2", qos=1)
            await detector2.subscribe(f"{root}/commands/detector/all", qos=1)
            await reid.subscribe(f"{root}/commands/reid/+", qos=1)
            async with (
                connect(production_broker, "tracker-cam1") as tracker1,
                connect(production_broker, "detector-cam1") as detector1,
            ):
                clients = {"tracker-cam1": tracker1, "detector-cam1": detector1}
                for user, topic in sorted(denied):
                    await clients[user].publish(topic, b'{"forged": true}', qos=1)
                marker = f"{root}/cameras/cam1/events"
                await tracker1.publish(marker, b'{"real": true}', qos=1)
                seen = await topics_until(watcher, marker)
                others = []
                for client in (api, tracker2, detector2, reid):
                    with contextlib.suppress(TimeoutError):
                        async with asyncio.timeout(DENIED_GRACE_S):
                            async for message in client.messages:
                                others.append(str(message.topic))  # noqa: PERF401
    forged = sorted({t for _, t in denied} & {*seen, *others})
    assert forged == [], forged
    assert marker in seen
