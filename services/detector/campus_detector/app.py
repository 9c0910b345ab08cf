"""The detector service: capture -> detect -> (warp) -> publish ``detections``; snapshots on request.

Frames never leave this process except as a privacy-blurred snapshot, and only where the camera's config
allows it. Capture, inference and motion estimation run in one worker thread (off the event loop); the
event loop publishes results through a bounded drop-oldest hand-over, so a slow broker never stalls capture.
The camera's retained config is applied live: a new model, input size or source is reopened in place.
"""

from __future__ import annotations

import asyncio
import base64
import dataclasses
import datetime as dt
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
from campus_shared.codec import encode_embeddings
from campus_shared.config import PERSON_CLASS, CameraConfig
from campus_shared.errors import CampusError, ConfigError
from campus_shared.live_config import ConfigFollower, subscribe_config
from campus_shared.metrics import MetricSpecs, counter, gauge
from campus_shared.redaction import mask_urls_in
from campus_shared.runtime import RateMeter, ServiceContext, StatusFields, next_or_stop, utc_now
from campus_shared.schemas.v1 import (
    MAX_OBJECTS_PER_FRAME,
    CommandMessage,
    Detection,
    DetectionsMessage,
    SnapshotMessage,
    new_message_id,
)

from campus_detector.adapters.detector import Detector
from campus_detector.adapters.embedder import Embedder
from campus_detector.adapters.source_guard import SourceSpec, resolve_source
from campus_detector.adapters.sources import Frame, FrameSource, open_source
from campus_detector.core.config import DetectorConfig, model_kind_for
from campus_detector.core.detections import Detections
from campus_detector.core.embed_budget import EmbedBudget
from campus_detector.core.privacy import blur_people
from campus_detector.core.warp import CameraMotionEstimator, warp_to_original
from campus_detector.embedding import (
    embed_budget_for,
    embed_persons,
    embedder_key,
    media_time_s,
    open_embedder,
)
from campus_detector.embedding import embedder_wanted as embedder_wanted  # re-exported: it lived here
from campus_detector.settings import DetectorServiceSettings

log = logging.getLogger(__name__)

#: Results waiting to be published; the oldest is dropped (and counted) when the broker is slower.
RESULT_QUEUE_FRAMES = 8
#: The blank frame a new config's model is tried on (height, width, channels).
TRIAL_FRAME_HWC = (240, 320, 3)
#: JPEG quality of snapshots.
SNAPSHOT_JPEG_QUALITY = 80


def detector_config_for(config: CameraConfig) -> DetectorConfig:
    """The detector core's settings for a camera config."""
    d = config.detector
    kind = model_kind_for(d.model)
    return DetectorConfig(
        model_kind=kind,
        input_hw=d.effective_input_hw,
        score_threshold=d.conf_thres,
        nms_iou=d.iou_thres,
        class_ids=d.classes,
        remove_areas_norm=tuple(tuple(p for p in area.polygon) for area in config.remove_areas),
    )


def load_initial_config(settings: DetectorServiceSettings) -> CameraConfig:
    """``config_file`` if given, else the defaults (revision 0)."""
    if settings.config_file is not None:
        try:
            config = CameraConfig.model_validate_json(settings.config_file.read_bytes())
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{settings.config_file}: {exc}") from exc
        if config.camera_id != settings.camera_id:
            raise ConfigError(
                f"{settings.config_file} is for camera {config.camera_id!r}, not {settings.camera_id!r}"
            )
        return config
    return CameraConfig(camera_id=settings.camera_id, name=settings.camera_id)


def native_size_hw(
    original_hw: tuple[int, int], resized_hw: tuple[int, int], processed_hw: tuple[int, int]
) -> tuple[int, int]:
    """The camera's own frame size for a processed image: the source's size before ``resize_wh``, and of a
    ``crop_cols`` strip its share of it. The wire carries this size (boxes are normalised, so they need no
    change), so the tracker works in the camera's geometry whatever size the detector ran at: a resized
    frame's boxes keep their true aspect ratio, as in the offline pipeline."""
    if resized_hw == original_hw:
        return processed_hw
    (oh, ow), (rh, rw), (ph, pw) = original_hw, resized_hw, processed_hw
    return (max(1, round(ph * oh / rh)), max(1, round(pw * ow / rw)))


@dataclass(frozen=True, slots=True, eq=False)
class FrameResult:
    """One processed frame: ``detections`` in the pixels of the image detected on (``frame_size_px``),
    ``warp`` in the camera's own pixels (``camera_size_px``: the size before the detector's resize; the wire
    carries it as the frame size)."""

    frame_index: int
    captured_at: dt.datetime
    frame_size_px: tuple[int, int]
    detections: Detections
    warp: npt.NDArray[np.float64] | None
    inference_ms: float
    #: Detection row -> unit-length appearance embedding (D,), for the rows the budget chose.
    embeddings: dict[int, npt.NDArray[np.float32]] = dataclasses.field(default_factory=dict)
    embed_ms: float = 0.0
    #: The run of the source this frame came from (``frame_index`` counts from 0 within it).
    run_id: str | None = None
    #: Width and height of the camera's own frame (None: ``frame_size_px``, the frame was not resized).
    camera_size_px: tuple[int, int] | None = None


class DetectionWorker:
    """Owns the source, the model and the motion estimator; runs in one thread (``run``)."""

    def __init__(self, settings: DetectorServiceSettings, config: CameraConfig) -> None:
        self.settings = settings
        self._lock = threading.Lock()
        self._pending: CameraConfig | None = None
        self.config = config
        self.spec = resolve_source(config, settings)
        self.detector = self._open_detector(config)
        self.embedder = self._open_embedder(config)
        self.budget = self._budget(config)
        self.error: str | None = None
        self.dropped_capture = 0
        self.fps = 0.0
        self._latest: tuple[npt.NDArray[np.uint8], Detections] | None = None
        self.frames_done = 0
        #: A new id each time the source is opened: its frames are numbered from 0 again, and the tracker
        #: starts a new frame order for the new run instead of taking its frames for stale ones.
        self.run_id = ""
        #: Told (from the worker thread) when a pending config could not be applied: previous, new, reason.
        self.on_apply_failed: Callable[[CameraConfig, CameraConfig, str], None] | None = None
        #: Frames with more detections than a message holds (``MAX_OBJECTS_PER_FRAME``), cut to the strongest.
        self.truncated_frames = 0

    def model_path(self, config: CameraConfig) -> Path:
        return self.settings.models_dir / config.detector.model

    def _open_detector(self, config: CameraConfig) -> Detector:
        return Detector(
            self.model_path(config),
            detector_config_for(config),
            intra_op_threads=self.settings.intra_op_threads,
            inter_op_threads=self.settings.inter_op_threads,
            allow_spinning=self.settings.allow_spinning,
        )

    def _tried_detector(self, config: CameraConfig) -> Detector:
        """A detector for a new config, run once on a small blank frame (letterboxed to the config's
        network input), so a config the model cannot run fails now, while the previous one still runs,
        not on the next frame."""
        detector = self._open_detector(config)
        detector.detect(np.zeros(TRIAL_FRAME_HWC, dtype=np.uint8))
        return detector

    def _open_embedder(self, config: CameraConfig) -> Embedder | None:
        return open_embedder(
            config, self.settings.models_dir, intra_op_threads=1, cache_dir=self.settings.model_cache_dir
        )

    @staticmethod
    def _budget(config: CameraConfig) -> EmbedBudget:
        return embed_budget_for(config)

    def _open_source(self, spec: SourceSpec) -> FrameSource:
        return open_source(
            spec.target,
            realtime=self.settings.realtime,
            fps=self.settings.source_fps,
            resize_wh=self.settings.resize_wh,
        )

    def request_config(self, config: CameraConfig) -> None:
        """Thread-safe: the worker applies ``config`` before its next frame."""
        with self._lock:
            self._pending = config

    def latest(self) -> tuple[npt.NDArray[np.uint8], Detections] | None:
        with self._lock:
            return self._latest

    def _apply_pending(self) -> FrameSource | None:
        """Apply a pending config; returns the new config's source, opened, when the source changed.

        All or nothing: the new source is checked and opened, and a new model loaded and tried, before the
        config is swapped in; any exception keeps the previous config, model and source running and is
        reported in the service's status (``error``).
        """
        with self._lock:
            new, self._pending = self._pending, None
        if new is None:
            return None
        old = self.config
        source: FrameSource | None = None
        try:
            spec = resolve_source(new, self.settings)
            detector, embedder = self.detector, self.embedder
            if (new.detector, new.remove_areas) != (old.detector, old.remove_areas):
                detector = self._tried_detector(new)
            if embedder_key(new) != embedder_key(old):
                embedder = self._open_embedder(new)
                if embedder is not None:  # tried on one crop of the blank frame, like the model
                    embedder.embed(np.zeros(TRIAL_FRAME_HWC, dtype=np.uint8), [[0.0, 0.0, 64.0, 128.0]])
            budget = self._budget(new)
            if spec != self.spec:
                source = self._open_source(spec)
        except Exception as exc:  # any failure keeps the last good config: never a crash
            reason = f"{type(exc).__name__}: {exc}"
            self.error = f"revision {new.revision} not applied: {reason}; keeping revision {old.revision}"
            log.error("%s", self.error)  # noqa: TRY400 - the reason is in the message
            if self.on_apply_failed is not None:
                self.on_apply_failed(old, new, reason)
            return None
        self.error = None
        self.config, self.spec = new, spec
        self.detector, self.embedder, self.budget = detector, embedder, budget
        return source

    def run(self, emit: Callable[[FrameResult], None], stop: threading.Event) -> None:
        """Capture and detect until ``stop`` is set, a file source ends or ``max_frames`` are done.

        With ``loop``, a file source that ends (or has played ``max_frames``) is opened again: a new run."""
        limit = self.settings.max_frames
        source = self._open_source(self.spec)
        try:
            while not stop.is_set():
                run_start = self.frames_done
                self.fps = source.fps
                self.run_id = new_message_id()[:16]
                motion = CameraMotionEstimator()
                log.info("reading %s at %.1f fps (run %s)", self.spec.shown, source.fps, self.run_id)
                reopened: FrameSource | None = None
                for frame in source:
                    if stop.is_set():
                        return
                    reopened = self._apply_pending()
                    if reopened is not None:
                        break
                    emit(self._process(frame, motion))
                    self.dropped_capture = source.dropped
                    self.frames_done += 1
                    if limit is not None and self.frames_done - run_start >= limit:
                        if not self.settings.loop:
                            log.info("stopping after %d frames (max_frames)", limit)
                            return
                        break
                if reopened is None:  # the source ended (or played max_frames)
                    if not (self.settings.loop and self.frames_done > run_start):
                        log.info("source %s ended", self.spec.shown)
                        return
                    log.info(
                        "source %s ended after %d frames; playing it again",
                        self.spec.shown,
                        self.frames_done - run_start,
                    )
                    reopened = self._open_source(self.spec)
                source.close()
                source = reopened
        finally:
            source.close()

    def _process(self, frame: Frame, motion: CameraMotionEstimator) -> FrameResult:
        image = frame.image
        resized_hw = (int(image.shape[0]), int(image.shape[1]))
        if self.settings.crop_cols is not None:
            start, end = self.settings.crop_cols
            image = np.ascontiguousarray(image[:, start:end])
        frame = dataclasses.replace(frame, image=image)
        t0 = time.perf_counter()
        dets = self.detector.detect(frame.image)
        inference_ms = (time.perf_counter() - t0) * 1000.0
        if len(dets) > MAX_OBJECTS_PER_FRAME:  # a very low threshold: the message holds the strongest only
            dets = dets.strongest(MAX_OBJECTS_PER_FRAME)
            self.truncated_frames += 1
        warp = motion.update(frame.image).matrix if self.config.detector.cmc_method != "none" else None
        with self._lock:
            self._latest = (frame.image, dets) if self.config.snapshot_allowed else None
        h, w = frame.image.shape[:2]
        embeddings, embed_ms = self._embed(frame, dets)
        native_hw = native_size_hw(frame.original_hw, resized_hw, (h, w))
        if warp is not None and native_hw != (h, w):
            warp = warp_to_original(warp, (h, w), native_hw)
        return FrameResult(
            frame.index,
            frame.captured_at,
            (w, h),
            dets,
            warp,
            inference_ms,
            embeddings,
            embed_ms,
            self.run_id,
            (native_hw[1], native_hw[0]),
        )

    def _embed(self, frame: Frame, dets: Detections) -> tuple[dict[int, npt.NDArray[np.float32]], float]:
        """Embeddings of the person boxes the budget picks this frame (row -> vector) and their cost (ms);
        ``campus_detector.embedding.embed_persons``, the function the offline pipeline calls too, at the
        frame's media time (``index / source fps``)."""
        t0 = time.perf_counter()
        t_s = media_time_s(frame.index, self.fps)
        embeddings = embed_persons(self.embedder, self.budget, t_s, frame.image, dets)
        return embeddings, (time.perf_counter() - t0) * 1000.0 if embeddings else 0.0


def detections_message(
    result: FrameResult,
    envelope: dict[str, object],
    fps: float,
    revision: int,
    embedder: tuple[str, int] | None = None,
) -> DetectionsMessage:
    """The wire message for a processed frame (boxes normalised to the frame; embeddings as float16).

    ``embedder``: model file name and dimension of the embeddings in ``result`` (None: none sent)."""
    w, h = result.frame_size_px
    scale = np.array([w, h, w, h], dtype=np.float64)
    boxes = np.clip(result.detections.boxes_xyxy.astype(np.float64) / scale, 0.0, 1.0)
    emb = result.embeddings if embedder is not None else {}
    dets = tuple(
        Detection(
            box_xyxy_norm=(b[0], b[1], b[2], b[3]),
            score=min(1.0, max(0.0, s)),
            class_id=c,
            embedding_f16_b64=encode_embeddings(emb[i]) if i in emb else None,
        )
        for i, (b, s, c) in enumerate(
            zip(
                boxes.tolist(),
                result.detections.scores.tolist(),
                result.detections.class_ids.tolist(),
                strict=True,
            )
        )
    )
    warp = None
    if result.warp is not None:
        r = result.warp.tolist()
        warp = ((r[0][0], r[0][1], r[0][2]), (r[1][0], r[1][1], r[1][2]))
    return DetectionsMessage(
        **envelope,
        frame_index=result.frame_index,
        run_id=result.run_id,
        frame_size_px=result.camera_size_px or result.frame_size_px,
        detections=dets,
        embedding_model=embedder[0] if emb and embedder else None,
        embedding_dim=embedder[1] if emb and embedder else None,
        warp_prev_to_curr_px=warp,
        source_fps=fps if fps > 0 else None,
        inference_ms=round(result.inference_ms, 3),
        config_revision=revision,
    )


#: The status stats as Prometheus metrics (``campus_shared.metrics``; one camera per detector).
METRICS = MetricSpecs(
    service={
        "fps": gauge("frames detected and published per second (10 s window)"),
        "inference_ms": gauge("milliseconds of the last detector inference"),
        "embed_ms": gauge("milliseconds of the last appearance-embedding batch"),
        "embedder_int8": gauge(
            "1 when the camera's embedder runs the int8 OSNet, 0 when it runs fp32 (or none runs)"
        ),
        "frames_published": counter("detection frames published"),
        "dropped_frames": counter("frames dropped (capture overrun, publish queue full)"),
        "truncated_frames": counter(
            "frames with more detections than a message holds (cut to the strongest)"
        ),
        "unsendable_frames": counter("frames the wire schema refused (skipped)"),
    }
)


class DetectorService:
    """Implements ``campus_shared.runtime.Service``."""

    name = "detector"
    metric_specs = METRICS

    def __init__(self, settings: DetectorServiceSettings) -> None:
        self.settings = settings
        initial = load_initial_config(settings)
        self.follower = ConfigFollower(settings.camera_id, initial)
        self.worker = DetectionWorker(settings, initial)
        self._results: deque[FrameResult] = deque()
        self._ready = asyncio.Event()
        self._meter = RateMeter()
        self._dropped_publish = 0
        self._last_inference_ms = 0.0
        self._embed_ms = 0.0
        self._published = 0
        self._unsendable = 0

    def _embedder_int8(self) -> bool:
        embedder = self.worker.embedder
        return embedder is not None and embedder.info.precision == "int8"

    def status_fields(self) -> StatusFields:
        errors = {}
        error = self.follower.error or self.worker.error
        if error:
            errors[self.settings.camera_id] = mask_urls_in(error)
        return StatusFields(
            cameras=(self.settings.camera_id,),
            config_revisions={self.settings.camera_id: self.worker.config.revision},
            config_errors=errors,
            stats={
                "fps": round(self._meter.rate(time.monotonic()), 2),
                "inference_ms": round(self._last_inference_ms, 2),
                "embed_ms": round(self._embed_ms, 2),
                "embedder_int8": float(self._embedder_int8()),
                "frames_published": float(self._published),
                "dropped_frames": float(self.worker.dropped_capture + self._dropped_publish),
                "truncated_frames": float(self.worker.truncated_frames),
                "unsendable_frames": float(self._unsendable),
            },
        )

    async def on_command(self, ctx: ServiceContext, command: CommandMessage) -> None:
        if command.command != "snapshot":
            return
        cam = self.settings.camera_id
        if command.camera_id not in (None, cam):
            return
        if not self.worker.config.snapshot_allowed:
            log.warning("snapshot %s refused: camera %s does not allow snapshots", command.request_id, cam)
            return
        latest = self.worker.latest()
        if latest is None:
            log.warning("snapshot %s: no frame yet", command.request_id)
            return
        image, dets = latest
        people = dets.of_class(PERSON_CLASS)
        blurred = await asyncio.to_thread(blur_people, image, people.boxes_xyxy)
        ok, jpeg = cv2.imencode(".jpg", blurred, [cv2.IMWRITE_JPEG_QUALITY, SNAPSHOT_JPEG_QUALITY])
        if not ok:
            log.error("snapshot %s: JPEG encoding failed", command.request_id)
            return
        topic = ctx.topics.snapshot(cam)
        msg = SnapshotMessage(
            **ctx.envelope(topic.name, cam, utc_now()),
            request_id=command.request_id,
            width_px=int(image.shape[1]),
            height_px=int(image.shape[0]),
            people_blurred=len(people),
            jpeg_b64=base64.b64encode(jpeg.tobytes()).decode("ascii"),
        )
        await ctx.bus.publish(topic, msg)

    def _emit(self, loop: asyncio.AbstractEventLoop) -> Callable[[FrameResult], None]:
        def hand_over(result: FrameResult) -> None:
            def put() -> None:
                if len(self._results) >= RESULT_QUEUE_FRAMES:
                    self._results.popleft()
                    self._dropped_publish += 1
                self._results.append(result)
                self._ready.set()

            loop.call_soon_threadsafe(put)

        return hand_over

    async def run(self, ctx: ServiceContext) -> None:
        loop = asyncio.get_running_loop()
        stop = threading.Event()

        def apply_failed(previous: CameraConfig, config: CameraConfig, reason: str) -> None:
            # the follower takes the previous config back, so the same revision sent again is tried again
            loop.call_soon_threadsafe(self.follower.apply_failed, previous, config, reason)

        self.worker.on_apply_failed = apply_failed
        worker_done = asyncio.Event()

        async def capture() -> None:
            try:
                await asyncio.to_thread(self.worker.run, self._emit(loop), stop)
            finally:
                worker_done.set()
                self._ready.set()

        async with asyncio.TaskGroup() as tg:
            tg.create_task(self._follow_config(ctx))
            if ctx.instance != self.settings.camera_id:
                tg.create_task(self._camera_commands(ctx))
            capture_task = tg.create_task(capture())
            await self._publish_loop(ctx, worker_done)
            stop.set()
            await capture_task
            if self.settings.stop_at_end:
                ctx.stopping.set()

    async def _camera_commands(self, ctx: ServiceContext) -> None:
        """Snapshot requests go to ``commands/detector/{camera}`` (the config API asks the one camera, on
        the topic only that camera's box may read). The runtime follows this instance's own command topic;
        when the instance is not named after its camera (demos, tests), follow the camera's as well."""
        sub = ctx.bus.subscribe(ctx.topics.commands(self.name, self.settings.camera_id))
        while (delivery := await next_or_stop(sub, ctx.stopping)) is not None:
            try:
                await self.on_command(ctx, delivery.message)
            except CampusError as exc:
                log.warning("command %s failed: %s", delivery.message.command, exc)

    async def _publish_loop(self, ctx: ServiceContext, worker_done: asyncio.Event) -> None:
        cam = self.settings.camera_id
        topic = ctx.topics.detections(cam)
        while not ctx.stopping.is_set():
            if not self._results:
                if worker_done.is_set():
                    return
                self._ready.clear()
                await next_or_stop(_EventGet(self._ready), ctx.stopping)
                continue
            result = self._results.popleft()
            embedder = self.worker.embedder
            try:
                msg = detections_message(
                    result,
                    ctx.envelope(topic.name, cam, result.captured_at),
                    self.worker.fps,
                    self.worker.config.revision,
                    None if embedder is None else (embedder.info.model, embedder.info.dim),
                )
            except (
                ValueError
            ) as exc:  # a frame the wire schema refuses: counted, logged now and then, skipped
                self._unsendable += 1
                if self._unsendable == 1 or self._unsendable % 100 == 0:
                    log.warning(
                        "frame %d not sent (%d so far): %s", result.frame_index, self._unsendable, exc
                    )
                continue
            self._embed_ms = result.embed_ms
            await ctx.bus.publish(topic, msg)
            self._published += 1
            self._last_inference_ms = result.inference_ms
            self._meter.tick(time.monotonic())

    async def _follow_config(self, ctx: ServiceContext) -> None:
        cam = self.settings.camera_id

        sub = subscribe_config(ctx.bus, ctx.topics.config(cam), self.follower, log)
        while (delivery := await next_or_stop(sub, ctx.stopping)) is not None:
            decision = self.follower.offer(delivery.message)
            if decision.action == "apply" and decision.config is not None:
                self.worker.request_config(decision.config)
                log.info("%s: config revision %d requested", cam, decision.config.revision)


class _EventGet:
    """Adapts an ``asyncio.Event`` to ``next_or_stop``'s ``get()``."""

    def __init__(self, event: asyncio.Event) -> None:
        self._event = event

    async def get(self) -> bool:
        return await self._event.wait()
