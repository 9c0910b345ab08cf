"""The cause of the handoffs once lost across a broker restart, pinned down deterministically.

Mosquitto 2.0.11 (the test broker) saves a persistent session's ``$share`` subscription but does not restore
it from its persistence file on restart (fixed upstream in 2.0.12: "$share subscriptions not being recovered
for durable clients that reconnect"). Until the consumer has resubscribed, a QoS 1 publish is acknowledged
with reason code 16 "no matching subscribers" and delivered to nobody. The bus resends publishes on the
topics that need a consumer (``MqttSettings.consumer_required``) until one has subscribed again.
"""

from __future__ import annotations

import asyncio
import contextlib
import uuid
from collections.abc import Callable

import pytest
from campus_shared.mqtt import MqttBus, MqttSettings
from campus_shared.schemas.v1 import HandoffMessage
from campus_shared.topics import ANY, Topic, TopicTree

from tests.integration.faults import feeds
from tests.support.eventually import eventually_async
from tests.support.servers import Mosquitto

pytestmark = pytest.mark.integration


def settings(port: int, root: str, **kw: object) -> MqttSettings:
    return MqttSettings(
        port=port, topic_root=root, reconnect_min_s=0.1, reconnect_max_s=0.5, publish_timeout_s=30.0, **kw
    )


async def test_handoff_published_before_the_shared_consumer_resubscribes_is_not_lost(
    start_server: Callable[[Mosquitto], Mosquitto], topic_prefix: str
) -> None:
    broker = start_server(Mosquitto())
    group = f"g{uuid.uuid4().hex[:6]}"
    consumer_settings = settings(broker.port, topic_prefix, client_id=f"reid-{group}", session_expiry_s=600)
    # 1. the consumer subscribes through $share with a persistent session, then goes away
    consumer = MqttBus(consumer_settings)
    sub = consumer.subscribe(consumer_topic := _handoffs(topic_prefix, ANY).shared(group))
    task = asyncio.create_task(consumer.run())
    await consumer.wait_connected(10)
    await consumer.close()
    with contextlib.suppress(asyncio.CancelledError):
        await task
    # 2. the broker restarts (SIGTERM saves the session; the $share subscription is not restored)
    await asyncio.to_thread(broker.restart)
    sender = MqttBus(settings(broker.port, topic_prefix))
    sender_task = asyncio.create_task(sender.run())
    consumer = MqttBus(consumer_settings)
    sub = consumer.subscribe(consumer_topic)
    consumer_task: asyncio.Task[None] | None = None
    try:
        await sender.wait_connected(10)
        # 3. an entry handoff is published while nobody is subscribed: the broker reports no subscriber
        published = asyncio.create_task(sender.publish(_handoffs(topic_prefix), feeds.handoff("entry", 0)))
        await eventually_async(
            lambda: sender.stats.publish_resent_unrouted > 0, what="the broker reports no subscriber"
        )
        assert not published.done(), "the publish waits for a consumer instead of going to nobody"
        # 4. the consumer comes back (same session) and resubscribes: the handoff reaches it
        consumer_task = asyncio.create_task(consumer.run())
        await asyncio.wait_for(published, 20)
        got = await asyncio.wait_for(sub.get(), 10)
        assert got.message.kind == "entry"
        assert got.message.track_id == 0
        assert sender.stats.publish_unrouted == 0
        assert sender.stats.published == 1
    finally:
        for bus in (sender, consumer):
            await bus.close()
        for t in (sender_task, consumer_task):
            if t is not None:
                with contextlib.suppress(asyncio.CancelledError):
                    await t


async def test_a_topic_without_any_consumer_is_counted_unrouted_and_does_not_stall_later_publishes(
    start_server: Callable[[Mosquitto], Mosquitto], topic_prefix: str
) -> None:
    broker = start_server(Mosquitto())
    sender = MqttBus(settings(broker.port, topic_prefix).model_copy(update={"publish_timeout_s": 1.0}))
    task = asyncio.create_task(sender.run())
    try:
        await sender.wait_connected(10)
        for n in range(5):
            await sender.publish(_handoffs(topic_prefix), feeds.handoff("entry", n))
        # the first waited for its deadline and was counted; the others were not waited for again
        assert sender.stats.publish_unrouted == 5
        assert sender.stats.published == 0
        assert 1 <= sender.stats.publish_resent_unrouted <= 10
    finally:
        await sender.close()
        with contextlib.suppress(asyncio.CancelledError):
            await task


def _handoffs(root: str, camera: str = "east") -> Topic[HandoffMessage]:
    """The entering camera's handoff topic (the entries of feeds.handoff are on "east"), or a filter."""
    return TopicTree(root).handoffs(camera)
