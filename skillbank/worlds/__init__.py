"""skillbank.worlds: any Gymnasium environment as a skillbank world.

A world is a Gymnasium env plus what skillbank must know to speak TLTL about it: how its
observation becomes the state vector, the fields, constants and predicates over that vector,
the episode's length and handling, and optional capabilities (an exact model, a reset to
chosen states, goal fields). One definition format (:class:`WorldDefinition`), written in
TOML (``skillbank train lab/reach.toml "F near_a"``) or from Python, behind every world,
the three built-in ones included; worlds come from the package, from installed packages'
``skillbank.worlds`` entry points and from ``SKILLBANK_WORLD_PATH``
(:mod:`skillbank.worlds.catalog`).

>>> from skillbank.worlds import get_world
>>> get_world("grid").id
'skillbank/GridWorld-v0'
"""

from __future__ import annotations

from typing import Any

from skillbank.spec import StateSignature
from skillbank.worlds.catalog import (
    ENTRY_POINT_GROUP,
    WORLD_PATH_VARIABLE,
    World,
    WorldCatalog,
    default_catalog,
    is_world_file,
    load_catalog,
    resolve_world,
)
from skillbank.worlds.definition import TrainingAids, WorldDefinition
from skillbank.worlds.env import WorldEnv
from skillbank.worlds.files import load_world_file
from skillbank.worlds.tabular import TabularModel

__all__ = [
    "ENTRY_POINT_GROUP",
    "WORLD_PATH_VARIABLE",
    "TabularModel",
    "TrainingAids",
    "World",
    "WorldCatalog",
    "WorldDefinition",
    "WorldEnv",
    "default_catalog",
    "get_world",
    "is_world_file",
    "known_worlds",
    "load_catalog",
    "load_world_file",
    "make_world",
    "resolve_world",
    "resolve_world_id",
    "world_signature",
]


def get_world(name: str | World | WorldDefinition, files: bool = False) -> World:
    """The world an id, alias, definition or (with ``files``) world file path names."""
    if isinstance(name, World):
        return name
    if isinstance(name, WorldDefinition):
        return default_catalog().add(World(name, name.origin))
    return resolve_world(name, files=files)


def known_worlds() -> list[World]:
    """Every world this process knows, sorted by id."""
    return default_catalog().worlds()


def resolve_world_id(name: str) -> str:
    """The world id of an id or alias (:class:`~skillbank.errors.WorldError` otherwise)."""
    return default_catalog().resolve_id(name)


def world_signature(name: str) -> StateSignature:
    """The state signature of a known world."""
    return get_world(name).signature


def make_world(
    name: str | World | WorldDefinition, episode_steps: int | None = None, **kwargs: Any
) -> WorldEnv:
    """A new env of a world (its episode length ``episode_steps``, default the world's)."""
    return get_world(name).make(episode_steps, **kwargs)
