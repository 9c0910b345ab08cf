"""MOTChallenge text files: ``seqinfo.ini``, ``det.txt`` detections and tracker results.

Coordinates in these files are ``x, y, w, h`` in image pixels (top-left corner and size); frames are
1-based. Reading is done with plain numpy (no pandas) so that tools stay quick to start.
"""

from __future__ import annotations

import configparser
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from campus_tracker.core.errors import TrackerError

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: Columns of a MOTChallenge detection row: frame, id, x, y, w, h, score (more may follow).
MIN_DET_COLUMNS = 7


class MotFileError(TrackerError):
    """A MOTChallenge file is missing or malformed; the message names the file."""


@dataclass(frozen=True, slots=True)
class SeqInfo:
    """The ``[Sequence]`` section of a ``seqinfo.ini``."""

    name: str
    frame_rate_hz: float
    seq_length: int
    im_width: int
    im_height: int


@dataclass(frozen=True, slots=True, eq=False)
class MotDetections:
    """Detections of one sequence, sorted by frame (stable, so the file's order within a frame is kept).

    ``frames`` (N,) 1-based, ``boxes_xywh`` (N,4) pixels, ``scores`` (N,); ``starts[f]``..``starts[f+1]``
    are the rows of frame ``f`` (1-based, ``starts`` has ``last_frame + 2`` entries).
    """

    frames: IntArray
    boxes_xywh: FloatArray
    scores: FloatArray
    starts: IntArray

    @property
    def last_frame(self) -> int:
        """The highest frame number with a detection (0 if none)."""
        return int(self.starts.shape[0]) - 2

    def frame_rows(self, frame: int) -> slice:
        """Rows of ``frame`` (1-based); an empty slice for frames without detections."""
        if frame < 1 or frame > self.last_frame:
            return slice(0, 0)
        return slice(int(self.starts[frame]), int(self.starts[frame + 1]))


def read_seqinfo(path: Path) -> SeqInfo:
    """Parse a MOTChallenge ``seqinfo.ini``."""
    parser = configparser.ConfigParser()
    try:
        with path.open(encoding="utf-8") as f:
            parser.read_file(f)
        sec = parser["Sequence"]
        return SeqInfo(
            name=sec.get("name", path.parent.name),
            frame_rate_hz=float(sec["frameRate"]),
            seq_length=int(sec["seqLength"]),
            im_width=int(sec.get("imWidth", "0")),
            im_height=int(sec.get("imHeight", "0")),
        )
    except (OSError, KeyError, ValueError, configparser.Error) as exc:
        raise MotFileError(f"{path}: not a readable seqinfo.ini ({exc})") from exc


def read_frame_rate(path: Path) -> float:
    """Only ``frameRate`` of a ``seqinfo.ini`` (what a plain video's pipeline run needs from it)."""
    parser = configparser.ConfigParser()
    try:
        with path.open(encoding="utf-8") as f:
            parser.read_file(f)
        rate = float(parser["Sequence"]["frameRate"])
    except (OSError, KeyError, ValueError, configparser.Error) as exc:
        raise MotFileError(f"{path}: no readable frameRate in a [Sequence] section ({exc})") from exc
    if rate <= 0:
        raise MotFileError(f"{path}: frameRate must be > 0, got {rate}")
    return rate


def _parse_table(path: Path, min_columns: int) -> FloatArray:
    """A comma-separated numeric table -> (R, C) float64 (C = columns of the first row)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise MotFileError(f"{path}: cannot read ({exc})") from exc
    lines = [ln for ln in text.replace("\r", "").split("\n") if ln.strip()]
    if not lines:
        return np.zeros((0, min_columns))
    n_cols = lines[0].count(",") + 1
    if n_cols < min_columns:
        raise MotFileError(f"{path}: expected at least {min_columns} columns, got {n_cols}")
    try:
        flat = np.array(",".join(lines).split(","), dtype=np.float64)
    except ValueError as exc:
        raise MotFileError(f"{path}: non-numeric value ({exc})") from exc
    if flat.shape[0] != n_cols * len(lines):
        raise MotFileError(f"{path}: rows have different numbers of columns")
    return flat.reshape(len(lines), n_cols)


def read_detections(path: Path) -> MotDetections:
    """Read a MOTChallenge ``det.txt`` (rows in any frame order)."""
    table = _parse_table(path, MIN_DET_COLUMNS)
    frames = table[:, 0].astype(np.int64)
    if frames.size and frames.min() < 1:
        raise MotFileError(f"{path}: frame numbers must be >= 1")
    order = np.argsort(frames, kind="stable")
    frames = frames[order]
    last = int(frames[-1]) if frames.size else 0
    starts = np.searchsorted(frames, np.arange(last + 2), side="left").astype(np.int64)
    return MotDetections(
        frames=frames,
        boxes_xywh=np.ascontiguousarray(table[order, 2:6]),
        scores=np.ascontiguousarray(table[order, 6]),
        starts=starts,
    )


def iter_split(split_dir: Path) -> Iterator[Path]:
    """Sequence folders of a MOTChallenge split (those with a ``seqinfo.ini``), sorted by name."""
    if not split_dir.is_dir():
        raise MotFileError(f"{split_dir}: not a folder")
    for child in sorted(split_dir.iterdir()):
        if child.is_dir() and (child / "seqinfo.ini").is_file():
            yield child


def format_results(frames: IntArray, ids: IntArray, boxes_xywh: FloatArray, scores: FloatArray) -> str:
    """MOTChallenge result lines ``frame,id,x,y,w,h,score,-1,-1,-1`` (R rows; pixels with 2 decimals)."""
    rows = zip(
        frames.tolist(),
        ids.tolist(),
        np.round(boxes_xywh, 2).tolist(),
        np.round(scores, 3).tolist(),
        strict=True,
    )
    return "".join(
        f"{f},{i},{b[0]:.2f},{b[1]:.2f},{b[2]:.2f},{b[3]:.2f},{s:.3f},-1,-1,-1\n" for f, i, b, s in rows
    )


def write_results(
    path: Path, frames: IntArray, ids: IntArray, boxes_xywh: FloatArray, scores: FloatArray
) -> None:
    """Write MOTChallenge results (parent folders are created; an existing file is overwritten)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(format_results(frames, ids, boxes_xywh, scores), encoding="utf-8")
    except OSError as exc:
        raise MotFileError(f"{path}: cannot write ({exc})") from exc
