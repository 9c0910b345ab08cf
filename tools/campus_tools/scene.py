"""Offline glue for the scene rules: ``--scene``/``--events-out``/``--map-out`` and their files.

The offline tools (``campus_tools.offline``, ``campus_tools.pipeline``) add the options with
:func:`add_scene_args`, open a :class:`SceneRecorder` with :func:`open_scene_recorder` and feed it every
frame's tracker output. Files:

- ``--scene SCENE.json``: the JSON of a ``CameraConfig`` (the document the config service stores); fields left
  out take their defaults (``camera_id`` and ``name`` too). A wrong field is reported with its location. The
  settings that counted frames before they were seconds (``detector.embed_every_n_frames``,
  ``zones[].min_frames_inside``) are converted as the config service converts its stored documents (at 7 fps,
  ``campus_config_api.core.doc_migrations.frame_counts_to_seconds``), with a warning naming the new field.
- ``--events-out EVENTS.jsonl``: one JSON object per event: ``type``, ``frame``, ``track_id``, plus ``line``
  and ``direction`` (crossings) or ``zone`` (zone and crowding events), and the other fields that are set.
- ``--map-out MAP.csv``: ``frame,track_id,map_x,map_y`` (metres in the campus frame; needs a calibration).

It is also a tool of its own: ``python -m campus_tools.scene --scene S.json --tracks MOT.txt --seqinfo
seqinfo.ini`` runs the scene engine over MOTChallenge tracks (results or ground truth) and prints the counts
as JSON; ``--reference`` prints the counts of the scalar reference rules instead (what the tests and the
benchmark use to compute the expected counts from ground truth).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Protocol

import numpy as np
import numpy.typing as npt
from campus_config_api.core.doc_migrations import frame_counts_to_seconds_changes
from campus_shared.config import CameraConfig
from campus_shared.mapping import fit_homography
from campus_tracker.core.bytetrack import TrackerStep
from campus_tracker.core.config import TrackerConfig
from campus_tracker.core.errors import TrackerError
from campus_tracker.core.scene import SceneEngine, SceneEvent, SceneStep, SceneTrack, scene_tracks
from campus_tracker.core.scene.bridge import ClassIds
from pydantic import ValidationError

from campus_tools.cli import add_version
from campus_tools.motio import read_seqinfo
from campus_tools.scene_args import add_scene_args as add_scene_args  # re-exported for the offline tools
from campus_tools.scene_reference import CountSummary, count_paths

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

log = logging.getLogger(__name__)

#: Filled in when a scene file leaves them out (offline runs need no real camera identity).
OFFLINE_CAMERA_ID = "offline"
OFFLINE_CAMERA_NAME = "offline"
#: Columns of a MOTChallenge track row this tool needs: frame, id, x, y, w, h.
MOT_TRACK_COLUMNS = 6


class SceneFileError(TrackerError):
    """A scene, track or output file is unreadable or invalid; the message names the file and the field."""


def _location(loc: Sequence[int | str]) -> str:
    return ".".join(str(p) for p in loc) or "(document)"


def parse_scene(values: Any, source: str = "scene") -> CameraConfig:
    """A ``CameraConfig`` from a JSON-like object; ``camera_id``/``name`` default for offline use."""
    if not isinstance(values, dict):
        raise SceneFileError(f"{source}: a scene must be a JSON object of CameraConfig fields")
    doc, notes = frame_counts_to_seconds_changes(values)
    for note in notes:
        log.warning("%s: %s; write the new field (seconds) in the file", source, note)
    doc = {"camera_id": OFFLINE_CAMERA_ID, "name": OFFLINE_CAMERA_NAME, **doc}
    try:
        return CameraConfig.model_validate(doc)
    except ValidationError as exc:
        problems = "; ".join(f"{_location(e['loc'])}: {e['msg']}" for e in exc.errors())
        raise SceneFileError(f"{source}: {problems}") from exc


def load_scene(path: Path) -> CameraConfig:
    """Read a scene file (see the module docstring)."""
    try:
        values = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise SceneFileError(f"{path}: cannot read scene JSON ({exc})") from exc
    return parse_scene(values, str(path))


def event_record(event: SceneEvent) -> dict[str, Any]:
    """The JSON-lines record of one event (``type``, ``frame``, ``track_id`` first; None fields left out)."""
    rec: dict[str, Any] = {"type": event.type, "frame": event.frame_index, "track_id": event.track_id}
    optional = (
        ("t_s", event.t_s),
        ("line", event.line),
        ("direction", event.direction),
        ("direction_key", event.direction_key),
        ("zone", event.zone),
        ("dwell_s", None if event.dwell_s is None else round(event.dwell_s, 3)),
        ("people", event.people),
        ("active", event.active),
        ("class_id", event.class_id),
        ("carried_by", event.carried_by),
        ("continues", event.continues),
        ("reason", event.reason),
        ("foot_map_m", None if event.foot_map_m is None else [round(v, 3) for v in event.foot_map_m]),
    )
    rec.update({k: v for k, v in optional if v is not None})
    if event.type == "line_crossed":
        rec["handoff"] = event.handoff
        if event.is_exit is not None:
            rec["is_exit"] = event.is_exit
    return rec


@dataclass(frozen=True, slots=True)
class SceneSummary:
    """What a recorder saw: frames, events per type, crossings per line/direction, zone visits."""

    frames: int
    events: dict[str, int]
    line_counts: dict[str, dict[str, int]]
    zone_visits: dict[str, int]

    def counts(self) -> CountSummary:
        """The counts in the reference's form (for comparisons)."""
        return CountSummary(self.line_counts, self.zone_visits)


class FrameStepLike(Protocol):
    """What the offline tool's per-frame hook passes (``campus_tools.offline.FrameStep``)."""

    @property
    def frame(self) -> int: ...

    @property
    def step(self) -> TrackerStep: ...


class SceneRecorder:
    """Runs a :class:`SceneEngine` over an offline run and writes the optional event and map files.

    Args:
        config: the scene.
        frame_size_px: ``(width, height)`` of the frames, pixels.
        frame_rate_hz: the source's frame rate; frame ``f`` (1-based) is at ``(f - 1) / rate`` seconds.
        events_out: JSON-lines file for events, or None.
        map_out: CSV file for map points, or None.
    """

    def __init__(
        self,
        config: CameraConfig,
        frame_size_px: tuple[int, int],
        frame_rate_hz: float,
        events_out: Path | None = None,
        map_out: Path | None = None,
    ) -> None:
        self.engine = SceneEngine(config, frame_size_px, frame_rate_hz)
        self.frame_rate_hz = float(frame_rate_hz)
        self._events_f: IO[str] | None = None
        self._map_f: IO[str] | None = None
        self._frames = 0
        self._by_type: dict[str, int] = {}
        self._visits = dict.fromkeys(self.engine.zone_names, 0)
        try:
            if events_out is not None:
                events_out.parent.mkdir(parents=True, exist_ok=True)
                self._events_f = events_out.open("w", encoding="utf-8")
            if map_out is not None:
                map_out.parent.mkdir(parents=True, exist_ok=True)
                self._map_f = map_out.open("w", encoding="utf-8")
                self._map_f.write("frame,track_id,map_x,map_y\n")
        except OSError as exc:
            self.close()
            raise SceneFileError(f"cannot open scene output ({exc})") from exc

    def feed(self, frame: int, tracks: Sequence[SceneTrack], ended_ids: Sequence[int] = ()) -> SceneStep:
        """One frame (1-based number) of tracks; writes its events and map points."""
        step = self.engine.step(frame, (frame - 1) / self.frame_rate_hz, tracks, ended_ids)
        self._frames += 1
        for ev in step.events:
            self._by_type[ev.type] = self._by_type.get(ev.type, 0) + 1
            if ev.is_new_visit and ev.zone is not None:
                self._visits[ev.zone] += 1
        try:
            if self._events_f is not None:
                for ev in step.events:
                    self._events_f.write(json.dumps(event_record(ev), ensure_ascii=False) + "\n")
            if self._map_f is not None:
                self._map_f.write(
                    "".join(
                        f"{frame},{t.track_id},{t.foot_map_m[0]:.3f},{t.foot_map_m[1]:.3f}\n"
                        for t in step.tracks
                        if t.foot_map_m is not None
                    )
                )
        except OSError as exc:
            raise SceneFileError(f"cannot write scene output ({exc})") from exc
        return step

    def feed_tracker_step(
        self, frame: int, step: TrackerStep, class_ids: ClassIds | None = None
    ) -> SceneStep:
        """One frame of ``ByteTracker.update`` output (its ``ended_ids`` close zone visits).

        ``class_ids``: the class of each detection row given to the tracker in this frame (all persons when
        None), so carried objects are recognised.
        """
        return self.feed(frame, scene_tracks(step, class_ids), step.ended_ids)

    def summary(self) -> SceneSummary:
        """Counts so far."""
        return SceneSummary(self._frames, dict(self._by_type), self.engine.line_counts(), dict(self._visits))

    def feed_frame_step(self, frame_step: FrameStepLike) -> None:
        """``campus_tools.offline.track_sequence``'s ``on_step`` hook (persons only)."""
        self.feed_tracker_step(frame_step.frame, frame_step.step)

    def close(self) -> SceneSummary:
        """Close the files; returns the summary."""
        for f in (self._events_f, self._map_f):
            if f is not None:
                f.close()
        self._events_f = self._map_f = None
        return self.summary()


def open_scene_recorder(
    args: argparse.Namespace, frame_size_px: tuple[int, int], frame_rate_hz: float
) -> SceneRecorder | None:
    """The recorder the parsed ``--scene``/``--events-out``/``--map-out`` ask for (None without ``--scene``).

    Raises:
        SceneFileError: an output option without ``--scene``, or an invalid scene file.
    """
    scene: Path | None = getattr(args, "scene", None)
    events_out: Path | None = getattr(args, "events_out", None)
    map_out: Path | None = getattr(args, "map_out", None)
    if scene is None:
        if events_out is not None or map_out is not None:
            raise SceneFileError("--events-out and --map-out need --scene")
        return None
    return SceneRecorder(load_scene(scene), frame_size_px, frame_rate_hz, events_out, map_out)


# -- MOTChallenge tracks (results or ground truth) ------------------------------------------------------


@dataclass(frozen=True, slots=True, eq=False)
class MotTracks:
    """Rows of a MOTChallenge track file, sorted by frame then id.

    ``frames`` (R,) 1-based, ``ids`` (R,), ``boxes_xyxy`` (R, 4) pixels.
    """

    frames: IntArray
    ids: IntArray
    boxes_xyxy: FloatArray


def read_mot_tracks(path: Path, min_conf: float | None = None) -> MotTracks:
    """Read ``frame,id,x,y,w,h[,conf,...]`` rows; with ``min_conf``, keep rows whose column 7 is >= it."""
    try:
        table = np.loadtxt(path, delimiter=",", ndmin=2, dtype=np.float64)
    except (OSError, ValueError) as exc:
        raise SceneFileError(f"{path}: not a readable MOTChallenge track file ({exc})") from exc
    if table.shape[0] and table.shape[1] < MOT_TRACK_COLUMNS:
        raise SceneFileError(f"{path}: expected at least {MOT_TRACK_COLUMNS} columns, got {table.shape[1]}")
    if min_conf is not None and table.shape[0] and table.shape[1] > MOT_TRACK_COLUMNS:
        table = table[table[:, 6] >= min_conf]
    table = table.reshape(-1, max(table.shape[1], MOT_TRACK_COLUMNS))
    order = np.lexsort((table[:, 1], table[:, 0]))
    t = table[order]
    xyxy = np.concatenate([t[:, 2:4], t[:, 2:4] + t[:, 4:6]], axis=1)
    return MotTracks(t[:, 0].astype(np.int64), t[:, 1].astype(np.int64), xyxy)


def run_on_mot(recorder: SceneRecorder, tracks: MotTracks, hold_s: float | None = None) -> SceneSummary:
    """Feed every frame of ``tracks`` (persons) to the recorder, as the live tracker would.

    A track ends ``hold_s`` seconds after its last row (default: the scene's ``tracker.track_buffer_s``, else
    the tracker's default: the time the tracker keeps a lost track before it reports it ended).
    """
    if tracks.frames.shape[0] == 0:
        return recorder.summary()
    hold = hold_s if hold_s is not None else recorder.engine.config.tracker.track_buffer_s
    if hold is None:
        hold = TrackerConfig().track_buffer_s
    hold_frames = round(hold * recorder.frame_rate_hz)
    last_of = dict(zip(tracks.ids.tolist(), tracks.frames.tolist(), strict=True))  # rows in frame order
    ends_at: dict[int, list[int]] = {}
    for i, f in last_of.items():
        ends_at.setdefault(f + hold_frames + 1, []).append(i)
    last = max(ends_at)
    starts: list[int] = np.searchsorted(tracks.frames, np.arange(last + 2)).tolist()
    ids: list[int] = tracks.ids.tolist()
    boxes: list[list[float]] = tracks.boxes_xyxy.tolist()
    for frame in range(1, last + 1):
        rows = [
            SceneTrack(ids[r], 0, (boxes[r][0], boxes[r][1], boxes[r][2], boxes[r][3]))
            for r in range(starts[frame], starts[frame + 1])
        ]
        recorder.feed(frame, rows, ends_at.get(frame, ()))
    return recorder.summary()


def reference_counts(
    config: CameraConfig, tracks: MotTracks, frame_size_px: tuple[int, int], frame_rate_hz: float
) -> CountSummary:
    """Counts of the scalar reference rules over each track's path (see ``campus_tools.scene_reference``);
    frame ``f`` (1-based) is at ``(f - 1) / frame_rate_hz`` seconds, as :class:`SceneRecorder` feeds it."""
    w, h = frame_size_px
    feet: list[list[tuple[float, float]]] = []
    centers: list[list[tuple[float, float]]] = []
    times: list[list[float]] = []
    for tid in np.unique(tracks.ids).tolist():
        mine = tracks.ids == tid
        b = tracks.boxes_xyxy[mine]  # already in frame order
        cx = ((b[:, 0] + b[:, 2]) / 2.0 / w).tolist()
        feet.append(list(zip(cx, (b[:, 3] / h).tolist(), strict=True)))
        centers.append(list(zip(cx, ((b[:, 1] + b[:, 3]) / 2.0 / h).tolist(), strict=True)))
        times.append([(int(f) - 1) / frame_rate_hz for f in tracks.frames[mine].tolist()])
    return count_paths(config, feet, centers, times)


@dataclass(frozen=True, slots=True)
class GroundPlaneAccuracy:
    """How well a homography fitted from a few gt foot points maps every other gt foot point (metres)."""

    pairs_used: int
    points_checked: int
    fit_rms_m: float
    median_m: float
    p95_m: float
    max_m: float


def spread_points(points_norm: FloatArray, grid: tuple[int, int] = (3, 3)) -> IntArray:
    """Indices of points spread over the image: per cell of a rows x cols grid, the one nearest its centre.

    ``points_norm`` (N, 2) normalised; cells without a point are skipped; deterministic (ties: lowest index).
    """
    rows, cols = grid
    picked: list[int] = []
    for r in range(rows):
        for c in range(cols):
            cx, cy = (c + 0.5) / cols, (r + 0.5) / rows
            in_cell = np.flatnonzero(
                (points_norm[:, 0] >= c / cols)
                & (points_norm[:, 0] < (c + 1) / cols)
                & (points_norm[:, 1] >= r / rows)
                & (points_norm[:, 1] < (r + 1) / rows)
            )
            if in_cell.shape[0]:
                d = np.hypot(points_norm[in_cell, 0] - cx, points_norm[in_cell, 1] - cy)
                picked.append(int(in_cell[int(np.argmin(d))]))
    return np.array(picked, dtype=np.int64)


def ground_plane_accuracy(
    gt_path: Path, frame_size_px: tuple[int, int], grid: tuple[int, int] = (3, 3)
) -> GroundPlaneAccuracy:
    """Fit image -> ground from one gt foot point per grid cell, then map all other gt foot points.

    ``gt_path`` is a MOT15-style gt with world x, y in metres in columns 8-9 (1-based; PETS09-S2L1).
    """
    try:
        gt = np.loadtxt(gt_path, delimiter=",", ndmin=2, dtype=np.float64)
    except (OSError, ValueError) as exc:
        raise SceneFileError(f"{gt_path}: not a readable gt file ({exc})") from exc
    if gt.shape[1] < 9:
        raise SceneFileError(f"{gt_path}: needs world x, y in columns 8-9, got {gt.shape[1]} columns")
    w, h = frame_size_px
    foot = np.stack([(gt[:, 2] + gt[:, 4] / 2.0) / w, (gt[:, 3] + gt[:, 5]) / h], axis=1)
    world = gt[:, 7:9]
    picked = spread_points(foot, grid)
    fit = fit_homography(foot[picked], world[picked])
    rest = np.ones(gt.shape[0], dtype=np.bool_)
    rest[picked] = False
    err = np.hypot(*(fit.homography.apply(foot[rest]) - world[rest]).T)
    return GroundPlaneAccuracy(
        pairs_used=int(picked.shape[0]),
        points_checked=int(err.shape[0]),
        fit_rms_m=fit.rms_m,
        median_m=float(np.median(err)),
        p95_m=float(np.percentile(err, 95)),
        max_m=float(np.max(err)),
    )


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m campus_tools.scene",
        description="Run the scene rules over MOTChallenge tracks (results or gt); print the counts as JSON.",
    )
    add_version(p)
    p.add_argument("--tracks", type=Path, required=True, help="frame,id,x,y,w,h[,conf,...] rows")
    p.add_argument("--seqinfo", type=Path, required=True, help="seqinfo.ini (frame rate and size)")
    p.add_argument("--min-conf", type=float, default=None, help="keep rows whose column 7 is >= this (gt)")
    p.add_argument("--reference", action="store_true", help="count with the scalar reference rules")
    add_scene_args(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.scene is None:
        parser.error("--scene is required")
    try:
        info = read_seqinfo(args.seqinfo)
        size = (info.im_width, info.im_height)
        tracks = read_mot_tracks(args.tracks, args.min_conf)
        if args.reference:
            counts = reference_counts(load_scene(args.scene), tracks, size, info.frame_rate_hz)
            print(json.dumps(counts.as_dict(), indent=2, sort_keys=True))
            return 0
        recorder = open_scene_recorder(args, size, info.frame_rate_hz)
        assert recorder is not None  # --scene was given
        try:
            run_on_mot(recorder, tracks)
        finally:
            summary = recorder.close()
    except TrackerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({**summary.counts().as_dict(), "events": summary.events}, indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
