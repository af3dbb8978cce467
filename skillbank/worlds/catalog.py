"""Where worlds come from: the built-ins, packages' entry points and the world path.

* the built-in worlds: TOML files shipped in this package (``skillbank/worlds/builtin``);
* Python packages, through the entry-point group ``skillbank.worlds``: each entry point
  names a :class:`WorldDefinition`, its TOML structure (a dict), a path to a world file, a
  list of those, or a function returning one;
* the world files of ``SKILLBANK_WORLD_PATH`` (directories or files, separated by ``:``).

All of these are configuration an operator controls; a world definition imports code, so no
request, upload or bundle ever adds one. Every world is registered with Gymnasium under its
id, so ``gymnasium.make(world_id)`` makes it with its episode handling.
"""

from __future__ import annotations

import functools
import importlib.metadata
import importlib.resources
import importlib.util
import logging
import os
import threading
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import gymnasium as gym

from skillbank.errors import WorldDefinitionError, WorldError, close_matches
from skillbank.layout import ObservationLayout
from skillbank.spec import StateSignature
from skillbank.worlds.definition import WorldDefinition
from skillbank.worlds.env import WorldEnv, import_named, make_inner_env
from skillbank.worlds.files import load_world_file, world_files
from skillbank.worlds.spaces import layout_of
from skillbank.worlds.versions import package_versions

logger = logging.getLogger(__name__)

ENTRY_POINT_GROUP = "skillbank.worlds"
WORLD_PATH_VARIABLE = "SKILLBANK_WORLD_PATH"
#: the source of the worlds shipped in this package
BUILT_IN = "built-in"


@dataclass(frozen=True, eq=False)
class World:
    """A world definition as loaded, with its signature, fingerprint and package versions.

    :param source: where it came from (``built-in``, ``entry point NAME``, ``file PATH``).
    """

    definition: WorldDefinition
    source: str = "python"

    @property
    def id(self) -> str:
        """The world id."""
        return self.definition.id

    @property
    def built_in(self) -> bool:
        """Whether the world is one shipped in this package."""
        return self.source == BUILT_IN

    @cached_property
    def layout(self) -> ObservationLayout:
        """How the env's observation becomes the state vector (its env made once, in this
        process, to read the observation space)."""
        env = make_inner_env(self.definition, self.definition.episode_steps)
        try:
            return layout_of(self.definition, env.observation_space)
        finally:
            env.close()

    @property
    def observation_size(self) -> int:
        """How many values the env's observation gives (the declared ``observation.size``,
        else :attr:`layout`'s)."""
        declared = self.definition.observation_size
        return declared if declared is not None else self.layout.size

    @cached_property
    def signature(self) -> StateSignature:
        """The state signature specs on this world are parsed against."""
        return self.definition.signature_for(self.observation_size)

    @cached_property
    def fingerprint(self) -> str:
        """The world fingerprint (:meth:`WorldDefinition.fingerprint_for`)."""
        return self.definition.fingerprint_for(self.signature)

    @cached_property
    def package_versions(self) -> dict[str, str]:
        """The versions of the distributions the world's code comes from."""
        return package_versions(self.definition)

    def capabilities(self) -> dict[str, bool]:
        """Which optional capabilities the world declares."""
        d = self.definition
        return {
            "exact_model": bool(d.model_source),
            "curriculum_reset": bool(d.training.reset),
            "goal_relabelling": bool(d.training.goal_fields and d.training.achieved_field),
            "label_function": bool(d.labels_function),
        }

    def label_function(self) -> Any:
        """The world's label function (``None`` without one): code an operator configured,
        imported here, for the runtime of policies this process validates."""
        if not self.definition.labels_function:
            return None
        return import_named(self.definition.labels_function, "labels.function")

    def make(self, episode_steps: int | None = None, **kwargs: Any) -> WorldEnv:
        """A new env of this world (the world layer's own, without Gymnasium's wrappers)."""
        return WorldEnv(self.definition, episode_steps, **kwargs)

    def describe(self) -> dict[str, Any]:
        """Everything ``world show`` and ``GET /worlds/{id}`` tell about the world."""
        sig = self.signature
        return {
            "id": self.id,
            "aliases": list(self.definition.aliases),
            "description": self.definition.description,
            "source": self.source,
            "world_fingerprint": self.fingerprint,
            "package_versions": dict(self.package_versions),
            "capabilities": self.capabilities(),
            "signature": sig.to_dict(),
            "definition": self.definition.to_json(),
        }


class WorldCatalog:
    """The worlds a process knows, by id and alias, each registered with Gymnasium."""

    def __init__(self, worlds: Iterable[World] = ()) -> None:
        self._worlds: dict[str, World] = {}
        self._aliases: dict[str, str] = {}
        self._lock = threading.Lock()
        for world in worlds:
            self.add(world)

    def add(self, world: World) -> World:
        """Add ``world`` (refusing an id or alias another world already has) and register it
        with Gymnasium; adding the same definition again returns the known one."""
        with self._lock:
            known = self._worlds.get(world.id)
            if known is not None:
                if known.definition.to_json() == world.definition.to_json():
                    return known
                raise WorldDefinitionError(
                    f"world {world.id!r} is defined twice: by {known.source} and by {world.source}",
                    origin=world.definition.origin,
                    key="id",
                )
            for alias in world.definition.aliases:
                if alias in self._aliases or alias in self._worlds:
                    raise WorldDefinitionError(
                        f"alias {alias!r} is taken", origin=world.definition.origin, key="aliases"
                    )
            self._worlds[world.id] = world
            self._aliases.update(dict.fromkeys(world.definition.aliases, world.id))
        _register_with_gymnasium(world)
        return world

    def ids(self) -> list[str]:
        """The world ids, sorted."""
        return sorted(self._worlds)

    def worlds(self) -> list[World]:
        """Every world, sorted by id."""
        return [self._worlds[i] for i in self.ids()]

    def aliases(self) -> dict[str, str]:
        """Alias -> world id."""
        return dict(self._aliases)

    def resolve_id(self, name: str) -> str:
        """The world id of ``name`` (an id or an alias); :class:`WorldError` otherwise."""
        if name in self._worlds:
            return name
        if name in self._aliases:
            return self._aliases[name]
        known = [*self._worlds, *self._aliases]
        matches = close_matches(name, known)
        hint = f"; did you mean {', '.join(repr(m) for m in matches)}?" if matches else ""
        raise WorldError(
            f"unknown world {name!r}{hint} (known: {', '.join(known)}). An operator adds a "
            f"world with a world file in {WORLD_PATH_VARIABLE} or a package's "
            f"'{ENTRY_POINT_GROUP}' entry point",
            world_id=name,
            close_matches=matches,
        )

    def get(self, name: str) -> World:
        """The world ``name`` (an id or an alias) names."""
        return self._worlds[self.resolve_id(name)]


def _register_with_gymnasium(world: World) -> None:
    spec = gym.registry.get(world.id)
    creator = getattr(spec, "entry_point", None) if spec is not None else None
    if isinstance(creator, functools.partial) and creator.args == (world.definition,):
        return
    if spec is not None:
        del gym.registry[world.id]  # a new definition of the id replaces the last
    gym.register(id=world.id, entry_point=functools.partial(WorldEnv, world.definition))


# ---- the sources ------------------------------------------------------------------------------


def _installed(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def builtin_worlds() -> list[World]:
    """The worlds shipped with skillbank whose packages are installed (the panda-gym world
    only with ``skillbank[panda]``)."""
    folder = importlib.resources.files("skillbank.worlds") / "builtin"
    out = []
    for item in sorted(folder.iterdir(), key=lambda p: p.name):
        if item.name.endswith(".toml"):
            with importlib.resources.as_file(item) as path:
                definition = load_world_file(path)
            missing = [m for m in definition.imports if not _installed(m)]
            if missing:
                logger.debug("built-in world %s needs %s: not installed", definition.id, missing)
                continue
            out.append(World(definition, BUILT_IN))
    return out


def _definitions_of(obj: Any, origin: str) -> list[WorldDefinition]:
    if callable(obj) and not isinstance(obj, WorldDefinition):
        obj = obj()
    if isinstance(obj, WorldDefinition):
        return [obj]
    if isinstance(obj, Mapping):
        return [WorldDefinition.from_mapping(obj, origin=origin)]
    if isinstance(obj, str | Path):
        return [load_world_file(obj)]
    if isinstance(obj, list | tuple):
        return [d for item in obj for d in _definitions_of(item, origin)]
    raise WorldDefinitionError(
        f"an entry point of '{ENTRY_POINT_GROUP}' gives a {type(obj).__name__}: expected a "
        "WorldDefinition, its TOML structure, a world file's path or a list of them",
        origin=origin,
    )


def entry_point_worlds() -> list[World]:
    """The worlds installed packages declare in the ``skillbank.worlds`` entry-point group."""
    out: list[World] = []
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        origin = f"entry point {ep.name} ({ep.value})"
        try:
            loaded = ep.load()
        except Exception as exc:  # an installed package's code: say which and what
            raise WorldDefinitionError(
                f"cannot load: {type(exc).__name__}: {exc}", origin=origin
            ) from exc
        out.extend(World(d, origin) for d in _definitions_of(loaded, origin))
    return out


def path_worlds(world_path: str) -> list[World]:
    """The worlds of the files and directories of ``world_path`` (``:``-separated)."""
    out = []
    for entry in (e for e in world_path.split(os.pathsep) if e):
        for file in world_files(entry):
            out.append(World(load_world_file(file), f"file {file}"))
    return out


def load_catalog(world_path: str | None = None, entry_points: bool = True) -> WorldCatalog:
    """The built-ins, then the entry points' worlds, then ``world_path``'s."""
    worlds = builtin_worlds()
    if entry_points:
        worlds += entry_point_worlds()
    if world_path:
        worlds += path_worlds(world_path)
    return WorldCatalog(worlds)


_DEFAULT: WorldCatalog | None = None
_DEFAULT_LOCK = threading.Lock()


def default_catalog() -> WorldCatalog:
    """The process's catalog, read once from the built-ins, the entry points and
    ``SKILLBANK_WORLD_PATH``."""
    global _DEFAULT
    with _DEFAULT_LOCK:
        if _DEFAULT is None:
            _DEFAULT = load_catalog(os.environ.get(WORLD_PATH_VARIABLE, ""))
        return _DEFAULT


def is_world_file(name: str) -> bool:
    """Whether a CLI argument names a world file (an existing ``*.toml`` path)."""
    return name.endswith(".toml") and Path(name).is_file()


def resolve_world(name: str, files: bool = False) -> World:
    """The world ``name`` names: an id or alias of the catalog, or, with ``files``, a world
    file's path (local work only: the file's world is added to this process's catalog)."""
    catalog = default_catalog()
    if is_world_file(name):
        if not files:
            raise WorldError(
                f"{name!r} is a world file; here the world must be one the server knows "
                "(an id or alias): a world file is local",
                world_id=name,
            )
        return catalog.add(World(load_world_file(name), f"file {name}"))
    return catalog.get(name)
