"""The reid service: exit galleries into Redis, entries matched against them, identities out.

Subscribes to every camera's ``cameras/+/handoffs`` (QoS 1; through ``$share/<group>/`` when
``share_group`` is set, so several instances split the work) and to every camera's retained ``config``
(plain subscription: brokers do not deliver retained messages to shared subscriptions), whose ``reid``
section sets the rule for entries of that camera, the retention of its exits and its handoffs' size. A
handoff over its camera's limits (size, rate: ``campus_reid.core.limits``) is counted and dropped before
Redis. For an exit it stores the gallery (TTL = its camera's configured retention, not the message's). For
an entry it matches against the lines its camera's config associates with its line, claims the winner
atomically in Redis, logs the decision with its scores (DEBUG), records the outcome (so a redelivered
entry gets the same answer) and publishes ``identity`` to the entering camera. An entry that matches
nothing keeps its own global id (``matched=False``). Stateless apart from Redis and the travel windows it
learns from its confirmed handoffs (``campus_reid.core.travel``, in memory).

One identity in one place (``campus_reid.core.lease``, docs/REID.md): an exit makes its track the holder of
its global id; an entry that matched an exit whose identity another live track still holds waits (counted
as ``lease_conflicts``; nothing is published) until that track's ``end`` handoff releases it (or its lease's
TTL runs out: the sweep every ``lease_sweep_s``), and is then granted: its identity is published then, with
a newer ``revision`` than any before for that track. Every published identity carries the track's next
revision, so a consumer applies only the newest.

At-least-once: a handoff is acknowledged to the broker only after its outcome is in Redis (an exit stored)
or published (an entry's identity), or after it was skipped as bad; one that was queued or being handled when
the process died is sent again by the broker (persistent session: ``MQTT__CLIENT_ID`` and
``MQTT__SESSION_EXPIRY_S``). Handling one twice is harmless: an exit already stored is stored alike, an exit
already claimed or superseded is not brought back (the store keeps a tombstone), and an entry already decided
gets its recorded identity again (same ``message_id``, so consumers can drop the copy).
"""

from __future__ import annotations

import asyncio
import contextlib
import datetime as dt
import logging
import time
from collections import Counter
from dataclasses import dataclass, field

from campus_shared.backoff import Backoff
from campus_shared.config import CameraConfig, ReidSettings
from campus_shared.errors import CampusError
from campus_shared.metrics import MetricSpecs, counter
from campus_shared.runtime import ServiceContext, StatusFields, next_or_stop
from campus_shared.schemas.v1 import CommandMessage, ConfigMessage, HandoffMessage, IdentityMessage
from campus_shared.topics import ANY

from campus_reid.adapters.redis_store import RedisGalleryStore, StoreError
from campus_reid.core.errors import ReidError
from campus_reid.core.lease import Waiter, lease_ttl_s, track_uid
from campus_reid.core.limits import (
    HandoffLimits,
    LiveExitCap,
    PerCameraRate,
    allowed_associations,
    size_problem,
)
from campus_reid.core.matcher import MatchDecision
from campus_reid.core.ports import IdentityStore
from campus_reid.core.travel import TravelWindows
from campus_reid.flow import (
    end_track,
    entry_from_message,
    exit_from_message,
    hold_exit,
    match_entry_leased,
    store_exit,
)
from campus_reid.settings import ReidServiceSettings, match_rule_from

log = logging.getLogger(__name__)

#: A bad handoff is logged with its topic on the first and then every this many occurrences.
LOG_EVERY_BAD = 100
#: What an entry waiting for its identity records as its decision (then the identity it waits for).
WAITING_DECISION = "waiting:"
#: Backoff of a handoff retried while the gallery store is unreachable, seconds (doubling up to the max).
STORE_RETRY_MIN_S = 0.5
STORE_RETRY_MAX_S = 10.0


@dataclass
class _Stats:
    exits: int = 0
    entries: int = 0
    matched: int = 0
    unmatched: int = 0
    redelivered: int = 0
    bad: int = 0
    store_errors: int = 0
    ends: int = 0
    #: entries that matched an identity still held by another live track (they wait for its end)
    lease_conflicts: int = 0
    #: waiting entries granted their identity when its holder ended, or when its lease lapsed
    lease_granted_late: int = 0
    lease_lapsed: int = 0
    #: exits whose identity another live track held (the exit is stored; its track does not hold it)
    lease_exit_conflicts: int = 0
    #: entries of a track already waiting for an identity (an entry retry): they claimed nothing
    lease_queued: int = 0
    rate_limited: Counter[str] = field(default_factory=Counter)
    too_large: Counter[str] = field(default_factory=Counter)
    over_cap: Counter[str] = field(default_factory=Counter)


#: The status stats as Prometheus metrics (``campus_shared.metrics``); the refusals also per camera.
METRICS = MetricSpecs(
    service={
        "exits": counter("exit handoffs kept in a gallery"),
        "entries": counter("entry handoffs matched against the galleries"),
        "matched": counter("entries given the global identity of an exit"),
        "unmatched": counter("entries without a match"),
        "redelivered": counter("handoffs seen again (a redelivery; handled once)"),
        "bad_handoffs": counter("handoffs refused as malformed"),
        "store_errors": counter("gallery store (Redis) errors"),
        "handoffs_rate_limited": counter("handoffs refused by the per-camera rate limit"),
        "handoffs_too_large": counter("handoffs refused as too large"),
        "exits_over_cap": counter("exits refused as over the per-camera gallery cap"),
        "ends": counter("end handoffs (a track's end releases the identity it held)"),
        "lease_conflicts": counter("entries that matched an identity another live track still held (waited)"),
        "lease_granted_late": counter("waiting entries granted their identity when its holder ended"),
        "lease_lapsed": counter("waiting entries granted their identity when its holder's lease lapsed"),
        "lease_exit_conflicts": counter("exits whose identity another live track already held"),
        "lease_queued": counter("entries of a track already waiting for an identity (they claimed nothing)"),
    },
    per_camera={
        "handoffs_rate_limited": counter("handoffs refused by the per-camera rate limit"),
        "handoffs_too_large": counter("handoffs refused as too large"),
        "exits_over_cap": counter("exits refused as over the per-camera gallery cap"),
    },
)


class ReidService:
    """Implements ``campus_shared.runtime.Service``.

    Args:
        settings: the service settings.
        store: the gallery store (default: Redis at ``settings.redis_url``; tests may pass another).
    """

    name = "reid"
    metric_specs = METRICS

    def __init__(self, settings: ReidServiceSettings, store: IdentityStore | None = None) -> None:
        self.settings = settings
        self._store = store
        self._own_store: RedisGalleryStore | None = None
        self._configs: dict[str, CameraConfig] = {}
        #: Travel windows learned from this instance's confirmed handoffs, per line pair (in memory: each
        #: replica learns from the entries it handles; a restart starts again from the configured windows).
        self.travel = TravelWindows()
        self.stats = _Stats()
        self._store_down = False
        self._rate = PerCameraRate(settings.handoff_rate_per_camera_s, settings.handoff_burst_per_camera)
        self._exit_cap = LiveExitCap(settings.max_live_exits_per_camera)

    def status_fields(self) -> StatusFields:
        """Counters for the heartbeat."""
        s = self.stats
        return StatusFields(
            cameras=tuple(sorted(self._configs)),
            config_revisions={c: cfg.revision for c, cfg in self._configs.items()},
            stats={
                "exits": float(s.exits),
                "entries": float(s.entries),
                "matched": float(s.matched),
                "unmatched": float(s.unmatched),
                "redelivered": float(s.redelivered),
                "bad_handoffs": float(s.bad),
                "store_errors": float(s.store_errors),
                "ends": float(s.ends),
                "lease_conflicts": float(s.lease_conflicts),
                "lease_granted_late": float(s.lease_granted_late),
                "lease_lapsed": float(s.lease_lapsed),
                "lease_exit_conflicts": float(s.lease_exit_conflicts),
                "lease_queued": float(s.lease_queued),
                "handoffs_rate_limited": float(s.rate_limited.total()),
                "handoffs_too_large": float(s.too_large.total()),
                "exits_over_cap": float(s.over_cap.total()),
                **{f"handoffs_rate_limited.{c}": float(n) for c, n in sorted(s.rate_limited.items())},
                **{f"handoffs_too_large.{c}": float(n) for c, n in sorted(s.too_large.items())},
                **{f"exits_over_cap.{c}": float(n) for c, n in sorted(s.over_cap.items())},
            },
            degraded=self._store_down,
        )

    async def on_command(self, ctx: ServiceContext, command: CommandMessage) -> None:
        """No service-specific commands (ping is answered by the runtime)."""
        return

    def reid_settings(self, camera_id: str) -> ReidSettings:
        """The entering camera's reid settings (the defaults until its config arrives)."""
        cfg = self._configs.get(camera_id)
        return cfg.reid if cfg is not None else ReidSettings()

    def lease_ttl_s(self, camera_id: str) -> float:
        """The identity lease TTL of a track of ``camera_id``: its tracker buffer plus ``lease_hold_s``."""
        cfg = self._configs.get(camera_id)
        buffer_s = cfg.tracker.track_buffer_s if cfg is not None else None
        return lease_ttl_s(buffer_s, self.reid_settings(camera_id).lease_hold_s)

    async def run(self, ctx: ServiceContext) -> None:
        """Follow configs and handle handoffs until ``ctx.stopping``; then close the store."""
        store = self._store
        if store is None:
            self._own_store = RedisGalleryStore.from_url(
                self.settings.redis_url.get_secret_value(),
                self.settings.redis_prefix,
                self.settings.redis_timeout_s,
            )
            store = self._own_store
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._follow_configs(ctx))
                tg.create_task(self._handoffs(ctx, store))
                tg.create_task(self._sweep_leases(ctx, store))
        finally:
            if self._own_store is not None:
                await self._own_store.close()

    async def _follow_configs(self, ctx: ServiceContext) -> None:
        sub = ctx.bus.subscribe(ctx.topics.config(ANY))
        while (delivery := await next_or_stop(sub, ctx.stopping)) is not None:
            self.offer_config(delivery.message)

    def offer_config(self, msg: ConfigMessage) -> None:
        """Keep a camera's config if it is newer than the one held (retained configs, in any order)."""
        cfg = msg.config
        old = self._configs.get(cfg.camera_id)
        if old is None or cfg.revision > old.revision:
            self._configs[cfg.camera_id] = cfg

    async def _sweep_leases(self, ctx: ServiceContext, store: IdentityStore) -> None:
        """Every ``lease_sweep_s``: grant the entries waiting for an identity whose lease lapsed."""
        while not ctx.stopping.is_set():
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(ctx.stopping.wait(), timeout=self.settings.lease_sweep_s)
            if ctx.stopping.is_set():
                return
            try:
                granted = await store.grant_lapsed(time.time())
                for waiter in granted:
                    self.stats.lease_lapsed += 1
                    await self.publish_grant(ctx, store, waiter)
            except ReidError as exc:  # the store is away: the next sweep tries again
                self.stats.store_errors += 1
                log.warning("lease sweep failed: %s", exc)

    async def _handoffs(self, ctx: ServiceContext, store: IdentityStore) -> None:
        topic = ctx.topics.handoffs(ANY)
        if self.settings.share_group:
            topic = topic.shared(self.settings.share_group)
        sub = ctx.bus.subscribe(topic, manual_ack=True)
        while (delivery := await next_or_stop(sub, ctx.stopping)) is not None:
            if not self.admit(delivery.message, delivery.topic, time.monotonic()):
                delivery.ack()  # dropped before it touches Redis (counted)
            elif await self.handle_reliably(ctx, store, delivery.message, delivery.topic):
                delivery.ack()

    def admit(self, msg: HandoffMessage, topic: str, now_s: float) -> bool:
        """Whether a handoff is within its camera's limits: its size (embeddings at most the camera's
        ``samples_k``, dimension at most ``max_embedding_dim``), the per-camera rate and, for an exit, the
        cap on the camera's live exits (its retention is its config's). The camera is the
        topic's (the bus refused any other in the envelope), which the broker's ACL ties to one box. A
        refused handoff is counted per camera and logged once in a while."""
        camera = msg.camera_id or ""
        cfg = self._configs.get(camera)
        # a camera whose config has not arrived yet (queued handoffs delivered before the retained configs
        # after a restart) is held only to the wire schema's bound, not to the default samples_k
        samples_k = None if cfg is None else cfg.reid.samples_k
        limits = HandoffLimits(samples_k, self.settings.max_embedding_dim)
        problem = size_problem(msg, limits)
        if problem is not None:
            self.stats.too_large[camera] += 1
            if self.stats.too_large.total() % LOG_EVERY_BAD == 1:
                log.warning("dropping handoff %s on %s: %s", msg.message_id, topic, problem)
            return False
        if not self._rate.allow(camera, now_s):
            self.stats.rate_limited[camera] += 1
            if self.stats.rate_limited[camera] % LOG_EVERY_BAD == 1:
                log.warning(
                    "dropping handoffs of camera %s over %.1f/s (burst %d); %d so far",
                    camera,
                    self._rate.rate_per_s,
                    self._rate.burst,
                    self.stats.rate_limited[camera],
                )
            return False
        retention_s = self.reid_settings(camera).retention_s
        if msg.kind == "exit" and not self._exit_cap.admit(camera, now_s, now_s + retention_s):
            self.stats.over_cap[camera] += 1
            if self.stats.over_cap[camera] % LOG_EVERY_BAD == 1:
                log.warning(
                    "dropping exits of camera %s: %d live exits stored (its cap), %d so far",
                    camera,
                    self._exit_cap.max_per_camera,
                    self.stats.over_cap[camera],
                )
            return False
        return True

    async def handle_reliably(
        self, ctx: ServiceContext, store: IdentityStore, msg: HandoffMessage, topic: str
    ) -> bool:
        """``handle`` one handoff; a store outage is retried with backoff (the handoff is never dropped
        while the service runs: unacknowledged handoffs stay with the broker meanwhile), a bad handoff is
        counted, logged once in a while and skipped. True when it is done with (to be acknowledged); False
        if the service stopped first (not acknowledged: the broker sends it again)."""
        backoff = Backoff(STORE_RETRY_MIN_S, STORE_RETRY_MAX_S)
        while True:
            try:
                await self.handle(ctx, store, msg)
                self._store_down = False
                return True
            except StoreError as exc:
                self.stats.store_errors += 1
                self._store_down = True
                if ctx.stopping.is_set():
                    log.warning(
                        "gallery store unavailable while stopping; handoff %s left unacknowledged (%s)",
                        msg.message_id,
                        exc,
                    )
                    return False
                delay_s = backoff.next_s()
                log.warning(
                    "gallery store unavailable (%s); retrying handoff %s in %.1f s",
                    exc,
                    msg.message_id,
                    delay_s,
                )
                await asyncio.sleep(delay_s)
            except ReidError as exc:
                self.stats.bad += 1
                if self.stats.bad % LOG_EVERY_BAD == 1:
                    log.warning("skipping handoff on %s (%d so far): %s", topic, self.stats.bad, exc)
                return True

    async def handle(self, ctx: ServiceContext, store: IdentityStore, msg: HandoffMessage) -> None:
        """Store an exit (its track holds its identity), match an entry and publish its identity (or
        queue it until the identity is free), or release what an ended track held."""
        camera = msg.camera_id or ""
        if msg.kind == "end":
            self.stats.ends += 1
            granted = await end_track(store, msg, self.settings.ended_ttl_s)
            for waiter in granted:
                self.stats.lease_granted_late += 1
                await self.publish_grant(ctx, store, waiter)
            return
        if msg.kind == "exit":
            # the retention is the camera's stored config's, not the message's: a box cannot keep its
            # exits (and their embeddings) longer than the campus configured
            key, gallery = exit_from_message(msg, self.reid_settings(camera).retention_s)
            # held before it is stored: an entry that sees the exit sees its holder too
            if not await hold_exit(store, msg, self.lease_ttl_s(camera)):
                self.stats.lease_exit_conflicts += 1
            await store_exit(store, key, gallery)
            self.stats.exits += 1
            log.debug("exit %s: %s left %s/%s", msg.message_id, msg.global_id, msg.camera_id, msg.line)
            return
        # matched only against the lines its camera's config associates with the line it entered by
        associated = allowed_associations(msg, self._configs.get(camera))
        entry = entry_from_message(msg, associated, self.lease_ttl_s(camera))
        self.stats.entries += 1
        prior = await store.get_decision(entry.entry_id)
        if prior is not None and prior.startswith(WAITING_DECISION):
            self.stats.redelivered += 1
            return  # still waiting: its grant publishes the identity
        if prior is not None:
            self.stats.redelivered += 1
            identity = IdentityMessage.model_validate_json(prior)
        else:
            rule = match_rule_from(self.reid_settings(entry.camera_id))
            outcome = await match_entry_leased(store, entry, rule, self.travel)
            decision = outcome.decision
            _log_decision(msg, decision)
            if outcome.lease == "waiting" and outcome.waiter is not None:
                self.stats.lease_conflicts += 1
                await store.put_decision(
                    entry.entry_id, WAITING_DECISION + outcome.waiter.global_id, self.settings.decision_ttl_s
                )
                log.debug("entry %s waits for %s (held elsewhere)", msg.message_id, outcome.waiter.global_id)
                return
            if outcome.lease == "queued":  # its track already waits for an identity: that claim stands
                self.stats.lease_queued += 1
                await store.put_decision(entry.entry_id, WAITING_DECISION, self.settings.decision_ttl_s)
                log.debug("entry %s: its track already waits for an identity", msg.message_id)
                return
            holder = entry.holder or track_uid(entry.camera_id, entry.track_id, None)
            revision = await store.next_revision(holder, self.settings.decision_ttl_s)
            identity = self._identity(ctx, msg, decision, revision, holder)
            await store.put_decision(entry.entry_id, identity.model_dump_json(), self.settings.decision_ttl_s)
        if identity.matched:
            self.stats.matched += 1
        else:
            self.stats.unmatched += 1
        try:
            await ctx.bus.publish(ctx.topics.identity(entry.camera_id), identity)
        except CampusError as exc:
            raise ReidError(f"cannot publish the identity of entry {entry.entry_id}: {exc}") from exc

    async def publish_grant(self, ctx: ServiceContext, store: IdentityStore, waiter: Waiter) -> None:
        """Publish the identity of an entry that waited for it (recorded as its decision first)."""
        revision = await store.next_revision(waiter.holder, self.settings.decision_ttl_s)
        try:
            at = dt.datetime.fromisoformat(waiter.captured_at)
        except ValueError:
            at = dt.datetime.now(dt.UTC)
        env = ctx.envelope(f"identity:{waiter.camera_id}", waiter.camera_id, at)
        identity = IdentityMessage(
            **env,
            track_id=waiter.track_id,
            global_id=waiter.global_id,
            matched=True,
            handoff_id=waiter.exit_id,
            from_camera_id=waiter.from_camera_id or None,
            from_line=self._line_name(waiter.from_camera_id, waiter.from_line),
            from_line_id=waiter.from_line or None,
            similarity=waiter.similarity,
            travel_s=waiter.travel_s,
            revision=revision,
            entry_id=waiter.entry_id,
            track_uid=waiter.holder,
        )
        await store.put_decision(waiter.entry_id, identity.model_dump_json(), self.settings.decision_ttl_s)
        self.stats.matched += 1
        log.debug("entry %s granted %s late (revision %d)", waiter.entry_id, waiter.global_id, revision)
        try:
            await ctx.bus.publish(ctx.topics.identity(waiter.camera_id), identity)
        except CampusError as exc:
            raise ReidError(f"cannot publish the identity of entry {waiter.entry_id}: {exc}") from exc

    def _identity(
        self, ctx: ServiceContext, msg: HandoffMessage, decision: MatchDecision, revision: int, uid: str
    ) -> IdentityMessage:
        camera_id = msg.camera_id or ""
        env = ctx.envelope(f"identity:{camera_id}", camera_id, msg.captured_at)
        won = decision.matched
        if won is None:
            return IdentityMessage(
                **env,
                track_id=msg.track_id,
                global_id=msg.global_id,
                matched=False,
                revision=revision,
                entry_id=msg.message_id,
                track_uid=uid,
            )
        return IdentityMessage(
            **env,
            track_id=msg.track_id,
            global_id=won.global_id,
            matched=True,
            handoff_id=won.exit_id,
            from_camera_id=won.camera_id or None,
            from_line=self._line_name(won.camera_id, won.line),
            from_line_id=won.line or None,
            similarity=max(-1.0, min(1.0, won.score)),
            travel_s=max(0.0, won.travel_s),
            revision=revision,
            entry_id=msg.message_id,
            track_uid=uid,
        )

    def _line_name(self, camera_id: str, line_id: str) -> str | None:
        """The label of the exit line: its name in the camera's config (None while that is unknown)."""
        cfg = self._configs.get(camera_id)
        line = cfg.line_by_id(line_id) if cfg is not None else None
        return line.name if line is not None else None


def _log_decision(msg: HandoffMessage, decision: MatchDecision) -> None:
    scores = ", ".join(
        f"{c.global_id}:{c.score:.3f}({c.status})" for c in decision.candidates[:LOG_TOP_CANDIDATES]
    )
    lead = "-" if decision.lead is None else f"{decision.lead:.3f}"
    log.debug(
        "entry %s of %s/%s track %d: %s, lead %s, candidates [%s]",
        msg.message_id,
        msg.camera_id,
        msg.line,
        msg.track_id,
        decision.reason if decision.matched is None else f"matched {decision.matched.global_id}",
        lead,
        scores,
    )


#: Candidates named in a decision's log line.
LOG_TOP_CANDIDATES = 5
