"""The worlds a registry serves: those of the server's catalog, then those only its rows know.

The server's catalog (its configuration, read at start) is the truth about a world; a
``worlds`` row keeps what the server knew of a world when a skill was last registered for it
(definition, world fingerprint, package versions), so that a world whose package is gone
from the server is still described.
"""

from __future__ import annotations

from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import Session

from skillbank.errors import NotFoundError, close_matches
from skillbank.registry.admission import Admission
from skillbank.registry.blobs import insert_ignore
from skillbank.registry.db import Database
from skillbank.registry.domain import World
from skillbank.registry.models import WorldRow, utcnow

DATABASE_SOURCE = "database"


def _catalog() -> Any:
    # the worlds import gymnasium; the registry loads without it
    from skillbank import worlds  # noqa: PLC0415

    return worlds.default_catalog()


def world_of(world: Any) -> World:
    """A :class:`skillbank.worlds.World` of the server as a domain value."""
    return World(
        id=world.id,
        signature=world.signature.to_dict(),
        description=world.definition.description,
        aliases=tuple(world.definition.aliases),
        source=world.source,
        world_fingerprint=world.fingerprint,
        package_versions=dict(world.package_versions),
        capabilities=world.capabilities(),
        definition=world.definition.to_json(),
    )


def _row_world(row: WorldRow) -> World:
    return World(
        id=row.id,
        signature=row.signature,
        description=str(row.definition.get("description", "")),
        aliases=tuple(row.definition.get("aliases", ())),
        source=DATABASE_SOURCE,
        world_fingerprint=row.world_fingerprint,
        package_versions=row.package_versions,
        definition=row.definition,
    )


def list_worlds(db: Database) -> tuple[World, ...]:
    """The server's worlds by id, then those only the database knows, by id."""
    known = {w.id: world_of(w) for w in _catalog().worlds()}
    with db.session() as s:
        for row in s.execute(sa.select(WorldRow).order_by(WorldRow.id)).scalars():
            if row.id not in known:
                known[row.id] = _row_world(row)
    return tuple(known.values())


def find_world(db: Database, name: str) -> World:
    """The world ``name`` names (an id or alias of the server's, or the id of a world only the
    database knows); :class:`NotFoundError` with close matches otherwise. Nothing ``name``
    says is imported or opened."""
    catalog = _catalog()
    aliases = catalog.aliases()
    if name in catalog.ids() or name in aliases:
        return world_of(catalog.get(name))
    with db.session() as s:
        row = s.get(WorldRow, name)
        if row is not None:
            return _row_world(row)
        stored = s.execute(sa.select(WorldRow.id)).scalars().all()
    candidates = sorted({*catalog.ids(), *aliases, *stored})
    raise NotFoundError(
        f"no world {name!r}",
        close=close_matches(name, candidates),
        world_id=name,
    )


def store_world_row(s: Session, admission: Admission) -> None:
    """Insert the row of the admitted bundle's world, or bring it up to the server's
    definition when that changed since (within the registering transaction)."""
    check = admission.world
    definition = dict(check.definition) if check else {}
    fingerprint = check.server_fingerprint if check else ""
    packages = dict(check.server_package_versions) if check else {}
    values = {
        "id": admission.world_id,
        "signature": admission.signature,
        "created_at": utcnow(),
        "definition": definition,
        "world_fingerprint": fingerprint,
        "package_versions": packages,
    }
    if insert_ignore(s, WorldRow, values):
        return
    s.execute(
        sa.update(WorldRow)
        .where(
            WorldRow.id == admission.world_id,
            WorldRow.world_fingerprint != fingerprint,
        )
        .values(
            signature=admission.signature,
            definition=definition,
            world_fingerprint=fingerprint,
            package_versions=packages,
        )
    )
