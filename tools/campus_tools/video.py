"""A plain video for the offline tools: what its container says, and its frames with decode errors skipped.

``probe_video`` reads the container's frame rate, frame count and size (no seqinfo.ini needed).
``TolerantVideoSource`` decodes in a reader thread (decoding overlaps inference, as in the detector's own
``VideoFileSource``) but does not stop at the first frame that fails to decode: OpenCV's ``read()`` returns
False for a damaged frame and goes on with the next one, so failed frames are counted (``failed``) and
skipped, and each good frame keeps its position in the file as its ``index`` (frame numbers and scene
time stay right). Reading ends after the container's frame count, or after ``MAX_CONSECUTIVE_FAILURES``
failed reads in a row (a file whose end is missing).
"""

from __future__ import annotations

import datetime as dt
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from campus_detector.adapters.sources import Frame, QueuedFileSource

from campus_tools.cli import UsageError

#: Failed reads in a row after which the rest of the file is taken for missing.
MAX_CONSECUTIVE_FAILURES = 250
#: Frames decoded ahead of the consumer.
QUEUE_FRAMES = 4


class VideoError(Exception):
    """A video cannot be opened or read; the message names the file."""


@dataclass(frozen=True, slots=True)
class VideoInfo:
    """What a video's container says.

    Attributes:
        fps: frames per second (0.0 when the container does not say).
        frame_count: frames (0 when unknown).
        size_wh: frame width and height, pixels.
    """

    fps: float
    frame_count: int
    size_wh: tuple[int, int]


def probe_video(path: Path) -> VideoInfo:
    """The container's frame rate, frame count and frame size; ``UsageError`` for a missing file,
    ``VideoError`` for one OpenCV cannot open (a truncated mp4 has lost its index: "moov atom not found")."""
    if not path.is_file():
        raise UsageError(f"video file {path} not found")
    capture = cv2.VideoCapture(str(path))
    try:
        if not capture.isOpened():
            raise VideoError(f"{path}: OpenCV cannot open this video (damaged, truncated or not a video)")
        fps = float(capture.get(cv2.CAP_PROP_FPS) or 0.0)
        count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        size = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    finally:
        capture.release()
    return VideoInfo(fps if fps > 0 else 0.0, max(count, 0), size)


class TolerantVideoSource(QueuedFileSource):
    """Every decodable frame of a video file, as ``campus_detector`` ``Frame`` values, as fast as possible
    (the detector's queued reader thread, numbering frames by their position in the file).

    Args:
        path: the video file.
        fps: the frame rate reported by ``fps`` (the tool's choice: ``--fps``, seqinfo or the container).
        resize_wh: scale each frame to this width and height in the reader thread (None: as stored).
        frame_count: frames the container announced (0: unknown; read until the failures run out).
    """

    def __init__(
        self, path: Path, fps: float, resize_wh: tuple[int, int] | None = None, frame_count: int = 0
    ) -> None:
        super().__init__(fps, realtime=False, queue_frames=QUEUE_FRAMES)
        self._capture = cv2.VideoCapture(str(path))
        if not self._capture.isOpened():
            raise VideoError(f"{path}: OpenCV cannot open this video (damaged, truncated or not a video)")
        self.path = path
        self.frame_count = frame_count
        self._resize_wh = resize_wh
        #: Frames that failed to decode and were skipped.
        self.failed = 0

    def _stamped(self) -> Iterator[Frame]:
        index = 0
        in_a_row = 0
        resize = self._resize_wh
        while not self._stop.is_set():
            if self.frame_count and index >= self.frame_count:
                return
            ok, image = self._capture.read()
            if not ok:
                in_a_row += 1
                if in_a_row >= MAX_CONSECUTIVE_FAILURES or not self.frame_count:
                    # without a frame count, the first failure may simply be the end of the file
                    return
                self.failed += 1
                index += 1
                continue
            in_a_row = 0
            hw = (int(image.shape[0]), int(image.shape[1]))
            if resize is not None and (hw[1], hw[0]) != resize:
                image = cv2.resize(image, resize, interpolation=cv2.INTER_LINEAR)
            yield Frame(
                index, np.asarray(image, dtype=np.uint8), dt.datetime.now(dt.UTC), time.monotonic(), hw
            )
            index += 1

    def _release(self) -> None:
        self._capture.release()

    def _read_failed(self, exc: BaseException) -> Exception:
        return VideoError(f"{self.path}: reading failed: {exc}")


def decoded_fraction(frames_read: int, failed: int, frame_count: int) -> float:
    """Share of the announced frames that decoded (frames never reached count as failed); 1.0 if unknown."""
    total = max(frame_count, frames_read + failed)
    return 1.0 if total == 0 else frames_read / total
