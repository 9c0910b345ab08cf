"""Offline detection: a video file or a MOT ``img1/`` folder -> MOTChallenge detections.

    python -m campus_tools.detect --source vtest.avi --out det.txt [--input-size HxW] [--conf C]

Writes one row per detection, ``frame,-1,x,y,w,h,score,-1,-1,-1`` (1-based frames, pixels of the source's
frames, persons only unless ``--classes`` says otherwise). File sources are read as fast as possible and no
frame is ever dropped; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

from campus_detector.adapters.detector import Detector
from campus_detector.adapters.sources import ImageFolderSource, VideoFileSource
from campus_detector.core.config import DEFAULT_MODEL_FILE, DetectorConfig, model_kind_for
from campus_detector.core.detections import Detections
from campus_detector.core.errors import DetectorError
from campus_detector.core.filters import PERSON_CLASS_ID
from campus_detector.core.picodet import PICODET_INPUT_HW
from campus_shared.config import DetectorSettings
from campus_shared.paths import default_models_dir

from campus_tools.cli import EXIT_RUNTIME, EXIT_USAGE, add_version, progress_bar

#: Default input (height, width) and score threshold of the offline tools: a default camera's (one source of
#: defaults: ``campus_shared.config.DetectorSettings``).
OFFLINE_INPUT_HW: tuple[int, int] = DetectorSettings().input_size_hw
OFFLINE_SCORE_THRESHOLD: float = DetectorSettings().conf_thres


def parse_hw(text: str) -> tuple[int, int]:
    """``"384x640"`` -> ``(384, 640)`` (height x width)."""
    try:
        h_text, w_text = text.lower().split("x")
        return int(h_text), int(w_text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected HxW such as 384x640, got {text!r}") from exc


def parse_wh(text: str) -> tuple[int, int]:
    """``"640x360"`` -> ``(640, 360)`` (width x height)."""
    w, h = parse_hw(text)
    return w, h


def resolve_model(model: str | None, models_dir: Path | None) -> Path:
    """A model given as a path, or as a file name in the models folder (default: the default model)."""
    folder = models_dir or default_models_dir()
    if model is None:
        return folder / DEFAULT_MODEL_FILE
    path = Path(model)
    return path if path.parent != Path() or path.is_file() else folder / model


def detector_config(
    model_path: Path, input_hw: tuple[int, int] | None, conf: float, class_ids: Sequence[int]
) -> DetectorConfig:
    """The detector settings for a model file; PicoDet gets its fixed input size."""
    kind = model_kind_for(model_path.name)
    hw = input_hw or (PICODET_INPUT_HW if kind == "picodet" else OFFLINE_INPUT_HW)
    return DetectorConfig(model_kind=kind, input_hw=hw, score_threshold=conf, class_ids=tuple(class_ids))


def write_mot_rows(out: TextIO, frame_1based: int, dets: Detections) -> None:
    """Append MOTChallenge detection rows (``frame,-1,x,y,w,h,score,-1,-1,-1``) for one frame."""
    for (x1, y1, x2, y2), score in zip(dets.boxes_xyxy.tolist(), dets.scores.tolist(), strict=True):
        out.write(f"{frame_1based},-1,{x1:.2f},{y1:.2f},{x2 - x1:.2f},{y2 - y1:.2f},{score:.4f},-1,-1,-1\n")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m campus_tools.detect",
        description="Run the detector on a video file or a MOT img1/ folder and write MOTChallenge "
        "detections (frame,-1,x,y,w,h,score,-1,-1,-1; 1-based frames; every frame, none dropped).",
    )
    parser.add_argument("--source", required=True, type=Path, help="video file, or a MOT img1/ folder")
    parser.add_argument("--out", required=True, type=Path, help="detections file to write (overwritten)")
    parser.add_argument(
        "--model",
        default=None,
        help=f"model file name in the models folder, or a path (default {DEFAULT_MODEL_FILE})",
    )
    parser.add_argument(
        "--models-dir", type=Path, default=None, help="models folder (default ../shared/models)"
    )
    parser.add_argument(
        "--input-size",
        type=parse_hw,
        default=None,
        help="model input HxW, multiples of 32 for YOLOX "
        f"(default {OFFLINE_INPUT_HW[0]}x{OFFLINE_INPUT_HW[1]}; PicoDet 416x416)",
    )
    parser.add_argument(
        "--conf", type=float, default=OFFLINE_SCORE_THRESHOLD, help="score threshold (default %(default)s)"
    )
    parser.add_argument(
        "--classes",
        type=int,
        nargs="+",
        default=[PERSON_CLASS_ID],
        help="COCO class ids to write (default: 0, person)",
    )
    parser.add_argument("--threads", type=int, default=2, help="onnxruntime intra-op threads (default 2)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    add_version(parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        model_path = resolve_model(args.model, args.models_dir)
        cfg = detector_config(model_path, args.input_size, args.conf, args.classes)
        detector = Detector(model_path, cfg, intra_op_threads=args.threads)
        source: VideoFileSource | ImageFolderSource
        source = ImageFolderSource(args.source) if args.source.is_dir() else VideoFileSource(args.source)
    except DetectorError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    args.out.parent.mkdir(parents=True, exist_ok=True)
    total = source.frame_count
    started = time.perf_counter()
    frames = boxes = 0
    try:
        with (
            source,
            args.out.open("w", encoding="utf-8") as out,
            progress_bar(args.source.name, total or None, enabled=not args.quiet) as advance,
        ):
            for frame in source:
                dets = detector.detect(frame.image)
                write_mot_rows(out, frame.index + 1, dets)
                frames += 1
                boxes += len(dets)
                advance(1)
    except DetectorError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_RUNTIME
    wall = time.perf_counter() - started
    fps = frames / wall if wall else 0.0
    print(f"{frames} frames, {boxes} detections, {wall:.2f} s, {fps:.1f} FPS -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
