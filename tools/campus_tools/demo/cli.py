"""The demo's command line: ``python -m campus_tools.demo``."""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from campus_shared.redaction import MaskingFormatter

from campus_tools.cli import EXIT_RUNTIME, EXIT_USAGE, add_version
from campus_tools.demo.observer import print_summary
from campus_tools.demo.run import DemoError, DemoRuntimeError, run_demo

#: Web app port of the interactive demo.
DEFAULT_PORT = 8000


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m campus_tools.demo",
        description="Run the whole suite on the PETS09 clip in one process (embedded default). "
        "Interactive: serves the web app and loops the clip until Ctrl-C or SIGTERM, then prints a summary. "
        "--headless: serves nothing, plays the clip once and writes only one JSON line to stdout.",
    )
    add_version(p)
    p.add_argument("--source", type=Path, default=None, help="video file (default: the PETS09 clip)")
    p.add_argument("--gt", type=Path, default=None, help="PETS09 gt.txt for the map calibration")
    p.add_argument("--max-frames", type=int, default=None, help="stop after N frames")
    p.add_argument(
        "--headless", action="store_true", help="serve nothing; play once; one JSON summary line on stdout"
    )
    speed = p.add_mutually_exclusive_group()
    speed.add_argument("--realtime", action="store_true", help="play at the clip's rate (the default)")
    speed.add_argument(
        "--fast", action="store_true", help="play as fast as possible (frames may be dropped on the way)"
    )
    p.add_argument("--host", default="127.0.0.1", help="web app address")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help="web app port")
    p.add_argument(
        "--exit-at-end", action="store_true", help="interactive: play the clip once and stop at its end"
    )
    p.add_argument("--real", action="store_true", help="use the servers of the services' settings (env)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(MaskingFormatter("%(levelname)s %(name)s: %(message)s"))  # --real: URLs masked
    logging.basicConfig(level=logging.WARNING if args.headless else logging.INFO, handlers=[handler])
    try:
        summary = asyncio.run(run_demo(args))
    except DemoRuntimeError as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return EXIT_RUNTIME
    except DemoError as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130
    if not args.headless:
        print_summary(summary)
    print(json.dumps(summary, sort_keys=True))
    codes = summary.get("exit_codes", {})
    return 0 if isinstance(codes, dict) and not any(codes.values()) else 1
