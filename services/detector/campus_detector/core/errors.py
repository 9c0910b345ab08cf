"""The detector package's exception type."""

from __future__ import annotations

from campus_shared.errors import CampusError


class DetectorError(CampusError):
    """A detector model, source or setting cannot be used (the message says which and why).

    A ``CampusError``: when it ends the service, the runtime logs its message as one line (no traceback)."""
