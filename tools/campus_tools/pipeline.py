"""Detector + tracker in one process, offline: a video (or ``img1/`` folder) -> MOTChallenge tracks.

    python -m campus_tools.pipeline --source vtest.avi --seqinfo seqinfo.ini --out OUT.txt
        [--resize WxH] [--max-frames N] [--model M] [--input-size HxW] [--conf C] [--threads T]

It runs the same classes as the services: ``campus_detector``'s frame source (a reader thread, so decoding
overlaps inference; a file never drops a frame), ``Detector`` and ``campus_tracker.core.ByteTracker``.
The tracker's frame rate comes from ``seqinfo.ini`` (PETS09 is 7 fps although the video header says 10).
With ``--resize`` each frame is scaled (in the reader thread, as the seed did) before detection; the boxes
written are still in the original frame's pixels. Prints frames, wall time, FPS, the steady per-frame
time and the peak RSS; ``--measure-floor N`` also times N bare ``session.run`` calls at the same input.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import resource
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from campus_detector.adapters.detector import Detector
from campus_detector.adapters.sources import ImageFolderSource, VideoFileSource
from campus_detector.core.config import DetectorConfig, model_kind_for
from campus_detector.core.errors import DetectorError
from campus_detector.core.filters import PERSON_CLASS_ID
from campus_detector.core.picodet import PICODET_INPUT_HW
from campus_detector.core.warp import CameraMotionEstimator
from campus_shared.config import CameraConfig
from campus_tracker.core import ByteTracker, IdAllocator, TrackerConfig, TrackerStep
from campus_tracker.core.camera import tracker_config_from
from campus_tracker.core.errors import TrackerError

from campus_tools.detect import parse_hw, parse_wh, resolve_model
from campus_tools.motio import read_seqinfo, write_results
from campus_tools.offline import load_config
from campus_tools.scene_args import add_scene_args

#: The camera every run uses unless ``--scene`` names another: a default ``CameraConfig``, so the pipeline
#: runs exactly what a deployed camera with a default config runs (one source of defaults; no preset of its
#: own). Its detector and tracker sections are the services' defaults (docs/CONFIG.md says how they were
#: chosen and docs/BENCHMARKS.md what they score, held out).
DEFAULT_CAMERA = CameraConfig(camera_id="offline", name="offline pipeline")
#: Frames left out of the steady per-frame time (session warm-up, first allocations).
WARMUP_FRAMES = 10
#: Progress is printed every this many frames.
PROGRESS_EVERY_FRAMES = 200


class PipelineError(TrackerError):
    """The pipeline cannot run (a bad source, model or setting); the message says which."""


def camera_tracker_config(camera: CameraConfig = DEFAULT_CAMERA) -> TrackerConfig:
    """The tracker settings a camera with this config runs (its overrides on the tracker's defaults)."""
    return tracker_config_from(camera.tracker)


@dataclass(frozen=True, slots=True)
class PipelineSettings:
    """One pipeline run.

    Attributes:
        source: video file or MOT ``img1/`` folder.
        seqinfo: the sequence's ``seqinfo.ini`` (frame rate for the tracker; fps for an image folder).
        out: MOTChallenge result file to write.
        model_path: detector model file.
        input_hw: model input height and width (default: a default camera's).
        score_threshold: detector score threshold (default: a default camera's).
        nms_iou: detector NMS IoU (default: a default camera's; ``None``: the model card's).
        threads: onnxruntime intra-op threads.
        allow_spinning: let onnxruntime's threads busy-wait between operators (its default).
        resize_wh: scale frames to this width and height before detection (``None``: as stored).
        max_frames: stop after this many frames (``None``: the whole source).
        tracker: tracker settings (default: a default camera's).
        warp: estimate camera motion and give it to the tracker (off: PETS09's camera is fixed).
    """

    source: Path
    seqinfo: Path
    out: Path
    model_path: Path
    input_hw: tuple[int, int] = DEFAULT_CAMERA.detector.input_size_hw
    score_threshold: float = DEFAULT_CAMERA.detector.conf_thres
    nms_iou: float | None = DEFAULT_CAMERA.detector.iou_thres
    threads: int = 2
    allow_spinning: bool = True
    resize_wh: tuple[int, int] | None = None
    max_frames: int | None = None
    tracker: TrackerConfig = dataclasses.field(default_factory=camera_tracker_config)
    warp: bool = False


@dataclass(frozen=True, slots=True, eq=False)
class PipelineResult:
    """What a run produced and how fast.

    Attributes:
        frames: frames processed.
        rows: result rows written.
        track_ids: distinct track ids written.
        wall_s: seconds from the first frame requested to the last frame tracked (start-up excluded).
        frame_intervals_s: ``(frames,)`` seconds between consecutive finished frames (the first is the
            time to the first finished frame); includes waiting for decode, detection and tracking.
        run_s: ``(frames,)`` seconds of each frame's ``session.run`` inside the loop (same load as the
            frame it belongs to; the per-frame overhead is ``steady_frame_ms - steady_run_ms``).
        peak_rss_mb: the process's peak resident set size in MiB.
    """

    frames: int
    rows: int
    track_ids: int
    wall_s: float
    frame_intervals_s: npt.NDArray[np.float64]
    run_s: npt.NDArray[np.float64]
    peak_rss_mb: float

    @property
    def fps(self) -> float:
        """Frames per second over the wall time."""
        return self.frames / self.wall_s if self.wall_s > 0 else 0.0

    @property
    def steady_frame_ms(self) -> float:
        """Median per-frame time in ms after the warm-up frames."""
        return _steady_ms(self.frame_intervals_s)

    @property
    def steady_run_ms(self) -> float:
        """Median in-loop ``session.run`` time in ms after the warm-up frames."""
        return _steady_ms(self.run_s)


def _steady_ms(seconds: npt.NDArray[np.float64]) -> float:
    steady = seconds[WARMUP_FRAMES:]
    if steady.size == 0:
        steady = seconds
    return 1000.0 * float(np.median(steady)) if steady.size else 0.0


def peak_rss_mb() -> float:
    """Peak resident set size of this process in MiB (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def make_detector(settings: PipelineSettings) -> Detector:
    """The pipeline's detector: persons only."""
    kind = model_kind_for(settings.model_path.name)
    hw = PICODET_INPUT_HW if kind == "picodet" else settings.input_hw
    cfg = DetectorConfig(
        model_kind=kind,
        input_hw=hw,
        score_threshold=settings.score_threshold,
        nms_iou=settings.nms_iou,
        class_ids=(PERSON_CLASS_ID,),
    )
    return Detector(
        settings.model_path, cfg, intra_op_threads=settings.threads, allow_spinning=settings.allow_spinning
    )


def warp_to_original(
    matrix: npt.NDArray[np.float64], image_hw: tuple[int, int], original_hw: tuple[int, int]
) -> npt.NDArray[np.float64]:
    """A ``(2, 3)`` affine in the resized image's pixels -> the same motion in original-frame pixels.

    With ``S = diag(original / image)`` per axis: ``M_orig = S M S^-1`` (in homogeneous form).
    """
    sx = original_hw[1] / image_hw[1]
    sy = original_hw[0] / image_hw[0]
    scale = np.diag([sx, sy, 1.0])
    unscale = np.diag([1.0 / sx, 1.0 / sy, 1.0])
    full = np.vstack([matrix, [0.0, 0.0, 1.0]])
    return np.asarray((scale @ full @ unscale)[:2], dtype=np.float64)


def run_pipeline(
    settings: PipelineSettings,
    detector: Detector | None = None,
    progress: Callable[[str], None] | None = None,
    on_step: Callable[[int, TrackerStep, npt.NDArray[np.int64]], object] | None = None,
) -> PipelineResult:
    """Detect and track every frame of the source, write the MOTChallenge results.

    ``on_step(frame_1based, step, class_ids)`` sees every frame's tracker step and the class of each
    detection row given to the tracker (the scene recorder of ``--scene``)."""
    try:
        info = read_seqinfo(settings.seqinfo)
    except TrackerError as exc:
        raise PipelineError(str(exc)) from exc
    try:
        det = detector or make_detector(settings)
        source: VideoFileSource | ImageFolderSource
        if settings.source.is_dir():
            source = ImageFolderSource(settings.source, fps=info.frame_rate_hz, resize_wh=settings.resize_wh)
        else:
            source = VideoFileSource(settings.source, fps=info.frame_rate_hz, resize_wh=settings.resize_wh)
    except DetectorError as exc:
        raise PipelineError(str(exc)) from exc
    tracker = ByteTracker(settings.tracker, info.frame_rate_hz, ids=IdAllocator())
    motion = CameraMotionEstimator() if settings.warp else None
    limit = settings.max_frames
    out_frames: list[npt.NDArray[np.int64]] = []
    out_ids: list[npt.NDArray[np.int64]] = []
    out_boxes: list[npt.NDArray[np.float64]] = []
    out_scores: list[npt.NDArray[np.float64]] = []
    intervals: list[float] = []
    run_times: list[float] = []
    count = 0
    start = last = time.perf_counter()
    try:
        with source:
            for frame in source:
                image = frame.image
                ih, iw = image.shape[0], image.shape[1]
                tensor, to_frame = det.preprocess(image)
                t_run = time.perf_counter()
                outputs = det.run(tensor)
                run_times.append(time.perf_counter() - t_run)
                dets = det.postprocess(outputs, to_frame, (ih, iw))
                boxes = dets.boxes_xyxy
                oh, ow = frame.original_hw
                if (oh, ow) != (ih, iw):
                    boxes = boxes * np.array([ow / iw, oh / ih, ow / iw, oh / ih], dtype=np.float32)
                warp = None
                if motion is not None:
                    warp = warp_to_original(motion.update(image).matrix, (ih, iw), (oh, ow))
                step = tracker.update(boxes, dets.scores, warp=warp, frame_wh=(ow, oh))
                if on_step is not None:
                    on_step(frame.index + 1, step, dets.class_ids)
                count += 1
                if len(step):
                    out_frames.append(np.full(len(step), frame.index + 1, dtype=np.int64))
                    out_ids.append(step.track_ids)
                    out_boxes.append(step.boxes_xyxy)
                    out_scores.append(step.scores)
                now = time.perf_counter()
                intervals.append(now - last)
                last = now
                if progress is not None and count % PROGRESS_EVERY_FRAMES == 0:
                    progress(f"  {count} frames, {count / (now - start):.1f} FPS")
                if limit is not None and count >= limit:
                    break
    except DetectorError as exc:
        raise PipelineError(str(exc)) from exc
    wall = last - start
    n_rows, n_ids = _write_rows(settings.out, out_frames, out_ids, out_boxes, out_scores)
    return PipelineResult(
        count,
        n_rows,
        n_ids,
        wall,
        np.asarray(intervals, dtype=np.float64),
        np.asarray(run_times, dtype=np.float64),
        peak_rss_mb(),
    )


def _write_rows(
    out: Path,
    frames: list[npt.NDArray[np.int64]],
    ids: list[npt.NDArray[np.int64]],
    boxes_xyxy: list[npt.NDArray[np.float64]],
    scores: list[npt.NDArray[np.float64]],
) -> tuple[int, int]:
    """Write the collected per-frame rows as MOTChallenge results; returns (rows, distinct track ids)."""
    if not frames:
        empty = np.zeros(0, dtype=np.int64)
        write_results(out, empty, empty, np.zeros((0, 4)), np.zeros(0))
        return 0, 0
    xyxy = np.concatenate(boxes_xyxy)
    xywh = np.concatenate([xyxy[:, :2], xyxy[:, 2:] - xyxy[:, :2]], axis=1)
    all_ids = np.concatenate(ids)
    write_results(out, np.concatenate(frames), all_ids, xywh, np.concatenate(scores))
    return int(all_ids.shape[0]), int(np.unique(all_ids).shape[0])


def measure_session_floor(detector: Detector, runs: int) -> float:
    """Median ms of ``runs`` bare ``session.run`` calls on a blank frame at the detector's input size."""
    h, w = detector.config.input_hw
    tensor, _ = detector.preprocess(np.zeros((h, w, 3), dtype=np.uint8))
    detector.run(tensor)  # warm-up
    times: list[float] = []
    for _ in range(runs):
        t0 = time.perf_counter()
        detector.run(tensor)
        times.append(time.perf_counter() - t0)
    return 1000.0 * float(np.median(times))


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m campus_tools.pipeline",
        description="Detector + tracker in one process on a video file or img1/ folder; writes MOTChallenge "
        "results (frame,id,x,y,w,h,score,-1,-1,-1) in the original frame's pixels and prints frames, wall "
        "time, FPS, the steady per-frame time and the peak RSS.",
    )
    p.add_argument("--source", required=True, type=Path, help="video file, or a MOT img1/ folder")
    p.add_argument("--seqinfo", required=True, type=Path, help="seqinfo.ini: the tracker uses its frameRate")
    p.add_argument("--out", required=True, type=Path, help="result file to write (overwritten)")
    p.add_argument("--resize", type=parse_wh, default=None, help="scale frames to WxH before detection")
    p.add_argument("--max-frames", type=int, default=None, help="stop after N frames")
    p.add_argument("--model", default=None, help="model file name in the models folder, or a path")
    p.add_argument("--models-dir", type=Path, default=None, help="models folder (default ../shared/models)")
    default_hw = DEFAULT_CAMERA.detector.input_size_hw
    p.add_argument(
        "--input-size",
        type=parse_hw,
        default=None,
        help=f"model input HxW (default: the camera config's; a default camera's is {default_hw[0]}x"
        f"{default_hw[1]})",
    )
    p.add_argument(
        "--conf",
        type=float,
        default=None,
        help="detector score threshold (default: the camera config's; a default camera's is "
        f"{DEFAULT_CAMERA.detector.conf_thres})",
    )
    p.add_argument("--threads", type=int, default=2, help="onnxruntime intra-op threads (default 2)")
    p.add_argument(
        "--no-spinning",
        action="store_true",
        help="onnxruntime threads sleep instead of busy-waiting (better when the cores are shared)",
    )
    p.add_argument(
        "--tracker-config",
        type=Path,
        default=None,
        help="JSON object of TrackerConfig fields applied on top of the camera config's tracker settings",
    )
    p.add_argument("--warp", action="store_true", help="estimate camera motion and pass it to the tracker")
    p.add_argument(
        "--measure-floor",
        type=int,
        default=0,
        metavar="N",
        help="after the run, time N bare session.run calls at the same input and print the ratio",
    )
    add_scene_args(p)
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON line instead")
    return p


def tracker_config_with(path: Path | None, camera: CameraConfig = DEFAULT_CAMERA) -> TrackerConfig:
    """The camera's tracker settings, with the fields of a JSON file (if given) on top."""
    try:
        return load_config(path, camera.tracker.overrides())
    except TrackerError as exc:
        raise PipelineError(str(exc)) from exc


def camera_for(scene: Path | None) -> CameraConfig:
    """The ``--scene`` file's camera config, or a default camera's."""
    if scene is None:
        return DEFAULT_CAMERA
    from campus_tools.scene import load_scene

    return load_scene(scene)


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        camera = camera_for(args.scene)
        tracker_cfg = tracker_config_with(args.tracker_config, camera)
    except TrackerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    det = camera.detector
    settings = PipelineSettings(
        source=args.source,
        seqinfo=args.seqinfo,
        out=args.out,
        model_path=resolve_model(args.model or det.model, args.models_dir),
        input_hw=args.input_size or det.input_size_hw,
        score_threshold=det.conf_thres if args.conf is None else args.conf,
        nms_iou=det.iou_thres,
        threads=args.threads,
        allow_spinning=not args.no_spinning,
        resize_wh=args.resize,
        max_frames=args.max_frames,
        tracker=tracker_cfg,
        warp=args.warp,
    )

    def progress(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    try:
        scene = None
        if args.scene is not None or args.events_out is not None or args.map_out is not None:
            from campus_tools.scene import open_scene_recorder

            info = read_seqinfo(settings.seqinfo)
            scene = open_scene_recorder(args, (info.im_width, info.im_height), info.frame_rate_hz)
        detector = make_detector(settings)
        result = run_pipeline(
            settings,
            detector,
            None if args.quiet else progress,
            None if scene is None else scene.feed_tracker_step,
        )
        if scene is not None:
            print(f"scene: {scene.close()}", file=sys.stderr, flush=True)
        floor_ms = measure_session_floor(detector, args.measure_floor) if args.measure_floor > 0 else None
    except (DetectorError, TrackerError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        summary = {
            "frames": result.frames,
            "wall_s": round(result.wall_s, 4),
            "fps": round(result.fps, 3),
            "steady_frame_ms": round(result.steady_frame_ms, 4),
            "steady_run_ms": round(result.steady_run_ms, 4),
            "session_floor_ms": None if floor_ms is None else round(floor_ms, 4),
            "rows": result.rows,
            "track_ids": result.track_ids,
            "peak_rss_mb": round(result.peak_rss_mb, 1),
        }
        print(json.dumps(summary))
        return 0
    print(
        f"frames {result.frames}, wall {result.wall_s:.2f} s, {result.fps:.1f} FPS, "
        f"steady {result.steady_frame_ms:.2f} ms/frame (in-loop session.run {result.steady_run_ms:.2f} ms), "
        f"{result.rows} rows, {result.track_ids} ids, "
        f"peak RSS {result.peak_rss_mb:.0f} MiB -> {settings.out}"
    )
    if floor_ms is not None:
        print(
            f"session.run floor {floor_ms:.2f} ms (median of {args.measure_floor}); "
            f"steady/floor {result.steady_frame_ms / floor_ms:.2f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
