"""World identity: the worlds' definitions and fingerprints, and each version's record.

Adds to ``worlds`` the world's ``definition`` (``WorldDefinition.to_json()``), its
``world_fingerprint`` and ``package_versions``; to ``skill_versions`` the world's fingerprint
and package versions the bundle recorded (``world_fingerprint``, ``world_package_versions``)
and what registration accepted about them (``world_warnings``, a list). Existing rows were
all registered for built-in worlds, whose bundles recorded no world: they are filled with the
built-in worlds' values, computed from the definitions shipped in ``skillbank.worlds`` (their
observation sizes are declared, so no environment is made). A row of a world that is not a
built-in gets an empty definition and fingerprint.

Revision ID: 0004
Revises: 0003
"""

from __future__ import annotations

import importlib.resources
from collections.abc import Sequence
from typing import Any

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

JSON_TYPE = sa.JSON().with_variant(postgresql.JSONB(), "postgresql")

_WORLD_COLUMNS = (
    ("definition", JSON_TYPE),
    ("world_fingerprint", sa.String(length=64)),
    ("package_versions", JSON_TYPE),
)
_VERSION_COLUMNS = (
    ("world_fingerprint", sa.String(length=64)),
    ("world_package_versions", JSON_TYPE),
    ("world_warnings", JSON_TYPE),
)


def builtin_facts(
    world_ids: Sequence[str],
) -> dict[str, tuple[dict[str, Any], str, dict[str, str]]]:
    """``id -> (definition, world fingerprint, package versions)`` of the built-in worlds
    among ``world_ids``, read from the shipped definitions whether or not their packages are
    installed."""
    # the world layer imports gymnasium: only when this revision runs
    from skillbank.worlds import World, load_world_file  # noqa: PLC0415

    wanted = set(world_ids)
    out: dict[str, tuple[dict[str, Any], str, dict[str, str]]] = {}
    folder = importlib.resources.files("skillbank.worlds") / "builtin"
    for item in sorted(folder.iterdir(), key=lambda p: p.name):
        if not item.name.endswith(".toml"):
            continue
        with importlib.resources.as_file(item) as path:
            world = World(load_world_file(path), "built-in")
        if world.id in wanted:
            facts = (world.definition.to_json(), world.fingerprint, dict(world.package_versions))
            out[world.id] = facts
    return out


def _fill() -> None:
    bind = op.get_bind()
    worlds = sa.table(
        "worlds", sa.column("id", sa.String()), *(sa.column(n, t) for n, t in _WORLD_COLUMNS)
    )
    versions = sa.table(
        "skill_versions",
        sa.column("world_id", sa.String()),
        *(sa.column(n, t) for n, t in _VERSION_COLUMNS),
    )
    ids = list(bind.execute(sa.select(worlds.c.id)).scalars())
    facts = builtin_facts(ids)
    for world_id in ids:
        definition, fingerprint, packages = facts.get(world_id, ({}, "", {}))
        bind.execute(
            sa.update(worlds)
            .where(worlds.c.id == world_id)
            .values(definition=definition, world_fingerprint=fingerprint, package_versions=packages)
        )
        bind.execute(
            sa.update(versions)
            .where(versions.c.world_id == world_id)
            .values(
                world_fingerprint=fingerprint, world_package_versions=packages, world_warnings=[]
            )
        )


def upgrade() -> None:
    """Add the columns, fill them with the built-in worlds' values, then require them."""
    for table, columns in (("worlds", _WORLD_COLUMNS), ("skill_versions", _VERSION_COLUMNS)):
        with op.batch_alter_table(table, schema=None) as batch_op:
            for name, type_ in columns:
                batch_op.add_column(sa.Column(name, type_, nullable=True))
    _fill()
    for table, columns in (("worlds", _WORLD_COLUMNS), ("skill_versions", _VERSION_COLUMNS)):
        with op.batch_alter_table(table, schema=None) as batch_op:
            for name, type_ in columns:
                batch_op.alter_column(name, existing_type=type_, nullable=False)


def downgrade() -> None:
    """Drop the world identity columns."""
    for table, columns in (("skill_versions", _VERSION_COLUMNS), ("worlds", _WORLD_COLUMNS)):
        with op.batch_alter_table(table, schema=None) as batch_op:
            for name, _ in reversed(columns):
                batch_op.drop_column(name)
