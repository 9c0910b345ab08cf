"""Run the pure tracker on MOTChallenge detections (one sequence or a whole split).

    python -m campus_tools.offline --det DET.txt --seqinfo seqinfo.ini --out OUT.txt [--config tracker.json]
    python -m campus_tools.offline --mot-dir SPLIT --out-dir OUT [--config tracker.json]

Imports stay light (numpy, lap); no pandas, OpenCV or onnxruntime, because whole-process time is measured.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from campus_tracker.core import ByteTracker, IdAllocator, TrackerConfig, TrackerStep
from campus_tracker.core.errors import TrackerError

from campus_tools.cli import add_version
from campus_tools.motio import (
    MotDetections,
    SeqInfo,
    iter_split,
    read_detections,
    read_seqinfo,
    write_results,
)
from campus_tools.scene_args import add_scene_args, check_single_or_split


@dataclass(frozen=True, slots=True)
class FrameStep:
    """One frame of an offline run: the 1-based frame number, the tracker's step and its inputs."""

    frame: int
    step: TrackerStep
    #: (N,4) ``x1,y1,x2,y2`` pixels given to the tracker in this frame.
    boxes_xyxy: npt.NDArray[np.float64]
    #: (N,) their scores.
    scores: npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True, eq=False)
class SequenceResult:
    """All reported tracks of one sequence (R rows) and the time spent in the tracker loop."""

    name: str
    frames: npt.NDArray[np.int64]
    ids: npt.NDArray[np.int64]
    boxes_xywh: npt.NDArray[np.float64]
    scores: npt.NDArray[np.float64]
    num_frames: int
    loop_s: float


def iter_sequence(dets: MotDetections, info: SeqInfo, config: TrackerConfig) -> Iterator[FrameStep]:
    """Feed every frame 1..seqLength (frames without detections too) to a fresh tracker, yield each step."""
    tracker = ByteTracker(config, info.frame_rate_hz, ids=IdAllocator())
    frame_wh = (info.im_width, info.im_height) if info.im_width and info.im_height else None
    xywh = dets.boxes_xywh
    xyxy = np.concatenate([xywh[:, :2], xywh[:, :2] + xywh[:, 2:4]], axis=1)
    scores = dets.scores
    n_frames = max(info.seq_length, dets.last_frame)
    starts = dets.starts.tolist()
    n_starts = len(starts)
    for frame in range(1, n_frames + 1):
        a = starts[frame] if frame < n_starts else 0
        b = starts[frame + 1] if frame + 1 < n_starts else a
        boxes = xyxy[a:b]
        sc = scores[a:b]
        yield FrameStep(frame, tracker.update(boxes, sc, frame_wh=frame_wh), boxes, sc)


def track_sequence(
    dets: MotDetections,
    info: SeqInfo,
    config: TrackerConfig,
    on_step: Callable[[FrameStep], None] | None = None,
) -> SequenceResult:
    """Run one sequence; the loop time covers only tracking and collecting rows (no file I/O).

    ``on_step`` sees every frame's step (the scene recorder of ``--scene``)."""
    t0 = time.perf_counter()
    counts: list[int] = []
    frame_nums: list[int] = []
    ids: list[npt.NDArray[np.int64]] = []
    boxes: list[npt.NDArray[np.float64]] = []
    scores: list[npt.NDArray[np.float64]] = []
    n = 0
    for fs in iter_sequence(dets, info, config):
        n += 1
        step = fs.step
        if on_step is not None:
            on_step(fs)
        k = step.track_ids.shape[0]
        if k:
            counts.append(k)
            frame_nums.append(fs.frame)
            ids.append(step.track_ids)
            boxes.append(step.boxes_xyxy)
            scores.append(step.scores)
    if counts:
        xyxy = np.concatenate(boxes)
        xywh = np.concatenate([xyxy[:, :2], xyxy[:, 2:] - xyxy[:, :2]], axis=1)
        frames = np.repeat(np.array(frame_nums, dtype=np.int64), counts)
        result = SequenceResult(info.name, frames, np.concatenate(ids), xywh, np.concatenate(scores), n, 0.0)
    else:
        empty_i = np.zeros(0, dtype=np.int64)
        result = SequenceResult(info.name, empty_i, empty_i, np.zeros((0, 4)), np.zeros(0), n, 0.0)
    loop_s = time.perf_counter() - t0
    return SequenceResult(result.name, result.frames, result.ids, result.boxes_xywh, result.scores, n, loop_s)


def load_config(path: Path | None, base: Mapping[str, object] | None = None) -> TrackerConfig:
    """``TrackerConfig`` defaults with ``base`` on top, then the fields of a JSON object file (if given).

    Unknown fields and bad values are rejected with the file's name in the message.
    """
    values: dict[str, object] = dict(base or {})
    if path is not None:
        try:
            loaded = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise TrackerError(f"{path}: cannot read tracker config JSON ({exc})") from exc
        if not isinstance(loaded, dict):
            raise TrackerError(f"{path}: tracker config must be a JSON object of TrackerConfig fields")
        values.update(loaded)
    try:
        return TrackerConfig.from_mapping(values)
    except TrackerError as exc:
        raise TrackerError(f"{path}: {exc}" if path is not None else str(exc)) from exc


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m campus_tools.offline",
        description=(
            "Track people in MOTChallenge detections with CampusTrack's ByteTrack and write MOTChallenge "
            "results (frame,id,x,y,w,h,score,-1,-1,-1; 1-based frames; one row per track and frame). "
            "Either one sequence (--det, --seqinfo, --out) or a whole split (--mot-dir, --out-dir)."
        ),
    )
    add_version(p)
    p.add_argument("--det", type=Path, help="detections det.txt (frame,-1,x,y,w,h,score,...; any row order)")
    p.add_argument("--seqinfo", type=Path, help="the sequence's seqinfo.ini (frame rate, length)")
    p.add_argument("--out", type=Path, help="result file to write (overwritten; folders created)")
    p.add_argument(
        "--mot-dir",
        type=Path,
        help="a MOTChallenge split: every SEQ/ with SEQ/det/det.txt and SEQ/seqinfo.ini",
    )
    p.add_argument("--out-dir", type=Path, help="with --mot-dir: writes OUT_DIR/SEQ.txt for each sequence")
    p.add_argument(
        "--config",
        type=Path,
        help="JSON object of tracker settings on top of the defaults (or of --scene's tracker section); "
        f"fields: {', '.join(TrackerConfig.field_names())}",
    )
    add_scene_args(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    check_single_or_split(parser, args, ("det", "seqinfo", "out"), ("mot_dir", "out_dir"))
    try:
        base = None
        if args.scene is not None:  # the scene's camera config: its tracker section is what that camera runs
            from campus_tools.scene import load_scene

            base = load_scene(args.scene).tracker.overrides()
        config = load_config(args.config, base)
        if args.mot_dir is not None:
            out_dir = Path(str(args.out_dir))
            jobs = [
                (s / "det" / "det.txt", s / "seqinfo.ini", out_dir / f"{s.name}.txt")
                for s in iter_split(args.mot_dir)
            ]
            if not jobs:
                print(f"error: {args.mot_dir}: no sequence folders with a seqinfo.ini", file=sys.stderr)
                return 2
        else:
            jobs = [(args.det, args.seqinfo, args.out)]
        total_frames = 0
        total_loop = 0.0
        for det_path, info_path, out_path in jobs:
            info = read_seqinfo(info_path)
            dets = read_detections(det_path)
            scene = None
            if args.scene is not None or args.events_out is not None or args.map_out is not None:
                if len(jobs) > 1:
                    parser.error(
                        "--scene, --events-out and --map-out take one sequence (--det), not --mot-dir"
                    )
                from campus_tools.scene import open_scene_recorder

                scene = open_scene_recorder(args, (info.im_width, info.im_height), info.frame_rate_hz)
            res = track_sequence(dets, info, config, on_step=None if scene is None else scene.feed_frame_step)
            if scene is not None:
                summary = scene.close()
                print(f"scene: {summary}", flush=True)
            write_results(out_path, res.frames, res.ids, res.boxes_xywh, res.scores)
            total_frames += res.num_frames
            total_loop += res.loop_s
            fps = res.num_frames / res.loop_s if res.loop_s > 0 else float("inf")
            print(
                f"{info.name}: {res.num_frames} frames, {res.ids.shape[0]} rows, "
                f"{np.unique(res.ids).shape[0]} ids, tracker loop {fps:.0f} frames/s -> {out_path}",
                flush=True,
            )
    except TrackerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    fps_all = total_frames / total_loop if total_loop > 0 else float("inf")
    print(f"tracker-loop throughput: {fps_all:.0f} frames/s ({total_frames} frames in {total_loop:.3f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
