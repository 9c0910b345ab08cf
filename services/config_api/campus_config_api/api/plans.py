"""``/areas/{area}/plan``: a campus area's floor plan or basemap, shown under the campus map.

The image is stored in the config database (PNG, JPEG or WebP, checked from its bytes; at most
``plan_max_bytes``); its placement on the map (origin, width in metres, rotation) is set apart, so either
can change alone. Staff policy: viewers read, admins write. Not part of the camera configs: no revision,
nothing published to the edge.
"""

import datetime as dt
import hashlib
from typing import Annotated

from fastapi import APIRouter, Depends, Path, Request, Response, status
from pydantic import BaseModel, ConfigDict, Field

from campus_config_api.adapters.store import AreaPlan
from campus_config_api.api.deps import API_PREFIX, Ctx, PrincipalDep, staff_policy
from campus_config_api.core.errors import TooLargeError
from campus_config_api.core.images import InvalidImageError, PlanPlacement, sniff_image

router = APIRouter(prefix=API_PREFIX, tags=["area plans"], dependencies=[Depends(staff_policy)])
AreaPath = Annotated[str, Path(min_length=1, max_length=80, description="campus area (a camera's `area`)")]
IMAGE_TYPES = ("image/png", "image/jpeg", "image/webp")


class PlacementIn(BaseModel):
    """Where the image lies on the campus map (metres; the map's x to the right, y down as drawn)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    origin_m: tuple[float, float] = Field(description="map metres of the image's top-left corner")
    width_m: float = Field(gt=0.0, le=100_000.0, description="the image's width in metres")
    rotation_deg: float = Field(0.0, ge=-360.0, le=360.0, description="clockwise from the map's x axis")


class PlanOut(BaseModel):
    model_config = ConfigDict(frozen=True)
    area: str
    content_type: str
    width_px: int
    height_px: int
    bytes: int
    sha256: str
    placement: PlacementIn | None = Field(description="null until placed")
    corners_m: list[tuple[float, float]] | None = Field(
        description="map metres of the top-left, top-right, bottom-right, bottom-left corners"
    )
    updated_at: dt.datetime
    updated_by: str


def _out(plan: AreaPlan) -> PlanOut:
    placement = PlacementIn.model_validate(plan.placement) if plan.placement else None
    corners = None
    if placement is not None:
        p = PlanPlacement(placement.origin_m, placement.width_m, placement.rotation_deg)
        aspect = plan.height_px / plan.width_px
        corners = [p.to_map(u, v, aspect) for u, v in ((0, 0), (1, 0), (1, 1), (0, 1))]
    return PlanOut(
        area=plan.area,
        content_type=plan.content_type,
        width_px=plan.width_px,
        height_px=plan.height_px,
        bytes=plan.size_bytes,
        sha256=plan.sha256,
        placement=placement,
        corners_m=corners,
        updated_at=plan.updated_at,
        updated_by=plan.updated_by,
    )


@router.get("/areas/plans")
async def list_plans(ctx: Ctx) -> list[PlanOut]:
    """Every area's plan (without the images)."""
    return [_out(p) for p in await ctx.deps.store.list_plans()]


@router.get("/areas/{area}/plan")
async def get_plan(ctx: Ctx, area: AreaPath) -> PlanOut:
    return _out(await ctx.deps.store.get_plan(area))


@router.get(
    "/areas/{area}/plan/image",
    response_class=Response,
    responses={200: {"content": {t: {} for t in IMAGE_TYPES}, "description": "the image as uploaded"}},
)
async def get_plan_image(ctx: Ctx, area: AreaPath) -> Response:
    plan = await ctx.deps.store.get_plan(area, with_image=True)
    assert plan.image is not None
    return Response(
        plan.image,
        media_type=plan.content_type,
        headers={"ETag": f'"{plan.sha256}"', "Cache-Control": "no-cache"},
    )


@router.put(
    "/areas/{area}/plan/image",
    openapi_extra={
        "requestBody": {
            "required": True,
            "content": {t: {"schema": {"type": "string", "format": "binary"}} for t in IMAGE_TYPES},
        }
    },
)
async def put_plan_image(ctx: Ctx, p: PrincipalDep, request: Request, area: AreaPath) -> PlanOut:
    """Upload (or replace) the area's image: the raw bytes of a PNG, JPEG or WebP file as the body. Its
    type is read from the bytes; a placement given before is kept."""
    data = await request.body()
    limit = ctx.settings.plan_max_bytes
    if len(data) > limit:
        raise TooLargeError(
            f"the image has {len(data)} bytes; plans are limited to {limit} "
            "(CAMPUS_CONFIG_API_PLAN_MAX_BYTES)"
        )
    if not data:
        raise InvalidImageError("the body is empty: send the image's bytes")
    info = sniff_image(data)
    plan = await ctx.deps.store.put_plan_image(
        area,
        data,
        content_type=info.content_type,
        width_px=info.width_px,
        height_px=info.height_px,
        sha256=hashlib.sha256(data).hexdigest(),
        actor=p.actor,
        now=ctx.deps.clock(),
    )
    return _out(plan)


@router.put("/areas/{area}/plan/placement")
async def put_plan_placement(ctx: Ctx, p: PrincipalDep, area: AreaPath, body: PlacementIn) -> PlanOut:
    """Place the area's image on the campus map."""
    plan = await ctx.deps.store.put_plan_placement(
        area, body.model_dump(mode="json"), actor=p.actor, now=ctx.deps.clock()
    )
    return _out(plan)


@router.delete("/areas/{area}/plan", status_code=status.HTTP_204_NO_CONTENT)
async def delete_plan(ctx: Ctx, area: AreaPath) -> None:
    await ctx.deps.store.delete_plan(area)
