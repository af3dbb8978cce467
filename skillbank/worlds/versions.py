"""The versions of the packages a world's code comes from (recorded with every skill)."""

from __future__ import annotations

import functools
import importlib.metadata
from typing import Any

import gymnasium as gym

from skillbank.worlds.definition import WorldDefinition


@functools.cache
def _distributions() -> dict[str, list[str]]:
    return dict(importlib.metadata.packages_distributions())


def _top_module(name: str) -> str:
    return name.split(":", 1)[0].split(".", 1)[0]


def _env_module(definition: WorldDefinition) -> str:
    if definition.entry_point:
        return _top_module(definition.entry_point)
    env_id = definition.env
    if ":" in env_id:
        return _top_module(env_id)
    # an env registered by one of the imports is that import's (listed already): nothing is
    # imported here to find out
    spec: Any = gym.registry.get(env_id)
    entry = getattr(spec, "entry_point", None)
    if isinstance(entry, str):
        return _top_module(entry)
    return _top_module(getattr(entry, "__module__", "") or "")


def package_versions(definition: WorldDefinition) -> dict[str, str]:
    """``distribution -> version`` for gymnasium, the modules the definition imports, the
    env's own module and the label and reset functions' modules."""
    modules = {"gymnasium", _env_module(definition), *map(_top_module, definition.imports)}
    for named in (definition.labels_function, definition.training.reset):
        if named and named != "options":
            modules.add(_top_module(named))
    out: dict[str, str] = {}
    dists = _distributions()
    for module in sorted(m for m in modules if m):
        for dist in dists.get(module, []):
            try:
                out[dist.lower()] = importlib.metadata.version(dist)
            except importlib.metadata.PackageNotFoundError:
                continue
    return dict(sorted(out.items()))
