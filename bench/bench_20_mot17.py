"""Benchmark 20: tracker only on MOT17 train (FRCNN public detections), against `trackers` 2.6.1.

    .venv/bin/python bench/bench_20_mot17.py [--runs N]

Runs, alternately and as whole processes (start-up included), ``campus_tools.offline --mot-dir`` in .venv
and bench/ref_trackers_mot17.py (``trackers`` ByteTrack, BoT-SORT, then SORT) in .venv-bench, N times each
(default 3), and takes medians: whole-process wall time and the tracker-loop throughput each tool prints
(file I/O excluded). Scores the last run of each with ``campus_tools.evaluate`` (TrackEval, MOT17 rules)
and writes docs/benchmarks/20_mot17.md. Exit status 1 if an acceptance target is missed.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from campus_shared.paths import default_data_dir
from campus_tools.evaluate import EvaluationResult, evaluate_split

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "out" / "bench_20"
DOC = ROOT / "docs" / "benchmarks" / "20_mot17.md"
BENCH_PY = ROOT / ".venv-bench" / "bin" / "python"
PY = ROOT / ".venv" / "bin" / "python"

#: Acceptance targets (issue 2): above every public tracker measured, and speed against trackers ByteTrack.
TARGET_HOTA = 48.1
TARGET_IDF1 = 55.4
TARGET_LOOP_RATIO = 3.0
TARGET_PROCESS_RATIO = 2.0
#: Sequences the defaults were tuned on (train split: there is no untouched test set here).
TUNED_ON = "these 7 and PETS09 by the held-out protocol of section 25 (its held-out numbers come first)"

_FPS_RE = re.compile(r"tracker-loop throughput: ([0-9.]+) frames/s")


@dataclass(frozen=True)
class Run:
    """One whole-process run: wall seconds and the tool's own tracker-loop throughput."""

    wall_s: float
    loop_fps: float


def _rel(path: Path) -> str:
    return os.path.relpath(path, ROOT)


def _run(cmd: list[str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"failed ({proc.returncode}): {' '.join(cmd)}\n{proc.stderr}")
    return wall, proc.stdout


def _ours(split: Path, out: Path) -> Run:
    wall, stdout = _run(
        [str(PY), "-m", "campus_tools.offline", "--mot-dir", str(split), "--out-dir", str(out)]
    )
    m = _FPS_RE.search(stdout)
    if m is None:
        raise SystemExit(f"campus_tools.offline printed no throughput:\n{stdout}")
    return Run(wall, float(m.group(1)))


def _ref(tracker: str, split: Path, out: Path) -> Run:
    cmd = [str(BENCH_PY), str(ROOT / "bench" / "ref_trackers_mot17.py"), "--tracker", tracker]
    wall, stdout = _run([*cmd, "--mot-dir", str(split), "--out-dir", str(out)])
    return Run(wall, float(json.loads(stdout.strip().splitlines()[-1])["fps"]))


def _med(values: list[float]) -> float:
    return statistics.median(values)


def _fmt_runs(values: list[float], unit: str, digits: int) -> str:
    return ", ".join(f"{v:.{digits}f}" for v in values) + f" {unit}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--runs", type=int, default=int(os.environ.get("BENCH_RUNS", "3")))
    parser.add_argument("--split", type=Path, default=default_data_dir() / "mot17_train")
    args = parser.parse_args()
    split: Path = args.split
    if not BENCH_PY.is_file():
        raise SystemExit(f"{_rel(BENCH_PY)} missing: run `make bench-env` (bench/make_bench_env.sh)")
    if not split.is_dir():
        raise SystemExit(f"MOT17 train not found at {split} (run `make data`)")
    started = dt.datetime.now(dt.UTC)
    load_before = os.getloadavg()
    ours: list[Run] = []
    ref_bt: list[Run] = []
    ref_sort: list[Run] = []
    ref_bot: list[Run] = []
    for k in range(args.runs):
        # alternate the tools so that machine load hits them alike
        ours.append(_ours(split, OUT / "ours"))
        ref_bt.append(_ref("bytetrack", split, OUT / "trackers_bytetrack"))
        ref_sort.append(_ref("sort", split, OUT / "trackers_sort"))
        ref_bot.append(_ref("botsort", split, OUT / "trackers_botsort"))
        print(
            f"run {k + 1}/{args.runs}: ours {ours[-1].wall_s:.2f} s ({ours[-1].loop_fps:.0f} f/s), "
            f"trackers ByteTrack {ref_bt[-1].wall_s:.2f} s ({ref_bt[-1].loop_fps:.0f} f/s), "
            f"SORT {ref_sort[-1].wall_s:.2f} s, BoT-SORT {ref_bot[-1].wall_s:.2f} s",
            flush=True,
        )
    load_after = os.getloadavg()

    def progress(line: str) -> None:
        print("  " + line, flush=True)

    scores: dict[str, EvaluationResult] = {}
    for name, folder in (
        ("CampusTrack ByteTracker (defaults)", OUT / "ours"),
        ("trackers 2.6.1 ByteTrack", OUT / "trackers_bytetrack"),
        ("trackers 2.6.1 BoT-SORT (no CMC)", OUT / "trackers_botsort"),
        ("trackers 2.6.1 SORT", OUT / "trackers_sort"),
    ):
        print(f"scoring {name}", flush=True)
        scores[name] = evaluate_split(split, folder, progress=progress)

    ours_wall = _med([r.wall_s for r in ours])
    ref_wall = _med([r.wall_s for r in ref_bt])
    ours_fps = _med([r.loop_fps for r in ours])
    ref_fps = _med([r.loop_fps for r in ref_bt])
    loop_ratio = ours_fps / ref_fps
    process_ratio = ref_wall / ours_wall
    mine = scores["CampusTrack ByteTracker (defaults)"].combined
    checks = [
        (f"HOTA > {TARGET_HOTA}", f"{mine.hota:.2f}", mine.hota > TARGET_HOTA),
        (f"IDF1 > {TARGET_IDF1}", f"{mine.idf1:.2f}", mine.idf1 > TARGET_IDF1),
        (
            f"tracker-loop throughput >= {TARGET_LOOP_RATIO:g}x trackers ByteTrack",
            f"{loop_ratio:.2f}x",
            loop_ratio >= TARGET_LOOP_RATIO,
        ),
        (
            f"whole process <= 1/{TARGET_PROCESS_RATIO:g} of the reference script",
            f"{process_ratio:.2f}x faster",
            process_ratio >= TARGET_PROCESS_RATIO,
        ),
    ]
    lines = [
        "## 20 · MOT17 train, tracker only (FRCNN public detections)",
        "",
        f"- command: `.venv/bin/python bench/bench_20_mot17.py --runs {args.runs}` (part of `make bench`)",
        f"- date: {started:%Y-%m-%d %H:%M} UTC; machine: {platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}; load average before/after: "
        f"{load_before[0]:.2f} / {load_after[0]:.2f} (shared machine)",
        f"- data: `{_rel(split)}` (7 sequences, 5316 frames); defaults chosen on {TUNED_ON}; "
        "the numbers below are in sample",
        "- ours: `.venv/bin/python -m campus_tools.offline "
        f"--mot-dir {_rel(split)} --out-dir {_rel(OUT / 'ours')}`",
        "- reference: `.venv-bench/bin/python bench/ref_trackers_mot17.py --tracker bytetrack|botsort|sort "
        f"--mot-dir {_rel(split)} --out-dir ...` (`trackers` 2.6.1 at its defaults, frame rate from seqinfo)",
        f"- {args.runs} alternating runs of each whole process; medians below; scored with "
        "`campus_tools.evaluate` (TrackEval HOTA/CLEAR/Identity, MOT17 preprocessing)",
        "",
        "### Speed (median of the runs, same run of the machine)",
        "",
        "| tool | whole process | tracker loop | runs (process) |",
        "|---|---|---|---|",
        f"| CampusTrack ByteTracker | {ours_wall:.2f} s | {ours_fps:.0f} frames/s | "
        f"{_fmt_runs([r.wall_s for r in ours], 's', 2)} |",
        f"| trackers 2.6.1 ByteTrack | {ref_wall:.2f} s | {ref_fps:.0f} frames/s | "
        f"{_fmt_runs([r.wall_s for r in ref_bt], 's', 2)} |",
        f"| trackers 2.6.1 BoT-SORT (no CMC) | {_med([r.wall_s for r in ref_bot]):.2f} s | "
        f"{_med([r.loop_fps for r in ref_bot]):.0f} frames/s | "
        f"{_fmt_runs([r.wall_s for r in ref_bot], 's', 2)} |",
        f"| trackers 2.6.1 SORT | {_med([r.wall_s for r in ref_sort]):.2f} s | "
        f"{_med([r.loop_fps for r in ref_sort]):.0f} frames/s | "
        f"{_fmt_runs([r.wall_s for r in ref_sort], 's', 2)} |",
        "",
        f"Ratios against trackers ByteTrack: tracker loop **{loop_ratio:.2f}x** "
        f"(loop runs: ours {_fmt_runs([r.loop_fps for r in ours], 'f/s', 0)}; "
        f"reference {_fmt_runs([r.loop_fps for r in ref_bt], 'f/s', 0)}), "
        f"whole process **{process_ratio:.2f}x** faster.",
        "",
        "### Accuracy, combined over the 7 sequences",
        "",
        "| tracker | HOTA | DetA | AssA | MOTA | IDF1 | ID switches |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, res in scores.items():
        c = res.combined
        lines.append(
            f"| {name} | {c.hota:.2f} | {c.deta:.2f} | {c.assa:.2f} | {c.mota:.2f} | {c.idf1:.2f} "
            f"| {c.id_switches} |"
        )
    lines += [
        "",
        "### Per sequence (HOTA / MOTA / IDF1 / ID switches)",
        "",
        "| sequence | " + " | ".join(scores) + " |",
        "|---|" + "---|" * len(scores),
    ]
    names = [s.name for s in next(iter(scores.values())).sequences]
    for i, seq in enumerate(names):
        cells = []
        for res in scores.values():
            s = res.sequences[i]
            cells.append(f"{s.hota:.2f} / {s.mota:.2f} / {s.idf1:.2f} / {s.id_switches}")
        lines.append(f"| {seq} | " + " | ".join(cells) + " |")
    lines += ["", "### Acceptance", "", "| target | measured | met |", "|---|---|---|"]
    lines += [f"| {t} | {v} | {'yes' if ok else '**no**'} |" for t, v, ok in checks]
    DOC.parent.mkdir(parents=True, exist_ok=True)
    DOC.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    print(f"wrote {_rel(DOC)}")
    return 0 if all(ok for _, _, ok in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
