"""An empty payload on a subscribed topic is a cleared retained message (the config API deletes a camera by
publishing ``b""`` retained on its config topic): counted as ``cleared``, not as invalid, and a config
follower keeps running its last config without reporting an error."""

from __future__ import annotations

import datetime as dt

from campus_shared.codec import encode
from campus_shared.config import CameraConfig
from campus_shared.errors import MessageError
from campus_shared.live_config import ConfigFollower
from campus_shared.mqtt import BusStats, Subscription
from campus_shared.schemas.v1 import ConfigMessage
from campus_shared.topics import TopicTree

AT = dt.datetime(2026, 1, 1, tzinfo=dt.UTC)
T = TopicTree()


def config(rev: int) -> ConfigMessage:
    return ConfigMessage(
        camera_id="cam1",
        captured_at=AT,
        producer="t",
        config=CameraConfig(camera_id="cam1", name=f"r{rev}", revision=rev),
    )


async def test_an_empty_payload_is_counted_as_cleared_not_invalid() -> None:
    invalid: list[str] = []
    cleared: list[str] = []
    sub = Subscription(
        T.config("cam1"),
        10,
        lambda topic, payload, exc: invalid.append(topic),
        on_cleared=cleared.append,
    )
    name = T.config("cam1").name
    await sub._offer(name, encode(config(3)), retain=True)
    await sub._offer(name, b"", retain=True)
    await sub._offer(name, b"{not json", retain=False)
    stats = BusStats(subscriptions=[sub])  # type: ignore[list-item]
    assert cleared == [name]
    assert invalid == [name]  # only the garbage payload
    assert (sub.stats.received, sub.stats.invalid, sub.stats.cleared) == (2, 1, 1)
    assert stats.totals()["mqtt_cleared"] == 1.0
    assert stats.totals()["mqtt_invalid"] == 1.0
    assert sub.qsize() == 1
    got = sub.get_nowait()
    assert got is not None
    assert got.message.config.revision == 3


async def test_an_empty_payload_on_a_topic_never_retained_is_invalid() -> None:
    sub = Subscription(T.events("cam1"), 10, None)
    await sub._offer(T.events("cam1").name, b"", retain=False)
    assert (sub.stats.invalid, sub.stats.cleared) == (1, 0)


def test_a_follower_keeps_its_config_when_the_retained_config_is_cleared() -> None:
    follower = ConfigFollower("cam1")
    assert follower.offer(config(2)).action == "apply"
    first = follower.offer_cleared()
    again = follower.offer_cleared()
    assert first.action == "cleared"  # said once (the service logs it)
    assert first.revision == 2
    assert again.action == "ignore"
    assert follower.current is not None
    assert follower.current.revision == 2
    assert follower.error is None  # not a config error: the service does not go degraded
    assert follower.offer(config(3)).action == "apply"
    assert follower.offer_cleared().action == "cleared"  # a new clear after a new config is said again


def test_a_clear_does_not_hide_an_earlier_config_error() -> None:
    follower = ConfigFollower("cam1")
    follower.offer(config(2))
    follower.offer_invalid(b'{"config": {"revision": 3}}', MessageError("t", "bad"))
    assert follower.offer_cleared().action == "cleared"
    assert follower.error is not None
    assert follower.current is not None
    assert follower.current.revision == 2
