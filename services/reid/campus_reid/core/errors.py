"""The reid package's exception type."""

from __future__ import annotations

from campus_shared.errors import CampusError


class ReidError(CampusError):
    """A re-identification input, setting or store cannot be used (the message says which and why)."""
