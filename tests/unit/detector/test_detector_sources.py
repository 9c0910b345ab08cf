"""Frame sources: MOT image folder, video file (no drops, clean end), live newest-frame semantics."""

from __future__ import annotations

import itertools
import threading
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import pytest
from campus_detector.adapters.sources import ImageFolderSource, LiveSource, VideoFileSource, open_source
from campus_detector.core.errors import DetectorError

from tests.support.eventually import eventually


def _frame(value: int, hw: tuple[int, int] = (48, 64)) -> npt.NDArray[np.uint8]:
    image = np.zeros((hw[0], hw[1], 3), dtype=np.uint8)
    image[:, :, 1] = value
    return image


def _img1(tmp_path: Path, count: int) -> Path:
    folder = tmp_path / "SEQ" / "img1"
    folder.mkdir(parents=True)
    for i in range(count):
        assert cv2.imwrite(str(folder / f"{i + 1:06d}.jpg"), _frame(20 * i))
    return folder


def test_image_folder_yields_every_frame_in_order(tmp_path: Path) -> None:
    folder = _img1(tmp_path, 6)
    with ImageFolderSource(folder, fps=7.0) as source:
        frames = list(source)
        assert source.dropped == 0
    assert [f.index for f in frames] == list(range(6))
    assert [round(float(f.image[:, :, 1].mean())) for f in frames] == [20 * i for i in range(6)]
    assert all(f.captured_at.tzinfo is not None for f in frames)
    assert all(a.captured_mono_s <= b.captured_mono_s for a, b in itertools.pairwise(frames))
    assert source.fps == 7.0


def test_image_folder_accepts_sequence_folder_and_resizes(tmp_path: Path) -> None:
    _img1(tmp_path, 2)
    with ImageFolderSource(tmp_path / "SEQ", resize_wh=(32, 24)) as source:
        frames = list(source)
    assert len(frames) == 2
    assert frames[0].image.shape == (24, 32, 3)
    assert frames[0].original_hw == (48, 64)


def test_image_folder_errors_name_the_folder(tmp_path: Path) -> None:
    with pytest.raises(DetectorError, match="not found"):
        ImageFolderSource(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DetectorError, match="no images"):
        ImageFolderSource(tmp_path / "empty")


def test_open_source_picks_the_kind(tmp_path: Path) -> None:
    _img1(tmp_path, 1)
    source = open_source(str(tmp_path / "SEQ"))
    assert isinstance(source, ImageFolderSource)
    source.close()
    with pytest.raises(DetectorError, match="not found"):
        open_source(str(tmp_path / "missing.avi"))


def test_video_file_never_drops_and_ends_cleanly(tmp_path: Path) -> None:
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 10.0, (64, 48))
    assert writer.isOpened()
    for i in range(12):
        writer.write(_frame(10 * i))
    writer.release()
    with VideoFileSource(path) as source:
        frames = []
        for frame in source:
            frames.append(frame)
            # A slow consumer: the reader must wait, not drop.
            threading.Event().wait(0.005)
        assert source.dropped == 0
    assert [f.index for f in frames] == list(range(12))
    assert source.fps == pytest.approx(10.0)
    greens = [float(f.image[:, :, 1].mean()) for f in frames]
    assert greens == sorted(greens)


class _FakeCapture:
    """A capture that produces ``count`` frames, each only after the consumer asks (via a semaphore)."""

    def __init__(self, count: int, gate: threading.Semaphore) -> None:
        self._left = count
        self._gate = gate
        self._value = 0

    def isOpened(self) -> bool:
        return True

    def get(self, prop: int) -> float:
        return 5.0

    def read(self) -> tuple[bool, npt.NDArray[np.uint8] | None]:
        self._gate.acquire()
        if self._left == 0:
            return False, None
        self._left -= 1
        self._value += 1
        return True, _frame(self._value)

    def release(self) -> None:
        pass


def test_live_source_keeps_newest_and_counts_drops() -> None:
    gate = threading.Semaphore(0)
    capture = _FakeCapture(10, gate)
    source = LiveSource("rtsp://example.invalid/stream", capture_factory=lambda: capture)  # type: ignore[arg-type, return-value]
    try:
        assert source.fps == 5.0
        for _ in range(5):  # five frames captured while the consumer is busy
            gate.release()
        eventually(lambda: source.dropped >= 4, what="the capture thread drops four frames", interval_s=0.01)
        first = next(iter(source))
        assert first.index == 4  # the newest of the five
        assert source.dropped == 4
    finally:
        source.close()
        gate.release()


def test_live_source_reopens_a_stream_that_fails_and_reports_frame_age(
    caplog: pytest.LogCaptureFixture,
) -> None:
    gate = threading.Semaphore(0)
    opened: list[_FakeCapture] = []

    def factory() -> _FakeCapture:
        opened.append(_FakeCapture(1, gate))  # one frame, then read() fails (as after a read timeout)
        return opened[-1]

    source = LiveSource("http://cam:s3cr3t-Pw@example.invalid/mjpeg", capture_factory=factory)  # type: ignore[arg-type]
    try:
        assert source.last_frame_age_s >= 0.0
        gate.release()  # frame 1 of the first connection
        first = next(iter(source))
        assert first.index == 0
        assert source.last_frame_age_s < 5.0
        gate.release()  # the first connection fails -> reopened after LIVE_REOPEN_DELAY_S
        waiter = threading.Event()
        for _ in range(200):  # at most 10 s
            if source.reopens >= 1:
                break
            waiter.wait(0.05)
        assert source.reopens == 1
        assert len(opened) == 2
        eventually(lambda: "reopened (1)" in caplog.text, what="the reopen is logged", interval_s=0.01)
        assert "http://cam:***@example.invalid/mjpeg" in caplog.text
        assert "s3cr3t-Pw" not in caplog.text
    finally:
        source.close()
        for _ in range(3):
            gate.release()
