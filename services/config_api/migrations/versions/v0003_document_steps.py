"""Stored documents brought in line with the tightened ``CameraConfig``: the per-step document migrations
of ``campus_config_api.core.doc_migrations`` applied to every revision and audit row (credentials out of
``source``, refused sources cleared, out-of-bounds fields back to their defaults).

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-19
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op
from campus_config_api.core.doc_migrations import migrate_diff, migrate_document

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None

_revisions = sa.table("config_revisions", sa.column("id", sa.Integer()), sa.column("document", sa.JSON()))
_audit = sa.table("audit_log", sa.column("id", sa.Integer()), sa.column("diff", sa.JSON()))


def upgrade() -> None:
    bind = op.get_bind()
    for row_id, document in bind.execute(sa.select(_revisions.c.id, _revisions.c.document)).all():
        migrated = migrate_document(document)
        if migrated != document:
            bind.execute(_revisions.update().where(_revisions.c.id == row_id).values(document=migrated))
    for row_id, diff in bind.execute(sa.select(_audit.c.id, _audit.c.diff)).all():
        migrated_diff = migrate_diff(diff)
        if migrated_diff != diff:
            bind.execute(_audit.update().where(_audit.c.id == row_id).values(diff=migrated_diff))


def downgrade() -> None:
    """Credentials removed are not put back (nothing to do: the documents stay valid for revision 0001)."""
