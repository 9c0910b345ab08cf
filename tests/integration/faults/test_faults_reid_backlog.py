"""The reid service SIGKILLed with a backlog of handoffs it had received but not handled yet.

Its gallery store (a private Redis) is frozen with SIGSTOP while a burst of handoffs arrives, so the reid is
stuck retrying the first of them with the rest queued; then it is SIGKILLed, Redis resumes and the reid is
started again with the same client id (persistent session). The bus acknowledges a handoff only after it
was handled (``manual_ack``), so the broker sends every unacknowledged one again; with acks on arrival the
queued ones were lost (the broker had been told they were delivered). Every entry must get exactly one
identity (copies of a redelivered decision carry the same ``message_id``), every exit must be stored.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import uuid
from collections.abc import Callable

import pytest
from campus_shared.mqtt import MqttBus, MqttSettings
from campus_shared.schemas.v1 import HandoffMessage
from campus_shared.topics import Topic

from tests.integration.faults import feeds
from tests.integration.faults.procs import (
    START_S,
    Observed,
    Processes,
    observing,
    online_since,
    service_env,
)
from tests.support.servers import Mosquitto, Redis

pytestmark = pytest.mark.integration

#: Pairs handled normally before the store freezes.
PAIRS_BEFORE = 3
#: Pairs published while the store is frozen: more handoffs than the broker keeps in flight to one client
#: (Mosquitto's max_inflight_messages, 20 by default), so some wait in the broker and some in the reid.
PAIRS_BACKLOG = 15
#: Exits without an entry, published in the backlog: each must end up stored.
LONE_EXITS = 3
#: Seconds the restarted reid gets to answer every entry.
ANSWER_S = 45.0


def _answered(seen: Observed, tracks: range) -> bool:
    return set(tracks) <= {i.track_id for i in seen.identities}


async def test_reid_sigkilled_mid_backlog_loses_no_handoff_and_answers_each_entry_once(
    mosquitto: Mosquitto,
    start_server: Callable[[Redis], Redis],
    topic_prefix: str,
    processes: Processes,
) -> None:
    redis = start_server(Redis())
    instance = f"reid-{uuid.uuid4().hex[:6]}"
    prefix = f"t{instance[-6:]}"
    env = service_env(
        "reid",
        port=mosquitto.port,
        topic_root=topic_prefix,
        instance=instance,
        REDIS_URL=redis.url(0),
        REDIS_PREFIX=prefix,
        REDIS_TIMEOUT_S="0.5",
        SHARE_GROUP=f"g{instance[-6:]}",
        MQTT__CLIENT_ID=f"campus-{instance}",
        MQTT__SESSION_EXPIRY_S="3600",
    )
    entries = range(PAIRS_BEFORE + PAIRS_BACKLOG)
    lone = [feeds.handoff("exit", 1000 + n) for n in range(LONE_EXITS)]
    reid = processes.start("reid", env, instance)
    redis_pid = redis.pid
    assert redis_pid is not None
    frozen = False
    async with observing(mosquitto.port, topic_prefix) as obs:
        sender = MqttBus(MqttSettings(port=mosquitto.port, topic_root=topic_prefix, publish_timeout_s=30.0))
        runner = asyncio.create_task(sender.run())
        try:
            await obs.until(
                lambda s: online_since(s, "reid", instance, None), START_S, f"reid online\n{reid.log_tail()}"
            )
            await sender.wait_connected(START_S)

            def handoffs(msg: HandoffMessage) -> Topic[HandoffMessage]:
                return obs.topics.handoffs(msg.camera_id or "")  # each on its camera's topic

            for pair in range(PAIRS_BEFORE):
                for kind in ("exit", "entry"):
                    msg = feeds.handoff(kind, pair)
                    await sender.publish(handoffs(msg), msg)
            await obs.until(
                lambda s: _answered(s, range(PAIRS_BEFORE)), 20.0, f"first identities\n{reid.log_tail()}"
            )
            # The store freezes: the reid takes the next handoff and retries it; the others queue up.
            os.kill(redis_pid, signal.SIGSTOP)
            frozen = True
            for pair in range(PAIRS_BEFORE, PAIRS_BEFORE + PAIRS_BACKLOG):
                for kind in ("exit", "entry"):
                    msg = feeds.handoff(kind, pair)
                    await sender.publish(handoffs(msg), msg)
            for message in lone:
                await sender.publish(handoffs(message), message)
            await obs.until(
                lambda s: (s.stat("reid", instance, "store_errors") or 0.0) >= 2.0,
                20.0,
                f"the reid retrying against the frozen store\n{reid.log_tail()}",
            )
            received = obs.seen.stat("reid", instance, "mqtt_received")
            dead = obs.seen.status("reid", instance)
            assert dead is not None
            assert dead.started_at is not None
            reid.kill()
            await obs.until(
                lambda s: s.state("reid", instance) == "offline", START_S, "the last will of the reid"
            )
            os.kill(redis_pid, signal.SIGCONT)
            frozen = False
            reid.start()
            await obs.until(
                lambda s: online_since(s, "reid", instance, dead.started_at),
                START_S,
                f"the restarted reid online\n{reid.log_tail()}",
            )
            with contextlib.suppress(AssertionError):  # compared below, with what is missing
                await obs.until(lambda s: _answered(s, entries), ANSWER_S, "identities")
            await obs.settled(("reid", instance))  # whatever it was still sending has arrived
        finally:
            if frozen:
                os.kill(redis_pid, signal.SIGCONT)
            await sender.close()
            runner.cancel()
            await asyncio.gather(runner, return_exceptions=True)
        identities = list(obs.seen.identities)
    assert reid.alive, reid.log_tail()
    logs = processes.logs()
    answered = sorted({i.track_id for i in identities})
    assert answered == list(entries), f"entries without identity: {set(entries) - set(answered)}\n{logs}"
    by_track: dict[int, set[str]] = {}
    for identity in identities:
        by_track.setdefault(identity.track_id, set()).add(identity.message_id)
    twice = {t: ids for t, ids in by_track.items() if len(ids) != 1}
    assert not twice, f"entries with more than one distinct identity: {twice}"
    wrong = [
        (i.track_id, i.global_id)
        for i in identities
        if (i.matched, i.global_id) != (True, f"west-{i.track_id}-1")
    ]
    assert not wrong, f"entries not matched to their own exit: {wrong}"
    stored = [redis.command("EXISTS", f"{prefix}:exit:{m.message_id}") for m in lone]
    assert stored == [1] * LONE_EXITS, stored
    # The handoffs were in the killed process (not only in the broker) when it died.
    assert received is not None
    assert received > 2 * PAIRS_BEFORE, received
