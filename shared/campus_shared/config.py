"""``CameraConfig``: the human-written configuration of one camera, the document the config service stores.

Every field of the seed system's camera config file has a home here (see ``SEED_FIELD_MAP`` and
docs/CONFIG.md). The model forbids unknown fields, so a typo is rejected with the field's location; geometry
is typed and checked (points in [0, 1], polygons with at least 3 points and no self-intersection).

Coordinates: image points are normalised ``(x, y)`` in [0, 1] of the frame (x right, y down); map points are
metres in the campus frame.
"""

from __future__ import annotations

import hashlib
import re
from typing import Annotated, Any, Literal, Self

from pydantic import (
    AfterValidator,
    AwareDatetime,
    BaseModel,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)

from campus_shared import bounds as b
from campus_shared.sources import source_kind, source_problem
from campus_shared.validation import polygon_problem

#: Identifiers that end up in MQTT topics and InfluxDB tags: lower case, no separators or wildcards.
ID_PATTERN = r"^[a-z0-9][a-z0-9_-]{0,62}$"
_ID_RE = re.compile(ID_PATTERN)

CameraId = Annotated[str, Field(pattern=ID_PATTERN, description="lower-case id: letters, digits, _ and -")]
#: The immutable id of a zone or line (unique within its camera; same alphabet as camera ids).
ElementId = Annotated[
    str,
    Field(
        pattern=ID_PATTERN, description="immutable id (unique within the camera); the name is only a label"
    ),
]
#: Characters of a name that do not go into a generated id.
_SLUG_UNSAFE = re.compile(r"[^a-z0-9_-]+")
#: Longest slug part of a generated id that had to be shortened (the id adds ``_`` and 6 hex digits).
_SLUG_MAX = 48


def element_id(name: str) -> str:
    """The id a zone or line called ``name`` gets when its document has none.

    The name in lower case with every run of characters outside ``[a-z0-9_-]`` replaced by ``_``; when
    anything had to change, ``_`` and 6 hex digits of the name's SHA-1 follow, so two names never share an
    id (``"gate"`` -> ``gate``, ``"Main Plaza"`` -> ``main_plaza_a77103``). This is the slug the Home
    Assistant entities of earlier releases were named by, so their ``unique_id`` stays. A slug that cannot
    be an id (too long, or not starting with a letter or digit) is shortened and always gets the hash.

    Deterministic, so a stored document without ids (migrated by ``doc_migrations``) and an association
    that named the line (``LineRef`` with ``line``) arrive at the same id; names are unique within a
    camera, so these ids are too. Ids are kept from then on: a rename changes only the name.
    """
    cleaned = name.strip()
    slug = _SLUG_UNSAFE.sub("_", cleaned.lower()).strip("_") or "x"
    digest = hashlib.sha1(cleaned.encode("utf-8")).hexdigest()[:6]
    candidate = slug if slug == cleaned else f"{slug}_{digest}"
    if _ID_RE.match(candidate):
        return candidate
    short = slug.lstrip("_-")[:_SLUG_MAX].rstrip("_-") or "x"
    return f"{short}_{digest}"


Name = Annotated[str, Field(min_length=1, max_length=80)]
UnitFloat = Annotated[float, Field(ge=0.0, le=1.0)]
PointNorm = tuple[UnitFloat, UnitFloat]
MapMetres = Annotated[float, Field(ge=-b.MAP_MAX_ABS_M, le=b.MAP_MAX_ABS_M)]
PointMap = tuple[MapMetres, MapMetres]
FrameSide = Annotated[int, Field(ge=b.FRAME_SIDE_MIN_PX, le=b.FRAME_SIDE_MAX_PX)]
InputSide = Annotated[
    int, Field(ge=b.INPUT_SIDE_MIN_PX, le=b.INPUT_SIDE_MAX_PX, multiple_of=b.INPUT_SIDE_STEP_PX)
]
ClassId = Annotated[int, Field(ge=0, lt=b.MAX_CLASS_COUNT)]
Duration = Annotated[float, Field(ge=0.0, le=b.MAX_DURATION_S)]


def _check_polygon(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    problem = polygon_problem(points)
    if problem is not None:
        raise ValueError(problem)
    return points


PolygonNorm = Annotated[
    list[PointNorm], Field(max_length=b.MAX_POLYGON_POINTS), AfterValidator(_check_polygon)
]

#: COCO ids of the seed's classes: person, backpack, handbag, suitcase.
SEED_CLASSES = (0, 24, 26, 28)
PERSON_CLASS = 0
CARRIED_CLASSES = (24, 26, 28)


class _Strict(BaseModel):
    # NaN and Infinity are refused everywhere (JSON has neither; stored they would come back as null).
    model_config = ConfigDict(frozen=True, extra="forbid", str_strip_whitespace=True, allow_inf_nan=False)


class DetectorSettings(_Strict):
    """Detector stage. Thresholds trade recall (low) against false people (high)."""

    model: str = Field(
        "yolox_nano_dynamic_hw.onnx", description="detector file in the models folder (seed: weights)"
    )
    input_size_hw: tuple[InputSide, InputSide] = Field(
        (576, 768),
        description="network input height, width in pixels: 64 to 1280 in multiples of 32; models with a "
        "fixed input (bounds.DETECTOR_MODELS) run at theirs (seed: img_size)",
    )
    conf_thres: float = Field(0.2, ge=0.0, le=1.0, description="minimum detection score (seed: conf_thres)")
    iou_thres: float = Field(0.55, gt=0.0, le=1.0, description="NMS IoU (seed: iou_thres)")
    classes: tuple[ClassId, ...] = Field(
        SEED_CLASSES,
        max_length=b.MAX_CLASS_COUNT,
        description="COCO class ids to keep, below the model's class count (seed: classes)",
    )
    cmc_method: Literal["none", "sparse_flow"] = Field(
        "none",
        description="camera motion compensation sent to the tracker; the seed's 'orb' maps to 'sparse_flow'",
    )
    embed_every_s: float = Field(
        0.7,
        ge=0.0,
        le=600.0,
        description="an appearance embedding per region of the frame at most every this many seconds of "
        "video (frame index / fps; 0.7: every 5th frame at 7 fps, every 21st at 30 fps; 0: every frame)",
    )
    embedding_model: str = Field("osnet_x0_25_msmt17.onnx", description="ReID embedder in the models folder")
    max_embeddings_per_frame: int = Field(
        8, ge=0, le=256, description="embedding budget per frame (embeddings run only with a handoff line)"
    )
    embedding_precision: Literal["fp32", "int8"] = Field(
        "fp32",
        description="the embedder's weights: fp32 (the shipped file) or int8 (built on the box by "
        "`make models-int8`; when it is missing the box runs fp32 and logs it once); same vectors' space",
    )

    @field_validator("model")
    @classmethod
    def _shipped_detector(cls, value: str) -> str:
        problem = b.detector_model_problem(value)
        if problem is not None:
            raise ValueError(problem)
        return value

    @field_validator("embedding_model")
    @classmethod
    def _shipped_embedder(cls, value: str) -> str:
        problem = b.embedding_model_problem(value)
        if problem is not None:
            raise ValueError(problem)
        return value

    @field_validator("embedding_precision")
    @classmethod
    def _precision_of_the_embedder(cls, value: str, info: ValidationInfo) -> str:
        model = info.data.get("embedding_model")
        if isinstance(model, str):  # absent when the model itself failed: its own error says why
            problem = b.embedding_precision_problem(value, model)
            if problem is not None:
                raise ValueError(problem)
        return value

    @field_validator("classes", mode="before")
    @classmethod
    def _not_too_many_classes(cls, value: object) -> object:
        # before the items: 100 000 bad ids would otherwise be 100 000 errors in one answer
        if isinstance(value, list | tuple) and len(value) > b.MAX_CLASS_COUNT:
            raise ValueError(f"at most {b.MAX_CLASS_COUNT} class ids, got {len(value)}")
        return value

    @field_validator("classes")
    @classmethod
    def _classes_of_the_model(cls, value: tuple[int, ...], info: ValidationInfo) -> tuple[int, ...]:
        if not value:
            raise ValueError("at least one class id")
        model = info.data.get("model")
        if isinstance(model, str):  # absent when the model itself failed: its own error says why
            problem = b.classes_problem(value, model)
            if problem is not None:
                raise ValueError(problem)
        return value

    @property
    def effective_input_hw(self) -> tuple[int, int]:
        """The network input the detector runs at (the model's fixed size, else ``input_size_hw``)."""
        return b.input_size_for(self.model, self.input_size_hw)


Fraction = Annotated[float, Field(ge=0.0, le=1.0)]
NonNegative = Annotated[float, Field(ge=0.0)]
KalmanWeight = Annotated[float, Field(ge=0.0, le=b.MAX_KALMAN_WEIGHT)]


class TrackerSettings(_Strict):
    """Tracker stage (ByteTrack two-stage association): overrides of ``campus_tracker.core.TrackerConfig``.

    Every field left ``None`` takes the tracker's tuned default (documented in the tracker core and in
    docs/CONFIG.md), so the defaults live in one place. Field names are the core's; a test keeps them equal.
    """

    track_high_thresh: Fraction | None = Field(None, description="first-stage association score")
    track_low_thresh: Fraction | None = Field(None, description="second-stage (low score) minimum")
    new_track_thresh: Fraction | None = Field(None, description="score needed to start a new track")
    match_thresh: Annotated[float, Field(gt=0.0, le=1.0)] | None = Field(
        None, description="first-stage cost gate"
    )
    low_match_thresh: Annotated[float, Field(gt=0.0, le=1.0)] | None = Field(
        None, description="second-stage gate"
    )
    unconfirmed_match_thresh: Annotated[float, Field(gt=0.0, le=1.0)] | None = Field(
        None, description="gate for one-frame-old tracks"
    )
    track_buffer_s: Annotated[float, Field(ge=0.0, le=600.0)] | None = Field(
        None, description="how long a lost track is kept, seconds"
    )
    aspect_ratio_thresh: Annotated[float, Field(gt=0.0, le=b.MAX_ASPECT_RATIO)] | None = Field(
        None, description="w/h above: not a person"
    )
    min_box_frac: Fraction | None = Field(
        None, description="person boxes smaller than this fraction of the frame's area are dropped"
    )
    fuse_score: bool | None = Field(None, description="multiply IoU by the detection score")
    nsa_kalman: bool | None = Field(None, description="confidence-scaled Kalman measurement noise")
    std_weight_position: KalmanWeight | None = Field(None, description="Kalman position noise per frame")
    std_weight_velocity: KalmanWeight | None = Field(None, description="Kalman velocity noise per frame")
    kalman_fps_scaling: Annotated[float, Field(ge=0.0, le=2.0)] | None = Field(
        None, description="Kalman noise scales with (30 / fps) to this power (0: per frame at any rate)"
    )
    output_box: Literal["detection", "kalman"] | None = Field(None, description="box a matched track reports")
    duplicate_iou_thresh: Annotated[float, Field(gt=0.0, le=1.0)] | None = Field(
        None, description="tracked/lost pairs above this IoU are duplicates"
    )
    appearance_weight: Fraction | None = Field(None, description="weight of the appearance cost (0: off)")
    appearance_thresh: Annotated[float, Field(ge=0.0, le=2.0)] | None = Field(
        None, description="cosine distance above: no appearance help"
    )
    proximity_thresh: Annotated[float, Field(ge=0.0, le=2.0)] | None = Field(
        None, description="IoU cost above: no appearance help"
    )
    ema_alpha: Fraction | None = Field(None, description="EMA weight of a track's old embedding")
    appearance_veto_thresh: Fraction | None = Field(
        None, description="cosine distance / 2 above: a track and a detection never match (1: off)"
    )
    motion_compensation: bool | None = Field(
        None, description="shift predictions by the tracks' median motion (camera motion from detections)"
    )
    motion_min_pairs: Annotated[float, Field(ge=1.0, le=1000.0)] | None = Field(
        None, description="matched pairs needed before motion compensation acts"
    )
    lost_expand_per_s: Annotated[float, Field(ge=0.0, le=10.0)] | None = Field(
        None, description="buffered IoU: a lost track's box widens by this fraction per second lost (0: off)"
    )
    low_match_lost: bool | None = Field(
        None, description="low-score detections may also recover lost tracks (ByteTrack: tracked ones only)"
    )
    observation_recovery: bool | None = Field(
        None, description="OC-SORT OCR: unmatched tracks matched on their last observed box (off by default)"
    )
    ocr_match_thresh: Annotated[float, Field(gt=0.0, le=1.0)] | None = Field(
        None, description="OCR's gate on 1 - IoU with the last observed box"
    )
    observation_reupdate: bool | None = Field(
        None, description="OC-SORT ORU: re-run the Kalman filter along the gap on re-association (off)"
    )

    @model_validator(mode="after")
    def _low_below_high(self) -> Self:
        high = (
            b.TRACKER_DEFAULT_TRACK_HIGH_THRESH if self.track_high_thresh is None else self.track_high_thresh
        )
        low = b.TRACKER_DEFAULT_TRACK_LOW_THRESH if self.track_low_thresh is None else self.track_low_thresh
        if low > high:
            raise ValueError(f"track_low_thresh ({low}) must not exceed track_high_thresh ({high})")
        return self

    def overrides(self) -> dict[str, float | bool | str]:
        """The fields set to a value (the rest take the tracker's defaults)."""
        return {k: v for k, v in self.model_dump().items() if v is not None}


class ReidSettings(_Strict):
    """Cross-camera re-identification. Similarities are cosine similarities in [-1, 1]."""

    retention_s: float = Field(
        1800.0,
        gt=0.0,
        le=7 * 86400,
        description="how long an exit can still be matched (seed: "
        "folder_remove_seconds); embeddings are deleted after it",
    )
    samples_k: int = Field(20, ge=1, le=200, description="embeddings kept per exit / sent per entry")
    rule: Literal["topk_margin", "seed"] = Field(
        "topk_margin", description="'seed': mean, median and mode thresholds; 'topk_margin': top-k mean"
    )
    mean_threshold: float = Field(0.70, ge=-1.0, le=1.0, description="seed rule (ReID_mean_threshold/100)")
    median_threshold: float = Field(
        0.70, ge=-1.0, le=1.0, description="seed rule (ReID_median_threshold/100)"
    )
    mode_threshold: float = Field(0.75, ge=-1.0, le=1.0, description="seed rule (ReID_mode_threshold/100)")
    top_k: int = Field(5, ge=1, le=400, description="topk_margin: pairwise similarities averaged")
    min_similarity: float = Field(0.78, ge=-1.0, le=1.0, description="topk_margin: minimum top-k mean")
    margin: float = Field(0.05, ge=0.0, le=2.0, description="topk_margin: lead over the second-best exit")
    min_travel_s: float = Field(
        0.0, ge=0.0, le=b.MAX_DURATION_S, description="an exit younger than this cannot match"
    )
    max_travel_s: float | None = Field(
        None, gt=0.0, le=b.MAX_DURATION_S, description="an exit older than this cannot match"
    )
    max_position_offset_norm: float | None = Field(
        None, gt=0.0, le=1.0, description="largest gap between the crossing points along the two lines"
    )
    entry_timeout_s: float = Field(3.0, gt=0.0, le=600.0, description="send an entry after this long")
    lease_hold_s: float = Field(
        30.0,
        gt=0.0,
        le=3600.0,
        description="identity lease: how long a track may stay live after its handoff before its lease "
        "lapses without an end event (the lease TTL is this plus the tracker's track_buffer_s)",
    )
    drift_min_similarity: float | None = Field(
        0.65,
        ge=-1.0,
        le=1.0,
        description="identity split: a track with 3 embedding samples in a row whose mean similarity to its "
        "earlier ones is below this shows another person and gets a fresh global id (null: off)",
    )


class SceneSettings(_Strict):
    """Scene rules beyond the geometry (carried objects, broken-track stitching, map speed)."""

    unattended_after_s: float = Field(
        10.0, gt=0.0, le=3600.0, description="owner away this long: object_unattended"
    )
    carry_min_overlap: float = Field(
        0.2, ge=0.0, le=1.0, description="fraction of a bag's box inside a person's box to link them"
    )
    stitch_s: float = Field(
        3.0, ge=0.0, le=60.0, description="a new track near a person lost this recently continues its visits"
    )
    stitch_dist_norm: float = Field(0.1, ge=0.0, le=1.0, description="how near (normalised) for stitching")
    speed_time_constant_s: float = Field(1.0, gt=0.0, le=60.0, description="smoothing of map speeds")


class _WithId(_Strict):
    """A zone or line: an immutable ``id`` (generated from the name when the document has none) and a
    ``name`` that is only a label."""

    @model_validator(mode="before")
    @classmethod
    def _default_id(cls, data: Any) -> Any:
        # A model whose id defaults to None (the API's partial bodies) keeps "no id" as it came.
        if cls.model_fields["id"].default is None or not isinstance(data, dict):
            return data
        if data.get("id") in (None, "") and isinstance(data.get("name"), str):
            return {**data, "id": element_id(data["name"])}
        return data


class LineRef(_Strict):
    """A line of a (possibly other) camera, by its id.

    Documents from before ids named the line (``{"camera_id": ..., "line": <name>}``); such a reference is
    read as the id that name generates (``element_id``), which is the id the line itself was given.
    """

    camera_id: CameraId
    line_id: ElementId
    overlapping: bool = Field(
        False,
        description="the two cameras see the same ground at this pair of lines: a person may be in both "
        "views at once, so reid does not hold their identity to one track at a time across this pair",
        # documents (and their revisions' diffs) stay as they were for the default: the field is additive
        exclude_if=lambda value: not value,
    )

    @model_validator(mode="before")
    @classmethod
    def _line_name_to_id(cls, data: Any) -> Any:
        if isinstance(data, dict) and "line_id" not in data and isinstance(data.get("line"), str):
            out = {k: v for k, v in data.items() if k != "line"}
            out["line_id"] = element_id(data["line"])
            return out
        return data


class LineDirectionNames(_Strict):
    """Names of the two crossing directions of a line from ``start`` to ``end``.

    ``left_to_right`` is a crossing from the left side to the right side as seen standing on ``start``
    looking toward ``end`` in the image (x right, y down).
    """

    left_to_right: Name = "in"
    right_to_left: Name = "out"


class Line(_WithId):
    """A counting line (seed: line_intersection_zone)."""

    id: ElementId = Field("", description="immutable id; generated from the name when absent")
    name: Name
    start: PointNorm
    end: PointNorm
    directions: LineDirectionNames = LineDirectionNames()
    min_travel_norm: float = Field(
        0.01, ge=0.0, le=0.5, description="distance past the line (normalised) before a crossing counts"
    )
    handoff: bool = Field(False, description="people leaving/entering here are handed to re-identification")
    exit_direction: Literal["left_to_right", "right_to_left"] = Field(
        "left_to_right", description="for a handoff line: the direction that leaves this camera's view"
    )
    associations: tuple[LineRef, ...] = Field(
        (), max_length=b.MAX_ASSOCIATIONS, description="lines of other cameras this one leads to"
    )

    @model_validator(mode="after")
    def _not_a_point(self) -> Self:
        if self.start == self.end:
            raise ValueError("a line needs two different points")
        return self


class Zone(_WithId):
    """A counting zone (seed: zone) with optional crowd limits."""

    id: ElementId = Field("", description="immutable id; generated from the name when absent")
    name: Name
    inside_name: Name = "inside"
    outside_name: Name = "outside"
    polygon: PolygonNorm
    anchor: Literal["foot", "center"] = Field("foot", description="box point tested for membership")
    min_inside_s: float = Field(
        0.25,
        ge=0.0,
        le=600.0,
        description="hysteresis: entering (leaving) counts once the track is seen inside (outside) for this "
        "long, from its first such sighting to the latest, not seen the other way between (0.25: 3 frames at "
        "7 fps, 9 at 30 fps; 0: at once)",
    )
    capacity: int | None = Field(
        None, ge=1, le=b.MAX_ZONE_CAPACITY, description="crowding when more people than this"
    )
    density_limit_ppm2: float | None = Field(
        None, gt=0.0, le=b.MAX_DENSITY_PPM2, description="crowding above people per m^2"
    )


class RemoveArea(_Strict):
    """Detections whose foot point is inside are ignored (seed: remove_area)."""

    name: Name = "remove"
    polygon: PolygonNorm


class PointPair(_Strict):
    image: PointNorm
    map_m: PointMap


class HomographyCalibration(_Strict):
    """Image to campus map by a homography fitted (RANSAC) from at least 4 clicked point pairs."""

    method: Literal["homography"] = "homography"
    pairs: list[PointPair] = Field(min_length=4, max_length=b.MAX_CALIBRATION_PAIRS)


SeedScale = Annotated[float, Field(ge=-b.SEED_SCALE_MAX_ABS, le=b.SEED_SCALE_MAX_ABS)]
SeedOffset = Annotated[float, Field(ge=-b.SEED_OFFSET_MAX_ABS, le=b.SEED_OFFSET_MAX_ABS)]


class SeedCalibration(_Strict):
    """The seed's transform (its equations 4.1-4.3): scale to the map, rotate, offset.

    ``sx = x * scale[0] / frame_w``, ``sy = y * scale[1] / frame_h``; rotate by ``angle_deg``; add
    ``offset``; the result is in map-image pixels, times ``metres_per_map_px`` gives metres.
    """

    method: Literal["seed"] = "seed"
    scale: tuple[SeedScale, SeedScale] = (1785.6, 1004.4)
    angle_deg: float = Field(-21.76, ge=-b.SEED_ANGLE_MAX_ABS_DEG, le=b.SEED_ANGLE_MAX_ABS_DEG)
    offset: tuple[SeedOffset, SeedOffset] = (64278.0, 32242.0)
    metres_per_map_px: float = Field(1.0, gt=0.0, le=b.SEED_METRES_PER_PX_MAX)


MapCalibration = Annotated[HomographyCalibration | SeedCalibration, Field(discriminator="method")]


class CameraConfig(_Strict):
    """The full configuration of one camera, with its revision (see ``SEED_FIELD_MAP``)."""

    camera_id: CameraId
    name: Name = Field(description="human name (seed: camera_name)")
    area: Name = Field("campus", description="campus area the camera covers (seed: camera_zone)")
    revision: int = Field(
        0, ge=0, le=b.REVISION_MAX, description="bumped by the config service on every change"
    )
    updated_at: AwareDatetime | None = Field(
        None, description="last change (seed: timestamp_config_creation)"
    )
    source: str = Field(
        "",
        max_length=b.SOURCE_MAX_CHARS,
        description="video source: an rtsp/rtsps/http/https URL without credentials, a device index, or a "
        "file under the box's media folder (relative path); empty: the box's own setting "
        "(campus_shared.sources)",
    )
    source_secret: str | None = Field(
        None,
        pattern=ID_PATTERN,
        description="name of the secret on the edge box holding the stream's user:password (never the "
        "credentials themselves); only with a URL source",
    )
    broker_host: str | None = Field(
        None, max_length=b.TEXT_MAX_CHARS, description="the edge box's MQTT broker (seed: ip), for inventory"
    )
    frame_size_px: tuple[FrameSide, FrameSide] = Field(
        (1280, 720), description="width, height, 16 to 8192 pixels each (seed: cam_coordinates)"
    )
    snapshot_allowed: bool = Field(False, description="an admin may request a privacy-blurred snapshot")
    detector: DetectorSettings = DetectorSettings()
    tracker: TrackerSettings = TrackerSettings()
    reid: ReidSettings = ReidSettings()
    scene: SceneSettings = SceneSettings()
    zones: tuple[Zone, ...] = Field((), max_length=b.MAX_ZONES)
    lines: tuple[Line, ...] = Field((), max_length=b.MAX_LINES)
    remove_areas: tuple[RemoveArea, ...] = Field((), max_length=b.MAX_REMOVE_AREAS)
    map_calibration: MapCalibration | None = None

    @field_validator("source")
    @classmethod
    def _allowed_source(cls, value: str) -> str:
        problem = source_problem(value)
        if problem is not None:
            raise ValueError(problem)
        return value

    @field_validator("source_secret")
    @classmethod
    def _secret_for_a_stream(cls, value: str | None, info: ValidationInfo) -> str | None:
        source = info.data.get("source")
        if value is not None and isinstance(source, str) and source_kind(source) != "url":
            raise ValueError("a source secret goes with a stream URL (rtsp, rtsps, http, https) only")
        return value

    @model_validator(mode="after")
    def _unique_names(self) -> Self:
        for kind, label, values in (
            ("zones", "named", [z.name for z in self.zones]),
            ("lines", "named", [ln.name for ln in self.lines]),
            ("zones", "with the id", [z.id for z in self.zones]),
            ("lines", "with the id", [ln.id for ln in self.lines]),
        ):
            seen: set[str] = set()
            for value in values:
                if value in seen:
                    raise ValueError(f"two {kind} {label} {value!r}")
                seen.add(value)
        return self

    def line(self, name: str) -> Line | None:
        """The line called ``name``, if any."""
        return next((ln for ln in self.lines if ln.name == name), None)

    def line_by_id(self, line_id: str) -> Line | None:
        """The line with the id ``line_id``, if any."""
        return next((ln for ln in self.lines if ln.id == line_id), None)

    def zone_by_id(self, zone_id: str) -> Zone | None:
        """The zone with the id ``zone_id``, if any."""
        return next((z for z in self.zones if z.id == zone_id), None)


def is_valid_id(value: str) -> bool:
    """True when ``value`` can be a camera id (safe in topics and tags)."""
    return bool(_ID_RE.match(value))


#: Where each field of the seed's config file lives in ``CameraConfig`` (dotted paths).
SEED_FIELD_MAP: dict[str, str] = {
    "ip": "broker_host",
    "camera_id": "camera_id",
    "camera_name": "name",
    "camera_zone": "area",
    "timestamp_config_creation": "updated_at",
    "weights": "detector.model",
    "source": "source",
    "iou_thres": "detector.iou_thres",
    "conf_thres": "detector.conf_thres",
    "img_size": "detector.input_size_hw",
    "cmc_method": "detector.cmc_method",
    "track_high_thresh": "tracker.track_high_thresh",
    "track_low_thresh": "tracker.track_low_thresh",
    "new_track_thresh": "tracker.new_track_thresh",
    "aspect_ratio_thresh": "tracker.aspect_ratio_thresh",
    "classes": "detector.classes",
    "folder_remove_seconds": "reid.retention_s",
    "ReID_mean_threshold": "reid.mean_threshold",
    "ReID_median_threshold": "reid.median_threshold",
    "ReID_mode_threshold": "reid.mode_threshold",
    "cam_coordinates": "frame_size_px",
    "global_map_scale": "map_calibration.scale",
    "global_map_angle": "map_calibration.angle_deg",
    "global_map_offset": "map_calibration.offset",
    "zone": "zones",
    "line_intersection_zone": "lines",
    "remove_area": "remove_areas",
}
