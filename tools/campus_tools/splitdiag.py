"""Why a person seen in both views of a split-view run is (not) linked: a development aid.

    python -m campus_tools.splitdiag --out-dir DIR --gt GT.txt [--west-cols 0:352 --east-cols 416:768]

Reads ``DIR/report.json`` of a ``campus_tools.splitview`` run (its ``tracks``, ``exit_log``, ``decisions``),
its ``west.txt`` / ``east.txt`` (for the links, scored as the benchmark does) and the ground truth, and
prints per true person seen in both views: the frames they are in each view, the tracks that cover them
(frames matched to them, others, the track's global id per visit), the exits of those tracks and their
entry decisions with the top candidates (``*`` marks a candidate exit whose track covers the same person:
the right answer), and whether a right link came out.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from campus_tools.cli import add_version
from campus_tools.splitscore import Rows, link_scores, view_rows
from campus_tools.splitview.rows import read_gt
from campus_tools.splitview.views import Cols, parse_cols

#: A track "covers" a person when at least this many of its frames match them.
MIN_COVER_FRAMES = 5


def _segments(frames: Sequence[int]) -> str:
    """``[3, 4, 5, 9, 10]`` -> ``"3-5 9-10"``."""
    fs = sorted(set(frames))
    out: list[str] = []
    start = prev = fs[0]
    for f in fs[1:]:
        if f > prev + 1:
            out.append(f"{start}-{prev}")
            start = f
        prev = f
    out.append(f"{start}-{prev}")
    return " ".join(out)


def _read_mot(path: Path) -> Rows:
    """A view's MOTChallenge rows as the benchmark wrote them (boxes to ``x1, y1, x2, y2``)."""
    a = np.loadtxt(path, delimiter=",", ndmin=2)
    if a.size == 0:
        return Rows(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 4)))
    boxes = np.stack([a[:, 2], a[:, 3], a[:, 2] + a[:, 4], a[:, 3] + a[:, 5]], axis=1)
    return Rows(a[:, 0].astype(np.int64), a[:, 1].astype(np.int64), boxes)


def diagnose(report_dir: Path, gt_path: Path, west: Cols, east: Cols) -> list[str]:
    """The run's lines (one block per person seen in both views)."""
    report: dict[str, Any] = json.loads((report_dir / "report.json").read_text(encoding="utf-8"))
    gt = read_gt(gt_path)
    frames = int(report["frames"])
    views = {
        "west": view_rows(gt, west.start, west.end),
        "east": view_rows(gt, east.start, east.end),
    }
    tracks: dict[str, dict[str, Any]] = report["tracks"]
    in_view = {cam: set(np.unique(v.ids[v.frames <= frames]).tolist()) for cam, v in views.items()}
    both = sorted(in_view["west"] & in_view["east"])
    covering: dict[int, list[str]] = {}
    for key, t in tracks.items():
        for person, n in t["persons"].items():
            if n >= MIN_COVER_FRAMES:
                covering.setdefault(int(person), []).append(key)
    hyp = {cam: _read_mot(report_dir / f"{cam}.txt") for cam in ("west", "east")}
    linked_people = link_scores((views["west"], views["east"]), (hyp["west"], hyp["east"])).linked_ids
    lines: list[str] = []
    linked = 0
    for person in both:
        keys = sorted(covering.get(person, []), key=lambda k: tracks[k]["first"])
        right = person in linked_people
        linked += int(right)
        lines.append(f"person {person}: {'LINKED' if right else 'MISSED'}")
        for cam, v in views.items():
            fs = v.frames[(v.ids == person) & (v.frames <= frames)].tolist()
            lines.append(f"  {cam} gt frames {_segments(fs)}")
        for k in keys:
            t = tracks[k]
            mine = int(t["persons"].get(str(person), t["persons"].get(person, 0)))
            others = {p: n for p, n in t["persons"].items() if int(p) != person}
            visits = " ".join(f"{g}@{f}" for f, g in t.get("visits", [[t["first"], t["global_id"]]]))
            lines.append(
                f"  track {k}: frames {t['first']}-{t['last']} rows {t['rows']} on-person {mine}"
                f" others {others} global {visits}"
            )
        right_exits = set()
        for e in report["exit_log"]:
            cam, tid = e["exit"].split("-")[:2]
            if f"{cam}-{tid}" in keys:
                right_exits.add(e["exit"])
                lines.append(f"    exit {e['exit']} gid {e['global_id']} pos {e['position']:.2f}")
        for d in report["decisions"]:
            key = f"{d['camera']}-{d['track_id']}"
            if key not in keys:
                continue
            pos = d["position"]
            lead = d["lead"]
            lines.append(
                f"    entry {key} @frame {d['frame']} pos {pos if pos is None else round(pos, 2)}"
                f" -> {d['reason']} lead {lead if lead is None else round(lead, 3)}"
            )
            for c in d["candidates"]:
                mark = "*" if c.get("exit") in right_exits else " "
                lines.append(
                    f"      {mark} {c.get('exit', c['global_id'])} gid {c['global_id']}"
                    f" score {c['score']:.3f} travel {c.get('travel_s', float('nan'))} {c['status']}"
                )
    lines.append(f"linked {linked} of {len(both)} people seen in both views")
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point."""
    p = argparse.ArgumentParser(prog="python -m campus_tools.splitdiag", description=__doc__.split("\n\n")[0])
    add_version(p)
    p.add_argument("--out-dir", type=Path, required=True, help="a splitview run's output folder")
    p.add_argument("--gt", type=Path, required=True, help="MOTChallenge gt.txt of the video")
    p.add_argument("--west-cols", type=parse_cols, default=Cols(0, 352), help="west view columns A:B")
    p.add_argument("--east-cols", type=parse_cols, default=Cols(416, 768), help="east view columns A:B")
    args = p.parse_args(argv)
    print("\n".join(diagnose(args.out_dir, args.gt, args.west_cols, args.east_cols)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
