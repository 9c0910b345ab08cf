"""An in-memory ``GalleryStore`` for one process (the split-view benchmark, tests, the embedded demo).

Same behaviour as the Redis store: retention by time, per-line index, one-to-one claim (one event loop, so
the check-and-delete in ``claim`` cannot interleave), an exit claimed or superseded is not stored again by a
second delivery of its handoff. Not shared between processes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from campus_reid.core.matcher import ExitGallery
from campus_reid.core.ports import LineKey
from campus_reid.core.sketch import PREFILTER_TOP_N, sketch, top_by_sketch


@dataclass(frozen=True, slots=True)
class _Stored:
    gallery: ExitGallery
    sketch: npt.NDArray[np.float32]


class MemoryGalleryStore:
    """Exits in dictionaries; ``now_s`` of the reads decides what has expired."""

    def __init__(self, top_n: int = PREFILTER_TOP_N) -> None:
        self._lines: dict[LineKey, dict[str, _Stored]] = {}
        self._decisions: dict[str, str] = {}
        #: Exits claimed or superseded (kept for the process's life, like the decisions).
        self._gone: set[str] = set()
        self._top_n = top_n

    async def put_exit(self, key: LineKey, exit_gallery: ExitGallery) -> None:
        """Index an exit under its line (a new array copy is kept); idempotent, and an exit claimed or
        superseded before is not indexed again."""
        if exit_gallery.exit_id in self._gone:
            return
        emb = np.array(exit_gallery.embeddings, dtype=np.float32)
        stored = ExitGallery(
            exit_gallery.exit_id,
            exit_gallery.global_id,
            exit_gallery.camera_id,
            exit_gallery.line,
            exit_gallery.exited_at_s,
            exit_gallery.retention_s,
            emb,
            exit_gallery.position_norm,
        )
        line = self._lines.setdefault(key, {})
        for old in [
            e
            for e, st in line.items()
            if st.gallery.global_id == exit_gallery.global_id and e != exit_gallery.exit_id
        ]:
            del line[old]  # the newest exit of an identity supersedes its older ones on this line
            self._gone.add(old)
        line[exit_gallery.exit_id] = _Stored(stored, sketch(emb))

    async def candidates(
        self, keys: Sequence[LineKey], entry_embeddings: npt.NDArray[np.float32], now_s: float
    ) -> list[ExitGallery]:
        """The best ``top_n`` live exits of ``keys`` by sketch."""
        live: list[_Stored] = []
        for key in keys:
            line = self._lines.get(key, {})
            gone = [e for e, s in line.items() if s.gallery.exited_at_s + s.gallery.retention_s <= now_s]
            for exit_id in gone:
                del line[exit_id]
            live.extend(line.values())
        entry_sketch = sketch(entry_embeddings)
        live = [s for s in live if s.sketch.shape == entry_sketch.shape]
        if not live:
            return []
        order = top_by_sketch(entry_sketch, np.stack([s.sketch for s in live]), self._top_n)
        return [live[i].gallery for i in order]

    async def claim(self, key: LineKey, exit_id: str) -> bool:
        """Remove the exit; True if it was there."""
        won = self._lines.get(key, {}).pop(exit_id, None) is not None
        if won:
            self._gone.add(exit_id)
        return won

    async def get_decision(self, entry_id: str) -> str | None:
        """The recorded outcome of an entry."""
        return self._decisions.get(entry_id)

    async def put_decision(self, entry_id: str, outcome_json: str, ttl_s: float) -> None:
        """Record an outcome (kept for the process's life; ``ttl_s`` is not enforced here)."""
        self._decisions[entry_id] = outcome_json
