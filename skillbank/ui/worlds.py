"""The worlds pages' content: each world as ``GET /api/v1/worlds`` serves it.

A world's row gives its id, description, world fingerprint, capabilities, package versions,
signature (fields and predicates) and definition (constants, the env, episode handling).
Fields the read model lacks (a registry from before the world identity) are taken from the
server's own world catalog, which is where the API reads them from.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from skillbank.api.schemas import WorldRead
from skillbank.errors import NotFoundError, SkillbankError, close_matches
from skillbank.registry import Registry


@dataclass(frozen=True)
class PredicateLine:
    """A predicate of a world: its definition and whether it is actionable."""

    name: str
    definition: str
    actionable: bool


@dataclass(frozen=True)
class FieldLine:
    """A field of a world's state vector: its slot and whether it is a constant."""

    name: str
    slot: str
    constant: bool


@dataclass(frozen=True)
class WorldView:
    """One world on the worlds pages."""

    world: WorldRead
    aliases: tuple[str, ...]
    source: str
    world_fingerprint: str
    capabilities: Mapping[str, bool]
    package_versions: Mapping[str, str]
    fields: tuple[FieldLine, ...]
    constants: Mapping[str, Any]
    predicates: tuple[PredicateLine, ...]
    definition: Mapping[str, Any]
    skills: int

    @property
    def id(self) -> str:
        """The world id."""
        return self.world.id


def _catalog_world(world_id: str) -> Any:
    """The server's own world (None when its catalog does not have it)."""
    # the worlds import gymnasium; pages load without it
    from skillbank.worlds import get_world  # noqa: PLC0415

    try:
        return get_world(world_id)
    except SkillbankError:
        return None


def _identity(world: WorldRead) -> dict[str, Any]:
    """The world's identity facts: the read model's, else the server catalog's."""
    facts: dict[str, Any] = {
        "aliases": tuple(getattr(world, "aliases", ()) or ()),
        "source": str(getattr(world, "source", "") or ""),
        "world_fingerprint": str(getattr(world, "world_fingerprint", "") or ""),
        "capabilities": dict(getattr(world, "capabilities", {}) or {}),
        "package_versions": dict(getattr(world, "package_versions", {}) or {}),
        "definition": dict(getattr(world, "definition", {}) or {}),
    }
    if all(facts[k] for k in ("world_fingerprint", "capabilities", "definition")):
        return facts
    known = _catalog_world(world.id)
    if known is None:
        return facts
    described = known.describe()
    for key in facts:
        value = described[key]
        facts[key] = facts[key] or (tuple(value) if key == "aliases" else value)
    return facts


def _fields(signature: Mapping[str, Any], constants: Mapping[str, Any]) -> tuple[FieldLine, ...]:
    out = []
    for name, slot in (signature.get("fields") or {}).items():
        text = f"[{slot[0]}, {slot[1]})" if isinstance(slot, list | tuple) else str(slot)
        out.append(FieldLine(str(name), text, name in constants))
    return tuple(out)


def _predicates(signature: Mapping[str, Any]) -> tuple[PredicateLine, ...]:
    return tuple(
        PredicateLine(str(name), str(p.get("definition", "")), bool(p.get("actionable", True)))
        for name, p in (signature.get("predicates") or {}).items()
    )


def world_view(registry: Registry, world: WorldRead) -> WorldView:
    """The page view of one world, with the number of skills registered for it."""
    facts = _identity(world)
    constants = dict(facts["definition"].get("constants") or {})
    signature = world.signature
    return WorldView(
        world=world,
        aliases=facts["aliases"],
        source=facts["source"],
        world_fingerprint=facts["world_fingerprint"],
        capabilities=facts["capabilities"],
        package_versions=facts["package_versions"],
        fields=_fields(signature, constants),
        constants=constants,
        predicates=_predicates(signature),
        definition=facts["definition"],
        skills=registry.list_skills(world=world.id, offset=0, limit=1).count,
    )


def list_worlds(registry: Registry) -> list[WorldView]:
    """Every world, as ``GET /api/v1/worlds`` lists them."""
    return [world_view(registry, WorldRead.of(w)) for w in registry.list_worlds()]


def find_world(registry: Registry, name: str) -> WorldView:
    """The world ``name`` (an id or alias) names, as ``GET /api/v1/worlds/{id}`` serves it;
    :class:`NotFoundError` with close matches otherwise."""
    worlds: Sequence[Any] = registry.list_worlds()
    known = _catalog_world(name)  # the server's own aliases
    wanted = {name} if known is None else {name, known.id}
    for w in worlds:
        if w.id in wanted or name in tuple(getattr(w, "aliases", ()) or ()):
            return world_view(registry, WorldRead.of(w))
    names = [w.id for w in worlds] + [a for w in worlds for a in getattr(w, "aliases", ()) or ()]
    raise NotFoundError(f"no world {name!r}", close=close_matches(name, names), world_id=name)
