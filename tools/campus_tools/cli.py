"""What every offline tool's command line shares: exit codes, ``--version`` and the progress bar.

Exit codes, the same in every tool: 0 done, 1 a runtime failure (a video that does not decode, a model that
fails), 2 a usage error (a bad argument, a missing file, an invalid config: nothing was run). argparse
itself exits with 2 on a bad command line.

The progress bar (``rich``) goes to stderr, so stdout keeps only the tool's results (``--json``); it shows
frames done of the total, the time spent and the time left, and is left out with ``--quiet``.
"""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Callable, Iterator
from importlib.metadata import PackageNotFoundError, version

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskProgressColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

EXIT_OK = 0
EXIT_RUNTIME = 1
EXIT_USAGE = 2
#: The distribution whose version ``--version`` prints.
DISTRIBUTION = "campustrack"


class UsageError(Exception):
    """The tool was asked for something it cannot do (exit 2); the message says what to change."""


def package_version() -> str:
    """The installed CampusTrack version (``unknown`` when run from a tree that was never installed)."""
    try:
        return version(DISTRIBUTION)
    except PackageNotFoundError:
        return "unknown"


def add_version(parser: argparse.ArgumentParser) -> None:
    """``--version``: print ``PROG CampusTrack X.Y.Z`` and exit 0."""
    parser.add_argument("--version", action="version", version=f"%(prog)s (CampusTrack {package_version()})")


#: ``advance(frames_done_now)``: called once per unit of work.
Advance = Callable[[int], None]


@contextlib.contextmanager
def progress_bar(what: str, total: int | None, *, enabled: bool = True) -> Iterator[Advance]:
    """A progress bar on stderr for ``total`` units (None: unknown, no ETA); yields ``advance(n)``.

    Disabled (``--quiet``), it yields a function that does nothing."""
    if not enabled:
        yield lambda _n: None
        return
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TaskProgressColumn(),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
    )
    # stdout is left alone (a tool's results, e.g. one JSON line, go there while the bar runs on stderr)
    console = Console(stderr=True)
    with Progress(*columns, console=console, redirect_stdout=False, redirect_stderr=False) as bar:
        task = bar.add_task(what, total=total)

        def advance(n: int) -> None:
            bar.advance(task, n)

        yield advance
