"""What the browser tests share: the Debian Chromium they drive and where their screenshots go."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from campus_shared.paths import REPO_ROOT

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-dev-shm-usage",
]
#: Where the pages' screenshots go: docs/screenshots when CAMPUS_SCREENSHOTS=1 (`make screenshots`), else a
#: temporary folder, so `make test` leaves the tracked pictures alone.
SCREENSHOTS = (
    REPO_ROOT / "docs" / "screenshots"
    if os.environ.get("CAMPUS_SCREENSHOTS") == "1"
    else Path(tempfile.gettempdir()) / "campus-screenshots"
)
