"""``python -m campus_reid``: the cross-camera re-identification service (see ``--help``)."""

from __future__ import annotations

import sys

from campus_shared.runtime import service_main

from campus_reid.app import ReidService
from campus_reid.settings import ReidServiceSettings


def _check(settings: ReidServiceSettings) -> list[str]:
    problems = []
    if not settings.redis_url.get_secret_value().startswith(("redis://", "rediss://", "unix://")):
        problems.append(f"CAMPUS_REID_REDIS_URL is not a redis:// URL: '{settings.redis_url}'")
    if settings.share_group is not None and not settings.share_group.replace("-", "").isalnum():
        problems.append(f"CAMPUS_REID_SHARE_GROUP must be letters, digits and '-': {settings.share_group!r}")
    return problems


def main() -> int:
    """Entry point."""
    return service_main(
        "reid",
        "Cross-camera re-identification: exit galleries in Redis, entries matched, identities published.",
        ReidServiceSettings,
        ReidService,
        _check,
    )


if __name__ == "__main__":
    sys.exit(main())
