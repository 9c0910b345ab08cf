"""Reference for bench_20_mot17: `trackers` 2.6.1 ByteTrack, BoT-SORT or SORT at defaults on MOT dets.

Runs in ``.venv-bench`` (bench/make_bench_env.sh), never in ``.venv``: ``trackers`` pulls in opencv-python.

    .venv-bench/bin/python bench/ref_trackers_mot17.py --tracker bytetrack --mot-dir SPLIT --out-dir OUT

Writes ``OUT/SEQ.txt`` (MOTChallenge ``frame,id,x,y,w,h,score,-1,-1,-1``, tracks with an id only) and prints
one JSON line: frames, tracker-loop seconds and frames/s. The loop times what campus_tools.offline's does:
building each frame's input, the update and collecting its output; parsing and writing files are outside.
Only numpy is used for the files; the tracker gets one ``sv.Detections`` per frame (1..seqLength), with the
frame rate from ``seqinfo.ini`` and every other setting at the library's default.
"""

from __future__ import annotations

import argparse
import configparser
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import supervision as sv  # type: ignore[import-not-found, unused-ignore]
import trackers  # type: ignore[import-not-found, unused-ignore]


def _read_dets(path: Path) -> np.ndarray[Any, np.dtype[np.float64]]:
    rows = [ln for ln in path.read_text(encoding="utf-8").splitlines() if ln.strip()]
    table = np.array([[float(v) for v in ln.split(",")[:7]] for ln in rows], dtype=np.float64)
    return table[np.argsort(table[:, 0], kind="stable")]


def _make(name: str, frame_rate: float) -> Any:
    if name == "bytetrack":
        return trackers.ByteTrackTracker(frame_rate=frame_rate)
    if name == "botsort":  # no frames here, so no camera-motion compensation (its only non-default)
        return trackers.BoTSORTTracker(frame_rate=frame_rate, enable_cmc=False)
    return trackers.SORTTracker(frame_rate=frame_rate)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--tracker", choices=["bytetrack", "botsort", "sort"], default="bytetrack")
    parser.add_argument("--mot-dir", type=Path, required=True)
    parser.add_argument("--out-dir", type=Path, required=True)
    args = parser.parse_args()
    args.out_dir.mkdir(parents=True, exist_ok=True)
    total_frames = 0
    total_loop = 0.0
    for seq in sorted(p for p in args.mot_dir.iterdir() if (p / "seqinfo.ini").is_file()):
        ini = configparser.ConfigParser()
        ini.read(seq / "seqinfo.ini")
        frame_rate = float(ini["Sequence"]["frameRate"])
        n_frames = int(ini["Sequence"]["seqLength"])
        dets = _read_dets(seq / "det" / "det.txt")
        starts = np.searchsorted(dets[:, 0], np.arange(1, n_frames + 2), side="left")
        xyxy = np.concatenate([dets[:, 2:4], dets[:, 2:4] + dets[:, 4:6]], axis=1)
        tracker = _make(args.tracker, frame_rate)
        collected: list[tuple[int, Any, Any, Any]] = []
        t0 = time.perf_counter()
        for f in range(1, n_frames + 1):
            a, b = int(starts[f - 1]), int(starts[f])
            det = sv.Detections(xyxy=xyxy[a:b].copy(), confidence=dets[a:b, 6].copy())
            out = tracker.update(det)
            keep = out.tracker_id >= 0
            collected.append((f, out.xyxy[keep], out.tracker_id[keep], out.confidence[keep]))
        loop = time.perf_counter() - t0
        lines = [
            f"{f},{int(tid)},{box[0]:.2f},{box[1]:.2f},{box[2] - box[0]:.2f},{box[3] - box[1]:.2f},"
            f"{float(conf):.3f},-1,-1,-1\n"
            for f, boxes, ids, confs in collected
            for box, tid, conf in zip(boxes, ids, confs, strict=True)
        ]
        (args.out_dir / f"{seq.name}.txt").write_text("".join(lines), encoding="utf-8")
        total_frames += n_frames
        total_loop += loop
    print(
        json.dumps(
            {
                "tracker": f"trackers {args.tracker}",
                "frames": total_frames,
                "loop_s": round(total_loop, 4),
                "fps": round(total_frames / total_loop, 1),
            }
        )
    )


if __name__ == "__main__":
    main()
