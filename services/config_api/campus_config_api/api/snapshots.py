"""Privacy-blurred snapshots: ask a camera's detector for one, and read one still held in memory (staff
policy). They are never stored."""

import asyncio
from typing import Annotated, Any

from campus_shared.errors import CampusError
from campus_shared.schemas.v1 import new_message_id
from fastapi import APIRouter, Depends, Path, Response

from campus_config_api.adapters.live import HeldSnapshot
from campus_config_api.api.deps import API_PREFIX, CameraIdPath, Ctx, staff_policy
from campus_config_api.core.errors import (
    ConfigApiError,
    ConflictError,
    NotFoundError,
    TimeoutProblemError,
    UpstreamError,
)

router = APIRouter(prefix=API_PREFIX, tags=["snapshots"], dependencies=[Depends(staff_policy)])

JPEG_RESPONSE: dict[int | str, dict[str, Any]] = {
    200: {"content": {"image/jpeg": {"schema": {"type": "string", "format": "binary"}}}}
}


def jpeg(held: HeldSnapshot) -> Response:
    return Response(
        held.jpeg,
        media_type="image/jpeg",
        headers={
            "X-Snapshot-Id": held.message.request_id,
            "X-People-Blurred": str(held.message.people_blurred),
            "Cache-Control": "no-store",
        },
    )


@router.post("/cameras/{camera_id}/snapshot", response_class=Response, responses=JPEG_RESPONSE)
async def request_snapshot(ctx: Ctx, camera_id: CameraIdPath) -> Response:
    """Ask the camera's detector for a privacy-blurred JPEG (only if the config allows snapshots) and
    wait for it. It is held in memory for ``snapshot_ttl_s`` and never stored."""
    deps, settings = ctx.deps, ctx.settings
    config = await deps.store.get_config(camera_id)
    if not config.snapshot_allowed:
        raise ConflictError(f"camera {camera_id!r} does not allow snapshots (snapshot_allowed is false)")
    request_id = new_message_id()
    # to the one camera asked (its detector's instance topic, which only that camera's box may read), and
    # only a reply on that camera's snapshot topic for this request id is taken
    future = deps.live.expect_snapshot(request_id, camera_id)
    try:
        await deps.publisher.command(
            settings.snapshot_service,
            camera_id,
            "snapshot",
            request_id=request_id,
            camera_id=camera_id,
            args={"camera_id": camera_id},
        )
        async with asyncio.timeout(settings.command_wait_s):
            held = await future
    except TimeoutError as exc:
        raise TimeoutProblemError(
            f"no snapshot from camera {camera_id!r} within {settings.command_wait_s} s"
        ) from exc
    except CampusError as exc:
        if isinstance(exc, ConfigApiError):
            raise
        raise UpstreamError(f"snapshot request not sent: {exc}") from exc
    finally:
        deps.live.cancel_wait(request_id)
    return jpeg(held)


@router.get("/cameras/{camera_id}/snapshots/{request_id}", response_class=Response, responses=JPEG_RESPONSE)
async def get_snapshot(
    ctx: Ctx, camera_id: CameraIdPath, request_id: Annotated[str, Path(max_length=64)]
) -> Response:
    """A snapshot still held in memory."""
    held = ctx.deps.live.snapshot(request_id)
    if held is None or held.camera_id != camera_id:
        raise NotFoundError("no such snapshot (they are held only for a few minutes)")
    return jpeg(held)
