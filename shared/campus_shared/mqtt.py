"""The MQTT adapter every service uses: aiomqtt, MQTT v5, reconnect with backoff and jitter, typed topics.

``MqttBus`` owns one connection at a time and keeps it alive (reconnecting and resubscribing by itself).
Subscriptions are typed by their ``Topic``; each has its own bounded queue: QoS 0 streams drop the oldest
message when full (counted), QoS 1 streams apply back-pressure instead of dropping. A payload that does not
decode is counted, logged once in a while with its topic, and skipped; the bus never dies of bad input.

A QoS 1 publish on a topic that must reach a consumer (``MqttSettings.consumer_required``: handoffs
and identities by default) is sent again while the broker answers its PUBACK with reason code 16
"no matching subscribers" (MQTT v5 3.4.2.1): the broker accepted it and delivered it to nobody. That
happens after a broker restart until the consumers have resubscribed (Mosquitto before 2.0.12 does not
restore ``$share`` subscriptions of persistent sessions from its persistence file). See docs/SECURITY.md.

Acknowledgements: the bus acknowledges (PUBACK) an incoming QoS 1 message when it has been routed, unless a
subscription made with ``manual_ack=True`` took it: then the consumer calls ``Delivery.ack()`` once the
message is handled (at-least-once: a message still unacknowledged when the process dies or the connection
drops is sent again by the broker to a persistent session, so its handler must be idempotent). paho-mqtt 2.x
has ``manual_ack``; aiomqtt 2.5 does not expose it, so ``_Client`` switches it on for every message and the
bus acks each one itself. A message matched by several subscriptions is acked when every manual one acked.
An ack is sent only on the connection the message came on (message ids are per connection); an ack whose
connection is gone is counted as ``mqtt_ack_stale`` (the broker redelivers that message). An empty payload
on a retained topic is a cleared retained message (``mqtt_cleared``), not an invalid one; it is given to
``on_cleared``.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import random
import socket
import ssl
import time
from collections import deque
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import aiomqtt
import paho.mqtt.client as mqtt
from paho.mqtt.packettypes import PacketTypes
from paho.mqtt.properties import Properties
from pydantic import BaseModel, ConfigDict, Field, SecretStr

from campus_shared.codec import decode, encode
from campus_shared.errors import MessageError, TransportError
from campus_shared.schemas.v1 import Envelope
from campus_shared.topics import Topic

log = logging.getLogger(__name__)

M = TypeVar("M", bound=Envelope)

#: Seconds between two log lines about invalid payloads on the same subscription.
INVALID_LOG_INTERVAL_S = 10.0


class MqttSettings(BaseModel):
    """How to reach the broker. Nested in every service's settings as ``mqtt``."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    host: str = "127.0.0.1"
    port: int = Field(1883, ge=1, le=65535)
    username: str | None = None
    password: SecretStr | None = None
    tls_ca_file: str | None = Field(None, description="CA bundle; TLS is on when set")
    tls_cert_file: str | None = None
    tls_key_file: str | None = None
    topic_root: str = "campus/v1"
    client_id: str | None = Field(None, description="stable id for a persistent session (default: random)")
    session_expiry_s: int = Field(0, ge=0, description="MQTT v5 session expiry; >0 keeps QoS 1 while away")
    keepalive_s: int = Field(30, ge=5, le=3600)
    connect_timeout_s: float = Field(10.0, gt=0)
    publish_timeout_s: float = Field(10.0, gt=0)
    reconnect_min_s: float = Field(0.5, gt=0)
    reconnect_max_s: float = Field(15.0, gt=0)
    queue_size: int = Field(256, ge=1, description="per QoS 0 subscription, oldest dropped when full")
    reliable_queue_size: int = Field(10_000, ge=1, description="per QoS 1 subscription, back-pressure")
    consumer_required: tuple[str, ...] = Field(
        ("reid/handoffs", "cameras/+/identity"),
        description="topic filters under topic_root whose QoS 1 publishes are sent again while the broker "
        "reports no matching subscriber (up to publish_timeout_s; then counted as unrouted): handoffs "
        "(reid) and identities (tracker); add cameras/+/events on a broker older than Mosquitto 2.0.12 "
        "(docs/SECURITY.md)",
    )
    close_timeout_s: float = Field(3.0, gt=0, description="longest wait for a clean disconnect on close")


class PendingAck:
    """The acknowledgement of one incoming QoS 1/2 message: sent once, when every holder has released it,
    and only if the connection it came on is still the bus's current one."""

    __slots__ = ("_bus", "_client", "_holders", "_mid", "_qos")

    def __init__(self, bus: MqttBus, client: _Client, mid: int, qos: int) -> None:
        self._bus = bus
        self._client = client
        self._mid = mid
        self._qos = qos
        self._holders = 1

    def hold(self) -> None:
        self._holders += 1

    def release(self) -> None:
        if self._holders <= 0:
            return
        self._holders -= 1
        if self._holders == 0:
            self._bus._send_ack(self._client, self._mid, self._qos)


@dataclass(frozen=True, slots=True)
class Delivery(Generic[M]):
    """A decoded message with the topic it came on.

    From a ``manual_ack`` subscription, call ``ack()`` once the message is handled (stored, published); a
    delivery never acked is sent again by the broker after a reconnect (persistent sessions). ``ack()`` is
    idempotent and a no-op for QoS 0 and for other subscriptions (acked on arrival)."""

    topic: str
    message: M
    retain: bool
    pending_ack: PendingAck | None = field(default=None, repr=False, compare=False)
    _acked: list[bool] = field(default_factory=lambda: [False], repr=False, compare=False)

    def ack(self) -> None:
        if self.pending_ack is None or self._acked[0]:
            return
        self._acked[0] = True
        self.pending_ack.release()


InvalidHandler = Callable[[str, bytes, MessageError], None]
ClearedHandler = Callable[[str], None]


@dataclass
class SubscriptionStats:
    retained_skipped: int = 0
    received: int = 0
    invalid: int = 0
    #: Empty payloads on a retained topic: a retained message cleared, neither valid nor invalid.
    cleared: int = 0
    dropped: int = 0


class Subscription(Generic[M]):
    """A typed subscription; iterate it (``async for d in sub``) or ``await sub.get()``."""

    def __init__(
        self,
        topic: Topic[M],
        maxsize: int,
        on_invalid: InvalidHandler | None,
        *,
        manual_ack: bool = False,
        on_cleared: ClearedHandler | None = None,
    ) -> None:
        self.topic = topic
        self.stats = SubscriptionStats()
        self.manual_ack = manual_ack and topic.qos > 0
        self._on_cleared = on_cleared
        self._drop_oldest = topic.qos == 0
        self._maxsize = maxsize
        self._items: deque[Delivery[M]] = deque()
        self._ready = asyncio.Event()
        self._space = asyncio.Event()
        self._space.set()
        self._on_invalid = on_invalid
        self._last_invalid_log = -INVALID_LOG_INTERVAL_S
        filt = topic.name
        self.shared = filt.startswith("$share/")
        if self.shared:
            filt = filt.split("/", 2)[2]
        self.filter = filt

    def matches(self, topic_name: str) -> bool:
        return aiomqtt.Topic(topic_name).matches(self.filter)

    async def _offer(
        self, topic_name: str, payload: bytes, retain: bool, pending: PendingAck | None = None
    ) -> None:
        """Decode and queue one message; ``pending`` is held by the queued delivery of a ``manual_ack``
        subscription until the consumer acks it (a message this subscription skips is not held)."""
        if retain and self.shared:
            # MQTT v5 (4.8.2) sends no retained messages to shared subscriptions, but Mosquitto 2.0 does:
            # every member would get the same stale copy. Drop them here.
            self.stats.retained_skipped += 1
            return
        if not payload and self.topic.retain:
            # A retained message cleared (the config API deletes a camera this way): nothing to decode. On
            # a topic that is never retained an empty payload is just invalid.
            self.stats.cleared += 1
            if self._on_cleared is not None:
                self._on_cleared(topic_name)
            return
        self.stats.received += 1
        try:
            message = decode(self.topic, payload, topic_name=topic_name)
        except MessageError as exc:
            self.stats.invalid += 1
            now = time.monotonic()
            if now - self._last_invalid_log >= INVALID_LOG_INTERVAL_S:
                self._last_invalid_log = now
                log.warning("skipping invalid message (%d so far): %s", self.stats.invalid, exc)
            if self._on_invalid is not None:
                self._on_invalid(topic_name, payload, exc)
            return
        if len(self._items) >= self._maxsize:
            if self._drop_oldest:
                self._items.popleft()
                self.stats.dropped += 1
            else:
                self._space.clear()
                await self._space.wait()
        held = pending if self.manual_ack else None
        if held is not None:
            held.hold()
        self._items.append(Delivery(topic_name, message, retain, held))
        self._ready.set()

    async def get(self) -> Delivery[M]:
        while not self._items:
            self._ready.clear()
            await self._ready.wait()
        item = self._items.popleft()
        if len(self._items) < self._maxsize:
            self._space.set()
        return item

    def get_nowait(self) -> Delivery[M] | None:
        if not self._items:
            return None
        item = self._items.popleft()
        self._space.set()
        return item

    def qsize(self) -> int:
        return len(self._items)

    def __aiter__(self) -> AsyncIterator[Delivery[M]]:
        return self._iterate()

    async def _iterate(self) -> AsyncIterator[Delivery[M]]:
        while True:
            yield await self.get()


@dataclass
class BusStats:
    connects: int = 0
    published: int = 0
    publish_dropped: int = 0
    #: QoS 1 publishes sent again because the broker had no subscriber for them (yet).
    publish_resent_unrouted: int = 0
    #: QoS 1 publishes of a consumer-required topic that still had no subscriber at their deadline.
    publish_unrouted: int = 0
    unrouted: int = 0
    #: Acknowledgements of incoming QoS 1 messages sent (on arrival, or by a consumer after handling).
    acked: int = 0
    #: Acks not sent because the connection the message came on is gone (the broker redelivers it).
    ack_stale: int = 0
    subscriptions: list[Subscription[Envelope]] = field(default_factory=list)

    def totals(self) -> dict[str, float]:
        return {
            "mqtt_connects": float(self.connects),
            "mqtt_published": float(self.published),
            "mqtt_publish_dropped": float(self.publish_dropped),
            "mqtt_publish_resent_unrouted": float(self.publish_resent_unrouted),
            "mqtt_publish_unrouted": float(self.publish_unrouted),
            "mqtt_received": float(sum(s.stats.received for s in self.subscriptions)),
            "mqtt_invalid": float(sum(s.stats.invalid for s in self.subscriptions)),
            "mqtt_cleared": float(sum(s.stats.cleared for s in self.subscriptions)),
            "mqtt_acked": float(self.acked),
            "mqtt_ack_stale": float(self.ack_stale),
            "mqtt_queue_dropped": float(sum(s.stats.dropped for s in self.subscriptions)),
        }


@dataclass(frozen=True, slots=True)
class LastWill:
    topic: Topic[Any]
    message: Envelope


def _tls_context(settings: MqttSettings) -> ssl.SSLContext | None:
    if settings.tls_ca_file is None:
        return None
    ctx = ssl.create_default_context(cafile=settings.tls_ca_file)
    if settings.tls_cert_file:
        ctx.load_cert_chain(settings.tls_cert_file, settings.tls_key_file)
    return ctx


#: PUBACK reason code "No matching subscribers" (MQTT v5 3.4.2.1): accepted, delivered to nobody.
NO_MATCHING_SUBSCRIBERS = 16
#: First and longest pause between two sends of a publish nobody subscribes to yet, seconds.
UNROUTED_RETRY_MIN_S, UNROUTED_RETRY_MAX_S = 0.1, 1.0


class _Client(aiomqtt.Client):
    """``aiomqtt.Client`` that also tells whether the broker routed a QoS 1 publish to any subscriber.

    aiomqtt (2.5) drops the PUBACK reason code; ``publish_routed`` is its ``publish`` (same private helpers,
    pinned in requirements.lock) plus the reason code that ``_on_publish`` records per message id.

    It also turns on paho's ``manual_ack`` (aiomqtt 2.5 has no option for it): paho then sends no PUBACK
    by itself, and the bus acks every incoming QoS >= 1 message with ``ack`` (see ``PendingAck``)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._puback_codes: dict[int, int] = {}
        self._client.manual_ack_set(True)

    def ack(self, mid: int, qos: int) -> None:
        """Acknowledge incoming message ``mid`` (PUBACK for QoS 1, PUBCOMP for QoS 2)."""
        rc = self._client.ack(mid, qos)
        if rc != mqtt.MQTT_ERR_SUCCESS:
            raise aiomqtt.MqttCodeError(rc, f"could not acknowledge message {mid}")

    def _on_publish(self, client: Any, userdata: Any, mid: int, reason_code: Any, properties: Any) -> None:
        self._puback_codes[mid] = int(getattr(reason_code, "value", 0) or 0)
        super()._on_publish(client, userdata, mid, reason_code, properties)

    async def publish_routed(
        self, topic: str, payload: bytes, *, qos: int, retain: bool, wait_s: float
    ) -> bool:
        """Publish and wait for the broker's acknowledgement; False if it reports no matching subscriber."""
        sem = self._outgoing_calls_sem
        async with sem if sem is not None else contextlib.nullcontext():
            info = self._client.publish(topic, payload, qos, retain)
            if info.rc != mqtt.MQTT_ERR_SUCCESS:
                raise aiomqtt.MqttCodeError(info.rc, "Could not publish message")
            if not info.is_published():
                confirmation = asyncio.Event()
                with self._pending_call(info.mid, confirmation, self._pending_publishes):
                    await self._wait_for(confirmation.wait(), timeout=wait_s)
            code = self._puback_codes.pop(info.mid, 0)
        return qos == 0 or code != NO_MATCHING_SUBSCRIBERS

    def drop_connection(self) -> None:
        """Shut the socket down without a DISCONNECT (for a stop that must not wait on the broker): paho
        then sees the connection end and aiomqtt's disconnect wait returns."""
        sock = self._client.socket()
        shutdown = getattr(sock, "shutdown", None)
        if shutdown is not None:
            with contextlib.suppress(OSError):
                shutdown(socket.SHUT_RDWR)


class MqttBus:
    """One self-healing broker connection. Use ``run()`` inside the service's TaskGroup.

    Publishing while disconnected waits for the connection (QoS >= 1, up to ``publish_timeout_s``, then
    raises ``TransportError``) or drops and counts the message (QoS 0).
    """

    def __init__(self, settings: MqttSettings, *, will: LastWill | None = None) -> None:
        self.settings = settings
        self.stats = BusStats()
        self._will = will
        self._subs: list[Subscription[Envelope]] = []
        self._client: _Client | None = None
        self._consumer_filters = [f"{settings.topic_root}/{f.strip('/')}" for f in settings.consumer_required]
        self._unrouted_names: set[str] = set()
        self._connected = asyncio.Event()
        self._stopping = False
        self._rng = random.Random()
        self._run_task: asyncio.Task[None] | None = None

    # -- subscriptions -------------------------------------------------------------------------------
    def subscribe(
        self,
        topic: Topic[M],
        *,
        on_invalid: InvalidHandler | None = None,
        on_cleared: ClearedHandler | None = None,
        manual_ack: bool = False,
    ) -> Subscription[M]:
        """Register a subscription (made now if connected, and again after every reconnect).

        ``manual_ack``: a QoS 1 message is acknowledged to the broker only when the consumer calls
        ``Delivery.ack()`` (at-least-once handling; otherwise it is acked on arrival). ``on_cleared`` is
        called with the topic of an empty payload (a cleared retained message)."""
        size = self.settings.queue_size if topic.qos == 0 else self.settings.reliable_queue_size
        sub: Subscription[M] = Subscription(
            topic, size, on_invalid, manual_ack=manual_ack, on_cleared=on_cleared
        )
        self._subs.append(sub)  # type: ignore[arg-type]
        self.stats.subscriptions.append(sub)  # type: ignore[arg-type]
        client = self._client
        if client is not None and self._connected.is_set():
            task = asyncio.get_running_loop().create_task(self._subscribe_one(client, sub))  # type: ignore[arg-type]
            task.add_done_callback(lambda t: t.exception() if not t.cancelled() else None)
        return sub

    async def _subscribe_one(self, client: _Client, sub: Subscription[Envelope]) -> None:
        await client.subscribe(sub.topic.name, qos=sub.topic.qos, timeout=self.settings.connect_timeout_s)

    # -- publishing ----------------------------------------------------------------------------------
    @property
    def stopping(self) -> bool:
        return self._stopping

    @property
    def connected(self) -> bool:
        return self._connected.is_set()

    async def wait_connected(self, timeout_s: float | None = None) -> None:
        async with asyncio.timeout(timeout_s):
            await self._connected.wait()

    async def publish(self, topic: Topic[M], message: M) -> None:
        """Publish ``message`` on ``topic`` with the topic's QoS and retain policy."""
        await self.publish_raw(topic.name, encode(message), qos=topic.qos, retain=topic.retain)

    async def publish_raw(self, name: str, payload: bytes, *, qos: int, retain: bool) -> None:
        """Publish bytes (empty retained payloads clear a retained message)."""
        if topic_has_wildcard(name):
            raise TransportError(f"cannot publish to a filter: {name}")
        deadline = time.monotonic() + self.settings.publish_timeout_s
        needs_consumer = qos > 0 and not retain and self._consumer_required(name)
        retry_s = UNROUTED_RETRY_MIN_S
        while True:
            client = self._client
            if client is None or not self._connected.is_set():
                if qos == 0:
                    self.stats.publish_dropped += 1
                    return
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise TransportError(f"not connected to the broker; gave up publishing to {name}")
                try:
                    await self.wait_connected(remaining)
                except TimeoutError as exc:
                    raise TransportError(
                        f"not connected to the broker; gave up publishing to {name}"
                    ) from exc
                continue
            try:
                routed = await client.publish_routed(
                    name, payload, qos=qos, retain=retain, wait_s=max(0.1, deadline - time.monotonic())
                )
            except aiomqtt.MqttError as exc:
                if qos == 0:
                    self.stats.publish_dropped += 1
                    return
                if time.monotonic() >= deadline:
                    raise TransportError(f"publishing to {name} failed: {exc}") from exc
                self._connected.clear()
                await asyncio.sleep(0.05)
                continue
            if routed or not needs_consumer:
                self._unrouted_names.discard(name)
                self.stats.published += 1
                return
            # The broker accepted it and delivered it to nobody: no consumer has (re)subscribed yet. Send it
            # again until one has, up to the deadline; a topic that had none at its deadline is not waited
            # for again until a publish on it is routed (a missing consumer must not stall every publish).
            remaining = deadline - time.monotonic()
            if name in self._unrouted_names or remaining <= 0:
                self.stats.publish_unrouted += 1
                if name not in self._unrouted_names:
                    self._unrouted_names.add(name)
                    log.warning(
                        "no subscriber for %s within %.1f s; published to nobody (counted as unrouted)",
                        name,
                        self.settings.publish_timeout_s,
                    )
                return
            if retry_s == UNROUTED_RETRY_MIN_S:
                log.info("no subscriber for %s yet; sending it again until one has subscribed", name)
            self.stats.publish_resent_unrouted += 1
            await asyncio.sleep(min(retry_s, remaining))
            retry_s = min(2.0 * retry_s, UNROUTED_RETRY_MAX_S)

    def _consumer_required(self, name: str) -> bool:
        topic = aiomqtt.Topic(name)
        return any(topic.matches(f) for f in self._consumer_filters)

    # -- connection loop -----------------------------------------------------------------------------
    def _make_client(self) -> _Client:
        s = self.settings
        will = None
        if self._will is not None:
            will = aiomqtt.Will(
                self._will.topic.name,
                encode(self._will.message),
                qos=self._will.topic.qos,
                retain=self._will.topic.retain,
            )
        props = None
        if s.session_expiry_s > 0:
            props = Properties(PacketTypes.CONNECT)  # type: ignore[no-untyped-call]
            props.SessionExpiryInterval = s.session_expiry_s
        return _Client(
            s.host,
            s.port,
            username=s.username,
            password=s.password.get_secret_value() if s.password else None,
            identifier=s.client_id,
            protocol=aiomqtt.ProtocolVersion.V5,
            will=will,
            clean_start=s.session_expiry_s == 0,
            keepalive=s.keepalive_s,
            timeout=s.connect_timeout_s,
            properties=props,
            tls_context=_tls_context(s),
        )

    async def run(self) -> None:
        """Connect, subscribe, route messages; reconnect with exponential backoff and jitter. Runs until
        cancelled or ``close()``."""
        s = self.settings
        self._run_task = asyncio.current_task()
        delay = s.reconnect_min_s
        while not self._stopping:
            client = self._make_client()
            try:
                async with client:
                    self._client = client
                    for sub in list(self._subs):
                        await self._subscribe_one(client, sub)
                    self.stats.connects += 1
                    self._connected.set()
                    log.info("connected to mqtt %s:%d (%d subscriptions)", s.host, s.port, len(self._subs))
                    delay = s.reconnect_min_s
                    async for msg in client.messages:
                        pending = PendingAck(self, client, msg.mid, msg.qos) if msg.qos > 0 else None
                        await self._route(
                            str(msg.topic), _payload_bytes(msg.payload), bool(msg.retain), pending
                        )
            except aiomqtt.MqttError as exc:
                if self.stopping:
                    break
                log.warning("mqtt connection to %s:%d lost or refused: %s", s.host, s.port, exc)
            finally:
                self._connected.clear()
                self._client = None
            if self.stopping:
                break
            sleep_s = self._rng.uniform(0.5, 1.0) * delay
            log.info("reconnecting to mqtt in %.1f s", sleep_s)
            await asyncio.sleep(sleep_s)
            delay = min(delay * 2, s.reconnect_max_s)

    async def _route(
        self, topic_name: str, payload: bytes, retain: bool, pending: PendingAck | None = None
    ) -> None:
        """Offer a message to every matching subscription; ``pending`` (its ack) is released here once, so
        it is sent now unless a manual-ack delivery still holds it. Not released if this is interrupted
        (the connection is going away; the broker redelivers)."""
        routed = False
        for sub in self._subs:
            if sub.matches(topic_name):
                routed = True
                await sub._offer(topic_name, payload, retain, pending)
        if not routed:
            self.stats.unrouted += 1
        if pending is not None:
            pending.release()

    def _send_ack(self, client: _Client, mid: int, qos: int) -> None:
        if client is not self._client or not self._connected.is_set():
            self.stats.ack_stale += 1
            return
        try:
            client.ack(mid, qos)
        except aiomqtt.MqttError as exc:
            self.stats.ack_stale += 1
            log.info("could not acknowledge message %d (%s); the broker will send it again", mid, exc)
            return
        self.stats.acked += 1

    async def close(self, *, final: tuple[Topic[M], M] | None = None) -> None:
        """Publish ``final`` (e.g. an ``offline`` status, since a clean disconnect suppresses the last will)
        if connected, then end ``run()``, which disconnects."""
        client = self._client
        if final is not None and client is not None and self._connected.is_set():
            topic, message = final
            try:
                await client.publish(
                    topic.name, encode(message), qos=topic.qos, retain=topic.retain, timeout=2.0
                )
            except (aiomqtt.MqttError, TimeoutError) as exc:
                log.warning("could not publish the final message to %s: %s", topic.name, exc)
        self._stopping = True
        if self._run_task is not None and not self._run_task.done():
            self._run_task.cancel()

    def abort(self) -> None:
        """Stop without waiting on the broker: drop the connection (no DISCONNECT, so the broker publishes
        the last will) and end ``run()``."""
        self._stopping = True
        client = self._client
        if client is not None:
            client.drop_connection()
        if self._run_task is not None and not self._run_task.done():
            self._run_task.cancel()


def topic_has_wildcard(name: str) -> bool:
    return "+" in name or "#" in name


def _payload_bytes(payload: object) -> bytes:
    if isinstance(payload, bytes | bytearray):
        return bytes(payload)
    if payload is None:
        return b""
    return str(payload).encode("utf-8")
