"""Migrations of stored config documents: pure, per-step functions over one JSON document, in one place.

The store keeps every revision's full document (``config_revisions.document``) and every change's JSON diff
(``audit_log.diff``), and reads them back through ``CameraConfig``; when ``CameraConfig`` tightens, stored
documents must be brought in line or they can no longer be read. Each step here is a pure function
(document in, document out; no I/O, no clock); ``migrate_document`` applies them all in order, and
``migrate_diff`` does the same to the values an audit row holds. The Alembic revisions ``0003`` and ``0004``
(``migrations/versions/v000[34]_*.py``, through ``adapters.stored_documents``) apply them to every stored row;
every step is idempotent, so a later revision may apply the whole list again (0004 does: ``CameraConfig``
revision 2, the schema changes of issues 15 and 17 share it; append their steps to ``DOCUMENT_STEPS``).

Adding a step: append it to ``DOCUMENT_STEPS`` (and, if its values also appear in audit diffs, handle them
in ``migrate_value``) with a unit test. Steps added before a release run in the same revision; after a
release, a new Alembic revision applies only the new steps (``migrate_document(doc, steps=...)``).

Steps:

1. ``redact_source_credentials`` (issue 14): a ``user:password@`` in ``source`` is removed; credentials live
   on the edge box, and the document names the secret instead (``source_secret``: ``<camera>_source``, the
   name the operator gives the box's secret file).
2. ``clear_refused_source`` (issue 14): a source outside the allow-list (``file:``, ffmpeg protocols,
   absolute paths, the box's loopback) becomes ``""``, so the box's own source setting applies.
3. ``tracker_box_area_to_fraction`` (issue 15): the tracker's ``min_box_area`` in px² becomes
   ``min_box_frac``, the same area as a fraction of the document's ``frame_size_px`` (size settings are
   relative to the frame now, so one value serves any resolution).
4. ``give_zones_and_lines_ids`` (issue 17): every zone and line without an ``id`` gets the one its name
   generates (``campus_shared.config.element_id``: slug + 6 hex of the name's SHA-1), and every
   association that named the other camera's line (``{"camera_id", "line": <name>}``) names its id
   (``line_id``), the one that line's own document gets by the same rule. Deterministic, so re-running it
   changes nothing and both ends of an association agree without reading the other document.
5. ``frame_counts_to_seconds`` (issue 15): the two settings that counted frames are times now, so one value
   serves 7 to 30 fps: ``detector.embed_every_n_frames`` N becomes ``detector.embed_every_s`` and
   ``zones[].min_frames_inside`` N becomes ``zones[].min_inside_s``, converted at 7 fps (the rate the
   defaults were chosen at, PETS09's) to the middle of the range of seconds that behaves exactly as N frames
   did at 7 fps (:func:`embed_frames_to_s`, :func:`zone_frames_to_s`): the budget's N frames between samples
   is any period in ((N-1)/7, N/7] s, a zone's streak of N sightings spans (N-1)/7 s, so any value in
   ((N-2)/7, (N-1)/7] (0 for N = 1). The middle keeps the behaviour if the camera's rate is a little off 7.
   A new field already present wins; the old one is removed either way. The offline tools run the same
   conversion on a ``--scene`` file (``campus_tools.scene.parse_scene``) and log a line naming the new field.
6. ``reset_out_of_bounds_fields`` (issue 14): any other field outside the bounds (``campus_shared.bounds``)
   is removed and so takes its default; a document that still does not validate is left as it is.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Callable, Sequence
from typing import Any

from campus_shared.config import CameraConfig, element_id
from campus_shared.sources import source_kind, source_problem
from pydantic import ValidationError

Document = dict[str, Any]
DocumentStep = Callable[[Document], Document]

#: ``scheme://user[:password]@`` at the start of a string.
_USERINFO_RE = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*://)([^/@?#]*)@")
#: Rounds of ``reset_out_of_bounds_fields`` (each removes the fields of one validation).
MAX_RESET_ROUNDS = 20
#: Discriminator tags pydantic puts in error locations of the map calibration union.
_UNION_TAGS = frozenset({"seed", "homography"})


def strip_userinfo(value: str) -> str:
    """``value`` without the ``user:password@`` of a URL (unchanged when it has none)."""
    return _USERINFO_RE.sub(r"\1", value, count=1)


def redact_source_credentials(document: Document) -> Document:
    """Step 1: no credentials in ``source``; the document names the box's secret instead."""
    source = document.get("source")
    if not isinstance(source, str) or strip_userinfo(source) == source:
        return document
    out = dict(document)
    out["source"] = strip_userinfo(source)
    if not out.get("source_secret") and source_kind(out["source"]) == "url":
        out["source_secret"] = f"{document.get('camera_id', 'camera')}_source"[:63]
    return out


def clear_refused_source(document: Document) -> Document:
    """Step 2: a source outside the allow-list becomes empty (the box's own setting names its source)."""
    source = document.get("source")
    if not isinstance(source, str) or source_problem(source.strip()) is None:
        return document
    out = dict(document)
    out["source"] = ""
    out.pop("source_secret", None)
    return out


def _delete_at(document: Document, loc: Sequence[int | str]) -> bool:
    """Remove the deepest mapping key along ``loc`` (a list item's field, or the list itself); False when
    ``loc`` cannot be followed (already removed by another error, or a required field that is missing)."""
    path = [p for p in loc if p not in _UNION_TAGS]
    node: Any = document
    target: tuple[dict[str, Any], str] | None = None
    for part in path:
        if isinstance(node, dict) and isinstance(part, str) and part in node:
            target = (node, part)
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            node = node[part]
        else:
            return False
    if target is None or target[1] in ("camera_id", "name"):
        return False
    del target[0][target[1]]
    return True


def tracker_box_area_to_fraction(document: Document) -> Document:
    """Step 3: ``tracker.min_box_area`` (px²) -> ``tracker.min_box_frac`` (of ``frame_size_px``'s area)."""
    tracker = document.get("tracker")
    if not isinstance(tracker, dict) or "min_box_area" not in tracker:
        return document
    out = copy.deepcopy(document)
    moved = out["tracker"]
    area = moved.pop("min_box_area")
    size = out.get("frame_size_px")
    default_w, default_h = CameraConfig.model_fields["frame_size_px"].default
    w, h = size if isinstance(size, list | tuple) and len(size) == 2 else (default_w, default_h)
    if isinstance(area, int | float) and not isinstance(area, bool) and area > 0 and w > 0 and h > 0:
        moved["min_box_frac"] = min(1.0, float(area) / (float(w) * float(h)))
    return out


def _with_id(item: Any) -> Any:
    if not isinstance(item, dict) or item.get("id") or not isinstance(item.get("name"), str):
        return item
    return {**item, "id": element_id(item["name"])}


def _ref_by_id(ref: Any) -> Any:
    if not isinstance(ref, dict) or "line_id" in ref or not isinstance(ref.get("line"), str):
        return ref
    out = {k: v for k, v in ref.items() if k != "line"}
    out["line_id"] = element_id(ref["line"])
    return out


def give_zones_and_lines_ids(document: Document) -> Document:
    """Step 4: zones and lines get ids from their names; associations refer to lines by id."""
    zones, lines = document.get("zones"), document.get("lines")
    if not isinstance(zones, list) and not isinstance(lines, list):
        return document
    out = copy.deepcopy(document)
    if isinstance(zones, list):
        out["zones"] = [_with_id(z) for z in out["zones"]]
    if isinstance(lines, list):
        moved = []
        for line in out["lines"]:
            line = _with_id(line)
            if isinstance(line, dict) and isinstance(line.get("associations"), list):
                line = {**line, "associations": [_ref_by_id(r) for r in line["associations"]]}
            moved.append(line)
        out["lines"] = moved
    return out


#: The frame rate the frame-count settings were chosen at (PETS09 S2.L1, 7 fps); their conversion's rate.
LEGACY_FPS = 7.0


def embed_frames_to_s(frames: int) -> float:
    """An embedding period of ``frames`` at 7 fps in seconds: the middle of ((N-1)/7, N/7], to the ms."""
    return round((max(frames, 1) - 0.5) / LEGACY_FPS, 3)


def zone_frames_to_s(frames: int) -> float:
    """A zone hysteresis of ``frames`` sightings at 7 fps in seconds: the middle of ((N-2)/7, (N-1)/7], to
    the ms; 0 for one frame (flip at once)."""
    return 0.0 if frames <= 1 else round((frames - 1.5) / LEGACY_FPS, 3)


def _frame_count(value: Any) -> int | None:
    if isinstance(value, bool) or not isinstance(value, int | float) or value != value:
        return None
    return int(value) if float(value).is_integer() else None


def frame_counts_to_seconds_changes(document: Document) -> tuple[Document, list[str]]:
    """:func:`frame_counts_to_seconds`, and one line per field it converted or dropped (for a log)."""
    detector, zones = document.get("detector"), document.get("zones")
    old_zones = isinstance(zones, list) and any(
        isinstance(z, dict) and "min_frames_inside" in z for z in zones
    )
    if not (isinstance(detector, dict) and "embed_every_n_frames" in detector) and not old_zones:
        return document, []
    out = copy.deepcopy(document)
    notes: list[str] = []

    def move(node: dict[str, Any], where: str, old: str, new: str, convert: Callable[[int], float]) -> None:
        value = node.pop(old)
        frames = _frame_count(value)
        if new in node:
            notes.append(f"{where}.{old} ({value!r}) dropped: {where}.{new} is set")
        elif frames is None or frames < 1:
            notes.append(
                f"{where}.{old} ({value!r}) is not a frame count: dropped, {where}.{new} takes its default"
            )
        else:
            node[new] = convert(frames)
            notes.append(f"{where}.{old} {frames} (frames) -> {where}.{new} {node[new]} (seconds, at 7 fps)")

    if isinstance(out.get("detector"), dict) and "embed_every_n_frames" in out["detector"]:
        move(out["detector"], "detector", "embed_every_n_frames", "embed_every_s", embed_frames_to_s)
    if isinstance(out.get("zones"), list):
        for i, zone in enumerate(out["zones"]):
            if isinstance(zone, dict) and "min_frames_inside" in zone:
                move(zone, f"zones.{i}", "min_frames_inside", "min_inside_s", zone_frames_to_s)
    return out, notes


def frame_counts_to_seconds(document: Document) -> Document:
    """Step 5: ``detector.embed_every_n_frames`` -> ``embed_every_s``, ``zones[].min_frames_inside`` ->
    ``min_inside_s`` (frame counts at 7 fps -> seconds; see the module docstring)."""
    return frame_counts_to_seconds_changes(document)[0]


def reset_out_of_bounds_fields(document: Document) -> Document:
    """Step 6: the fields ``CameraConfig`` refuses take their defaults (removed from the document)."""
    out = copy.deepcopy(document)
    for _ in range(MAX_RESET_ROUNDS):
        try:
            CameraConfig.model_validate(out)
        except ValidationError as exc:
            removed = [_delete_at(out, tuple(e["loc"])) for e in exc.errors()]
            if not any(removed):
                return document  # nothing left to reset: keep the stored document as it was
            continue
        return out
    return document


DOCUMENT_STEPS: tuple[DocumentStep, ...] = (
    redact_source_credentials,
    clear_refused_source,
    tracker_box_area_to_fraction,
    give_zones_and_lines_ids,
    frame_counts_to_seconds,
    reset_out_of_bounds_fields,
)


def migrate_document(document: Document, steps: Sequence[DocumentStep] = DOCUMENT_STEPS) -> Document:
    """``document`` after every step, in order (the input is not changed)."""
    out = copy.deepcopy(document)
    for step in steps:
        out = step(out)
    return out


def migrate_value(value: Any) -> Any:
    """A value as an audit diff holds it (a whole document, a part of one, or a scalar) with every string's
    URL credentials removed."""
    if isinstance(value, str):
        return strip_userinfo(value)
    if isinstance(value, list):
        return [migrate_value(v) for v in value]
    if isinstance(value, dict):
        return {k: migrate_value(v) for k, v in value.items()}
    return value


def migrate_diff(diff: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """An audit row's diff (``{op, path, old, new}`` changes) with the old and new values migrated."""
    out = []
    for change in diff:
        moved = dict(change)
        for key in ("old", "new"):
            if key in moved:
                moved[key] = migrate_value(moved[key])
        out.append(moved)
    return out
