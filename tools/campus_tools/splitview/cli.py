"""The split-view benchmark's command line: ``python -m campus_tools.splitview``."""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from campus_reid.core.errors import ReidError
from campus_tracker.core.handoff import DEFAULT_BORN_ENTRIES, DEFAULT_ENTRY_RETRIES

from campus_tools.cli import add_version
from campus_tools.splitview.family import geometries, markdown_table, parse_geometry, summarise
from campus_tools.splitview.report import SplitReport
from campus_tools.splitview.run import run
from campus_tools.splitview.views import SPLIT_APPEARANCE_VETO, SPLIT_APPEARANCE_WEIGHT, Cols, parse_cols

#: The help's description (the first line of the package's documentation).
DESCRIPTION = (
    "The split-view handoff benchmark: two virtual cameras cut from one video, linked by re-identification."
)


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's options."""
    p = argparse.ArgumentParser(prog="python -m campus_tools.splitview", description=DESCRIPTION)
    add_version(p)
    p.add_argument("--video", type=Path, required=True, help="the video (PETS09-S2L1 vtest.avi)")
    p.add_argument("--gt", type=Path, required=True, help="MOTChallenge gt.txt of the video")
    p.add_argument("--seqinfo", type=Path, required=True, help="seqinfo.ini (frame rate, size)")
    p.add_argument("--west-cols", type=parse_cols, default=Cols(0, 352), help="west view columns A:B")
    p.add_argument("--east-cols", type=parse_cols, default=Cols(416, 768), help="east view columns A:B")
    p.add_argument(
        "--geometry",
        action="append",
        default=None,
        metavar="WEST|EAST",
        help="run these geometries in turn instead of --west-cols/--east-cols (repeatable; 'family' = the "
        "eight of the family, held out first); writes DIR/<geometry>/ per geometry and DIR/family.json, "
        "DIR/family.md (every geometry, the median and the worst)",
    )
    p.add_argument("--max-frames", type=int, default=None, help="stop after N frames")
    p.add_argument("--models-dir", type=Path, default=None, help="models folder (default: the shared one)")
    p.add_argument("--out-dir", type=Path, required=True, help="folder for west.txt, east.txt, report.json")
    p.add_argument(
        "--rule",
        choices=("topk_margin", "seed"),
        default="topk_margin",
        help="matching rule: top-k mean with margin (default) or the seed's mean/median/mode thresholds",
    )
    p.add_argument(
        "--learn-travel",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="travel-time windows learned from confirmed handoffs per line pair, as the reid service "
        "does (default on; --no-learn-travel: only the camera config's window)",
    )
    p.add_argument(
        "--hold-identities",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="an entry whose best candidate's identity a live track still holds waits until that track "
        "ended (default on)",
    )
    p.add_argument(
        "--split-on-drift",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="a track whose new embedding samples the reid rule would not match to its earlier ones gets "
        "a fresh identity there, as the tracker does (campus_tracker.core.drift; default on)",
    )
    p.add_argument(
        "--end-exits",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="a track that ends past the handoff line without having crossed it (first seen there) is "
        "handed off as an exit when it ends, as the tracker does (default on)",
    )
    p.add_argument(
        "--born-entries",
        action=argparse.BooleanOptionalAction,
        default=DEFAULT_BORN_ENTRIES,
        help="a track first seen past the handoff line (it came in from the far side) is held as an entry "
        f"from its first frame (HandoffPlanner(born_entries=...); default {DEFAULT_BORN_ENTRIES})",
    )
    p.add_argument(
        "--appearance-weight",
        type=float,
        default=None,
        help="weight of the tracker's appearance cost (BoT-SORT style; 0 = IoU only; default: the camera "
        f"config's, {SPLIT_APPEARANCE_WEIGHT})",
    )
    p.add_argument(
        "--appearance-veto",
        type=float,
        default=None,
        help="tracker appearance veto: cosine distance / 2 above which a track and a detection never match "
        f"(1.0 = off; default: the camera config's, {SPLIT_APPEARANCE_VETO})",
    )
    p.add_argument(
        "--min-box-frac",
        type=float,
        default=None,
        help="tracker min_box_frac: boxes below this fraction of the view's area are dropped (default: the "
        "camera config's)",
    )
    p.add_argument(
        "--entry-retries",
        type=int,
        default=DEFAULT_ENTRY_RETRIES,
        help="times an entry that got no identity is sent again with newer samples (the tracker's default)",
    )
    p.add_argument(
        "--cache-dir",
        type=Path,
        default=None,
        help="keep detections and embeddings here for faster reruns (development; embedding costs then "
        "count only the crops computed in this run)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    return p


def _line(report: SplitReport) -> str:
    """One line of a run's scores."""
    return (
        f"handoff_precision={report.handoff_precision:.3f} handoff_recall={report.handoff_recall:.3f} "
        f"pair_precision={report.pair_precision:.3f} person_link_recall={report.person_link_recall:.3f} "
        f"repeated_frame_ids={report.repeated_frame_ids} "
        f"global_idf1={report.global_idf1:.3f} idf1_no_reid={report.idf1_no_reid:.3f} "
        f"handoffs_predicted={report.handoffs_predicted} handoffs_true={report.handoffs_true} "
        f"handoffs_correct={report.handoffs_correct} pairs={report.pairs}/{report.pairs_right} right "
        f"link_precision={report.link_precision:.3f} link_recall={report.link_recall:.3f} "
        f"links={report.links}/{report.links_right} right "
        f"frames={report.frames} wall_s={report.wall_s:.1f} embed_ms_per_crop={report.embed_ms_per_crop:.2f}"
    )


def geometry_dir(geometry: str) -> str:
    """A geometry's folder name: ``0:352|416:768`` -> ``0-352_416-768``."""
    return geometry.replace(":", "-").replace("|", "_")


def run_family(args: argparse.Namespace, family: list[str]) -> int:
    """Run every geometry in turn, then write and print the family summary; 0 when all pass."""
    out_dir: Path = args.out_dir
    reports: dict[str, dict[str, object]] = {}
    for g in family:
        west, east = parse_geometry(g)
        sub = argparse.Namespace(**{**vars(args), "west_cols": west, "east_cols": east})
        sub.out_dir = out_dir / geometry_dir(g)
        report = asyncio.run(run(sub))
        print(f"{g}: {_line(report)}", flush=True)
        reports[g] = json.loads((sub.out_dir / "report.json").read_text(encoding="utf-8"))
    summary = summarise(reports)
    (out_dir / "family.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
    table = markdown_table(summary)
    (out_dir / "family.md").write_text("\n".join(table) + "\n", encoding="utf-8")
    print("\n".join(table))
    return 0 if summary["passes"] else 2


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point (with ``--geometry``: exit 2 when a geometry misses the acceptance)."""
    p = build_parser()
    args = p.parse_args(argv)
    if args.east_cols.start < args.west_cols.end:
        p.error("--east-cols must start at or after the end of --west-cols")
    try:
        family = geometries(args.geometry) if args.geometry else None
    except argparse.ArgumentTypeError as exc:
        p.error(str(exc))
    try:
        if family is not None:
            return run_family(args, family)
        report = asyncio.run(run(args))
    except ReidError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(_line(report))
    return 0
