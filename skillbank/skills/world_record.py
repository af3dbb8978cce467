"""What a skill records of the world it was trained in (bundle schema version 2).

A :class:`WorldRecord` is the world's fingerprint, the identity document it hashes, the
versions of the packages the world's code came from and the observation layout, taken from
this process's world catalog when a skill is trained. A bundle that records no world (schema
version 1, the zoo's) is taken to be of the built-in world of its id (:func:`assumed_record`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from skillbank.errors import WorldError
from skillbank.layout import ObservationLayout
from skillbank.worlds import World, get_world


@dataclass(frozen=True)
class WorldRecord:
    """A world as a skill records it.

    :param fingerprint: the world fingerprint (:attr:`skillbank.worlds.World.fingerprint`).
    :param identity: what the fingerprint hashes
        (:meth:`skillbank.worlds.WorldDefinition.identity`).
    :param package_versions: ``distribution -> version`` of the world's code.
    :param layout: how the env's observation becomes the state vector (None: not known
        without making the env).
    """

    fingerprint: str
    identity: Mapping[str, Any] | None = None
    package_versions: Mapping[str, str] = field(default_factory=dict)
    layout: ObservationLayout | None = None


def record_of(world: World, layout: ObservationLayout | None = None) -> WorldRecord:
    """The record of a world of this process (``layout``: its env's, where one was made)."""
    return WorldRecord(
        fingerprint=world.fingerprint,
        identity=world.definition.identity(world.signature),
        package_versions=dict(world.package_versions),
        layout=layout,
    )


def world_record(world_id: str, layout: ObservationLayout | None = None) -> WorldRecord:
    """The record of the world ``world_id`` names in this process (WorldError if unknown)."""
    return record_of(get_world(world_id), layout)


def assumed_record(world_id: str) -> WorldRecord | None:
    """The record a bundle without one (schema version 1) is taken to have: that of the
    built-in world of its id, or None where this process has no such built-in world."""
    try:
        world = get_world(world_id)
    except WorldError:
        return None
    if not world.built_in or world.id != world_id:
        return None
    return record_of(world)
