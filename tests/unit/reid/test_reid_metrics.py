"""Every stat reid puts on its status has a declared metric kind (``campus_reid.app.METRICS``): an
undeclared one would reach ``/metrics`` untyped (the deploy smoke test refuses that; this finds it without
starting the suite)."""

from __future__ import annotations

from campus_reid.app import METRICS, ReidService
from campus_reid.settings import ReidServiceSettings
from campus_shared.metrics import classify


def test_every_status_stat_has_a_declared_kind() -> None:
    svc = ReidService(ReidServiceSettings(instance="t"))
    # the per-camera refusal counters appear once a camera has one
    svc.stats.rate_limited["cam1"] += 1
    svc.stats.too_large["cam1"] += 1
    svc.stats.over_cap["cam1"] += 1
    stats = svc.status_fields().stats
    assert "handoffs_rate_limited.cam1" in stats
    undeclared = sorted(key for key in stats if classify(key, METRICS).spec is None)
    assert not undeclared, f"status stats without a metric kind in campus_reid.app.METRICS: {undeclared}"
