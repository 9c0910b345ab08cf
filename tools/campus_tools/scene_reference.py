"""A plain, scalar re-statement of the counting rules (line crossings and zone visits), track by track.

It exists to compute expected counts from ground-truth tracks and to cross-check the vectorised
:class:`SceneEngine` (the tests compare them on random paths). It shares no code with the engine's rules:
point-in-polygon, side of line and the crossing / hysteresis state machines are written out again here with
plain floats. Slow (Python loops); not for the live path.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from campus_shared.config import CameraConfig, Line, Zone

Point = tuple[float, float]


@dataclass(frozen=True, slots=True)
class CountSummary:
    """Crossings per line and direction name, and zone visits (confirmed entries) per zone."""

    line_counts: Mapping[str, Mapping[str, int]]
    zone_visits: Mapping[str, int]

    def as_dict(self) -> dict[str, dict[str, dict[str, int]] | dict[str, int]]:
        """Plain nested dicts (JSON-ready)."""
        return {
            "line_counts": {k: dict(v) for k, v in self.line_counts.items()},
            "zone_visits": dict(self.zone_visits),
        }


def inside_polygon(p: Point, polygon: Sequence[Point]) -> bool:
    """Even-odd rule for one point (same convention as ``campus_shared.geometry.points_in_polygon``)."""
    x, y = p
    inside = False
    n = len(polygon)
    for i in range(n):
        x1, y1 = polygon[i]
        x2, y2 = polygon[(i + 1) % n]
        if (y1 > y) != (y2 > y):
            x_cross = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if x < x_cross:
                inside = not inside
    return inside


def side_distance(p: Point, line: Line) -> float:
    """Signed distance of ``p`` to the line (positive on the right looking from start to end; y down)."""
    (sx, sy), (ex, ey) = line.start, line.end
    dx, dy = ex - sx, ey - sy
    return float((dx * (p[1] - sy) - dy * (p[0] - sx)) / (dx * dx + dy * dy) ** 0.5)


def _position_on_line(p: Point, line: Line) -> float:
    (sx, sy), (ex, ey) = line.start, line.end
    dx, dy = ex - sx, ey - sy
    return float(((p[0] - sx) * dx + (p[1] - sy) * dy) / (dx * dx + dy * dy))


def line_crossings(path: Sequence[Point], line: Line) -> list[str]:
    """The crossing direction keys (``left_to_right`` / ``right_to_left``) of one anchor path over a line."""
    settled = 0
    ok = False
    prev: tuple[Point, float] | None = None
    out: list[str] = []
    for p in path:
        d = side_distance(p, line)
        if prev is not None and (prev[1] >= 0.0) != (d >= 0.0):  # on the line = right side
            (px, py), pd = prev
            a = pd / (pd - d)
            meet = (px + a * (p[0] - px), py + a * (p[1] - py))
            ok = 0.0 <= _position_on_line(meet, line) <= 1.0
        side = 1 if d >= line.min_travel_norm else (-1 if d <= -line.min_travel_norm else 0)
        if side != 0:
            if settled != 0 and side != settled and ok:
                out.append("left_to_right" if side > 0 else "right_to_left")
            if side != settled:
                ok = False
            settled = side
        prev = (p, d)
    return out


def zone_visits(path: Sequence[Point], times: Sequence[float], zone: Zone) -> int:
    """Confirmed entries of one anchor path (seen at ``times``, seconds) into a zone: the new answer must hold
    from its first sighting to the current one for ``min_inside_s`` (a microsecond of slack)."""
    if len(times) != len(path):
        raise ValueError(f"a path of {len(path)} points needs as many times, got {len(times)}")
    inside = False
    since: float | None = None  # time of the first sighting that disagrees with ``inside``
    visits = 0
    polygon = [(float(x), float(y)) for x, y in zone.polygon]
    for p, t in zip(path, times, strict=True):
        raw = inside_polygon(p, polygon)
        if raw == inside:
            since = None
            continue
        if since is None:
            since = t
        if t - since >= zone.min_inside_s - 1e-6:
            inside = raw
            since = None
            visits += int(raw)
    return visits


def count_paths(
    config: CameraConfig,
    foot_paths: Iterable[Sequence[Point]],
    center_paths: Iterable[Sequence[Point]] | None = None,
    times: Iterable[Sequence[float]] | None = None,
) -> CountSummary:
    """Counts over person tracks given as anchor paths (normalised image points, one per frame seen).

    ``center_paths`` (box centres, same order) are needed only for zones with ``anchor="center"``; ``times``
    (seconds, one per point, same order) only for zones, whose hysteresis is in seconds.
    """
    feet = [list(p) for p in foot_paths]
    seen_at = [list(t) for t in times] if times is not None else None
    centers = [list(p) for p in center_paths] if center_paths is not None else None
    lines: dict[str, dict[str, int]] = {}
    for ln in config.lines:
        c = {ln.directions.left_to_right: 0, ln.directions.right_to_left: 0}
        for path in feet:
            for key in line_crossings(path, ln):
                c[getattr(ln.directions, key)] += 1
        lines[ln.name] = c
    zones: dict[str, int] = {}
    for z in config.zones:
        if z.anchor == "center":
            if centers is None:
                raise ValueError(f"zone {z.name!r} uses the box centre: give center_paths")
            paths = centers
        else:
            paths = feet
        if seen_at is None:
            raise ValueError(f"zone {z.name!r} has a hysteresis in seconds: give times")
        zones[z.name] = sum(zone_visits(path, t, z) for path, t in zip(paths, seen_at, strict=True))
    return CountSummary(lines, zones)
