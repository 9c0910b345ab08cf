"""Benchmark 30: the full pipeline on PETS09-S2L1 against a plain onnxruntime + `trackers` script.

    .venv/bin/python bench/bench_30_pets09.py [--runs 3] [--data DIR] [--models DIR]

Runs, as separate processes and interleaved (so machine load hits every variant alike), ``--runs`` times:

- ours, accuracy default: ``campus_tools.pipeline --source --seqinfo --out`` (nothing else);
- ours, edge setting: the same with ``--resize 640x360 --input-size 384x640 --threads 2``;
- ours, edge + embeddings: the edge setting with ``--scene tests/scenes/pets09_handoff.json`` (a handoff
  line across the walkway, so the embedder runs as a camera with that config runs it: issue 15 Build 5),
  with the embedder on its own thread (the pipeline's default) and in line (``--embed-in-line``; same
  tracks: which is faster on 2 cores is what the pair measures);
- ours, edge + embeddings, int8: the same scene with ``embedding_precision: int8`` (the int8 OSNet, built
  by ``campus_tools.quantize`` into the run's temporary model cache first);
- the plain reference (bench/ref_pets09_plain.py in ``.venv-bench``) at the same two settings
  (score 0.4, as the best plain script measured before).

Each process also times 100 bare ``session.run`` calls at its input size after its run (the inference
floor, measured in the same process and run). Every result file is scored with ``campus_tools.evaluate``
(MOT15 rules: gt rows with conf 1, IoU 0.5). Writes docs/benchmarks/30_pets09.md with medians.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "shared"), str(ROOT / "services" / "tracker"), str(ROOT / "services" / "detector")]

from campus_shared.paths import default_data_dir, default_models_dir  # noqa: E402
from campus_tools.evaluate import evaluate_one  # noqa: E402
from campus_tools.pipeline import DEFAULT_CAMERA  # noqa: E402

DEFAULT_HW = DEFAULT_CAMERA.detector.input_size_hw

OUT_MD = ROOT / "docs" / "benchmarks" / "30_pets09.md"
EDGE_ARGS = ["--resize", "640x360", "--input-size", "384x640", "--threads", "2"]
#: A PETS09 camera config with a handoff line: the edge runs its embedder (issue 15 Build 5).
HANDOFF_SCENE = ROOT / "tests" / "scenes" / "pets09_handoff.json"
EMBED_LABEL = "ours, edge + embeddings"
INT8_LABEL = f"{EMBED_LABEL}, int8"
#: The same runs with onnxruntime's busy-waiting threads (``--spinning``; the default is off).
EDGE_SPIN_LABEL = "ours, edge, spinning"
EMBED_SPIN_LABEL = f"{EMBED_LABEL}, spinning"
FLOOR_RUNS = 100
PLAIN_CONF = 0.4


@dataclass(frozen=True)
class Variant:
    """One process to run: a label, who runs it, the extra arguments, and whether it is timed."""

    label: str
    ours: bool
    extra: tuple[str, ...]
    timed: bool = True


def _int8_scene(tmp: Path, models: Path, data: Path) -> tuple[str, ...]:
    """Build the int8 OSNet into ``tmp/model-cache`` and write the handoff scene with ``embedding_precision:
    int8``; returns the pipeline arguments that run it."""
    cache = tmp / "model-cache"
    # in a process of its own: built here, onnx and the calibration would stay in this process's memory,
    # and every variant's peak RSS (ru_maxrss survives fork + exec on Linux) would start from it
    py = ROOT / ".venv" / "bin" / "python"
    quantize = [str(py), "-m", "campus_tools.quantize", "--models", str(models), "--data", str(data)]
    subprocess.run([*quantize, "--out", str(cache)], check=True, capture_output=True, cwd=ROOT)
    scene = json.loads(HANDOFF_SCENE.read_text(encoding="utf-8"))
    scene.setdefault("detector", {})["embedding_precision"] = "int8"
    path = tmp / "pets09_handoff_int8.json"
    path.write_text(json.dumps(scene), encoding="utf-8")
    return ("--scene", str(path), "--model-cache", str(cache))


def _variants(int8_args: tuple[str, ...]) -> list[Variant]:
    default_hw = f"{DEFAULT_HW[0]}x{DEFAULT_HW[1]}"
    embed = ("--scene", str(HANDOFF_SCENE))
    return [
        Variant("ours, default", True, ()),
        Variant(f"plain, {default_hw}", False, ("--input-size", default_hw)),
        Variant("ours, edge", True, tuple(EDGE_ARGS)),
        Variant("plain, edge", False, tuple(EDGE_ARGS)),
        Variant(EMBED_LABEL, True, (*EDGE_ARGS, *embed)),
        Variant(f"{EMBED_LABEL}, in line", True, (*EDGE_ARGS, *embed, "--embed-in-line")),
        Variant(INT8_LABEL, True, (*EDGE_ARGS, *int8_args)),
        Variant(EDGE_SPIN_LABEL, True, (*EDGE_ARGS, "--spinning")),
        Variant(EMBED_SPIN_LABEL, True, (*EDGE_ARGS, *embed, "--spinning")),
    ]


def _ablations(tracker_json: Path) -> list[Variant]:
    """Scored once, not timed: ours without the tracker's size filter (``min_box_frac`` 0)."""
    extra = ("--tracker-config", str(tracker_json))
    return [
        Variant("ours, default, min_box_frac 0", True, extra, timed=False),
        Variant("ours, edge, min_box_frac 0", True, (*EDGE_ARGS, *extra), timed=False),
    ]


def _command(v: Variant, seq: Path, out: Path, models: Path) -> list[str]:
    base = ["--source", str(seq / "vtest.avi"), "--seqinfo", str(seq / "seqinfo.ini"), "--out", str(out)]
    if v.ours:
        py = ROOT / ".venv" / "bin" / "python"
        return [str(py), "-m", "campus_tools.pipeline", *base, *v.extra, "--quiet", "--json",
                "--measure-floor", str(FLOOR_RUNS)]  # fmt: skip
    py = ROOT / ".venv-bench" / "bin" / "python"
    model = models / "yolox_nano_dynamic_hw.onnx"
    return [str(py), str(ROOT / "bench" / "ref_pets09_plain.py"), *base, "--model", str(model),
            "--conf", str(PLAIN_CONF), *v.extra, "--measure-floor", str(FLOOR_RUNS)]  # fmt: skip


def _shown(cmd: list[str], seq: Path, models: Path, out: Path) -> str:
    """The command as a reader would type it (machine paths replaced by placeholders)."""
    text = (
        " ".join(cmd).replace(str(ROOT) + "/", "").replace(str(seq), "PETS09").replace(str(models), "MODELS")
    )
    text = text.replace(str(out), "OUT.txt").replace(str(HANDOFF_SCENE), "tests/scenes/pets09_handoff.json")
    text = text.replace(str(out.parent / "pets09_handoff_int8.json"), "INT8_SCENE.json")
    text = text.replace(str(out.parent / "model-cache"), "MODEL_CACHE")
    return text.replace(" --quiet --json", "").replace(f" --measure-floor {FLOOR_RUNS}", "")


def _run(cmd: list[str]) -> tuple[dict[str, Any], float]:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=ROOT)
    elapsed = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")][-1]
    return json.loads(line), elapsed


def _fps_list(runs: list[dict[str, Any]]) -> str:
    return ", ".join(f"{float(r['fps']):.1f}" for r in runs)


def _cpu_list(runs: list[dict[str, Any]]) -> str:
    return ", ".join(f"{float(r['cpu_ms_per_frame']):.1f}" for r in runs)


def _med(values: list[float]) -> float:
    return statistics.median(values)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--runs", type=int, default=3, help="runs of each variant (median reported)")
    parser.add_argument("--data", type=Path, default=default_data_dir(), help="data folder")
    parser.add_argument("--models", type=Path, default=default_models_dir(), help="models folder")
    args = parser.parse_args()
    seq = args.data / "pets09_s2l1"
    for need in (seq / "vtest.avi", seq / "seqinfo.ini", seq / "gt" / "gt.txt"):
        if not need.is_file():
            print(f"error: {need} not found (data folder {args.data}; run `make data`)", file=sys.stderr)
            return 2
    if not (ROOT / ".venv-bench" / "bin" / "python").is_file():
        print("error: .venv-bench missing (run `make bench-env`)", file=sys.stderr)
        return 2
    load_before = os.getloadavg()[0]
    scores: dict[str, Any] = {}
    commands: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="bench30-") as tmp:
        variants = _variants(_int8_scene(Path(tmp), args.models, args.data))
        samples: dict[str, list[dict[str, Any]]] = {v.label: [] for v in variants}
        tracker_json = Path(tmp) / "min_box_frac_0.json"
        tracker_json.write_text(json.dumps({"min_box_frac": 0.0}), encoding="utf-8")
        ablations = _ablations(tracker_json)
        for v in ablations:
            samples[v.label] = []
        for run in range(args.runs):
            for v in variants + (ablations if run == 0 else []):
                out = Path(tmp) / f"{v.label.replace(', ', '_').replace(' ', '_')}_{run}.txt"
                cmd = _command(v, seq, out, args.models)
                shown = _shown(cmd, seq, args.models, out)
                commands[v.label] = shown.replace(str(tracker_json), "TRACKER.json")
                summary, elapsed = _run(cmd)
                summary["process_s"] = elapsed
                samples[v.label].append(summary)
                res = evaluate_one(seq / "gt" / "gt.txt", seq / "seqinfo.ini", out, mot15=True).combined
                key = (res.mota, res.idf1, res.hota, res.id_switches)
                if v.label in scores and scores[v.label] != key:
                    print(f"warning: {v.label}: scores differ between runs: {scores[v.label]} vs {key}")
                scores.setdefault(v.label, key)
                print(
                    f"[run {run + 1}/{args.runs}] {v.label}: MOTA {res.mota:.2f} IDF1 {res.idf1:.2f} "
                    f"{summary['fps']:.1f} FPS, steady {summary['steady_frame_ms']:.2f} ms, "
                    f"floor {summary['session_floor_ms']:.2f} ms, process {elapsed:.1f} s",
                    flush=True,
                )

    def med(label: str, field: str) -> float:
        return _med([float(s[field]) for s in samples[label]])

    def ratio(label: str) -> float:
        return _med([float(s["steady_frame_ms"]) / float(s["session_floor_ms"]) for s in samples[label]])

    def ratio_loop(label: str) -> float:
        return _med([float(s["steady_frame_ms"]) / float(s["steady_run_ms"]) for s in samples[label]])

    lines = [
        "## 30 · Full pipeline on PETS09-S2L1 (detector + tracker, one process)",
        "",
        f"- date: {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC; machine: {platform.machine()}, "
        f"{os.cpu_count()} cores (shared), Python {platform.python_version()}",
        "- command: `.venv/bin/python bench/bench_30_pets09.py` "
        f"(each variant {args.runs} times as its own process, interleaved; medians below)",
        "- data: PETS09-S2L1 `vtest.avi`, 795 frames 768x576, tracker at seqinfo's 7 fps; scored with "
        "`campus_tools.evaluate` (TrackEval, MOT15 rules: gt conf 1, IoU 0.5)",
        "- ours: `campus_tools.pipeline` with no flags, i.e. a default `CameraConfig` (the services' "
        f"defaults): YOLOX-Nano {DEFAULT_HW[0]}x{DEFAULT_HW[1]}, score {DEFAULT_CAMERA.detector.conf_thres}, "
        f"NMS {DEFAULT_CAMERA.detector.iou_thres}, the tracker's defaults (how they were chosen, and the "
        "held-out numbers: docs/BENCHMARKS.md, section 25);",
        "  plain: `bench/ref_pets09_plain.py` (onnxruntime + `trackers` 2.6.1 ByteTrack defaults, "
        f"score {PLAIN_CONF})",
        "- floor: median of 100 bare `session.run` calls at the same input, in the same process after its "
        "run; in-loop session.run: median of the `session.run` calls inside the frame loop; steady: median "
        "per-frame time (decode + detect + track) after 10 warm-up frames",
        f"- load average (1 min) {load_before:.1f} before the run and {os.getloadavg()[0]:.1f} at its end "
        "(the benchmark's own processes keep about 2 busy; more means other jobs shared the 2 cores): "
        "absolute "
        "times swing between runs; compare ratios",
        "",
        "| variant | MOTA | IDF1 | HOTA | IDsw | FPS | steady ms/frame | session.run floor ms "
        "| steady / floor | in-loop session.run ms | steady / in-loop run | whole process s | peak RSS MiB |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for v in variants + ablations:
        mota, idf1, hota, idsw = scores[v.label]
        if not v.timed:
            lines.append(f"| {v.label} (scores only) | {mota:.2f} | {idf1:.2f} | {hota:.2f} | {idsw} |"
                         " | | | | | | | |")  # fmt: skip
            continue
        lines.append(
            f"| {v.label} | {mota:.2f} | {idf1:.2f} | {hota:.2f} | {idsw} | {med(v.label, 'fps'):.1f} | "
            f"{med(v.label, 'steady_frame_ms'):.2f} | {med(v.label, 'session_floor_ms'):.2f} | "
            f"{ratio(v.label):.2f} | {med(v.label, 'steady_run_ms'):.2f} | {ratio_loop(v.label):.2f} | "
            f"{med(v.label, 'process_s'):.1f} | {med(v.label, 'peak_rss_mb'):.0f} |"
        )
    labels = [v.label for v in variants]
    fps_ratio_default = _med(
        [
            float(a["fps"]) / float(b["fps"])
            for a, b in zip(samples[labels[0]], samples[labels[1]], strict=True)
        ]
    )
    fps_ratio_edge = _med(
        [
            float(a["fps"]) / float(b["fps"])
            for a, b in zip(samples[labels[2]], samples[labels[3]], strict=True)
        ]
    )

    def process_ms_per_frame(run: dict[str, Any]) -> float:
        # whole process, start-up included, without the floor measurement it does after its run
        floor_s = (FLOOR_RUNS + 1) * float(run["session_floor_ms"]) / 1000.0
        return (float(run["process_s"]) - floor_s) * 1000.0 / float(run["frames"])

    ours_edge, plain_edge = samples[labels[2]], samples[labels[3]]
    process_ratio_edge = _med([process_ms_per_frame(r) / float(r["session_floor_ms"]) for r in ours_edge])
    process_ratio_edge_plain_floor = _med(
        [
            process_ms_per_frame(a) / float(b["session_floor_ms"])
            for a, b in zip(ours_edge, plain_edge, strict=True)
        ]
    )
    m_default, m_edge = scores[labels[0]], scores[labels[2]]
    edge_ratio = ratio(labels[2])
    rss = max(med(labels[0], "peak_rss_mb"), med(labels[2], "peak_rss_mb"))
    rss_embed = med(EMBED_LABEL, "peak_rss_mb")
    fps_edge, fps_embed = med(labels[2], "fps"), med(EMBED_LABEL, "fps")
    m_embed = scores[EMBED_LABEL]
    m_int8 = scores[INT8_LABEL]

    def spin_ratio(sleeping: str, spinning: str) -> float:
        return _med(
            [
                float(a["fps"]) / float(b["fps"])
                for a, b in zip(samples[sleeping], samples[spinning], strict=True)
            ]
        )

    def met(ok: bool) -> str:
        return "yes" if ok else "**no**"

    lines += [
        "",
        "| target (issue 2) | measured | met |",
        "|---|---|---|",
        f"| default: MOTA >= 82, IDF1 >= 80 | {m_default[0]:.2f} / {m_default[1]:.2f} "
        f"| {met(m_default[0] >= 82 and m_default[1] >= 80)} |",
        f"| default: at least as fast as the plain script (FPS ratio) | {fps_ratio_default:.2f}x "
        f"| {met(fps_ratio_default >= 1.0)} |",
        f"| edge: MOTA >= 80, IDF1 >= 75 | {m_edge[0]:.2f} / {m_edge[1]:.2f} "
        f"| {met(m_edge[0] >= 80 and m_edge[1] >= 75)} |",
        f"| edge: steady per-frame <= 1.3x bare session.run | {edge_ratio:.2f}x | {met(edge_ratio <= 1.3)} |",
        "| edge: whole process per frame (start-up included) <= 1.4x bare session.run (the check's "
        f"allowance) | {process_ratio_edge:.2f}x our floor, {process_ratio_edge_plain_floor:.2f}x the plain "
        f"script's floor (its own session) | {met(process_ratio_edge <= 1.4)} |",
        f"| detector process peak RSS < 300 MiB | {rss:.0f} MiB | {met(rss < 300)} |",
        f"| edge: >= 50 FPS (issue 15) | {fps_edge:.1f} | {met(fps_edge >= 50)} |",
        f"| edge + embeddings: >= 30 FPS (issue 15) | {fps_embed:.1f} | {met(fps_embed >= 30)} |",
        f"| edge + embeddings: peak RSS < 300 MiB | {rss_embed:.0f} MiB | {met(rss_embed < 300)} |",
        f"| edge + embeddings, int8 OSNet: >= 30 FPS (for comparison) | {med(INT8_LABEL, 'fps'):.1f} | "
        f"{met(med(INT8_LABEL, 'fps') >= 30)} |",
        "",
        f"- ours / plain FPS at the default input ({labels[1].split(', ')[1]}): {fps_ratio_default:.2f}x "
        "(median of per-run ratios)",
        f"- ours / plain FPS at the edge setting: {fps_ratio_edge:.2f}x",
        "- onnxruntime threads that sleep between operators (the default) against busy-waiting ones "
        f"(`--spinning`), FPS ratio: {spin_ratio(labels[2], EDGE_SPIN_LABEL):.2f}x at the edge, "
        f"{spin_ratio(EMBED_LABEL, EMBED_SPIN_LABEL):.2f}x at the edge with embeddings (median of per-run "
        "ratios; the floor is measured on the run's own session, so with sleeping threads it is a sleeping "
        "session's)",
        f"- ours, edge: steady per-frame time / bare session.run = {ratio(labels[2]):.2f} against the floor "
        f"measured after the run, {ratio_loop(labels[2]):.2f} against the session.run calls inside the loop "
        "(same load as the frames; target <= 1.3)",
        f"- edge + embeddings: MOTA {m_embed[0]:.2f} / IDF1 {m_embed[1]:.2f}; "
        f"{med(EMBED_LABEL, 'embeddings'):.0f} embeddings in the clip; process CPU per frame "
        f"{med(EMBED_LABEL, 'cpu_ms_per_frame'):.1f} ms vs {med(labels[2], 'cpu_ms_per_frame'):.1f} ms at "
        "the edge without embeddings (CPU time of every thread: less load-sensitive than FPS; with "
        "`--spinning` it includes the threads' busy-wait); the embedder runs on its own thread, "
        "overlapping the next frame's detection, and the scene (the line's counting) runs too",
        f"- edge + embeddings, int8 OSNet: MOTA {m_int8[0]:.2f} / IDF1 {m_int8[1]:.2f}; "
        f"process CPU per frame {med(INT8_LABEL, 'cpu_ms_per_frame'):.1f} ms (`INT8_SCENE.json` = the "
        'handoff scene with `"detector": {"embedding_precision": "int8"}`, `MODEL_CACHE` = where '
        "`campus_tools.quantize` built it for this run)",
        "- CPU per frame, per run (ms): "
        + "; ".join(f"{lb}: {_cpu_list(samples[lb])}" for lb in (labels[2], EMBED_LABEL, INT8_LABEL)),
        "- per-run samples (FPS): " + "; ".join(f"{lb}: {_fps_list(samples[lb])}" for lb in labels),
        "",
        "The `min_box_frac 0` rows show the scores without the tracker's size filter "
        '(`TRACKER.json` = `{"min_box_frac": 0.0}`): the smallest boxes are the far-away people outside '
        "PETS09's annotated area (gt conf 0), which MOT15 scoring counts as false positives.",
        "",
        "Commands:",
        "",
        *[f"- {label}: `{cmd}`" for label, cmd in commands.items()],
        "",
    ]
    OUT_MD.parent.mkdir(parents=True, exist_ok=True)
    OUT_MD.write_text("\n".join(lines), encoding="utf-8")
    print(f"wrote {OUT_MD.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
