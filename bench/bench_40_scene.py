"""Benchmark 40: scene analytics (issue 3): cost per frame, ground-plane accuracy, counting on PETS09.

    .venv/bin/python bench/bench_40_scene.py [--runs N] [--pipeline-tracks MOT.txt]

1. Cost: ``SceneEngine.step`` with 50 person tracks walking about, 20 zones (hexagons), 20 lines and a map
   calibration, N runs (default 5) of 400 frames; the median over runs of the per-frame median, and the p95.
   Reference in the same process: the scalar reference rules (``campus_tools.scene_reference``, plain
   Python, lines and zones only) on the same paths, per frame.
2. Ground plane: a homography fitted from one PETS09-S2L1 gt foot point per cell of a 3x3 grid (and 2x2) to
   the gt world x, y; every other gt foot point mapped and compared (metres).
3. Counting: tests/scenes/pets09_walkway.json; expected counts from the gt tracks by the reference rules;
   counted by the scene engine (a) fed live by the tracker core on the public detections det_sort_frcnn,
   (b) on the full pipeline's output (``python -m campus_tools.pipeline`` on vtest.avi, run here unless
   ``--pipeline-tracks`` names its MOT file), replayed with lost tracks held as the tracker holds them.

Writes docs/benchmarks/40_scene.md. Exit status 1 if an acceptance target is missed.
"""

from __future__ import annotations

import argparse
import datetime as dt
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from campus_shared.config import CameraConfig, HomographyCalibration, Line, PointPair, Zone
from campus_shared.paths import default_data_dir
from campus_tools.motio import read_detections, read_seqinfo
from campus_tools.offline import iter_sequence
from campus_tools.scene import (
    SceneRecorder,
    ground_plane_accuracy,
    load_scene,
    read_mot_tracks,
    reference_counts,
    run_on_mot,
)
from campus_tools.scene_reference import CountSummary, count_paths
from campus_tracker.core import TrackerConfig
from campus_tracker.core.scene import SceneEngine, SceneTrack

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "out" / "bench_40"
DOC = ROOT / "docs" / "benchmarks" / "40_scene.md"
SCENE = ROOT / "tests" / "scenes" / "pets09_walkway.json"
PY = ROOT / ".venv" / "bin" / "python"

#: Acceptance targets (issue 3).
TARGET_FRAME_MS = 1.0
TARGET_MEDIAN_M = 0.5
TARGET_COUNT_TOL = 0.10
N_TRACKS, N_ZONES, N_LINES, N_FRAMES = 50, 20, 20, 400
FRAME_W, FRAME_H, FPS = 1280, 720, 10.0


def _rel(path: Path) -> str:
    return os.path.relpath(path, ROOT)


def _cost_config(rng: np.random.Generator) -> CameraConfig:
    zones = []
    for i in range(N_ZONES):
        cx, cy = rng.uniform(0.15, 0.85, 2)
        r = rng.uniform(0.05, 0.12)
        pts = [(cx + r * math.cos(a), cy + r * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 7)[:-1]]
        # 0.2 s: 3 frames at this run's 10 fps, the workload of the runs before the hysteresis was in seconds
        zones.append(Zone(name=f"zone{i}", polygon=pts, capacity=5, density_limit_ppm2=1.0, min_inside_s=0.2))
    lines = []
    for i in range(N_LINES):
        s = rng.uniform(0.05, 0.95, 2)
        e = np.clip(s + rng.normal(0.0, 0.2, 2), 0.0, 1.0)
        lines.append(Line(name=f"line{i}", start=(float(s[0]), float(s[1])), end=(float(e[0]), float(e[1]))))
    cal = HomographyCalibration(
        pairs=[
            PointPair(image=(0.0, 0.3), map_m=(0.0, 40.0)),
            PointPair(image=(1.0, 0.3), map_m=(30.0, 40.0)),
            PointPair(image=(1.0, 1.0), map_m=(18.0, 0.0)),
            PointPair(image=(0.0, 1.0), map_m=(12.0, 0.0)),
            PointPair(image=(0.5, 0.6), map_m=(15.0, 12.0)),
        ]
    )
    return CameraConfig(camera_id="bench", name="bench", zones=zones, lines=lines, map_calibration=cal)


def _walks(rng: np.random.Generator) -> np.ndarray:
    """(F, N, 2) foot points in pixels: people walking at steady speeds with jitter, bouncing at edges."""
    pos = rng.uniform([0, 200], [FRAME_W, FRAME_H], size=(N_TRACKS, 2))
    vel = rng.normal(0.0, 4.0, size=(N_TRACKS, 2))
    out = np.empty((N_FRAMES, N_TRACKS, 2))
    for f in range(N_FRAMES):
        pos = pos + vel + rng.normal(0.0, 1.5, size=pos.shape)
        for d, hi in ((0, FRAME_W), (1, FRAME_H)):
            low, high = pos[:, d] < 0, pos[:, d] > hi
            vel[low | high, d] *= -1.0
            pos[:, d] = np.clip(pos[:, d], 0.0, hi)
        out[f] = pos
    return out


def _cost_run(config: CameraConfig, feet: np.ndarray) -> tuple[list[float], float, int]:
    """Per-frame engine times (s), reference seconds per frame, events seen."""
    engine = SceneEngine(config, (FRAME_W, FRAME_H), FPS)
    frames = [
        [
            SceneTrack(i + 1, 0, (x - 20.0, y - 90.0, x + 20.0, y), 0.9)
            for i, (x, y) in enumerate(feet[f].tolist())
        ]
        for f in range(feet.shape[0])
    ]
    times = []
    n_events = 0
    for f, tracks in enumerate(frames):
        t0 = time.perf_counter()
        step = engine.step(f + 1, f / FPS, tracks)
        times.append(time.perf_counter() - t0)
        n_events += len(step.events)
    paths = [[(x / FRAME_W, y / FRAME_H) for x, y in feet[:, i].tolist()] for i in range(feet.shape[1])]
    seen_at = [[f / FPS for f in range(feet.shape[0])]] * feet.shape[1]
    t0 = time.perf_counter()
    count_paths(config, paths, times=seen_at)
    ref_per_frame = (time.perf_counter() - t0) / feet.shape[0]
    return times, ref_per_frame, n_events


def _pipeline_tracks(pets09: Path, given: Path | None) -> tuple[Path, str, float]:
    if given is not None:
        return given, f"(given) {_rel(given) if given.is_absolute() else given}", 0.0
    OUT.mkdir(parents=True, exist_ok=True)
    out = OUT / "pipeline_pets09.txt"
    cmd = [
        str(PY),
        "-m",
        "campus_tools.pipeline",
        "--source",
        str(pets09 / "vtest.avi"),
        "--seqinfo",
        str(pets09 / "seqinfo.ini"),
        "--out",
        str(out),
        "--quiet",
    ]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    shown = " ".join(_rel(Path(c)) if c.startswith("/") else c for c in cmd[1:])
    return out, f".venv/bin/python {shown}", time.perf_counter() - t0


def _ok(got: int, expected: int) -> bool:
    return abs(got - expected) <= TARGET_COUNT_TOL * max(expected, 1)


def _count_rows(expected: CountSummary, runs: dict[str, CountSummary]) -> tuple[list[str], dict[str, bool]]:
    names = list(runs)
    rows = ["| count | gt (reference rules) | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    run_ok = dict.fromkeys(names, True)
    items = [(f"line walkway, {d}", "line", d) for d in expected.line_counts["walkway"]]
    items += [(f"zone {z}, visits", "zone", z) for z in expected.zone_visits]
    for label, kind, key in items:
        exp = expected.line_counts["walkway"][key] if kind == "line" else expected.zone_visits[key]
        cells = []
        for name in names:
            c = runs[name]
            got = c.line_counts["walkway"][key] if kind == "line" else c.zone_visits[key]
            ok = _ok(got, exp)
            run_ok[name] &= ok
            cells.append(f"{got} ({(got - exp) / max(exp, 1):+.0%}){'' if ok else ' **miss**'}")
        rows.append(f"| {label} | {exp} | " + " | ".join(cells) + " |")
    return rows, run_ok


def _word(ok: bool) -> str:
    return "met" if ok else "MISSED"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="cost runs (default 5)")
    parser.add_argument(
        "--pipeline-tracks", type=Path, help="reuse this pipeline MOT output instead of running it"
    )
    args = parser.parse_args()
    started = dt.datetime.now(dt.UTC)
    load_before = os.getloadavg()

    # 1. Cost per frame.
    rng = np.random.default_rng(40)
    config = _cost_config(rng)
    feet = _walks(rng)
    medians, p95s, refs = [], [], []
    n_events = 0
    for _ in range(args.runs):
        times, ref, n_events = _cost_run(config, feet)
        medians.append(statistics.median(times) * 1e3)
        p95s.append(float(np.percentile(times, 95)) * 1e3)
        refs.append(ref * 1e3)
        print(f"cost run: median {medians[-1]:.3f} ms/frame, reference {refs[-1]:.3f} ms/frame", flush=True)
    med_ms, p95_ms, ref_ms = statistics.median(medians), statistics.median(p95s), statistics.median(refs)

    # 2. Ground plane.
    pets09 = default_data_dir() / "pets09_s2l1"
    gt = pets09 / "gt" / "gt.txt"
    info = read_seqinfo(pets09 / "seqinfo.ini")
    size = (info.im_width, info.im_height)
    acc3 = ground_plane_accuracy(gt, size, (3, 3))
    acc2 = ground_plane_accuracy(gt, size, (2, 2))
    print(f"ground plane: median {acc3.median_m:.3f} m, p95 {acc3.p95_m:.3f} m", flush=True)

    # 3. Counting.
    scene = load_scene(SCENE)
    expected = reference_counts(scene, read_mot_tracks(gt, min_conf=1.0), size, info.frame_rate_hz)
    dets = read_detections(pets09 / "det_sort_frcnn" / "det.txt")

    def tracker_core(cfg: CameraConfig) -> CountSummary:
        live = SceneRecorder(cfg, size, info.frame_rate_hz)
        for fs in iter_sequence(dets, info, TrackerConfig()):
            live.feed_tracker_step(fs.frame, fs.step)
        return live.close().counts()

    tracker_only = tracker_core(scene)
    # Sensitivity: the same with a shorter hysteresis (0.25 s: 3 frames at 7 fps), gt recounted with it too.
    short = scene.model_copy(
        update={"zones": tuple(z.model_copy(update={"min_inside_s": 0.25}) for z in scene.zones)}
    )
    expected_short = reference_counts(short, read_mot_tracks(gt, min_conf=1.0), size, info.frame_rate_hz)
    short_rows, _ = _count_rows(expected_short, {"tracker core on det_sort_frcnn": tracker_core(short)})
    pipe_path, pipe_cmd, pipe_s = _pipeline_tracks(pets09, args.pipeline_tracks)
    replay = SceneRecorder(scene, size, info.frame_rate_hz)
    run_on_mot(replay, read_mot_tracks(pipe_path))
    pipeline = replay.close().counts()
    count_rows, run_ok = _count_rows(
        expected, {"tracker core on det_sort_frcnn": tracker_only, "full pipeline (YOLOX-Nano)": pipeline}
    )
    counts_ok = run_ok["full pipeline (YOLOX-Nano)"]  # the acceptance run; the tracker core is the CI test
    load_after = os.getloadavg()

    cost_ok = med_ms < TARGET_FRAME_MS
    plane_ok = acc3.median_m < TARGET_MEDIAN_M
    lines = [
        "## 40 · Scene analytics: cost per frame, ground-plane accuracy, counting (PETS09-S2L1)",
        "",
        f"- command: `.venv/bin/python bench/bench_40_scene.py --runs {args.runs}` (part of `make bench`)",
        f"- date: {started:%Y-%m-%d %H:%M} UTC; machine: {platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}; load average before/after: "
        f"{load_before[0]:.2f} / {load_after[0]:.2f} (shared machine)",
        "",
        "### Cost per frame",
        "",
        f"`SceneEngine.step` with {N_TRACKS} person tracks, {N_ZONES} zones (hexagons with capacity and "
        f"density limits), {N_LINES} lines and a homography map calibration; {N_FRAMES} frames of people "
        f"walking with jitter ({n_events} events per run); {args.runs} runs, median over runs.",
        "Reference, same process and paths: the scalar reference rules (plain Python; lines and zones only, "
        "no map, speed, carried objects or crowding), time per frame.",
        "",
        "| | median per frame | p95 per frame | runs (median per frame) |",
        "|---|---|---|---|",
        f"| SceneEngine (all rules) | {med_ms:.3f} ms | {p95_ms:.3f} ms | "
        + ", ".join(f"{m:.3f}" for m in medians)
        + " ms |",
        f"| scalar reference (lines, zones) | {ref_ms:.3f} ms | | "
        + ", ".join(f"{r:.3f}" for r in refs)
        + " ms |",
        "",
        f"Engine **{ref_ms / med_ms:.1f}x** faster than the scalar rules; target < {TARGET_FRAME_MS:g} ms "
        f"median: **{'met' if cost_ok else 'MISSED'}**.",
        "",
        "### Ground-plane accuracy (campus map)",
        "",
        "Homography (RANSAC, `campus_shared.mapping.fit_homography`) from the gt foot point (box bottom "
        "centre, normalised) nearest each grid cell's centre to its gt world x, y (gt.txt columns 8-9, "
        "metres); every other gt foot point mapped and compared.",
        "",
        "| pairs | points checked | fit RMS | median error | p95 error | max error |",
        "|---|---|---|---|---|---|",
    ]
    for grid, acc in (("3x3", acc3), ("2x2", acc2)):
        lines.append(
            f"| {acc.pairs_used} ({grid} grid) | {acc.points_checked} | {acc.fit_rms_m:.3f} m | "
            f"{acc.median_m:.3f} m | {acc.p95_m:.3f} m | {acc.max_m:.3f} m |"
        )
    lines += [
        "",
        f"Target median < {TARGET_MEDIAN_M} m: **{'met' if plane_ok else 'MISSED'}**. This sequence's gt "
        "world points are fitted almost exactly by one homography of the gt foot points, so the errors "
        "mostly show box annotation noise; pairs clicked by an admin will be worse.",
        "",
        "### Counting on real data",
        "",
        f"Scene `{_rel(SCENE)}`: line `walkway` across the path (x = 0.45), zones `west_path` and `junction` "
        "(capacity 3), `min_inside_s` 0.8 (7 frames at 7 fps: frames 0 to 6 span 6/7 s). Expected counts: "
        "the gt tracks (conf 1) through the scalar reference rules (`python -m campus_tools.scene "
        "--reference`). Counted: the scene engine with its defaults (stitching of tracks lost a moment "
        "ago on).",
        "- tracker core: `campus_tools.offline.iter_sequence` on `det_sort_frcnn`, each `TrackerStep` fed "
        "to the engine with its `ended_ids`",
        f"- full pipeline: `{pipe_cmd}`"
        + (f" ({pipe_s:.0f} s)" if pipe_s else "")
        + ", replayed with `campus_tools.scene.run_on_mot` (lost tracks held for the tracker's buffer)",
        "",
        *count_rows,
        "",
        f"Target (full pipeline) within {TARGET_COUNT_TOL:.0%} of gt: **{_word(counts_ok)}**; tracker core "
        f"on the public detections: **{_word(run_ok['tracker core on det_sort_frcnn'])}**. "
        "`min_inside_s` = 0.8 (7 frames) was chosen on this sequence (there is no held-out one); with 0.25 s "
        "(3 frames, the default):",
        "",
        *short_rows,
    ]
    DOC.parent.mkdir(parents=True, exist_ok=True)
    DOC.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {_rel(DOC)}")
    return 0 if (cost_ok and plane_ok and counts_ok) else 1


if __name__ == "__main__":
    sys.exit(main())
