"""Each service SIGKILLed and started again (no drain, no offline status of its own: the broker's last will
says ``offline``). After the restart it is online by itself, runs the retained config, and nothing reliable
that was published while it was away is lost.

The ingest service's SIGKILL test lives with its other fault tests (tests/integration/ingest/).
"""

from __future__ import annotations

import asyncio
import contextlib
import datetime as dt
import uuid
from pathlib import Path
from typing import Any

import httpx
import pytest
import yaml  # type: ignore[import-untyped, unused-ignore]
from campus_shared.mqtt import MqttBus, MqttSettings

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
from tests.support.servers import Mosquitto, OidcProvider

pytestmark = pytest.mark.integration

CAMERA = "cam1"
COMPOSE_FILE = Path(__file__).resolve().parents[3] / "deploy" / "compose" / "campus-compose.yaml"
#: Handoff pairs published while the reid service is down.
PAIRS_WHILE_DOWN = 3
#: Seconds the restarted reid gets to answer the entries that waited for it.
ANSWER_S = 15.0


async def kill_and_see_last_will(obs: Observer, proc: ServiceProcess) -> dt.datetime:
    """SIGKILL ``proc``; wait for the broker's last will (``offline``); return the dead process's start."""
    last = obs.seen.status(proc.service, proc.instance)
    assert last is not None
    assert last.started_at is not None
    proc.kill()
    await obs.until(
        lambda s: s.state(proc.service, proc.instance) == "offline",
        START_S,
        f"the last will of {proc.service}/{proc.instance}",
    )
    return last.started_at


async def test_tracker_sigkill_restart_runs_retained_config(
    mosquitto: Mosquitto, topic_prefix: str, processes: Processes
) -> None:
    instance = f"trk-{uuid.uuid4().hex[:6]}"
    env = service_env(
        "tracker", port=mosquitto.port, topic_root=topic_prefix, instance=instance, CAMERAS=CAMERA
    )
    async with observing(mosquitto.port, topic_prefix) as obs:
        t = obs.topics
        await obs.bus.publish(t.config(CAMERA), feeds.config(CAMERA, 3))
        tracker = processes.start("tracker", env, instance)
        await obs.until(
            lambda s: (s.status("tracker", instance) or _none()).config_revisions.get(CAMERA) == 3,
            START_S,
            f"tracker online on revision 3\n{tracker.log_tail()}",
        )
        dead_start = await kill_and_see_last_will(obs, tracker)
        tracker.start()
        await obs.until(
            lambda s: (
                online_since(s, "tracker", instance, dead_start)
                and (s.status("tracker", instance) or _none()).config_revisions.get(CAMERA) == 3
            ),
            START_S,
            f"the restarted tracker is online on the retained revision 3\n{tracker.log_tail()}",
        )
        restarted_at = dt.datetime.now(dt.UTC)
        for frame in range(2 * feeds.CYCLE_FRAMES):
            await obs.bus.publish(t.detections(CAMERA), feeds.detections(CAMERA, frame))
            await asyncio.sleep(1.0 / feeds.FPS)  # a camera's pace
        status = await obs.ping("tracker", instance)
        await obs.settled()  # what the tracker published before its answer is collected
        producer = f"tracker/{instance}"
        fresh = {
            m.message_id: m.seq
            for m in [*obs.seen.events, *obs.seen.occupancy]
            if m.producer == producer and m.captured_at >= restarted_at
        }
    assert tracker.alive, tracker.log_tail()
    assert status.stats[f"{CAMERA}.frames"] > 0
    assert sorted(fresh.values()) == list(range(1, len(fresh) + 1)), sorted(fresh.values())
    assert fresh, "the restarted tracker publishes events"


def reid_env(broker: Mosquitto, root: str, instance: str, redis_url: str, **extra: str) -> dict[str, str]:
    return service_env(
        "reid",
        port=broker.port,
        topic_root=root,
        instance=instance,
        REDIS_URL=redis_url,
        REDIS_PREFIX=f"t{uuid.uuid4().hex[:6]}",
        **extra,
    )


async def _handoffs_while_reid_is_down(
    broker: Mosquitto, root: str, processes: Processes, env: dict[str, str], instance: str
) -> list[int]:
    """Start reid, SIGKILL it, publish ``PAIRS_WHILE_DOWN`` exit/entry pairs, start it again; the track ids
    of the identities it then publishes."""
    reid = processes.start("reid", env, instance)
    async with observing(broker.port, root) as obs:
        await obs.until(
            lambda s: online_since(s, "reid", instance, None), START_S, f"reid online\n{reid.log_tail()}"
        )
        dead_start = await kill_and_see_last_will(obs, reid)
        sender = MqttBus(MqttSettings(port=broker.port, topic_root=root))
        runner = asyncio.create_task(sender.run())
        try:
            await sender.wait_connected(START_S)
            for pair in range(PAIRS_WHILE_DOWN):
                await sender.publish(obs.topics.handoffs("west"), feeds.handoff("exit", pair))
                await sender.publish(obs.topics.handoffs("east"), feeds.handoff("entry", pair))
        finally:
            await sender.close()
            runner.cancel()
            await asyncio.gather(runner, return_exceptions=True)
        reid.start()
        await obs.until(
            lambda s: online_since(s, "reid", instance, dead_start),
            START_S,
            f"the restarted reid is online\n{reid.log_tail()}",
        )
        with contextlib.suppress(AssertionError):  # the caller compares what arrived
            await obs.until(lambda s: len(s.identities) >= PAIRS_WHILE_DOWN, ANSWER_S, "identities")
        assert reid.alive, reid.log_tail()
        return sorted(i.track_id for i in obs.seen.identities)


async def test_reid_sigkill_with_production_settings_loses_no_handoff(
    mosquitto: Mosquitto, redis_db_url: str, topic_prefix: str, processes: Processes
) -> None:
    instance = f"reid-{uuid.uuid4().hex[:6]}"
    # the session settings of the reid service in deploy/compose/campus-compose.yaml (none today)
    env = reid_env(
        mosquitto,
        topic_prefix,
        instance,
        redis_db_url,
        SHARE_GROUP=f"g{instance[-6:]}",
        **production_reid_session(),
    )
    answered = await _handoffs_while_reid_is_down(mosquitto, topic_prefix, processes, env, instance)
    assert answered == list(range(PAIRS_WHILE_DOWN))


def production_reid_session() -> dict[str, str]:
    """``MQTT__CLIENT_ID`` / ``MQTT__SESSION_EXPIRY_S`` as the campus compose file sets them for reid (a
    unique client id per test run, so tests never share a session)."""
    compose = yaml.safe_load(COMPOSE_FILE.read_text())
    environment: dict[str, Any] = compose["services"]["reid"].get("environment") or {}
    found: dict[str, str] = {}
    if "CAMPUS_REID_MQTT__CLIENT_ID" in environment:
        found["MQTT__CLIENT_ID"] = f"{environment['CAMPUS_REID_MQTT__CLIENT_ID']}-{uuid.uuid4().hex[:6]}"
    if "CAMPUS_REID_MQTT__SESSION_EXPIRY_S" in environment:
        found["MQTT__SESSION_EXPIRY_S"] = str(environment["CAMPUS_REID_MQTT__SESSION_EXPIRY_S"])
    return found


async def test_reid_sigkill_with_a_persistent_session_loses_no_handoff(
    mosquitto: Mosquitto, redis_db_url: str, topic_prefix: str, processes: Processes
) -> None:
    instance = f"reid-{uuid.uuid4().hex[:6]}"
    env = reid_env(
        mosquitto,
        topic_prefix,
        instance,
        redis_db_url,
        SHARE_GROUP=f"g{instance[-6:]}",
        MQTT__CLIENT_ID=f"campus-{instance}",
        MQTT__SESSION_EXPIRY_S="3600",
    )
    answered = await _handoffs_while_reid_is_down(mosquitto, topic_prefix, processes, env, instance)
    assert answered == list(range(PAIRS_WHILE_DOWN))


async def test_config_api_sigkill_loses_no_config_change(
    mosquitto: Mosquitto,
    redis_db_url: str,
    topic_prefix: str,
    processes: Processes,
    oidc: OidcProvider,
    tmp_path: Path,
) -> None:
    """A change saved just before the kill is published after the restart (the outbox is in the database);
    every revision reaches the broker once, in order."""
    api, base = start_config_api(
        processes, mosquitto, topic_prefix, f"sqlite+aiosqlite:///{tmp_path / 'cfg.db'}", redis_db_url, oidc
    )
    camera = f"k{uuid.uuid4().hex[:6]}"
    document = {"camera_id": camera, "name": "Gate"}
    headers = {"Authorization": f"Bearer {oidc.token('campus-admin')}"}
    async with observing(mosquitto.port, topic_prefix) as obs:
        await wait_http(base, api)
        await obs.until(lambda s: online_since(s, "config-api", api.instance, None), START_S, api.log_tail())
        async with httpx.AsyncClient(base_url=base, timeout=10.0, headers=headers) as http:
            assert (await http.post("/api/v1/cameras", json=document)).status_code == 201
            saved = await http.put(f"/api/v1/cameras/{camera}/config", json={**document, "name": "Gate 2"})
            assert saved.status_code == 200, saved.text
        await kill_and_see_last_will(obs, api)
        api.start()
        await wait_http(base, api)
        async with httpx.AsyncClient(base_url=base, timeout=10.0, headers=headers) as http:
            head = (await http.get(f"/api/v1/cameras/{camera}/config")).json()
            third = await http.put(f"/api/v1/cameras/{camera}/config", json={**document, "name": "Gate 3"})
        await obs.until(lambda s: 3 in s.config_revisions(camera), 20.0, f"revision 3\n{api.log_tail()}")
        await obs.settled(("config-api", api.instance))  # a config published twice would be in by now
        revisions = obs.seen.config_revisions(camera)
    assert head["revision"] == 2
    assert head["name"] == "Gate 2"
    assert third.status_code == 200, third.text
    assert revisions == [1, 2, 3], revisions
    assert api.alive, api.log_tail()


class _NoStatus:
    config_revisions: dict[str, int] = {}  # noqa: RUF012 - read-only stand-in


def _none() -> _NoStatus:
    return _NoStatus()
