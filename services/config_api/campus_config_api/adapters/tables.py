"""SQL tables of the config store (SQLAlchemy 2 typed declarative). The schema is created and upgraded by
Alembic (services/config_api/migrations); keep the two in step."""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import JSON, DateTime, ForeignKey, Integer, LargeBinary, String, Text, UniqueConstraint
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

ID_LEN = 63
ACTOR_LEN = 200
ACTION_LEN = 40
AREA_LEN = 80
CONTENT_TYPE_LEN = 40


class Base(DeclarativeBase):
    pass


class CameraRow(Base):
    """A camera: its head (latest) revision and the newest revision the broker acknowledged."""

    __tablename__ = "cameras"

    camera_id: Mapped[str] = mapped_column(String(ID_LEN), primary_key=True)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True))
    head_revision: Mapped[int] = mapped_column(Integer)
    published_revision: Mapped[int | None] = mapped_column(Integer, nullable=True)


class RevisionRow(Base):
    """One saved revision of a camera's config: the full validated document (JSON)."""

    __tablename__ = "config_revisions"
    __table_args__ = (UniqueConstraint("camera_id", "revision", name="uq_config_revisions_camera_revision"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    camera_id: Mapped[str] = mapped_column(
        String(ID_LEN), ForeignKey("cameras.camera_id", ondelete="CASCADE"), index=True
    )
    revision: Mapped[int] = mapped_column(Integer)
    document: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True))
    created_by: Mapped[str] = mapped_column(String(ACTOR_LEN))
    action: Mapped[str] = mapped_column(String(ACTION_LEN))


class AuditRow(Base):
    """Who changed what, when: one row per saved revision or deletion (kept after a camera is deleted)."""

    __tablename__ = "audit_log"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    camera_id: Mapped[str] = mapped_column(String(ID_LEN), index=True)
    revision: Mapped[int | None] = mapped_column(Integer, nullable=True)
    actor: Mapped[str] = mapped_column(String(ACTOR_LEN))
    at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True))
    action: Mapped[str] = mapped_column(String(ACTION_LEN))
    diff: Mapped[list[dict[str, Any]]] = mapped_column(JSON)
    comment: Mapped[str] = mapped_column(Text, default="")


class TombstoneRow(Base):
    """A deleted camera whose retained config must still be cleared on the broker."""

    __tablename__ = "tombstones"

    camera_id: Mapped[str] = mapped_column(String(ID_LEN), primary_key=True)
    deleted_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True))


class AreaPlanRow(Base):
    """A campus area's floor plan or basemap: the image (PNG, JPEG or WebP, size-limited) and where it lies
    on the campus map (``placement``: origin, width in metres, rotation; null until calibrated)."""

    __tablename__ = "area_plans"

    area: Mapped[str] = mapped_column(String(AREA_LEN), primary_key=True)
    content_type: Mapped[str] = mapped_column(String(CONTENT_TYPE_LEN))
    image: Mapped[bytes] = mapped_column(LargeBinary)
    width_px: Mapped[int] = mapped_column(Integer)
    height_px: Mapped[int] = mapped_column(Integer)
    sha256: Mapped[str] = mapped_column(String(64))
    placement: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    updated_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True))
    updated_by: Mapped[str] = mapped_column(String(ACTOR_LEN))
