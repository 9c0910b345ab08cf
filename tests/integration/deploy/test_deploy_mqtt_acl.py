"""The production Mosquitto setup on a real broker: deploy/mosquitto/mosquitto.conf (paths and ports moved to
a temp dir), credentials and ACL from deploy/mosquitto/mqtt_auth.py, certificates from init_secrets.py.

ACLs are tested by delivery (Mosquitto grants a subscription to a denied topic and then delivers nothing):
an allowed message must arrive, a denied one must not arrive while a later allowed one does.
"""

from __future__ import annotations

import asyncio
import uuid
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

import pytest

from tests.integration.deploy.conftest import DeployedMosquitto, mqtt_auth
from tests.support.mqtt_client import Message, MqttTestError, TestClient

pytestmark = pytest.mark.integration

#: Seconds to wait for a message that should arrive (a generous bound, not a speed requirement).
ARRIVE_S = 10.0
#: Seconds a denied message gets to show up (after an allowed one that was sent later has arrived).
DENIED_GRACE_S = 0.5


@asynccontextmanager
async def connect(
    broker: DeployedMosquitto, user: str, password: str | None = None
) -> AsyncIterator[TestClient]:
    client = TestClient(
        "127.0.0.1",
        broker.port,
        username=user,
        password=broker.password(user) if password is None else password,
        v5=True,
        tls_context=broker.tls(),
        timeout=ARRIVE_S,
        client_id=mqtt_auth.client_id(user),  # the broker refuses any other id for this user
    )
    async with client:
        yield client


async def first_message(client: TestClient, timeout_s: float = ARRIVE_S) -> Message:
    async with asyncio.timeout(timeout_s):
        async for message in client.messages:
            return message
    raise AssertionError("the message stream ended")


async def received_topics(client: TestClient, until_topic: str) -> list[str]:
    """Topics received up to and including ``until_topic``, plus whatever comes in a short grace after."""
    seen: list[str] = []
    async with asyncio.timeout(ARRIVE_S):
        async for message in client.messages:
            seen.append(str(message.topic))
            if str(message.topic) == until_topic:
                break
    try:
        async with asyncio.timeout(DENIED_GRACE_S):
            # a plain loop, not a comprehension: what arrived before the timeout must be kept
            async for message in client.messages:
                seen.append(str(message.topic))  # noqa: PERF401
    except TimeoutError:
        pass
    return seen


async def test_edge_users_publish_only_for_their_own_camera(broker: DeployedMosquitto) -> None:
    root = broker.topic_root
    async with (
        connect(broker, "tracker-cam1") as tracker1,
        connect(broker, "tracker-cam2") as tracker2,
        connect(broker, "detector-cam1") as detector1,
    ):
        await tracker1.subscribe(f"{root}/cameras/cam1/detections", qos=1)
        await tracker2.subscribe(f"{root}/cameras/cam2/detections", qos=1)
        await tracker2.subscribe(f"{root}/cameras/cam2/config", qos=1)
        # denied: detector-cam1 writing cam2's detections; then an allowed message to tracker-cam1
        await detector1.publish(f"{root}/cameras/cam2/detections", b"forged", qos=1)
        await detector1.publish(f"{root}/cameras/cam1/detections", b"real", qos=1)
        message = await first_message(tracker1)
        assert str(message.topic) == f"{root}/cameras/cam1/detections"
        assert message.payload == b"real"
        async with connect(broker, "config-api") as config_api:
            await config_api.publish(f"{root}/cameras/cam2/config", b"{}", qos=1, retain=True)
            seen = await received_topics(tracker2, f"{root}/cameras/cam2/config")
        assert f"{root}/cameras/cam2/detections" not in seen


async def test_edge_users_read_only_their_own_camera(broker: DeployedMosquitto) -> None:
    root = broker.topic_root
    async with connect(broker, "tracker-cam1") as tracker1, connect(broker, "detector-cam2") as detector2:
        await tracker1.subscribe(f"{root}/cameras/cam2/detections", qos=1)  # granted, but nothing delivered
        await tracker1.subscribe(f"{root}/cameras/cam1/identity", qos=1)
        await detector2.publish(f"{root}/cameras/cam2/detections", b"not for cam1", qos=1)
        async with connect(broker, "reid") as reid:
            await reid.publish(f"{root}/cameras/cam1/identity", b"{}", qos=1)
            seen = await received_topics(tracker1, f"{root}/cameras/cam1/identity")
        assert seen == [f"{root}/cameras/cam1/identity"]


async def test_handoffs_reach_reid_and_ingest_through_shared_subscriptions(broker: DeployedMosquitto) -> None:
    root = broker.topic_root
    async with (
        connect(broker, "reid") as reid,
        connect(broker, "ingest") as ingest,
        connect(broker, "tracker-cam1") as tracker1,
    ):
        await reid.subscribe(f"$share/reid/{root}/cameras/+/handoffs", qos=1)
        await ingest.subscribe(f"$share/ingest/{root}/cameras/+/handoffs", qos=1)
        await tracker1.publish(f"{root}/cameras/cam1/handoffs", b"handoff", qos=1)
        for client in (reid, ingest):
            message = await first_message(client)
            assert str(message.topic) == f"{root}/cameras/cam1/handoffs"
            assert message.payload == b"handoff"


async def test_ingest_reads_results_and_writes_home_assistant_discovery(broker: DeployedMosquitto) -> None:
    root = broker.topic_root
    async with (
        connect(broker, "ingest") as ingest,
        connect(broker, "homeassistant") as hass,
        connect(broker, "tracker-cam1") as tracker1,
    ):
        await ingest.subscribe(f"$share/ingest/{root}/cameras/+/tracks", qos=1)
        await hass.subscribe("homeassistant/sensor/+/+/config", qos=1)
        await tracker1.publish(f"{root}/cameras/cam1/tracks", b"tracks", qos=1)
        assert str((await first_message(ingest)).topic) == f"{root}/cameras/cam1/tracks"
        topic = f"homeassistant/sensor/campustrack-{uuid.uuid4().hex[:6]}/occupancy/config"
        await ingest.publish(topic, b"{}", qos=1)
        assert str((await first_message(hass)).topic) == topic


async def test_every_service_reads_back_its_own_heartbeat(broker: DeployedMosquitto) -> None:
    """What the container health check does: publish the status, read the retained message back."""
    root = broker.topic_root
    checks = {
        "config-api": f"{root}/status/config-api/config-api-1",
        "reid": f"{root}/status/reid/reid-1",
        "ingest": f"{root}/status/ingest/ingest-1",
        "detector-cam1": f"{root}/status/detector/cam1",
        "tracker-cam2": f"{root}/status/tracker/cam2",
    }
    for user, topic in checks.items():
        async with connect(broker, user) as client:
            await client.publish(topic, user.encode(), qos=1, retain=True)
        async with connect(broker, user) as client:
            await client.subscribe(topic, qos=1)
            message = await first_message(client)
            assert message.payload == user.encode(), user
            assert message.retain


async def test_edge_user_cannot_forge_another_cameras_heartbeat(broker: DeployedMosquitto) -> None:
    root = broker.topic_root
    async with connect(broker, "config-api") as config_api, connect(broker, "detector-cam1") as detector1:
        await config_api.subscribe(f"{root}/status/#", qos=1)
        await detector1.publish(f"{root}/status/detector/cam2", b"forged", qos=1)
        await detector1.publish(f"{root}/status/detector/cam1", b"real", qos=1)
        seen = await received_topics(config_api, f"{root}/status/detector/cam1")
    assert f"{root}/status/detector/cam2" not in seen


async def test_wrong_password_and_plain_tcp_are_refused(broker: DeployedMosquitto) -> None:
    with pytest.raises(MqttTestError):
        async with connect(broker, "reid", password="not-the-password"):
            pass
    plain = TestClient(
        "127.0.0.1",
        broker.port,
        username="reid",
        password=broker.password("reid"),
        timeout=3.0,
        client_id=mqtt_auth.client_id("reid"),
    )
    with pytest.raises(MqttTestError):
        async with plain:
            pass


async def test_health_listener_reads_uptime_and_nothing_else(broker: DeployedMosquitto) -> None:
    root = broker.topic_root
    async with TestClient("127.0.0.1", broker.health_port, timeout=ARRIVE_S) as anonymous:
        await anonymous.subscribe("$SYS/broker/uptime")
        await anonymous.subscribe(f"{root}/#")
        async with connect(broker, "tracker-cam1") as tracker1:
            await tracker1.publish(f"{root}/cameras/cam1/events", b"secret", qos=1)
        async with asyncio.timeout(ARRIVE_S):
            async for message in anonymous.messages:
                # $SYS/broker/uptime is published every sys_interval (10 s); anything else is a leak
                assert str(message.topic) == "$SYS/broker/uptime"
                break
