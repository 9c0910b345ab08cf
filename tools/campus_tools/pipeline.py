"""Detector + tracker in one process, offline: a video (or ``img1/`` folder) -> MOTChallenge tracks.

    python -m campus_tools.pipeline --source clip.mp4 --out OUT.txt
        [--fps F] [--seqinfo seqinfo.ini] [--resize WxH] [--max-frames N] [--model M] [--input-size HxW]
        [--conf C] [--threads T] [--scene SCENE.json] [--embed-in-line] [--render PREVIEW.mp4]

It runs the services' ``Detector`` and ``campus_tracker.core.ByteTracker``. A video is read by
``campus_tools.video.TolerantVideoSource`` (a reader thread, so decoding overlaps inference; a frame that
fails to decode is skipped and counted, and the run fails with exit 1 when fewer than half decode); an
``img1/`` folder by ``campus_detector``'s ``ImageFolderSource``. The tracker's frame rate: ``--fps``, else
``frameRate`` of ``--seqinfo`` (the only field used; a warning when it disagrees with the container: PETS09
is 7 fps although the video header says 10), else the video container's. Exit codes: 0 done, 1 a runtime
failure, 2 a usage error (``campus_tools.cli``).
With ``--resize`` each frame is scaled (in the reader thread, as the seed did) before detection; the boxes
written are still in the original frame's pixels. Prints frames, wall time, FPS, the steady per-frame
time, the process CPU time per frame and the peak RSS; ``--measure-floor N`` also times N bare
``session.run`` calls at the same input.
With ``--scene`` naming a config with a handoff line, the embedder runs as the detector service runs it
(``campus_detector.embedding``: same model, budget and crops) on a thread of its own, overlapping the next
frame's detection (``--embed-in-line``: in the loop); the tracker gets the vectors through float16, as over
the wire, so the pipeline and the deployed camera write the same tracks.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
import numpy.typing as npt
from campus_detector.adapters.detector import Detector
from campus_detector.adapters.onnx_model import DEFAULT_ALLOW_SPINNING
from campus_detector.adapters.sources import ImageFolderSource
from campus_detector.core.config import DetectorConfig, model_kind_for
from campus_detector.core.detections import Detections
from campus_detector.core.errors import DetectorError
from campus_detector.core.filters import PERSON_CLASS_ID
from campus_detector.core.picodet import PICODET_INPUT_HW
from campus_detector.core.warp import CameraMotionEstimator, warp_to_original
from campus_detector.embedding import (
    RowEmbeddings,
    embed_budget_for,
    embed_persons,
    media_time_s,
    open_embedder,
)
from campus_shared.codec import decode_embeddings, encode_embeddings
from campus_shared.config import CameraConfig
from campus_shared.paths import default_models_dir
from campus_tracker.core import ByteTracker, IdAllocator, TrackerConfig, TrackerStep
from campus_tracker.core.camera import tracker_config_from
from campus_tracker.core.errors import TrackerError

from campus_tools.cli import EXIT_OK, EXIT_RUNTIME, EXIT_USAGE, UsageError, add_version, progress_bar
from campus_tools.detect import parse_hw, parse_wh, resolve_model
from campus_tools.motio import read_frame_rate, write_results
from campus_tools.offline import load_config
from campus_tools.render import Overlay, PreviewWriter
from campus_tools.scene_args import add_scene_args
from campus_tools.video import TolerantVideoSource, VideoError, decoded_fraction, probe_video

if TYPE_CHECKING:  # imported when --scene asks for it (start-up time is measured)
    from campus_tools.scene import SceneRecorder

#: The camera every run uses unless ``--scene`` names another: a default ``CameraConfig``, so the pipeline
#: runs exactly what a deployed camera with a default config runs (one source of defaults; no preset of its
#: own). Its detector and tracker sections are the services' defaults (docs/CONFIG.md says how they were
#: chosen and docs/BENCHMARKS.md what they score, held out).
DEFAULT_CAMERA = CameraConfig(camera_id="offline", name="offline pipeline")
#: Frames left out of the steady per-frame time (session warm-up, first allocations).
WARMUP_FRAMES = 10
#: A run fails (exit 1) when fewer than this share of the source's frames decode.
MIN_DECODED_FRACTION = 0.5
#: A seqinfo frame rate this far (relative) from the container's is warned about.
FPS_DISAGREEMENT = 0.01
#: OpenCV's FFmpeg log level variable, and AV_LOG_QUIET: the command line keeps FFmpeg quiet unless the
#: variable is set (decode failures are counted and reported by the tool itself).
FFMPEG_LOG_ENV = "OPENCV_FFMPEG_LOGLEVEL"
FFMPEG_LOG_QUIET = "-8"


class PipelineError(TrackerError):
    """The pipeline cannot run (a bad source, model or setting); the message says which."""


@dataclass(frozen=True, slots=True)
class FrameRate:
    """The tracker's frame rate and where it came from (``--fps``, ``seqinfo`` or ``container``)."""

    fps: float
    origin: str
    warning: str | None = None


def choose_frame_rate(
    override: float | None, seqinfo_fps: float | None, container_fps: float | None, seqinfo: Path | None
) -> FrameRate:
    """``--fps`` wins, then seqinfo's ``frameRate``, then the container's; ``UsageError`` when none says.

    A seqinfo rate that disagrees with the container is used (the container is sometimes wrong: PETS09's
    header says 10 fps for a 7 fps clip), with a warning."""
    if override is not None:
        if override <= 0:
            raise UsageError(f"--fps must be > 0, got {override}")
        return FrameRate(override, "--fps")
    if seqinfo_fps is not None:
        warning = None
        if container_fps and abs(seqinfo_fps - container_fps) > FPS_DISAGREEMENT * container_fps:
            warning = (
                f"{seqinfo}: frameRate {seqinfo_fps:g} disagrees with the video's {container_fps:g} fps; "
                f"using {seqinfo_fps:g} (pass --fps to choose)"
            )
        return FrameRate(seqinfo_fps, "seqinfo", warning)
    if container_fps:
        return FrameRate(container_fps, "container")
    raise UsageError("the source does not say its frame rate: pass --fps (or --seqinfo with frameRate)")


def camera_tracker_config(camera: CameraConfig = DEFAULT_CAMERA) -> TrackerConfig:
    """The tracker settings a camera with this config runs (its overrides on the tracker's defaults)."""
    return tracker_config_from(camera.tracker)


@dataclass(frozen=True, slots=True)
class PipelineSettings:
    """One pipeline run.

    Attributes:
        source: video file or MOT ``img1/`` folder.
        seqinfo: a ``seqinfo.ini`` whose ``frameRate`` overrides the video's (needed for an image folder
            unless ``fps`` is given); None: the video container's rate.
        out: MOTChallenge result file to write.
        model_path: detector model file.
        input_hw: model input height and width (default: a default camera's).
        score_threshold: detector score threshold (default: a default camera's).
        nms_iou: detector NMS IoU (default: a default camera's; ``None``: the model card's).
        threads: onnxruntime intra-op threads.
        allow_spinning: let onnxruntime's threads busy-wait between operators (off by default, as in the
            detector service: ``campus_detector.adapters.onnx_model.DEFAULT_ALLOW_SPINNING``).
        resize_wh: scale frames to this width and height before detection (``None``: as stored).
        max_frames: stop after this many frames (``None``: the whole source).
        tracker: tracker settings (default: a default camera's).
        warp: estimate camera motion and give it to the tracker (off: PETS09's camera is fixed).
        fps: the tracker's frame rate, over seqinfo and container (``--fps``).
        camera: the camera config (``--scene``): with a handoff line it runs the embedder exactly as the
            detector service does (``campus_detector.embedding``: same model, budget and crops), and the
            tracker gets the embeddings as the tracker service does (float16 over the wire).
        models_dir: where the embedding model is (None: the default models folder).
        model_cache_dir: where an int8 embedder is (``embedding_precision: int8``; None: the default model
            cache, ``$CAMPUS_MODEL_CACHE`` or ``~/.cache/campustrack/models``), as the detector service's
            ``CAMPUS_DETECTOR_MODEL_CACHE_DIR``.
        embed_thread: embed frame N on a thread of its own while frame N+1 is detected (same results,
            overlapped; off: embed in line, for comparison).
    """

    source: Path
    seqinfo: Path | None
    out: Path
    model_path: Path
    input_hw: tuple[int, int] = DEFAULT_CAMERA.detector.input_size_hw
    score_threshold: float = DEFAULT_CAMERA.detector.conf_thres
    nms_iou: float | None = DEFAULT_CAMERA.detector.iou_thres
    threads: int = 2
    allow_spinning: bool = DEFAULT_ALLOW_SPINNING
    resize_wh: tuple[int, int] | None = None
    max_frames: int | None = None
    tracker: TrackerConfig = dataclasses.field(default_factory=camera_tracker_config)
    warp: bool = False
    fps: float | None = None
    camera: CameraConfig = DEFAULT_CAMERA
    models_dir: Path | None = None
    embed_thread: bool = True
    model_cache_dir: Path | None = None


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
        decode_failed: frames of the source that failed to decode (skipped), or were never reached.
        frame_rate: the tracker's frame rate and where it came from.
        cpu_s: process CPU seconds (every thread) over the same span as ``wall_s``.
        embeddings: appearance embeddings computed (0 without a handoff line in the camera's config).
    """

    frames: int
    rows: int
    track_ids: int
    wall_s: float
    frame_intervals_s: npt.NDArray[np.float64]
    run_s: npt.NDArray[np.float64]
    peak_rss_mb: float
    decode_failed: int = 0
    frame_rate: FrameRate | None = None
    cpu_s: float = 0.0
    embeddings: int = 0

    @property
    def cpu_ms_per_frame(self) -> float:
        """Process CPU milliseconds per frame (less sensitive to other processes' load than wall time)."""
        return 1000.0 * self.cpu_s / self.frames if self.frames else 0.0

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


@dataclass(frozen=True, slots=True)
class SourcePlan:
    """What a run will read: the tracker's frame rate, the frames' size (pixels, as stored) and count."""

    frame_rate: FrameRate
    size_wh: tuple[int, int]
    frame_count: int


def plan_source(settings: PipelineSettings) -> SourcePlan:
    """Probe the source (``UsageError``: a missing file or no frame rate; ``VideoError``: unreadable)."""
    seqinfo_fps = None
    if settings.seqinfo is not None:
        try:
            seqinfo_fps = read_frame_rate(settings.seqinfo)
        except TrackerError as exc:
            raise UsageError(str(exc)) from exc
    if settings.source.is_dir():
        try:
            folder = ImageFolderSource(settings.source)
        except DetectorError as exc:
            raise UsageError(str(exc)) from exc
        first = cv2.imread(str(folder.files[0]), cv2.IMREAD_COLOR)
        if first is None:
            raise VideoError(f"cannot decode image {folder.files[0]}")
        rate = choose_frame_rate(settings.fps, seqinfo_fps, None, settings.seqinfo)
        return SourcePlan(rate, (int(first.shape[1]), int(first.shape[0])), folder.frame_count)
    info = probe_video(settings.source)
    rate = choose_frame_rate(settings.fps, seqinfo_fps, info.fps or None, settings.seqinfo)
    return SourcePlan(rate, info.size_wh, info.frame_count)


def run_pipeline(
    settings: PipelineSettings,
    detector: Detector | None = None,
    show_progress: bool = False,
    on_step: Callable[[int, TrackerStep, npt.NDArray[np.int64]], object] | None = None,
    plan: SourcePlan | None = None,
    on_frame: Callable[[int, npt.NDArray[np.uint8], TrackerStep], object] | None = None,
) -> PipelineResult:
    """Detect and track every frame of the source, write the MOTChallenge results.

    ``on_step(frame_1based, step, class_ids)`` sees every frame's tracker step and the class of each
    detection row given to the tracker (the scene recorder of ``--scene``); ``on_frame(frame_1based, image,
    step)`` then sees the frame as detected on (resized when ``resize_wh``; the step's boxes are in the
    original frame's pixels: the preview of ``--render``). ``show_progress``: a progress
    bar on stderr. Raises ``UsageError`` (bad arguments), ``VideoError`` (an unreadable source, or fewer
    than ``MIN_DECODED_FRACTION`` of its frames decoded: nothing is written then) or ``PipelineError``."""
    plan = plan or plan_source(settings)
    fps = plan.frame_rate.fps
    try:
        det = detector or make_detector(settings)
        source: TolerantVideoSource | ImageFolderSource
        if settings.source.is_dir():
            source = ImageFolderSource(settings.source, fps=fps, resize_wh=settings.resize_wh)
        else:
            source = TolerantVideoSource(
                settings.source, fps, resize_wh=settings.resize_wh, frame_count=plan.frame_count
            )
    except DetectorError as exc:
        raise PipelineError(str(exc)) from exc
    tracker = ByteTracker(settings.tracker, fps, ids=IdAllocator())
    try:
        embedder = open_embedder(
            settings.camera, settings.models_dir or default_models_dir(), cache_dir=settings.model_cache_dir
        )
    except DetectorError as exc:
        raise PipelineError(str(exc)) from exc
    budget = embed_budget_for(settings.camera)
    motion = CameraMotionEstimator() if settings.warp else None
    limit = settings.max_frames
    out_frames: list[npt.NDArray[np.int64]] = []
    out_ids: list[npt.NDArray[np.int64]] = []
    out_boxes: list[npt.NDArray[np.float64]] = []
    out_scores: list[npt.NDArray[np.float64]] = []
    intervals: list[float] = []
    run_times: list[float] = []
    count = read = embedded = 0
    total = plan.frame_count or None
    if total is not None and limit is not None:
        total = min(total, limit)
    pool = ThreadPoolExecutor(1, "embedder") if embedder is not None and settings.embed_thread else None
    pending: _Detected | None = None
    cpu_start = time.process_time()
    start = last = time.perf_counter()
    try:
        with source, progress_bar(settings.source.name, total, enabled=show_progress) as advance:

            def finish(done: _Detected) -> None:
                """Track one detected frame (its embeddings awaited), record it and call the callbacks."""
                nonlocal count, last, embedded
                rows = done.embeddings.result() if isinstance(done.embeddings, Future) else done.embeddings
                embedded += len(rows)
                emb = tracker_embeddings(rows, len(done.dets)) if tracker.config.uses_embeddings else None
                step = tracker.update(
                    done.boxes, done.dets.scores, warp=done.warp, embeddings=emb, frame_wh=done.frame_wh
                )
                if on_step is not None:
                    on_step(done.index + 1, step, done.dets.class_ids)
                if on_frame is not None:
                    on_frame(done.index + 1, done.image, step)
                count += 1
                if len(step):
                    out_frames.append(np.full(len(step), done.index + 1, dtype=np.int64))
                    out_ids.append(step.track_ids)
                    out_boxes.append(step.boxes_xyxy)
                    out_scores.append(step.scores)
                now = time.perf_counter()
                intervals.append(now - last)
                last = now
                advance(1)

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
                rows: RowEmbeddings | Future[RowEmbeddings]
                t_s = media_time_s(frame.index, fps)  # the detector service's time: index / source fps
                if pool is not None:  # one worker: frames are embedded in order, the budget stays sequential
                    rows = pool.submit(embed_persons, embedder, budget, t_s, image, dets)
                else:
                    rows = embed_persons(embedder, budget, t_s, image, dets)
                if pending is not None:
                    finish(pending)
                pending = _Detected(frame.index, image, dets, boxes, warp, (ow, oh), rows)
                read += 1
                if limit is not None and read >= limit:
                    break
            if pending is not None:
                finish(pending)
                pending = None
    except DetectorError as exc:
        raise PipelineError(str(exc)) from exc
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    cpu_s = time.process_time() - cpu_start
    failed = 0
    if isinstance(source, TolerantVideoSource):
        expected = plan.frame_count if limit is None else min(plan.frame_count, limit)
        failed = source.failed if limit is not None else max(source.failed, expected - count)
        if decoded_fraction(count, failed, expected) < MIN_DECODED_FRACTION:
            raise VideoError(
                f"{settings.source}: only {count} of {max(expected, count + failed)} frames decoded "
                f"({failed} failed); the file is damaged"
            )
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
        failed,
        plan.frame_rate,
        cpu_s,
        embedded,
    )


@dataclass(frozen=True, slots=True, eq=False)
class _Detected:
    """A frame detected and waiting for its embeddings (a future while the embedder thread works on it)."""

    index: int
    image: npt.NDArray[np.uint8]
    dets: Detections
    boxes: npt.NDArray[np.float32]
    warp: npt.NDArray[np.float64] | None
    frame_wh: tuple[int, int]
    embeddings: RowEmbeddings | Future[RowEmbeddings]


def tracker_embeddings(rows: RowEmbeddings, n: int) -> npt.NDArray[np.float32] | None:
    """``(n, D)`` embeddings of a frame's ``n`` person rows as the tracker service gets them: through the
    wire's float16 (``campus_shared.codec``), zero rows where none was computed; None when none was."""
    if not rows:
        return None
    dim = int(next(iter(rows.values())).shape[0])
    out = np.zeros((n, dim), dtype=np.float32)
    for row, vector in rows.items():
        out[row] = decode_embeddings(encode_embeddings(vector), dim, 1)[0]
    return out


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
        "time, FPS, the steady per-frame time and the peak RSS. Frames that fail to decode are skipped and "
        "counted. Exit codes: 0 done, 1 runtime failure (e.g. fewer than half the frames decode), 2 usage.",
    )
    add_version(p)
    p.add_argument("--source", required=True, type=Path, help="video file, or a MOT img1/ folder")
    p.add_argument(
        "--fps",
        type=float,
        default=None,
        help="the tracker's frame rate (default: seqinfo, else the video's)",
    )
    p.add_argument(
        "--seqinfo",
        type=Path,
        default=None,
        help="optional seqinfo.ini: only its frameRate is used (a warning if it disagrees with the video)",
    )
    p.add_argument("--out", required=True, type=Path, help="result file to write (overwritten)")
    p.add_argument("--resize", type=parse_wh, default=None, help="scale frames to WxH before detection")
    p.add_argument("--max-frames", type=int, default=None, help="stop after N frames")
    p.add_argument("--model", default=None, help="model file name in the models folder, or a path")
    p.add_argument("--models-dir", type=Path, default=None, help="models folder (default ../shared/models)")
    p.add_argument(
        "--model-cache",
        type=Path,
        default=None,
        help="folder of the int8 embedder (a --scene with embedding_precision int8; default "
        "$CAMPUS_MODEL_CACHE or ~/.cache/campustrack/models)",
    )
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
        "--spinning",
        action="store_true",
        help="onnxruntime threads busy-wait between operators instead of sleeping (off by default, as in "
        "the detector service: sleeping leaves the shared cores to the reader, embedder and tracker)",
    )
    p.add_argument(
        "--tracker-config",
        type=Path,
        default=None,
        help="JSON object of TrackerConfig fields applied on top of the camera config's tracker settings",
    )
    p.add_argument("--warp", action="store_true", help="estimate camera motion and pass it to the tracker")
    p.add_argument(
        "--embed-in-line",
        action="store_true",
        help="with a handoff line in --scene: embed in the main loop instead of on a thread of its own "
        "(same results, slower; for comparison)",
    )
    p.add_argument(
        "--measure-floor",
        type=int,
        default=0,
        metavar="N",
        help="after the run, time N bare session.run calls at the same input and print the ratio",
    )
    add_scene_args(p)
    p.add_argument(
        "--render",
        type=Path,
        default=None,
        metavar="OUT.mp4",
        help="write an annotated preview: track boxes and ids, and with --scene its zones (people inside), "
        "lines (crossings per direction) and totals",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON line instead")
    return p


@dataclass
class _Preview:
    """``--render``: each frame annotated with its tracks and, with a scene, the scene's state now."""

    writer: PreviewWriter
    scene: SceneRecorder | None
    original_wh: tuple[int, int]

    def on_frame(self, frame: int, image: npt.NDArray[np.uint8], step: TrackerStep) -> None:
        boxes = np.asarray(step.boxes_xyxy, dtype=np.float64)
        ih, iw = image.shape[:2]
        ow, oh = self.original_wh
        if (iw, ih) != (ow, oh):  # the step's boxes are in the original frame's pixels
            boxes = boxes * np.array([iw / ow, ih / oh, iw / ow, ih / oh])
        people: dict[str, int] = {}
        crowded: frozenset[str] = frozenset()
        lines: dict[str, dict[str, int]] = {}
        if self.scene is not None:
            occupancy = self.scene.engine.occupancy()
            people = {z.zone: z.people for z in occupancy}
            crowded = frozenset(z.zone for z in occupancy if z.crowded)
            lines = self.scene.engine.line_counts()
        overlay = Overlay(frame, boxes, np.asarray(step.track_ids, dtype=np.int64), people, crowded, lines)
        self.writer.write(image, overlay)


def _preview(path: Path, plan: SourcePlan, scene: SceneRecorder | None) -> _Preview:
    config = None if scene is None else scene.engine.config
    return _Preview(PreviewWriter(path, plan.frame_rate.fps, config), scene, plan.size_wh)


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
    # FFmpeg's line per damaged packet would bury the count this tool reports; set the variable to see them
    os.environ.setdefault(FFMPEG_LOG_ENV, FFMPEG_LOG_QUIET)
    try:
        camera = camera_for(args.scene)
        tracker_cfg = tracker_config_with(args.tracker_config, camera)
    except TrackerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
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
        allow_spinning=args.spinning,
        resize_wh=args.resize,
        max_frames=args.max_frames,
        tracker=tracker_cfg,
        warp=args.warp,
        fps=args.fps,
        camera=camera,
        models_dir=args.models_dir,
        model_cache_dir=args.model_cache,
        embed_thread=not args.embed_in_line,
    )
    try:
        plan = plan_source(settings)
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except VideoError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_RUNTIME
    if plan.frame_rate.warning is not None:
        print(f"warning: {plan.frame_rate.warning}", file=sys.stderr, flush=True)
    try:
        scene = None
        if args.scene is not None or args.events_out is not None or args.map_out is not None:
            from campus_tools.scene import open_scene_recorder

            scene = open_scene_recorder(args, plan.size_wh, plan.frame_rate.fps)
        detector = make_detector(settings)
        preview = None if args.render is None else _preview(args.render, plan, scene)
        try:
            result = run_pipeline(
                settings,
                detector,
                not args.quiet,
                None if scene is None else scene.feed_tracker_step,
                plan,
                None if preview is None else preview.on_frame,
            )
        finally:
            if preview is not None:
                preview.writer.close()
        if scene is not None:
            print(f"scene: {scene.close()}", file=sys.stderr, flush=True)
        if preview is not None:
            print(f"preview: {preview.writer.frames} frames -> {args.render}", file=sys.stderr, flush=True)
        floor_ms = measure_session_floor(detector, args.measure_floor) if args.measure_floor > 0 else None
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (DetectorError, TrackerError, VideoError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_RUNTIME
    if result.decode_failed:
        print(
            f"warning: {result.decode_failed} frames of {settings.source} failed to decode and were skipped",
            file=sys.stderr,
        )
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
            "cpu_ms_per_frame": round(result.cpu_ms_per_frame, 3),
            "embeddings": result.embeddings,
            "decode_failed": result.decode_failed,
            "frame_rate_hz": plan.frame_rate.fps,
            "frame_rate_from": plan.frame_rate.origin,
        }
        print(json.dumps(summary))
        return EXIT_OK
    print(
        f"frames {result.frames}, wall {result.wall_s:.2f} s, {result.fps:.1f} FPS, "
        f"steady {result.steady_frame_ms:.2f} ms/frame (in-loop session.run {result.steady_run_ms:.2f} ms), "
        f"{result.rows} rows, {result.track_ids} ids, CPU {result.cpu_ms_per_frame:.2f} ms/frame, "
        f"{result.embeddings} embeddings, peak RSS {result.peak_rss_mb:.0f} MiB -> {settings.out}"
    )
    if floor_ms is not None:
        print(
            f"session.run floor {floor_ms:.2f} ms (median of {args.measure_floor}); "
            f"steady/floor {result.steady_frame_ms / floor_ms:.2f}"
        )
    return EXIT_OK


if __name__ == "__main__":
    raise SystemExit(main())
