"""The document migrations on a real database (SQLite and PostgreSQL): a store at Alembic revision 0001
holding revisions and audit rows written before issue 14 (an RTSP password in ``source``, a ``file://``
source, a class id of 10^40) is upgraded to head; afterwards every document reads as a ``CameraConfig``, no
credential is left in a revision or an audit row, and the other fields are kept."""

from __future__ import annotations

import datetime as dt
from typing import Any

import pytest
import sqlalchemy as sa
from alembic import command
from alembic.config import Config
from campus_config_api.adapters.store import MIGRATIONS_DIR, ConfigStore, make_engine, migrate
from campus_config_api.core.doc_migrations import embed_frames_to_s, zone_frames_to_s
from campus_shared.config import CameraConfig
from sqlalchemy.engine import Connection

pytestmark = pytest.mark.integration

T0 = dt.datetime(2026, 12, 1, tzinfo=dt.UTC)
PASSWORD = "hunter2"


def _upgrade_to(revision: str) -> Any:
    def run(connection: Connection) -> None:
        cfg = Config()
        cfg.set_main_option("script_location", str(MIGRATIONS_DIR))
        cfg.attributes["connection"] = connection
        command.upgrade(cfg, revision)

    return run


def _old_document(revision: int, **fields: Any) -> dict[str, Any]:
    """A document as stored before issues 14 and 15: frame counts where the settings are seconds now."""
    doc = CameraConfig(camera_id="cam1", name="Gate", area="North", revision=revision).model_dump(mode="json")
    doc["detector"] = {k: v for k, v in doc["detector"].items() if k != "embed_every_s"}
    doc["detector"]["embed_every_n_frames"] = 10
    triangle = [[0.1, 0.1], [0.9, 0.1], [0.9, 0.9]]
    doc["zones"] = [{"name": "plaza", "polygon": triangle, "min_frames_inside": 7}]
    return {**doc, **fields}


async def test_stored_documents_and_audit_rows_are_migrated(database_url: str) -> None:
    engine = make_engine(database_url)
    try:
        async with engine.begin() as conn:
            await conn.run_sync(_upgrade_to("0001"))
        first = _old_document(1, source=f"rtsp://admin:{PASSWORD}@10.0.0.5:554/stream1")
        second = _old_document(2, source="file:///etc/passwd")
        second["detector"] = {**second["detector"], "classes": [10**40], "conf_thres": 0.3}
        meta = sa.MetaData()
        cameras = sa.Table("cameras", meta, *_columns("cameras"))
        revisions = sa.Table("config_revisions", meta, *_columns("config_revisions"))
        audit = sa.Table("audit_log", meta, *_columns("audit_log"))
        async with engine.begin() as conn:
            await conn.execute(
                cameras.insert().values(
                    camera_id="cam1", created_at=T0, head_revision=2, published_revision=2
                )
            )
            for doc in (first, second):
                await conn.execute(
                    revisions.insert().values(
                        camera_id="cam1",
                        revision=doc["revision"],
                        document=doc,
                        created_at=T0,
                        created_by="admin",
                        action="update",
                    )
                )
            await conn.execute(
                audit.insert().values(
                    camera_id="cam1",
                    revision=1,
                    actor="admin",
                    at=T0,
                    action="create",
                    diff=[{"op": "add", "path": "/source", "new": first["source"]}],
                    comment="",
                )
            )
            await conn.execute(
                audit.insert().values(
                    camera_id="cam1",
                    revision=None,
                    actor="admin",
                    at=T0,
                    action="delete",
                    diff=[{"op": "remove", "path": "", "old": first}],
                    comment="",
                )
            )
        await migrate(engine)
        store = ConfigStore(engine)
        head = await store.get_config("cam1")
        old = await store.get_revision("cam1", 1)
        rows = await store.audit("cam1")
        async with engine.connect() as conn:
            raw = [str(r) for r in (await conn.execute(sa.select(revisions.c.document))).scalars()]
            raw += [str(r) for r in (await conn.execute(sa.select(audit.c.diff))).scalars()]
    finally:
        await engine.dispose()
    assert old.source == "rtsp://10.0.0.5:554/stream1"
    assert old.source_secret == "cam1_source"
    assert head.source == ""
    assert head.detector.classes == CameraConfig(camera_id="cam1", name="x").detector.classes
    assert head.detector.conf_thres == 0.3
    assert head.area == "North"
    # frame counts -> seconds at 7 fps (doc_migrations.frame_counts_to_seconds)
    for config in (head, old):
        assert config.detector.embed_every_s == embed_frames_to_s(10) == 1.357
        assert config.zones[0].min_inside_s == zone_frames_to_s(7) == 0.786
    assert "min_frames_inside" not in " ".join(raw[:2])
    assert PASSWORD not in str([r.diff for r in rows])
    assert len(rows) == 2
    assert PASSWORD not in " ".join(raw)


def _columns(table: str) -> list[sa.Column[Any]]:
    """The columns of revision 0001's tables that the test writes (the SQLAlchemy types of tables.py)."""
    common: dict[str, list[sa.Column[Any]]] = {
        "cameras": [
            sa.Column("camera_id", sa.String(63), primary_key=True),
            sa.Column("created_at", sa.DateTime(timezone=True)),
            sa.Column("head_revision", sa.Integer()),
            sa.Column("published_revision", sa.Integer()),
        ],
        "config_revisions": [
            sa.Column("id", sa.Integer(), primary_key=True),
            sa.Column("camera_id", sa.String(63)),
            sa.Column("revision", sa.Integer()),
            sa.Column("document", sa.JSON()),
            sa.Column("created_at", sa.DateTime(timezone=True)),
            sa.Column("created_by", sa.String(200)),
            sa.Column("action", sa.String(40)),
        ],
        "audit_log": [
            sa.Column("id", sa.Integer(), primary_key=True),
            sa.Column("camera_id", sa.String(63)),
            sa.Column("revision", sa.Integer()),
            sa.Column("actor", sa.String(200)),
            sa.Column("at", sa.DateTime(timezone=True)),
            sa.Column("action", sa.String(40)),
            sa.Column("diff", sa.JSON()),
            sa.Column("comment", sa.Text()),
        ],
    }
    return common[table]
