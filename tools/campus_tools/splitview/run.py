"""The split-view run: the video's frames through both virtual cameras, their handoffs through the reid flow,
then the scores and files."""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

from campus_detector.adapters.embedder import Embedder
from campus_detector.adapters.sources import VideoFileSource
from campus_reid.adapters.memory_store import MemoryGalleryStore
from campus_reid.core.travel import TravelWindows
from campus_reid.settings import match_rule_from
from campus_shared.paths import default_models_dir

from campus_tools.cli import progress_bar
from campus_tools.motio import read_seqinfo
from campus_tools.splitview.cache import FrameCache
from campus_tools.splitview.handoffs import Counters, handle_requests, sweep_leases
from campus_tools.splitview.report import SplitReport, score, write_outputs
from campus_tools.splitview.rows import read_gt
from campus_tools.splitview.step import step_camera
from campus_tools.splitview.views import build_camera


async def run(args: argparse.Namespace) -> SplitReport:
    """Run the benchmark and write its files."""
    info = read_seqinfo(args.seqinfo)
    models: Path = args.models_dir or default_models_dir()
    fps = info.frame_rate_hz
    source = VideoFileSource(args.video, fps=fps)
    height = int(source.original_hw[0]) if hasattr(source, "original_hw") else info.im_height
    height = info.im_height or height
    aw = args.appearance_weight
    rt, mba, veto = args.entry_retries, args.min_box_frac, args.appearance_veto
    drift = args.split_on_drift
    west = build_camera("west", "east", args.west_cols, height, True, fps, models, aw, rt, mba, veto, drift)
    east = build_camera("east", "west", args.east_cols, height, False, fps, models, aw, rt, mba, veto, drift)
    east.shown = west.shown  # where each global id was last shown, over both views
    west.end_exits = east.end_exits = args.end_exits
    west.planner.born_entries = east.planner.born_entries = args.born_entries
    embedder = Embedder(models / west.config.detector.embedding_model)
    w_cols, e_cols = args.west_cols, args.east_cols
    tag = f"{args.video.stem}-{w_cols.start}-{w_cols.end}-{e_cols.start}-{e_cols.end}"
    cache = FrameCache(args.cache_dir, tag)
    store = MemoryGalleryStore()
    windows = TravelWindows() if args.learn_travel else None
    rule = replace(match_rule_from(west.config.reid), rule=args.rule)
    counters = Counters(hold=args.hold_identities)
    frames = 0
    start = time.perf_counter()
    total = source.frame_count or None
    if total is not None and args.max_frames is not None:
        total = min(total, args.max_frames)
    with source, progress_bar(args.video.name, total, enabled=not args.quiet) as advance:
        for frame in source:
            frames += 1
            advance(1)
            t_s = frame.index / fps
            cams = {"west": west, "east": east}
            for cam in (west, east):
                requests = step_camera(cam, frames, t_s, frame.image, embedder, cache)
                await handle_requests(cam, requests, store, rule, counters, frames, cams, windows)
            await sweep_leases(store, t_s, counters, frames, cams, windows)
            if args.max_frames is not None and frames >= args.max_frames:
                break
    wall = time.perf_counter() - start
    cache.save()
    report, hw, he = score(read_gt(args.gt), west, east, counters, frames, wall)
    write_outputs(args.out_dir, report, hw, he, west, east, counters)
    return report
