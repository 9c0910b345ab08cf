"""Exit galleries in Redis, with a TTL equal to the retention and an atomic one-to-one claim.

Layout (``prefix`` defaults to ``campus:reid:v1``):

- ``{prefix}:exit:{exit_id}`` hash, expiring after the retention: ``meta`` (JSON: global id, camera, line,
  exit time, retention, dimension, count) and ``emb`` (``K x D`` little-endian float16).
- ``{prefix}:line:{camera}:{line}:{model}`` hash: ``exit_id`` -> 20-byte header (exit time, expiry time as
  float64 epoch seconds, the sketch's float32 scale) + the exit's int8 sketch (``campus_reid.core.sketch``).
  A match reads the ids of this hash (one script call, one string back), ranks the live exits by sketch and
  scores only the top few full galleries. Index rows and galleries never change once written (an exit is
  only ever removed: claimed, superseded or expired), so the store keeps them in the process and fetches
  only ones it has not seen: a steady-state match is two round trips (ids, claim) and about 40 bytes per
  live exit, not the index's D + 20 bytes per exit plus the galleries. Stale fields (their exit key
  expired) are pruned on read; the hash itself expires with its newest exit.
- ``{prefix}:line:{camera}:{line}:{model}:gid:{global_id}``: the identity's newest exit there; a newer
  exit of the same identity (left, came back, left again) supersedes the older one.

- ``{prefix}:gone:{exit_id}``: a tombstone of an exit claimed or superseded, for the rest of its retention,
  so that the same exit handoff delivered again (at-least-once) does not bring it back.

The claim is a Lua script that deletes the exit key and its index field and writes the tombstone; only the
caller whose ``DEL`` removed the key wins, so two reid instances can never both take one exit.

The identity lease (``campus_reid.core.lease``; each step one Lua script, so it is atomic across replicas):

- ``{prefix}:lease:{global_id}``: the uid of the track holding the identity, with the lease TTL;
- ``{prefix}:ended:{track_uid}``: a track that ended (never a holder or a waiter again while it lives);
- ``{prefix}:waiting:{global_id}`` hash: waiting entries, track uid -> ``Waiter`` JSON; ``{prefix}:waiting``:
  the set of identities with waiters (what the sweep looks at); ``{prefix}:waitfor:{track_uid}``: the
  identity a track waits for;
- ``{prefix}:rev:{track_uid}``: the track's last identity revision (``INCR``).
"""

from __future__ import annotations

import json
import struct
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import redis.asyncio as aioredis
from redis.exceptions import RedisError

from campus_reid.core.errors import ReidError
from campus_reid.core.lease import ClaimOutcome, Waiter
from campus_reid.core.matcher import ExitGallery
from campus_reid.core.ports import LineKey
from campus_reid.core.sketch import PREFILTER_TOP_N, quantize, sketch, top_by_sketch

DEFAULT_PREFIX = "campus:reid:v1"
#: Header of an index field: exit time and expiry time (float64 epoch seconds), sketch scale (float32).
_HEADER = struct.Struct("<ddf")
_HEADER_DTYPE = np.dtype([("exited", "<f8"), ("expires", "<f8"), ("scale", "<f4")])
_F16 = np.dtype("<f2")

# The exit ids of each line index as one bulk string (ids joined by newlines): parsing one string instead of
# 1000 items is fast with or without the hiredis parser.
_IDS_LUA = """
local out = {}
for k = 1, #KEYS do
  out[#out + 1] = table.concat(redis.call('HKEYS', KEYS[k]), '\\n')
end
return out
"""
#: Full galleries kept in the process (about 40 KB each for K = 20, D = 512).
DEFAULT_MAX_CACHED_GALLERIES = 1024

_CLAIM_LUA = """
local ttl = redis.call('PTTL', KEYS[1])
local won = redis.call('DEL', KEYS[1])
redis.call('HDEL', KEYS[2], ARGV[1])
if won == 1 and ttl > 0 then
  redis.call('SET', KEYS[3], '1', 'PX', ttl)
end
return won
"""

# Grants one waiter of an identity (any one: a second waiter is rare, it needs two exits of one identity):
# it becomes the holder with its own lease TTL. Shared by the end and sweep scripts.
_GRANT_LUA = """
local function grant(lease, waiting, waitset, gid)
  local f = redis.call('HGETALL', waiting)
  if #f == 0 then
    redis.call('SREM', waitset, gid)
    return false
  end
  redis.call('HDEL', waiting, f[1])
  if #f <= 2 then redis.call('SREM', waitset, gid) end
  local rec = cjson.decode(f[2])
  redis.call('SET', lease, f[1], 'PX', math.max(1, math.floor(rec['lease_ttl_s'] * 1000)))
  return f[2]
end
"""
# KEYS: lease, ended(me); ARGV: me, ttl ms
_HOLD_LUA = """
if redis.call('EXISTS', KEYS[2]) == 1 then return 0 end
local h = redis.call('GET', KEYS[1])
if h and h ~= ARGV[1] then return 0 end
redis.call('SET', KEYS[1], ARGV[1], 'PX', ARGV[2])
return 1
"""
# KEYS: exit, line index, gone, lease, ended(me), waiting, waitset, waitfor(me)
# ARGV: exit id, me, lease ttl ms, waiter json, global id, overlapping ('1' / '0'), hold ('1' / '0'),
# the waiting hashes' key prefix (a track still queued in the hash of the identity it waits for claims
# nothing: lease.may_claim; a grant leaves waitfor behind, so the hash is what says it still waits)
_CLAIM_IDENTITY_LUA = """
local waits = redis.call('GET', KEYS[8])
if waits and redis.call('HEXISTS', ARGV[8] .. waits, ARGV[2]) == 1 then return 'queued' end
local ttl = redis.call('PTTL', KEYS[1])
local won = redis.call('DEL', KEYS[1])
redis.call('HDEL', KEYS[2], ARGV[1])
if won == 0 then return 'lost' end
if ttl > 0 then redis.call('SET', KEYS[3], '1', 'PX', ttl) end
local overlapping = ARGV[6] == '1'
local ended = redis.call('EXISTS', KEYS[5]) == 1
local h = redis.call('GET', KEYS[4])
if overlapping or ended or (not h) or h == ARGV[2] then
  if not overlapping and not ended and ARGV[7] == '1' then
    redis.call('SET', KEYS[4], ARGV[2], 'PX', ARGV[3])
  end
  return 'granted'
end
local left = redis.call('PTTL', KEYS[4])
if left < 0 then left = 0 end
local keep = left + tonumber(ARGV[3])
redis.call('HSET', KEYS[6], ARGV[2], ARGV[4])
if redis.call('PTTL', KEYS[6]) < keep then redis.call('PEXPIRE', KEYS[6], keep) end
redis.call('SADD', KEYS[7], ARGV[5])
redis.call('SET', KEYS[8], ARGV[5], 'PX', keep)
return 'waiting'
"""
# KEYS: lease, ended(me), waiting, waitset, waitfor(me); ARGV: me, global id, ended ttl ms
# Returns {identity me waited for or false, granted waiter json or false}.
_END_LUA = (
    _GRANT_LUA
    + """
redis.call('SET', KEYS[2], '1', 'PX', ARGV[3])
local w = redis.call('GET', KEYS[5])
redis.call('DEL', KEYS[5])
local h = redis.call('GET', KEYS[1])
if (not h) or h ~= ARGV[1] then return {w, false} end
redis.call('DEL', KEYS[1])
return {w, grant(KEYS[1], KEYS[3], KEYS[4], ARGV[2])}
"""
)
# KEYS: waiting(gid), waitset; ARGV: me, gid
_UNWAIT_LUA = """
redis.call('HDEL', KEYS[1], ARGV[1])
if redis.call('HLEN', KEYS[1]) == 0 then redis.call('SREM', KEYS[2], ARGV[2]) end
return 1
"""
# KEYS: lease, waiting, waitset; ARGV: gid
_SWEEP_LUA = (
    _GRANT_LUA
    + """
if redis.call('EXISTS', KEYS[1]) == 1 then return false end
return grant(KEYS[1], KEYS[2], KEYS[3], ARGV[1])
"""
)


class StoreError(ReidError):
    """The gallery store (Redis) cannot be reached or holds something unreadable."""


class RedisGalleryStore:
    """A ``GalleryStore`` on Redis (``redis.asyncio``).

    Args:
        client: a ``redis.asyncio.Redis`` with ``decode_responses=False``.
        prefix: key prefix (one per deployment or test).
        top_n: full galleries fetched per entry after the sketch pass.
        use_cache: keep index rows and full galleries in this process (they never change once written, so
            the cache can only miss, never be wrong; Redis stays the one truth of what is live and claimed).
            ``False`` reads every row and gallery each time (a reference, and for tests).
        max_cached_galleries: bound of the gallery cache (oldest dropped first).
    """

    def __init__(
        self,
        client: aioredis.Redis[bytes],
        prefix: str = DEFAULT_PREFIX,
        top_n: int = PREFILTER_TOP_N,
        use_cache: bool = True,
        max_cached_galleries: int = DEFAULT_MAX_CACHED_GALLERIES,
    ):
        self._r = client
        self._prefix = prefix
        self._top_n = top_n
        self._claim = client.register_script(_CLAIM_LUA)
        self._ids = client.register_script(_IDS_LUA)
        self._hold = client.register_script(_HOLD_LUA)
        self._claim_identity = client.register_script(_CLAIM_IDENTITY_LUA)
        self._end = client.register_script(_END_LUA)
        self._unwait = client.register_script(_UNWAIT_LUA)
        self._sweep = client.register_script(_SWEEP_LUA)
        self._use_cache = use_cache
        self._max_cached = max(1, max_cached_galleries)
        #: line key -> exit id -> index row (header + sketch), for the exits last seen on that line.
        self._rows: dict[str, dict[bytes, bytes]] = {}
        #: exit id -> (line key, full gallery), oldest first.
        self._galleries: OrderedDict[bytes, tuple[str, ExitGallery]] = OrderedDict()

    @classmethod
    def from_url(
        cls,
        url: str,
        prefix: str = DEFAULT_PREFIX,
        timeout_s: float = 2.0,
        use_cache: bool = True,
    ) -> RedisGalleryStore:
        """A store on a new client for ``redis://host:port/db`` with socket timeouts."""
        client: aioredis.Redis[bytes] = aioredis.Redis.from_url(
            url, socket_timeout=timeout_s, socket_connect_timeout=timeout_s
        )
        return cls(client, prefix, use_cache=use_cache)

    @property
    def prefix(self) -> str:
        """The key prefix of this store."""
        return self._prefix

    async def close(self) -> None:
        """Close the client's connections."""
        await self._r.aclose()  # type: ignore[attr-defined]  # types-redis lags redis 5+

    def _exit_key(self, exit_id: str) -> str:
        return f"{self._prefix}:exit:{exit_id}"

    def _gone_key(self, exit_id: str) -> str:
        return f"{self._prefix}:gone:{exit_id}"

    def _line_key(self, key: LineKey) -> str:
        return f"{self._prefix}:line:{key.camera_id}:{key.line}:{key.model}"

    async def put_exit(self, key: LineKey, exit_gallery: ExitGallery) -> None:
        """Store an exit with a TTL of its retention and index its sketch under its line. Idempotent: the
        same exit stored again changes nothing, and one already claimed or superseded is not stored again
        (its tombstone lives as long as its retention)."""
        emb = np.ascontiguousarray(exit_gallery.embeddings, dtype=_F16)
        if emb.ndim != 2 or emb.shape[0] == 0:
            raise ReidError(f"exit {exit_gallery.exit_id}: embeddings must be (K, D) with K >= 1")
        meta = {
            "global_id": exit_gallery.global_id,
            "camera_id": exit_gallery.camera_id,
            "line": exit_gallery.line,
            "exited_at_s": exit_gallery.exited_at_s,
            "retention_s": exit_gallery.retention_s,
            "dim": int(emb.shape[1]),
            "count": int(emb.shape[0]),
            "position_norm": exit_gallery.position_norm,
        }
        expires = exit_gallery.exited_at_s + exit_gallery.retention_s
        scale, q = quantize(sketch(emb))
        field = _HEADER.pack(exit_gallery.exited_at_s, expires, scale) + q.tobytes()
        ttl_ms = max(1, int(exit_gallery.retention_s * 1000))
        ekey = self._exit_key(exit_gallery.exit_id)
        lkey = self._line_key(key)
        gkey = f"{lkey}:gid:{exit_gallery.global_id}"
        try:
            if await self._r.exists(self._gone_key(exit_gallery.exit_id)):
                return  # delivered again after it was claimed or superseded
            old = await self._r.set(gkey, exit_gallery.exit_id, px=ttl_ms, get=True)
            async with self._r.pipeline(transaction=True) as pipe:
                if old is not None and bytes(old).decode() != exit_gallery.exit_id:
                    pipe.delete(self._exit_key(bytes(old).decode()))
                    pipe.hdel(lkey, bytes(old).decode())
                    pipe.set(self._gone_key(bytes(old).decode()), b"1", px=ttl_ms)
                pipe.hset(ekey, mapping={"meta": json.dumps(meta), "emb": emb.tobytes()})
                pipe.pexpire(ekey, ttl_ms)
                pipe.hset(lkey, exit_gallery.exit_id, field)
                pipe.pexpire(lkey, ttl_ms, gt=True)
                pipe.pexpire(lkey, ttl_ms, nx=True)
                await pipe.execute()
        except RedisError as exc:
            raise StoreError(f"cannot store exit {exit_gallery.exit_id}: {exc}") from exc

    async def candidates(
        self, keys: Sequence[LineKey], entry_embeddings: npt.NDArray[np.float32], now_s: float
    ) -> list[ExitGallery]:
        """Live exits of ``keys`` ranked by sketch; the best ``top_n`` full galleries are returned.

        Round trips: one for the lines' exit ids; with the cache (the default) a second one only for index
        rows or galleries not seen before (an exit is never changed once written, only removed).
        """
        if not keys:
            return []
        lkeys = [self._line_key(k) for k in keys]
        entry_sketch = sketch(entry_embeddings)
        row_bytes = _HEADER.size + entry_sketch.shape[0]
        line_ids = await self._read_ids(lkeys)
        if not self._use_cache:
            self._rows.clear()
            self._galleries.clear()
        # Per line: the rows still indexed (an exit id never comes back once removed), plus the new ones.
        # Local dicts, so a concurrent match replacing the cache meanwhile cannot hide rows from this one.
        fresh: dict[str, dict[bytes, bytes]] = {}
        missing: list[tuple[str, list[bytes]]] = []
        for lk, lids in zip(lkeys, line_ids, strict=True):
            old = self._rows.get(lk, {})
            fresh[lk] = {i: old[i] for i in lids if i in old}
            new = [i for i in lids if i not in old]
            if new:
                missing.append((lk, new))
        if missing:
            for (lk, new), values in zip(missing, await self._fetch_rows(missing), strict=True):
                fresh[lk].update((i, v) for i, v in zip(new, values, strict=True) if v is not None)
        self._rows.update(fresh)
        ids: list[bytes] = []
        where: list[str] = []
        rows: list[bytes] = []
        for lk in lkeys:
            for i, row in fresh[lk].items():
                if len(row) != row_bytes:
                    raise StoreError(f"{lk}: index rows are not {row_bytes} bytes (another embedding size?)")
                ids.append(i)
                where.append(lk)
                rows.append(row)
        self._forget_galleries(set(lkeys), set(ids))
        if not ids:
            return []
        table = np.frombuffer(b"".join(rows), dtype=np.uint8).reshape(len(ids), row_bytes)
        header = np.frombuffer(table[:, : _HEADER.size].tobytes(), dtype=_HEADER_DTYPE)
        live = header["expires"] > now_s
        gone = [(where[i], ids[i]) for i in np.flatnonzero(~live)]
        if gone:
            await self._prune(gone)
        keep = np.flatnonzero(live)
        if keep.shape[0] == 0:
            return []
        q = np.ascontiguousarray(table[keep, _HEADER.size :]).view(np.int8)
        order = top_by_sketch(entry_sketch, q, self._top_n)
        chosen = [(where[int(keep[i])], ids[int(keep[i])]) for i in order]
        await self._fetch_galleries([(lk, c) for lk, c in chosen if c not in self._galleries])
        return [self._galleries[c][1] for _, c in chosen if c in self._galleries]

    async def _read_ids(self, lkeys: list[str]) -> list[list[bytes]]:
        """The exit ids of each line index (one script call; the ids come back as one string per line)."""
        try:
            packed: list[bytes] = await self._ids(keys=lkeys, args=[])
        except RedisError as exc:
            raise StoreError(f"cannot read the exit index: {exc}") from exc
        return [bytes(p).split(b"\n") if p else [] for p in packed]

    async def _fetch_rows(self, missing: list[tuple[str, list[bytes]]]) -> list[list[bytes | None]]:
        """Index rows (header + sketch) of the given exits, one pipelined ``HMGET`` per line."""
        try:
            async with self._r.pipeline(transaction=False) as pipe:
                for lk, ids in missing:
                    pipe.hmget(lk, ids)
                replies: list[list[bytes | None]] = await pipe.execute()
        except RedisError as exc:
            raise StoreError(f"cannot read the exit index: {exc}") from exc
        return [[None if v is None else bytes(v) for v in values] for values in replies]

    async def _fetch_galleries(self, wanted: list[tuple[str, bytes]]) -> None:
        """Full galleries of exits ``(line key, exit id)`` not in the cache, in one pipeline."""
        if not wanted:
            return
        try:
            async with self._r.pipeline(transaction=False) as pipe:
                for _, exit_id in wanted:
                    pipe.hmget(self._exit_key(exit_id.decode()), ["meta", "emb"])
                rows: list[list[Any]] = await pipe.execute()
        except RedisError as exc:
            raise StoreError(f"cannot read exit galleries: {exc}") from exc
        for (lk, exit_id), (meta_raw, emb_raw) in zip(wanted, rows, strict=True):
            if meta_raw is None or emb_raw is None:
                continue  # expired or claimed between the two reads
            meta = json.loads(meta_raw)
            emb = np.frombuffer(emb_raw, dtype=_F16).astype(np.float32).reshape(meta["count"], meta["dim"])
            emb.flags.writeable = False  # shared by every match that reads it from the cache
            self._galleries[exit_id] = (
                lk,
                ExitGallery(
                    exit_id=exit_id.decode(),
                    global_id=str(meta["global_id"]),
                    camera_id=str(meta["camera_id"]),
                    line=str(meta["line"]),
                    exited_at_s=float(meta["exited_at_s"]),
                    retention_s=float(meta["retention_s"]),
                    embeddings=emb,
                    position_norm=meta.get("position_norm"),
                ),
            )
        while len(self._galleries) > self._max_cached:
            self._galleries.popitem(last=False)

    def _forget_galleries(self, lkeys: set[str], live_ids: set[bytes]) -> None:
        """Drop cached galleries of the lines just read whose exits are no longer indexed there."""
        for exit_id in [e for e, (lk, _) in self._galleries.items() if lk in lkeys and e not in live_ids]:
            del self._galleries[exit_id]

    async def _prune(self, stale: list[tuple[str, bytes]]) -> None:
        try:
            async with self._r.pipeline(transaction=False) as pipe:
                for lk, exit_id in stale:
                    pipe.hdel(lk, exit_id)
                await pipe.execute()
        except RedisError as exc:
            raise StoreError(f"cannot prune the exit index: {exc}") from exc

    async def claim(self, key: LineKey, exit_id: str) -> bool:
        """Delete the exit atomically (leaving its tombstone); True only for the caller that removed it."""
        keys = [self._exit_key(exit_id), self._line_key(key), self._gone_key(exit_id)]
        try:
            won = await self._claim(keys=keys, args=[exit_id])
        except RedisError as exc:
            raise StoreError(f"cannot claim exit {exit_id}: {exc}") from exc
        return bool(int(won))

    async def get_decision(self, entry_id: str) -> str | None:
        """The recorded outcome of an entry, or ``None``."""
        try:
            raw = await self._r.get(f"{self._prefix}:decision:{entry_id}")
        except RedisError as exc:
            raise StoreError(f"cannot read decision {entry_id}: {exc}") from exc
        return None if raw is None else bytes(raw).decode()

    async def put_decision(self, entry_id: str, outcome_json: str, ttl_s: float) -> None:
        """Record an entry's outcome for ``ttl_s`` seconds."""
        try:
            await self._r.set(
                f"{self._prefix}:decision:{entry_id}", outcome_json, px=max(1, int(ttl_s * 1000))
            )
        except RedisError as exc:
            raise StoreError(f"cannot record decision {entry_id}: {exc}") from exc

    # -- the identity lease ----------------------------------------------------------------------------
    def _lease_key(self, global_id: str) -> str:
        return f"{self._prefix}:lease:{global_id}"

    def _ended_key(self, uid: str) -> str:
        return f"{self._prefix}:ended:{uid}"

    def _waiting_key(self, global_id: str) -> str:
        return f"{self._prefix}:waiting:{global_id}"

    @property
    def _waitset_key(self) -> str:
        return f"{self._prefix}:waiting"

    def _waitfor_key(self, uid: str) -> str:
        return f"{self._prefix}:waitfor:{uid}"

    async def hold(self, global_id: str, holder: str, ttl_s: float, now_s: float) -> bool:
        """Make an exiting track the holder of its identity (TTL on Redis's clock; ``now_s`` unused)."""
        keys = [self._lease_key(global_id), self._ended_key(holder)]
        try:
            held = await self._hold(keys=keys, args=[holder, _ms(ttl_s)])
        except RedisError as exc:
            raise StoreError(f"cannot hold identity {global_id}: {exc}") from exc
        return bool(int(held))

    async def claim_identity(
        self, key: LineKey, exit_id: str, waiter: Waiter, overlapping: bool, now_s: float, hold: bool = True
    ) -> ClaimOutcome:
        """Claim the exit and take its identity, or queue the entry as its waiter (one script); nothing
        while the entering track already waits for an identity (``queued``)."""
        gid, me = waiter.global_id, waiter.holder
        keys = [
            self._exit_key(exit_id),
            self._line_key(key),
            self._gone_key(exit_id),
            self._lease_key(gid),
            self._ended_key(me),
            self._waiting_key(gid),
            self._waitset_key,
            self._waitfor_key(me),
        ]
        args: list[str | int] = [
            exit_id,
            me,
            _ms(waiter.lease_ttl_s),
            waiter.to_json(),
            gid,
            "1" if overlapping else "0",
            "1" if hold else "0",
            self._waiting_key(""),
        ]
        try:
            raw = await self._claim_identity(keys=keys, args=args)
        except RedisError as exc:
            raise StoreError(f"cannot claim exit {exit_id}: {exc}") from exc
        outcome = bytes(raw).decode()
        if outcome not in ("granted", "waiting", "lost", "queued"):
            raise StoreError(f"claim of exit {exit_id} answered {outcome!r}")
        return outcome  # type: ignore[return-value]  # checked just above

    async def end_track(self, holder: str, global_id: str, ended_ttl_s: float, now_s: float) -> list[Waiter]:
        """Mark the track ended, drop it as a waiter, release its identity and grant the next waiter."""
        keys = [
            self._lease_key(global_id),
            self._ended_key(holder),
            self._waiting_key(global_id),
            self._waitset_key,
            self._waitfor_key(holder),
        ]
        try:
            waited, granted = await self._end(keys=keys, args=[holder, global_id, _ms(ended_ttl_s)])
            if waited:
                gid = bytes(waited).decode()
                await self._unwait(keys=[self._waiting_key(gid), self._waitset_key], args=[holder, gid])
        except RedisError as exc:
            raise StoreError(f"cannot end track {holder}: {exc}") from exc
        return _waiters([granted])

    async def grant_lapsed(self, now_s: float) -> list[Waiter]:
        """Grant the waiters of identities whose holder's TTL ran out (one script per waited identity)."""
        try:
            gids = [bytes(g).decode() for g in await self._r.smembers(self._waitset_key)]
            granted = [
                await self._sweep(
                    keys=[self._lease_key(g), self._waiting_key(g), self._waitset_key], args=[g]
                )
                for g in gids
            ]
        except RedisError as exc:
            raise StoreError(f"cannot sweep the identity leases: {exc}") from exc
        return _waiters(granted)

    async def next_revision(self, holder: str, ttl_s: float) -> int:
        """``INCR`` of the track's revision counter (expiring ``ttl_s`` after its last use)."""
        key = f"{self._prefix}:rev:{holder}"
        try:
            async with self._r.pipeline(transaction=True) as pipe:
                pipe.incr(key)
                pipe.pexpire(key, _ms(ttl_s))
                rev, _ = await pipe.execute()
        except RedisError as exc:
            raise StoreError(f"cannot count the identity revision of {holder}: {exc}") from exc
        return int(rev)

    async def holder_of(self, global_id: str) -> str | None:
        """Who holds an identity now (for tests and operators)."""
        try:
            raw = await self._r.get(self._lease_key(global_id))
        except RedisError as exc:
            raise StoreError(f"cannot read the lease of {global_id}: {exc}") from exc
        return None if raw is None else bytes(raw).decode()


def _ms(seconds: float) -> int:
    return max(1, int(seconds * 1000))


def _waiters(raws: Sequence[Any]) -> list[Waiter]:
    out = []
    for raw in raws:
        if not raw:
            continue
        try:
            out.append(Waiter.from_json(bytes(raw)))
        except ValueError as exc:
            raise StoreError(f"unreadable waiter record: {exc}") from exc
    return out
