"""Frame sources: video files, live streams (RTSP/HTTP URL or camera index) and MOT image folders.

Every source reads frames in its own thread, so decoding overlaps inference:

- file sources (video file, ``img1/`` folder) hand over every frame through a small bounded queue (the
  reader waits when it is full: nothing is ever dropped); optionally paced to the file's frame rate;
- live sources keep only the newest frame; frames the consumer was too slow for are counted as drops.

Iterating a source yields ``Frame`` values; the end of a file ends the iteration. ``close()`` (or the
context manager) stops the thread.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import logging
import queue
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Protocol, Self

import cv2
import numpy as np
import numpy.typing as npt
from campus_shared.redaction import mask_url, mask_urls_in

from campus_detector.core.errors import DetectorError

log = logging.getLogger(__name__)

#: Frames decoded ahead of the consumer for file sources.
FILE_QUEUE_FRAMES = 4
#: Frame rate assumed when a file does not say (frames per second).
FALLBACK_FPS = 25.0
#: Seconds a live source waits before reopening a stream that stopped delivering.
LIVE_REOPEN_DELAY_S = 1.0
#: Reopens of a live source that are logged (then every 100th): a long outage does not flood the log.
LIVE_REOPENS_LOGGED = 3
#: Milliseconds OpenCV may take to open a live stream, and to wait for one frame of an open stream, before
#: giving up (a stream that stalls with its connection open is then reopened instead of blocking for
#: FFmpeg's default 30 s).
LIVE_OPEN_TIMEOUT_MS = 5000
LIVE_READ_TIMEOUT_MS = 5000
#: Seconds ``__next__`` of a live source waits for a new frame before checking whether it was closed.
LIVE_POLL_S = 0.5
#: Image file suffixes read from a MOT ``img1/`` folder.
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")


@dataclass(frozen=True, slots=True, eq=False)
class Frame:
    """One captured frame.

    Attributes:
        index: 0-based position in the source (for live sources it counts captured frames, drops included).
        image: ``H x W x 3`` uint8 BGR pixels.
        captured_at: aware UTC wall time when the frame was read.
        captured_mono_s: ``time.monotonic()`` seconds at the same moment (for latency maths).
        original_hw: height and width of the frame as the source stored it, before any ``resize_wh``
            (boxes found on ``image`` scale back to it by ``original_hw / image.shape[:2]``).
    """

    index: int
    image: npt.NDArray[np.uint8]
    captured_at: dt.datetime
    captured_mono_s: float
    original_hw: tuple[int, int]


class FrameSource(Protocol):
    """What the detector consumes: an iterator of frames with a drop counter."""

    @property
    def fps(self) -> float:
        """Nominal frames per second of the source."""
        ...

    @property
    def dropped(self) -> int:
        """Frames captured but never handed to the consumer."""
        ...

    def __iter__(self) -> Iterator[Frame]: ...

    def close(self) -> None: ...


def _stamp(index: int, image: npt.NDArray[np.uint8], original_hw: tuple[int, int] | None = None) -> Frame:
    hw = original_hw or (int(image.shape[0]), int(image.shape[1]))
    return Frame(index, image, dt.datetime.now(dt.UTC), time.monotonic(), hw)


_END = object()


class QueuedFileSource:
    """Base of the file sources (the offline tools' too): a reader thread fills a bounded queue; nothing is
    dropped. A subclass gives ``_read_frames`` (or, to number frames itself, ``_stamped``)."""

    def __init__(self, fps: float, realtime: bool, queue_frames: int = FILE_QUEUE_FRAMES) -> None:
        self._fps = fps if fps > 0 else FALLBACK_FPS
        self._realtime = realtime
        self._queue: queue.Queue[object] = queue.Queue(maxsize=queue_frames)
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None

    @property
    def fps(self) -> float:
        return self._fps

    @property
    def dropped(self) -> int:
        return 0

    def _read_frames(self) -> Iterator[tuple[npt.NDArray[np.uint8], tuple[int, int]]]:
        """Yield each frame (resized if asked) with its stored height and width."""
        raise NotImplementedError

    def _release(self) -> None:
        """Free the decoder (called in the reader thread when it ends)."""

    def _stamped(self) -> Iterator[Frame]:
        """Each frame read, stamped with its index (a subclass that skips frames keeps their positions)."""
        for index, (image, original_hw) in enumerate(self._read_frames()):
            yield _stamp(index, image, original_hw)

    def _read_failed(self, exc: BaseException) -> Exception:
        """The error the consumer gets when the reader thread failed with ``exc``."""
        return DetectorError(f"reading the source failed: {mask_urls_in(str(exc))}")

    def _put(self, item: object) -> bool:
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=LIVE_POLL_S)
            except queue.Full:
                continue
            return True
        return False

    def _run(self) -> None:
        try:
            for frame in self._stamped():
                if not self._put(frame):
                    return
        except BaseException as exc:  # handed to the consumer, re-raised there
            self._error = exc
        finally:
            self._release()
            self._put(_END)

    def __iter__(self) -> Iterator[Frame]:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=type(self).__name__, daemon=True)
            self._thread.start()
        start: float | None = None
        while True:
            item = self._queue.get()
            if item is _END:
                if self._error is not None:
                    raise self._read_failed(self._error) from self._error
                return
            assert isinstance(item, Frame)
            if self._realtime:
                start = start if start is not None else time.monotonic() - item.index / self._fps
                delay = start + item.index / self._fps - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            yield item

    def close(self) -> None:
        self._stop.set()
        with contextlib.suppress(queue.Empty):
            while True:
                self._queue.get_nowait()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


class VideoFileSource(QueuedFileSource):
    """A video file decoded by OpenCV; every frame delivered, as fast as possible or in real time.

    Args:
        path: the video file.
        realtime: pace frames at ``fps`` (as a camera would) instead of as fast as possible.
        fps: override the file's frame rate (PETS09's header says 10, the clip is 7).
        resize_wh: scale each frame to this width and height in the reader thread (``None``: as stored).
    """

    def __init__(
        self,
        path: Path,
        realtime: bool = False,
        fps: float | None = None,
        resize_wh: tuple[int, int] | None = None,
    ) -> None:
        if not path.is_file():
            raise DetectorError(f"video file {path} not found")
        self._capture = cv2.VideoCapture(str(path))
        if not self._capture.isOpened():
            raise DetectorError(f"OpenCV cannot open the video file {path}")
        file_fps = float(self._capture.get(cv2.CAP_PROP_FPS) or 0.0)
        self.frame_count = int(self._capture.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        self._resize_wh = resize_wh
        self.path = path
        super().__init__(fps if fps else file_fps, realtime)

    def _read_frames(self) -> Iterator[tuple[npt.NDArray[np.uint8], tuple[int, int]]]:
        resize = self._resize_wh
        while not self._stop.is_set():
            ok, image = self._capture.read()
            if not ok:
                return
            hw = (int(image.shape[0]), int(image.shape[1]))
            if resize is not None and (hw[1], hw[0]) != resize:
                image = cv2.resize(image, resize, interpolation=cv2.INTER_LINEAR)
            yield np.asarray(image, dtype=np.uint8), hw

    def _release(self) -> None:
        self._capture.release()


class ImageFolderSource(QueuedFileSource):
    """A MOTChallenge image folder (``img1/000001.jpg`` ...), read in name order.

    Args:
        folder: the ``img1`` folder itself, or a sequence folder that contains ``img1/``.
        fps: frames per second (a folder has none; take it from ``seqinfo.ini``).
        realtime: pace frames at ``fps``.
        resize_wh: scale each frame to this width and height in the reader thread.
    """

    def __init__(
        self,
        folder: Path,
        fps: float = FALLBACK_FPS,
        realtime: bool = False,
        resize_wh: tuple[int, int] | None = None,
    ) -> None:
        if (folder / "img1").is_dir():
            folder = folder / "img1"
        if not folder.is_dir():
            raise DetectorError(f"image folder {folder} not found")
        self.files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise DetectorError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in {folder}")
        self.frame_count = len(self.files)
        self._resize_wh = resize_wh
        super().__init__(fps, realtime)

    def _read_frames(self) -> Iterator[tuple[npt.NDArray[np.uint8], tuple[int, int]]]:
        for path in self.files:
            if self._stop.is_set():
                return
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if image is None:
                raise DetectorError(f"cannot decode image {path}")
            hw = (int(image.shape[0]), int(image.shape[1]))
            if self._resize_wh is not None and (hw[1], hw[0]) != self._resize_wh:
                image = cv2.resize(image, self._resize_wh, interpolation=cv2.INTER_LINEAR)
            yield np.asarray(image, dtype=np.uint8), hw


CaptureFactory = Callable[[], "cv2.VideoCapture"]


class LiveSource:
    """An RTSP/HTTP stream or a local camera: a capture thread keeps only the newest frame.

    A frame the consumer did not take before the next one arrived is counted in ``dropped``. A stream that
    stops delivering is reopened after ``LIVE_REOPEN_DELAY_S``. Iteration ends only after ``close()``.

    Args:
        target: a URL (``rtsp://``, ``http://`` ...) or a camera index.
        fps: nominal rate if the stream does not report one.
        capture_factory: builds the ``cv2.VideoCapture`` (for tests); default opens ``target``.
    """

    def __init__(
        self, target: str | int, fps: float | None = None, capture_factory: CaptureFactory | None = None
    ) -> None:
        self.target = target
        self._shown = mask_url(target) if isinstance(target, str) else str(target)
        self._factory: CaptureFactory = capture_factory or (lambda: _open_live(target))
        self._capture = self._factory()
        if not self._capture.isOpened():
            raise DetectorError(f"OpenCV cannot open the live source '{self._shown}'")
        stream_fps = float(self._capture.get(cv2.CAP_PROP_FPS) or 0.0)
        self._fps = fps or (stream_fps if stream_fps > 0 else FALLBACK_FPS)
        self._lock = threading.Condition()
        self._latest: Frame | None = None
        self._captured = 0
        self._delivered = 0
        self._opened_mono_s = time.monotonic()
        self._last_frame_mono_s: float | None = None
        self.reopens = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="LiveSource", daemon=True)
        self._thread.start()

    @property
    def fps(self) -> float:
        return self._fps

    @property
    def dropped(self) -> int:
        with self._lock:
            pending = 1 if self._latest is not None else 0
            return self._captured - self._delivered - pending

    def _run(self) -> None:
        while not self._stop.is_set():
            ok, image = self._capture.read()
            if not ok:
                self._capture.release()
                if self._stop.wait(LIVE_REOPEN_DELAY_S):
                    break
                self._capture = self._factory()
                self.reopens += 1
                if self.reopens <= LIVE_REOPENS_LOGGED or self.reopens % 100 == 0:
                    log.warning("live source %s stopped delivering; reopened (%d)", self._shown, self.reopens)
                continue
            with self._lock:
                self._latest = _stamp(self._captured, np.asarray(image, dtype=np.uint8))
                self._last_frame_mono_s = self._latest.captured_mono_s
                self._captured += 1
                self._lock.notify_all()
        self._capture.release()

    @property
    def last_frame_age_s(self) -> float:
        """Seconds since the newest frame arrived (since opening if none has): a stall watch for status."""
        with self._lock:
            since = self._last_frame_mono_s if self._last_frame_mono_s is not None else self._opened_mono_s
        return time.monotonic() - since

    def __iter__(self) -> Iterator[Frame]:
        while not self._stop.is_set():
            with self._lock:
                if self._latest is None:
                    self._lock.wait(timeout=LIVE_POLL_S)
                frame, self._latest = self._latest, None
                if frame is not None:
                    self._delivered += 1
            if frame is not None:
                yield frame

    def close(self) -> None:
        self._stop.set()
        with self._lock:
            self._lock.notify_all()
        self._thread.join(timeout=5.0)

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _open_live(target: str | int) -> cv2.VideoCapture:
    """Open a stream or camera with open and read timeouts (so a stalled stream fails instead of hanging)."""
    params = [
        cv2.CAP_PROP_OPEN_TIMEOUT_MSEC,
        LIVE_OPEN_TIMEOUT_MS,
        cv2.CAP_PROP_READ_TIMEOUT_MSEC,
        LIVE_READ_TIMEOUT_MS,
    ]
    return cv2.VideoCapture(target, cv2.CAP_ANY, params)


def open_source(
    spec: str,
    realtime: bool = False,
    fps: float | None = None,
    resize_wh: tuple[int, int] | None = None,
) -> VideoFileSource | ImageFolderSource | LiveSource:
    """Open a source from its setting string.

    - an integer (``"0"``): a local camera index; a string with ``://``: an RTSP/HTTP stream;
    - a folder: a MOT image folder (``img1/`` or its parent);
    - anything else: a video file.

    ``realtime`` and ``resize_wh`` apply to file sources; ``fps`` overrides the nominal rate.
    """
    if spec.isdigit():
        return LiveSource(int(spec), fps=fps)
    if "://" in spec:
        return LiveSource(spec, fps=fps)
    path = Path(spec)
    if path.is_dir():
        return ImageFolderSource(path, fps=fps or FALLBACK_FPS, realtime=realtime, resize_wh=resize_wh)
    return VideoFileSource(path, realtime=realtime, fps=fps, resize_wh=resize_wh)
