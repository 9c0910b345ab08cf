"""The identity lease: one global identity held by at most one live track at a time (pure rules, and the
reid service's handling of exits, entries and ends on the in-memory store)."""

from __future__ import annotations

import datetime as dt
from typing import Any

import pytest
from campus_reid.adapters.memory_store import MemoryGalleryStore
from campus_reid.app import ReidService
from campus_reid.core import lease
from campus_reid.core.lease import Waiter
from campus_reid.core.matcher import MatchRule
from campus_reid.core.travel import TravelLearning, TravelWindows
from campus_reid.flow import QUEUED, entry_from_message, match_entry_leased
from campus_reid.settings import ReidServiceSettings
from campus_shared.config import CameraConfig, Line, LineRef, ReidSettings, TrackerSettings
from campus_shared.schemas.v1 import ConfigMessage, HandoffMessage
from campus_tracker.core.config import TrackerConfig

from tests.support.reid_fakes import T0, FakeContext, ended, handoff, person


def test_the_lease_rules() -> None:
    assert lease.may_hold(None, "a", me_ended=False)
    assert lease.may_hold("a", "a", me_ended=False)
    assert not lease.may_hold("b", "a", me_ended=False)  # another live track holds it
    assert not lease.may_hold(None, "a", me_ended=True)  # an ended track never holds again
    assert lease.claim_outcome(None, "a", me_ended=False, overlapping=False) == "granted"
    assert lease.claim_outcome("a", "a", me_ended=False, overlapping=False) == "granted"
    assert lease.claim_outcome("b", "a", me_ended=False, overlapping=False) == "waiting"
    assert lease.claim_outcome("b", "a", me_ended=False, overlapping=True) == "granted"
    assert lease.claim_outcome("b", "a", me_ended=True, overlapping=False) == "granted"
    assert lease.takes_hold("granted", me_ended=False, overlapping=False)
    assert not lease.takes_hold("granted", me_ended=False, overlapping=True)
    assert not lease.takes_hold("granted", me_ended=True, overlapping=False)
    assert not lease.takes_hold("waiting", me_ended=False, overlapping=False)
    assert lease.releases("a", "a")
    assert not lease.releases("b", "a")
    assert not lease.releases(None, "a")
    assert lease.may_claim(None)
    assert not lease.may_claim("west-1-1")  # the track waits for an identity already


async def test_a_waiting_track_claims_no_second_exit() -> None:
    """An entry retry of a track that waits for an identity claims nothing (``lease.may_claim``): the other
    person's exit stays free for that person's own entry, and the track gets the identity it waited for."""
    svc, store, ctx = _svc(), MemoryGalleryStore(), FakeContext()
    anyctx: Any = ctx
    await svc.handle(anyctx, store, handoff("exit", "west", 1, person(1), 0.0, uid=True))
    await svc.handle(anyctx, store, handoff("entry", "east", 7, person(1), 3.0, uid=True))  # waits
    assert store.waiting_for("east-7-1") == "west-1-1"
    await svc.handle(anyctx, store, handoff("exit", "west", 2, person(2), 4.0, uid=True))
    await svc.handle(anyctx, store, ended("west", 2, 4.5))
    retry = handoff("entry", "east", 7, person(2), 5.0, uid=True)  # newer samples, like person 2
    await svc.handle(anyctx, store, retry)
    assert ctx.bus.identities == []
    assert (svc.stats.lease_queued, svc.stats.lease_conflicts) == (1, 1)
    await svc.handle(anyctx, store, retry)  # redelivered: still nothing
    assert ctx.bus.identities == []
    await svc.handle(anyctx, store, handoff("entry", "east", 8, person(2), 6.0, uid=True))
    (second,) = ctx.bus.identities
    assert (second.track_id, second.global_id) == (8, "west-2-1")  # person 2's exit was still there
    await svc.handle(anyctx, store, ended("west", 1, 7.0))
    assert [(i.track_id, i.global_id) for i in ctx.bus.identities] == [(8, "west-2-1"), (7, "west-1-1")]
    assert store.waiting_for("east-7-1") is None  # granted: it waits no more


async def test_a_queued_entry_claims_and_teaches_nothing() -> None:
    """The flow's answer for an entry of a waiting track: no match, ``queued``, the exit still there, and no
    travel time learned from a handoff that did not happen."""
    svc, store, ctx = _svc(), MemoryGalleryStore(), FakeContext()
    anyctx: Any = ctx
    await svc.handle(anyctx, store, handoff("exit", "west", 1, person(1), 0.0, uid=True))
    await svc.handle(anyctx, store, handoff("entry", "east", 7, person(1), 3.0, uid=True))  # waits
    await svc.handle(anyctx, store, handoff("exit", "west", 2, person(2), 4.0, uid=True))
    windows = TravelWindows(TravelLearning(min_confirmed=1, confirm_lead=0.0))
    retry = entry_from_message(handoff("entry", "east", 7, person(2), 5.0, uid=True))
    outcome = await match_entry_leased(store, retry, MatchRule(min_similarity=0.5), windows)
    assert (outcome.lease, outcome.decision.reason, outcome.decision.matched) == ("queued", QUEUED, None)
    assert outcome.decision.candidates[0].global_id == "west-2-1"  # it did match person 2's exit ...
    assert windows.max_travel_s("west", "edge", "east", "edge") is None  # ... and learned nothing from it
    other = entry_from_message(handoff("entry", "east", 8, person(2), 6.0, uid=True))
    taken = await match_entry_leased(store, other, MatchRule(min_similarity=0.5), windows)
    assert taken.lease == "waiting"  # person 2's exit was still there; its track still holds the identity
    assert taken.waiter is not None
    assert taken.waiter.global_id == "west-2-1"


def test_lease_ttl_is_the_track_buffer_plus_the_hold() -> None:
    assert lease.lease_ttl_s(5.0, 30.0) == 35.0
    assert lease.lease_ttl_s(None, 30.0) == 30.0 + lease.TRACKER_DEFAULT_BUFFER_S
    # the reid service cannot import the tracker: its copy of the default must follow the tracker's
    assert TrackerConfig().track_buffer_s == lease.TRACKER_DEFAULT_BUFFER_S


def test_track_uid_falls_back_to_camera_and_track() -> None:
    assert lease.track_uid("west", 3, "west-3-99") == "west-3-99"
    assert lease.track_uid("west", 3, None) == "west-3"


def test_waiter_round_trips_and_refuses_junk() -> None:
    w = Waiter("e1", "east-7-1", "east", 7, "west-1-1", "x1", "west", "edge", 0.9, 4.0, T0.isoformat(), 32.0)
    assert Waiter.from_json(w.to_json()) == w
    with pytest.raises(ValueError, match="not a waiter record"):
        Waiter.from_json(b'{"entry_id": 1}')


def _svc(**configs: CameraConfig) -> ReidService:
    svc = ReidService(ReidServiceSettings(instance="t"))
    for cfg in configs.values():
        svc.offer_config(ConfigMessage(camera_id=cfg.camera_id, captured_at=T0, producer="api/1", config=cfg))
    return svc


async def test_an_entry_waits_while_the_exiting_track_lives_and_gets_the_identity_at_its_end() -> None:
    svc, store, ctx = _svc(), MemoryGalleryStore(), FakeContext()
    anyctx: Any = ctx
    await svc.handle(anyctx, store, handoff("exit", "west", 1, person(1), 0.0, uid=True))
    assert (
        store.holder_of("west-1-1", _at(0.5).timestamp()) == "west-1-1"
    )  # the exiting track still holds its id
    entry = handoff("entry", "east", 7, person(1), 3.0, uid=True)
    await svc.handle(anyctx, store, entry)
    assert ctx.bus.identities == []  # one person, two places: not published
    assert svc.stats.lease_conflicts == 1
    await svc.handle(anyctx, store, entry)  # redelivered while waiting: still nothing, no second claim
    assert ctx.bus.identities == []
    await svc.handle(anyctx, store, ended("west", 1, 4.0))
    (identity,) = ctx.bus.identities
    assert (identity.track_id, identity.global_id, identity.matched) == (7, "west-1-1", True)
    assert identity.entry_id == entry.message_id
    assert identity.revision == 1
    assert (identity.from_camera_id, identity.from_line_id) == ("west", "edge")
    assert svc.stats.lease_granted_late == 1
    assert store.holder_of("west-1-1", _at(4.5).timestamp()) == "east-7-1"
    await svc.handle(anyctx, store, entry)  # redelivered after the grant: the granted identity again
    assert [i.message_id for i in ctx.bus.identities] == [identity.message_id] * 2


async def test_a_later_assignment_of_a_track_has_a_newer_revision() -> None:
    svc, store, ctx = _svc(), MemoryGalleryStore(), FakeContext()
    anyctx: Any = ctx
    await svc.handle(anyctx, store, handoff("entry", "east", 7, person(1), 3.0, uid=True))  # nothing to match
    await svc.handle(anyctx, store, handoff("exit", "west", 1, person(1), 4.0, uid=True))
    await svc.handle(anyctx, store, ended("west", 1, 5.0))
    await svc.handle(anyctx, store, handoff("entry", "east", 7, person(1), 6.0, uid=True))  # a retry: matched
    first, second = ctx.bus.identities
    assert (first.matched, second.matched) == (False, True)
    assert second.revision > first.revision


async def test_a_waiting_track_that_ends_first_is_never_granted() -> None:
    svc, store, ctx = _svc(), MemoryGalleryStore(), FakeContext()
    anyctx: Any = ctx
    await svc.handle(anyctx, store, handoff("exit", "west", 1, person(1), 0.0, uid=True))
    await svc.handle(anyctx, store, handoff("entry", "east", 7, person(1), 3.0, uid=True))
    await svc.handle(anyctx, store, ended("east", 7, 3.5))
    await svc.handle(anyctx, store, ended("west", 1, 4.0))
    assert ctx.bus.identities == []
    assert store.holder_of("west-1-1", _at(4.5).timestamp()) is None


async def test_an_end_handled_before_the_exit_leaves_the_identity_free() -> None:
    """Two replicas may handle a track's end before its exit: the ended track never holds again."""
    svc, store, ctx = _svc(), MemoryGalleryStore(), FakeContext()
    anyctx: Any = ctx
    await svc.handle(anyctx, store, ended("west", 1, 1.0))
    await svc.handle(anyctx, store, handoff("exit", "west", 1, person(1), 0.0, uid=True))
    await svc.handle(anyctx, store, handoff("entry", "east", 7, person(1), 3.0, uid=True))
    (identity,) = ctx.bus.identities
    assert identity.global_id == "west-1-1"
    assert svc.stats.lease_exit_conflicts == 1


async def test_overlapping_lines_have_no_lease() -> None:
    east = CameraConfig(
        camera_id="east",
        name="east",
        revision=1,
        lines=(
            Line(
                name="edge",
                start=(0.2, 0.0),
                end=(0.2, 1.0),
                handoff=True,
                associations=(LineRef(camera_id="west", line_id="edge", overlapping=True),),
            ),
        ),
    )
    svc, store, ctx = _svc(east=east), MemoryGalleryStore(), FakeContext()
    anyctx: Any = ctx
    await svc.handle(anyctx, store, handoff("exit", "west", 1, person(1), 0.0, uid=True))
    msg = handoff("entry", "east", 7, person(1), 3.0, uid=True)
    refs = (LineRef(camera_id="west", line_id="edge", overlapping=True),)
    await svc.handle(anyctx, store, msg.model_copy(update={"associated": refs}))
    (identity,) = ctx.bus.identities
    assert identity.global_id == "west-1-1"
    assert svc.stats.lease_conflicts == 0
    assert store.holder_of("west-1-1", _at(3.5).timestamp()) == "west-1-1"  # the west track still holds it


async def test_a_lapsed_lease_is_released_by_the_sweep() -> None:
    """A lost end: the holder's lease TTL (its camera's track buffer plus lease_hold_s) runs out."""
    west = CameraConfig(
        camera_id="west",
        name="west",
        revision=1,
        tracker=TrackerSettings(track_buffer_s=1.0),
        reid=ReidSettings(lease_hold_s=4.0),
    )
    svc, store, ctx = _svc(west=west), MemoryGalleryStore(), FakeContext()
    anyctx: Any = ctx
    assert svc.lease_ttl_s("west") == 5.0
    await svc.handle(anyctx, store, handoff("exit", "west", 1, person(1), 0.0, uid=True))
    await svc.handle(anyctx, store, handoff("entry", "east", 7, person(1), 3.0, uid=True))
    assert await store.grant_lapsed(_at(4.9).timestamp()) == []
    (waiter,) = await store.grant_lapsed(_at(5.1).timestamp())
    await svc.publish_grant(anyctx, store, waiter)
    (identity,) = ctx.bus.identities
    assert (identity.track_id, identity.global_id) == (7, "west-1-1")


async def test_two_entries_for_one_identity_one_gets_it_the_other_waits() -> None:
    """The identity left through two lines (two exits of one global id): only one entry takes it."""
    svc, store, ctx = _svc(), MemoryGalleryStore(), FakeContext()
    anyctx: Any = ctx
    await svc.handle(anyctx, store, handoff("exit", "west", 1, person(1), 0.0, uid=True))
    other_line = handoff("exit", "west", 1, person(1), 1.0, uid=True).model_copy(update={"line": "north"})
    await svc.handle(anyctx, store, other_line)
    await svc.handle(anyctx, store, ended("west", 1, 2.0))
    await svc.handle(anyctx, store, handoff("entry", "east", 7, person(1), 3.0, uid=True))
    north = LineRef(camera_id="west", line_id="north")
    second = handoff("entry", "east", 8, person(1), 3.5, uid=True).model_copy(update={"associated": (north,)})
    await svc.handle(anyctx, store, second)
    (identity,) = ctx.bus.identities
    assert identity.track_id == 7
    assert svc.stats.lease_conflicts == 1
    await svc.handle(anyctx, store, ended("east", 7, 9.0, global_id="west-1-1"))
    assert [(i.track_id, i.global_id) for i in ctx.bus.identities] == [(7, "west-1-1"), (8, "west-1-1")]


def test_an_end_handoff_carries_no_embeddings() -> None:
    with pytest.raises(ValueError, match="no embeddings"):
        HandoffMessage(
            camera_id="west",
            captured_at=T0,
            producer="tracker/t",
            kind="end",
            track_id=1,
            global_id="g",
            line="",
            retention_s=60.0,
            embedding_count=1,
        )
    with pytest.raises(ValueError, match="at least one embedding"):
        HandoffMessage(
            camera_id="west",
            captured_at=T0,
            producer="t/t",
            kind="exit",
            track_id=1,
            global_id="g",
            line="l",
            retention_s=60.0,
        )


def _at(s: float) -> dt.datetime:
    return T0 + dt.timedelta(seconds=s)


async def test_a_tracker_that_does_not_report_ends_holds_nothing() -> None:
    """Exits and entries without a track uid (a tracker from before the lease) are matched as before."""
    svc, store, ctx = _svc(), MemoryGalleryStore(), FakeContext()
    anyctx: Any = ctx
    await svc.handle(anyctx, store, handoff("exit", "west", 1, person(1), 0.0))
    await svc.handle(anyctx, store, handoff("entry", "east", 7, person(1), 3.0))
    (identity,) = ctx.bus.identities
    assert identity.global_id == "west-1-1"
    assert store.holder_of("west-1-1", _at(3.5).timestamp()) is None
