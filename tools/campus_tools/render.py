"""An annotated preview video of an offline run (``--render OUT.mp4``): is the scene set up right?

Each frame shows the tracks (box and id, a colour per id), and with a scene (``--scene``) its zones (with
the people inside now, red when crowded) and lines (name, an arrow from start to end, and the crossings so
far per direction name), plus a header with the frame number and the running totals. Drawn with OpenCV on a
copy of the frame; written with OpenCV's ``mp4v`` encoder at the run's frame rate and the frame's size.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Self

import cv2
import numpy as np
import numpy.typing as npt
from campus_shared.config import CameraConfig

from campus_tools.video import VideoError

#: Four-character code of the preview's codec (OpenCV's built-in MPEG-4 Part 2: plays everywhere).
PREVIEW_FOURCC = "mp4v"
#: Text and line sizes, relative to a 720-pixel-high frame (scaled with the frame).
TEXT_SCALE_720 = 0.6
LINE_WIDTH_720 = 2
#: Colours, BGR.
ZONE_BGR = (255, 200, 0)
CROWDED_BGR = (0, 0, 255)
LINE_BGR = (0, 220, 255)
HEADER_BGR = (255, 255, 255)
#: Golden-ratio hue steps give neighbouring ids distinct colours.
HUE_STEP = 0.618033988749895

ImageU8 = npt.NDArray[np.uint8]


def id_colour(track_id: int) -> tuple[int, int, int]:
    """A stable, bright BGR colour for a track id."""
    hue = int(((track_id * HUE_STEP) % 1.0) * 180)
    hsv = np.array([[[hue, 220, 255]]], dtype=np.uint8)
    b, g, r = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0, 0].tolist()
    return int(b), int(g), int(r)


@dataclass(frozen=True, slots=True)
class Overlay:
    """What one frame shows besides the image.

    Attributes:
        frame: the frame number shown (1-based).
        boxes_xyxy_px: ``(N, 4)`` track boxes in the image's pixels.
        track_ids: ``(N,)`` their ids.
        zone_people: people in each zone now (by zone name); a missing zone shows no number.
        crowded: zones crowded now.
        line_counts: crossings so far: line name -> direction name -> count.
    """

    frame: int
    boxes_xyxy_px: npt.NDArray[np.float64]
    track_ids: npt.NDArray[np.int64]
    zone_people: Mapping[str, int] = field(default_factory=dict)
    crowded: frozenset[str] = frozenset()
    line_counts: Mapping[str, Mapping[str, int]] = field(default_factory=dict)


def _px(point: Sequence[float], size_wh: tuple[int, int]) -> tuple[int, int]:
    return round(point[0] * size_wh[0]), round(point[1] * size_wh[1])


def _label(img: ImageU8, text: str, org: tuple[int, int], colour: tuple[int, int, int], scale: float) -> None:
    """Text with a dark outline, readable on any background."""
    thick = max(1, round(scale * 2))
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), thick + 1, cv2.LINE_AA)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, thick, cv2.LINE_AA)


def annotate(image: ImageU8, overlay: Overlay, scene: CameraConfig | None = None) -> ImageU8:
    """A copy of ``image`` (H x W x 3 BGR) with the overlay drawn (zones and lines of ``scene``)."""
    out = image.copy()
    h, w = out.shape[:2]
    size = (w, h)
    scale = TEXT_SCALE_720 * h / 720
    width = max(1, round(LINE_WIDTH_720 * h / 720))
    if scene is not None:
        for zone in scene.zones:
            pts = np.array([_px(p, size) for p in zone.polygon], dtype=np.int32)
            colour = CROWDED_BGR if zone.name in overlay.crowded else ZONE_BGR
            cv2.polylines(out, [pts], isClosed=True, color=colour, thickness=width, lineType=cv2.LINE_AA)
            people = overlay.zone_people.get(zone.name)
            text = zone.name if people is None else f"{zone.name}: {people}"
            x0, y0 = pts.min(axis=0).tolist()
            _label(out, text, (x0 + 4, y0 + round(20 * scale / TEXT_SCALE_720)), colour, scale)
        for line in scene.lines:
            a, b = _px(line.start, size), _px(line.end, size)
            cv2.arrowedLine(out, a, b, LINE_BGR, width, cv2.LINE_AA, tipLength=0.03)
            counts = overlay.line_counts.get(line.name, {})
            dirs = line.directions
            text = (
                f"{line.name}: {dirs.left_to_right} {counts.get(dirs.left_to_right, 0)}, "
                f"{dirs.right_to_left} {counts.get(dirs.right_to_left, 0)}"
            )
            mid = ((a[0] + b[0]) // 2 + 6, (a[1] + b[1]) // 2)
            _label(out, text, mid, LINE_BGR, scale)
    for box, tid in zip(overlay.boxes_xyxy_px.tolist(), overlay.track_ids.tolist(), strict=True):
        x1, y1, x2, y2 = (round(v) for v in box)
        colour = id_colour(int(tid))
        cv2.rectangle(out, (x1, y1), (x2, y2), colour, width)
        _label(out, str(tid), (x1, max(y1 - 4, 12)), colour, scale)
    header = f"frame {overlay.frame}  tracks {len(overlay.track_ids)}"
    if overlay.zone_people:
        header += f"  in zones {sum(overlay.zone_people.values())}"
    _label(out, header, (8, round(24 * scale / TEXT_SCALE_720)), HEADER_BGR, scale)
    return out


class PreviewWriter:
    """Writes annotated frames to ``path`` (a video at ``fps``; its size is the first frame's).

    Raises ``VideoError`` when OpenCV cannot write the file (a missing folder, an unknown codec)."""

    def __init__(self, path: Path, fps: float, scene: CameraConfig | None = None) -> None:
        self.path = path
        self.fps = fps
        self.scene = scene
        self.frames = 0
        self._writer: cv2.VideoWriter | None = None

    def write(self, image: ImageU8, overlay: Overlay) -> None:
        frame = annotate(image, overlay, self.scene)
        if self._writer is None:
            h, w = frame.shape[:2]
            self.path.parent.mkdir(parents=True, exist_ok=True)
            writer = cv2.VideoWriter(
                str(self.path), cv2.VideoWriter.fourcc(*PREVIEW_FOURCC), self.fps, (w, h)
            )
            if not writer.isOpened():
                raise VideoError(f"{self.path}: OpenCV cannot write a {PREVIEW_FOURCC} video here")
            self._writer = writer
        self._writer.write(frame)
        self.frames += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
