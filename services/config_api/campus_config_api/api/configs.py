"""A camera's config, its revisions, diff, rollback, resend and the audit log.

Two routers: ``device_router`` (read and replace the config; devices may read their own camera's) and
``router`` (history and audit; staff only).
"""

from typing import Annotated

from campus_shared.bounds import REVISION_MAX
from campus_shared.config import ID_PATTERN, CameraConfig
from fastapi import APIRouter, Depends, Query, Response, status

from campus_config_api.adapters.store import PendingChange
from campus_config_api.api.deps import (
    API_PREFIX,
    BaseRev,
    CameraIdPath,
    Ctx,
    RevisionPath,
    WriterDep,
    camera_config_policy,
    fields_of,
    staff_policy,
)
from campus_config_api.api.models import AcceptedOut, AuditOut, ChangeOut, DiffOut, RevisionOut, RollbackIn
from campus_config_api.core.diff import json_diff

router = APIRouter(prefix=API_PREFIX, tags=["config"], dependencies=[Depends(staff_policy)])
device_router = APIRouter(prefix=API_PREFIX, tags=["config"], dependencies=[Depends(camera_config_policy)])


@device_router.get("/cameras/{camera_id}/config")
async def get_config(ctx: Ctx, camera_id: CameraIdPath, response: Response) -> CameraConfig:
    """The camera's current config (devices may read their own camera's)."""
    config = await ctx.deps.store.get_config(camera_id)
    response.headers["ETag"] = f'"{config.revision}"'
    return config


@device_router.put("/cameras/{camera_id}/config")
async def put_config(
    writer: WriterDep, camera_id: CameraIdPath, config: CameraConfig, base_revision: BaseRev = None
) -> CameraConfig:
    """Replace the camera's config: validated, saved as a new revision with an audit row, published."""
    return await writer.save_one(camera_id, config.model_dump(mode="json"), base_revision, "update")


@router.get("/cameras/{camera_id}/config/revisions")
async def list_revisions(
    ctx: Ctx,
    camera_id: CameraIdPath,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    before: Annotated[int | None, Query(ge=1, le=REVISION_MAX)] = None,
) -> list[RevisionOut]:
    infos = await ctx.deps.store.history(camera_id, limit=limit, before=before)
    return [RevisionOut(**fields_of(i)) for i in infos]


@router.get("/cameras/{camera_id}/config/revisions/{revision}")
async def get_revision(ctx: Ctx, camera_id: CameraIdPath, revision: RevisionPath) -> CameraConfig:
    return await ctx.deps.store.get_revision(camera_id, revision)


@router.get("/cameras/{camera_id}/config/diff")
async def diff_revisions(
    ctx: Ctx,
    camera_id: CameraIdPath,
    from_revision: Annotated[int, Query(alias="from", ge=1, le=REVISION_MAX)],
    to_revision: Annotated[
        int | None, Query(alias="to", ge=1, le=REVISION_MAX, description="default: the head")
    ] = None,
) -> DiffOut:
    """What changed from one revision to another (JSON Pointer paths)."""
    store = ctx.deps.store
    old = await store.get_revision(camera_id, from_revision)
    new = (
        await store.get_config(camera_id)
        if to_revision is None
        else await store.get_revision(camera_id, to_revision)
    )
    changes = json_diff(old.model_dump(mode="json"), new.model_dump(mode="json"))
    return DiffOut(
        camera_id=camera_id,
        from_revision=old.revision,
        to_revision=new.revision,
        changes=[ChangeOut(op=c.op, path=c.path, old=c.old, new=c.new) for c in changes],
    )


@router.post("/cameras/{camera_id}/config/rollback")
async def rollback(ctx: Ctx, writer: WriterDep, camera_id: CameraIdPath, body: RollbackIn) -> CameraConfig:
    """A new revision whose content equals an old revision's."""
    old = await ctx.deps.store.get_revision(camera_id, body.revision)
    saved = await writer.save(
        [PendingChange(camera_id, old.model_dump(mode="json"))],
        "rollback",
        body.comment or f"rollback to revision {body.revision}",
    )
    return saved[0]


@router.post(
    "/cameras/{camera_id}/config/resend",
    status_code=status.HTTP_202_ACCEPTED,
    tags=["commands"],
)
async def resend_config(ctx: Ctx, camera_id: CameraIdPath) -> AcceptedOut:
    """Publish the camera's current config again (retained), e.g. after a broker lost its state."""
    deps = ctx.deps
    config = await deps.store.get_config(camera_id)
    await deps.store.mark_unpublished(camera_id)
    deps.kick_outbox()
    return AcceptedOut(camera_id=camera_id, revision=config.revision)


@router.get("/audit")
async def audit(
    ctx: Ctx,
    camera_id: Annotated[str | None, Query(pattern=ID_PATTERN)] = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
) -> list[AuditOut]:
    """Who changed what, when (newest first)."""
    rows = await ctx.deps.store.audit(camera_id, limit=limit)
    return [
        AuditOut(
            id=r.id,
            camera_id=r.camera_id,
            revision=r.revision,
            actor=r.actor,
            at=r.at,
            action=r.action,
            changes=[ChangeOut.model_validate(c) for c in r.diff],
            comment=r.comment,
        )
        for r in rows
    ]
