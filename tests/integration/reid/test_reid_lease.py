"""The identity lease against real servers: two stores (as two reid replicas) racing for one identity on
one Redis, two reid services racing over a shared subscription, and the real tracker ending a track whose
identity a waiting entry then gets, over the real broker."""

from __future__ import annotations

import asyncio
import datetime as dt
import uuid
from collections.abc import AsyncIterator
from pathlib import Path

import numpy as np
import pytest
from campus_reid.adapters.redis_store import RedisGalleryStore
from campus_reid.core.lease import Waiter
from campus_reid.core.matcher import ExitGallery
from campus_reid.core.ports import LineKey
from campus_shared.codec import encode_embeddings
from campus_shared.config import CameraConfig, Line, LineRef, TrackerSettings
from campus_shared.mqtt import MqttSettings
from campus_shared.runtime import run_service
from campus_shared.schemas.v1 import Detection, DetectionsMessage, HandoffMessage
from campus_shared.topics import TopicTree
from campus_tracker.app import TrackerService
from campus_tracker.settings import TrackerServiceSettings

from tests.integration.reid.test_reid_service import MODEL, D, Running, _person, client, handoff, settings
from tests.support.eventually import eventually_async
from tests.support.ready import service_online
from tests.support.servers import Mosquitto

pytestmark = pytest.mark.integration

T0 = dt.datetime(2026, 3, 2, 9, 0, tzinfo=dt.UTC)


@pytest.fixture
async def two_stores(redis_db_url: str) -> AsyncIterator[tuple[RedisGalleryStore, RedisGalleryStore]]:
    """Two stores on one Redis and one prefix, each with its own connection: two reid replicas."""
    prefix = f"t{uuid.uuid4().hex[:8]}"
    a = RedisGalleryStore.from_url(redis_db_url, prefix)
    b = RedisGalleryStore.from_url(redis_db_url, prefix)
    try:
        yield a, b
    finally:
        await a.close()
        await b.close()


def _exit(exit_id: str, gid: str, line: str) -> tuple[LineKey, ExitGallery]:
    emb = _person(1, 4)
    return LineKey("west", line, MODEL), ExitGallery(exit_id, gid, "west", line, T0.timestamp(), 600.0, emb)


def _waiter(entry: str, track: int, gid: str, exit_id: str) -> Waiter:
    """Track ``track`` of east (its uid ``east-<track>-1``) waiting for ``gid`` taken from ``exit_id``."""
    return Waiter(entry, f"east-{track}-1", "east", track, gid, exit_id, "west", "edge", 0.9, 3.0, "", 40.0)


async def test_two_replicas_racing_for_one_identity_exactly_one_gets_it(
    two_stores: tuple[RedisGalleryStore, RedisGalleryStore],
) -> None:
    """The identity left through two lines (two exits of one global id); two entries, each matched to one
    of the exits by another replica at the same moment: one takes the identity, the other waits for it."""
    a, b = two_stores
    for round_ in range(20):
        gid = f"west-{round_}-1"
        exits = [_exit(f"x{round_}-{line}", gid, line) for line in ("edge", "north")]
        for key, gallery in exits:
            await a.put_exit(key, gallery)
        (ka, ga), (kb, gb) = exits
        ta, tb = 2 * round_ + 1, 2 * round_ + 2  # new tracks each round (an ended track never holds again)
        got = await asyncio.gather(
            a.claim_identity(ka, ga.exit_id, _waiter(f"e{round_}a", ta, gid, ga.exit_id), False, 0.0),
            b.claim_identity(kb, gb.exit_id, _waiter(f"e{round_}b", tb, gid, gb.exit_id), False, 0.0),
        )
        assert sorted(got) == ["granted", "waiting"], got
        winner, loser = (ta, tb) if got[0] == "granted" else (tb, ta)
        assert await a.holder_of(gid) == f"east-{winner}-1"
        # the winner's track ends (on the other replica): the waiting entry is granted, once
        (granted,) = await b.end_track(f"east-{winner}-1", gid, 60.0, 0.0)
        assert granted.track_id == loser
        assert await a.holder_of(gid) == f"east-{loser}-1"
        assert await a.end_track(f"east-{winner}-1", gid, 60.0, 0.0) == []


async def test_two_replicas_racing_for_one_exit_one_claims_it(
    two_stores: tuple[RedisGalleryStore, RedisGalleryStore],
) -> None:
    a, b = two_stores
    for round_ in range(20):
        gid = f"west-{round_}-1"
        key, gallery = _exit(f"x{round_}", gid, "edge")
        await a.put_exit(key, gallery)
        holder = f"west-{round_}-1"
        assert await a.hold(gid, holder, 30.0, 0.0)
        ta, tb = 2 * round_ + 1, 2 * round_ + 2  # new tracks each round (an ended track never holds again)
        wa = _waiter(f"e{round_}a", ta, gid, gallery.exit_id)
        wb = _waiter(f"e{round_}b", tb, gid, gallery.exit_id)
        got = await asyncio.gather(
            a.claim_identity(key, gallery.exit_id, wa, False, 0.0),
            b.claim_identity(key, gallery.exit_id, wb, False, 0.0),
        )
        assert sorted(got) == ["lost", "waiting"], got  # the exiting track still holds the identity
        (granted,) = await b.end_track(holder, gid, 60.0, 0.0)
        assert granted.track_id == (ta if got[0] == "waiting" else tb)
        assert await a.end_track(holder, gid, 60.0, 0.0) == []  # an end delivered twice grants nothing


async def test_a_lapsed_lease_is_granted_by_the_sweep(
    two_stores: tuple[RedisGalleryStore, RedisGalleryStore],
) -> None:
    """A lost end: the holder's key expires (Redis's TTL), the sweep grants the waiting entry."""
    a, b = two_stores
    key, gallery = _exit("x-lapse", "west-1-1", "edge")
    await a.put_exit(key, gallery)
    assert await a.hold("west-1-1", "west-1-1", 0.3, 0.0)
    waiter = _waiter("e-lapse", 7, "west-1-1", gallery.exit_id)
    assert await a.claim_identity(key, gallery.exit_id, waiter, False, 0.0) == "waiting"

    async def swept() -> bool:
        return bool(await b.grant_lapsed(0.0))

    await eventually_async(swept, what="the lapsed lease's waiter granted", timeout_s=10)
    assert await a.holder_of("west-1-1") == "east-7-1"


async def test_a_waiting_track_claims_nothing_until_granted(
    two_stores: tuple[RedisGalleryStore, RedisGalleryStore],
) -> None:
    """A track waiting for an identity (on one replica) claims no second exit (its entry retry, on the
    other replica): ``queued``, and the exit stays for another entry; once granted it may claim again."""
    a, b = two_stores
    k1, x1 = _exit("x-wait-1", "west-1-1", "edge")
    k2, x2 = _exit("x-wait-2", "west-2-1", "edge")
    k3, x3 = _exit("x-wait-3", "west-3-1", "edge")
    for key, gallery in ((k1, x1), (k2, x2), (k3, x3)):
        await a.put_exit(key, gallery)
    assert await a.hold("west-1-1", "west-1-1", 30.0, 0.0)
    assert await a.claim_identity(k1, x1.exit_id, _waiter("e1", 7, "west-1-1", x1.exit_id), False, 0.0) == (
        "waiting"
    )
    retry = _waiter("e1-retry", 7, "west-2-1", x2.exit_id)
    assert await b.claim_identity(k2, x2.exit_id, retry, False, 0.0) == "queued"
    other = _waiter("e2", 8, "west-2-1", x2.exit_id)
    assert await b.claim_identity(k2, x2.exit_id, other, False, 0.0) == "granted"  # the exit was still there
    (granted,) = await b.end_track("west-1-1", "west-1-1", 60.0, 0.0)
    assert (granted.track_id, await a.holder_of("west-1-1")) == (7, "east-7-1")
    later = _waiter("e1-later", 7, "west-3-1", x3.exit_id)  # granted: no longer waiting (waitfor is stale)
    assert await a.claim_identity(k3, x3.exit_id, later, False, 0.0) == "granted"


def _with_uid(msg: HandoffMessage) -> HandoffMessage:
    return msg.model_copy(update={"track_uid": f"{msg.camera_id}-{msg.track_id}-1"})


def _end(camera: str, track: int, gid: str) -> HandoffMessage:
    return HandoffMessage(
        camera_id=camera,
        captured_at=dt.datetime.now(dt.UTC),
        producer="test/1",
        kind="end",
        track_id=track,
        global_id=gid,
        line="",
        retention_s=600.0,
        track_uid=f"{camera}-{track}-1",
    )


async def test_two_reid_services_give_one_identity_to_one_track(
    mosquitto: Mosquitto, redis_db_url: str, topic_prefix: str
) -> None:
    """Entries spread over two reid services: the identity (two exits of it, on two lines) goes to one
    entering track; a second entry that matched it waits, and gets it when the first track ends."""
    prefix, group = f"t{uuid.uuid4().hex[:6]}", f"g{uuid.uuid4().hex[:6]}"
    a = Running(settings(mosquitto, redis_db_url, topic_prefix, prefix, share_group=group))
    b = Running(settings(mosquitto, redis_db_url, topic_prefix, prefix, share_group=group))
    await a.start()
    await b.start()
    topics = TopicTree(topic_prefix)
    north = (LineRef(camera_id="west", line_id="north"),)
    try:
        async with client(mosquitto, topic_prefix) as (bus, identities):
            exit_edge = _with_uid(handoff("exit", "west", 1, _person(1)))
            exit_north = exit_edge.model_copy(update={"line": "north", "message_id": uuid.uuid4().hex})
            for msg in (exit_edge, exit_north):
                await bus.publish(topics.handoffs("west"), msg)
            await eventually_async(
                lambda: a.service.stats.exits + b.service.stats.exits == 2, what="two exits stored"
            )
            await bus.publish(topics.handoffs("west"), _end("west", 1, "west-1-1"))
            await eventually_async(lambda: a.service.stats.ends + b.service.stats.ends == 1, what="the end")
            for track in range(2, 8):
                entry = _with_uid(handoff("entry", "east", track, _person(1) + 0.01))
                if track % 2:
                    entry = entry.model_copy(update={"associated": north})
                await bus.publish(topics.handoffs("east"), entry)

            def answered() -> bool:
                waits = a.service.stats.lease_conflicts + b.service.stats.lease_conflicts
                return len(identities) == 5 and waits == 1

            await eventually_async(answered, what="5 answers, 1 wait")
            winners = [i for i in identities if i.matched]
            assert [w.global_id for w in winners] == ["west-1-1"]
            first = winners[0].track_id
            await bus.publish(topics.handoffs("east"), _end("east", first, "west-1-1"))
            await eventually_async(lambda: len(identities) == 6, what="the waiting entry's identity")
    finally:
        await a.stop()
        await b.stop()
    assert a.service.stats.entries > 0
    assert b.service.stats.entries > 0
    late = identities[-1]
    assert (late.global_id, late.matched) == ("west-1-1", True)
    assert late.track_id != first
    assert a.service.stats.lease_granted_late + b.service.stats.lease_granted_late == 1


def _walk(frame: int, rng: np.random.Generator, base: np.ndarray) -> DetectionsMessage:
    """West's frame ``frame``: one person walking right across the handoff line at x = 0.5 for 60 frames,
    then nobody (the track is lost, then ended after its buffer)."""
    dets: tuple[Detection, ...] = ()
    if frame < 60:
        x = 0.2 + 0.01 * frame
        emb = (base + 0.3 * rng.standard_normal(D)).astype(np.float32)[None, :]
        dets = (
            Detection(
                box_xyxy_norm=(x, 0.3, x + 0.08, 0.8),
                score=0.9,
                class_id=0,
                embedding_f16_b64=encode_embeddings(emb),
            ),
        )
    return DetectionsMessage(
        camera_id="west",
        captured_at=dt.datetime.now(dt.UTC),
        producer="test/detector",
        frame_index=frame,
        run_id="r1",
        frame_size_px=(640, 480),
        detections=dets,
        embedding_model=MODEL,
        embedding_dim=D,
        source_fps=10.0,
    )


async def test_the_tracker_ending_a_track_releases_its_identity_to_the_waiting_entry(
    mosquitto: Mosquitto, redis_db_url: str, topic_prefix: str, tmp_path: Path
) -> None:
    """The real tracker: its track crosses the handoff line (exit), an entry on the other camera matches it
    while it is still live (it waits), the track is lost and ended (its ``end``), the entry gets the id."""
    west = CameraConfig(
        camera_id="west",
        name="west",
        tracker=TrackerSettings(track_buffer_s=0.5),
        lines=(
            Line(
                name="edge",
                start=(0.5, 0.0),
                end=(0.5, 1.0),
                handoff=True,
                exit_direction="right_to_left",
                associations=(LineRef(camera_id="east", line_id="edge"),),
            ),
        ),
    )
    (tmp_path / "west.json").write_text(west.model_dump_json(), encoding="utf-8")
    mqtt = MqttSettings(host=mosquitto.host, port=mosquitto.port, topic_root=topic_prefix)
    tracker_cfg = TrackerServiceSettings(
        instance=f"trk-{uuid.uuid4().hex[:6]}",
        cameras=("west",),
        config_dir=tmp_path,
        mqtt=mqtt,
        heartbeat_s=0.5,
    )
    stop_tracker = asyncio.Event()
    reid = Running(settings(mosquitto, redis_db_url, topic_prefix, f"t{uuid.uuid4().hex[:6]}"))
    await reid.start()
    before = dt.datetime.now(dt.UTC)
    tracker = asyncio.create_task(
        run_service(TrackerService(tracker_cfg), tracker_cfg, install_signals=False, stop_event=stop_tracker)
    )
    topics = TopicTree(topic_prefix)
    rng = np.random.default_rng(3)
    base = rng.standard_normal(D)
    try:
        await service_online(
            mosquitto.port, topic_prefix, "tracker", tracker_cfg.instance, started_after=before
        )
        async with client(mosquitto, topic_prefix) as (bus, identities):
            frame = 0
            while reid.service.stats.exits == 0:
                assert frame < 60, "the walk ended without an exit handoff reaching reid"
                await bus.publish(topics.detections("west"), _walk(frame, rng, base))
                frame += 1
                await asyncio.sleep(0.05)  # a camera's pace (the tracker's queue drops the oldest frame)
            # the person is on the other camera now; west's track is still live (in view, then lost)
            entry = handoff(
                "entry", "east", 7, (base + 0.3 * rng.standard_normal((10, D))).astype(np.float32)
            )
            entry = _with_uid(entry)
            await bus.publish(topics.handoffs("east"), entry)
            await eventually_async(lambda: reid.service.stats.lease_conflicts == 1, what="the entry waits")
            assert identities == []
            while reid.service.stats.ends == 0:
                assert frame < 200, "the tracker never ended the track"
                await bus.publish(topics.detections("west"), _walk(frame, rng, base))
                frame += 1
                await asyncio.sleep(0.05)
            await eventually_async(lambda: len(identities) == 1, what="the granted identity")
    finally:
        stop_tracker.set()
        await asyncio.wait_for(tracker, 20.0)
        await reid.stop()
    (identity,) = identities
    assert identity.track_id == 7
    assert identity.matched
    assert identity.global_id.startswith("west-1-")  # the west track's own id, <camera>-<track>-<epoch>
    assert identity.entry_id == entry.message_id
    assert identity.revision >= 1
    assert reid.service.stats.lease_granted_late == 1
