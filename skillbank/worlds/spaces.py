"""From a Gymnasium observation space to an observation layout and the state vector's Box.

Box, Dict (of Boxes and Discretes, by the declared keys) and Discrete spaces become state
vectors; images and text cannot, and are refused with the reason.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from skillbank.layout import ObservationLayout
from skillbank.worlds.definition import WorldDefinition


def _is_image(space: gym.spaces.Box) -> bool:
    return len(space.shape) == 3 and space.dtype == np.uint8


def _flat_size(space: gym.Space[Any], where: str, definition: WorldDefinition) -> int:
    if isinstance(space, gym.spaces.Box):
        if _is_image(space):
            raise definition.error(
                f"{where} is an image {space.shape} (uint8): skillbank's predicates read a "
                "state vector; give the world the positions an image shows instead",
                key="observation",
            )
        return int(np.prod(space.shape))
    if isinstance(space, gym.spaces.Discrete):
        return 1
    if isinstance(space, gym.spaces.MultiDiscrete | gym.spaces.MultiBinary):
        return int(np.prod(space.shape))
    if isinstance(space, gym.spaces.Text):
        raise definition.error(
            f"{where} is text ({space}): a state vector holds numbers only", key="observation"
        )
    raise definition.error(
        f"{where} is a {type(space).__name__} space, which is not a state vector "
        "(a Box, a Dict with keys, or a Discrete)",
        key="observation",
    )


def layout_of(definition: WorldDefinition, space: gym.Space[Any]) -> ObservationLayout:
    """The layout of ``definition``'s state vector for the env's observation ``space``."""
    labels = definition.label_names
    constants = definition.constant_values()
    if isinstance(space, gym.spaces.Dict):
        keys = definition.observation_keys
        if not keys:
            raise definition.error(
                f"the observation is a Dict with entries {list(space.spaces)}: "
                "name the ones to use in observation.keys",
                key="observation.keys",
            )
        missing = [k for k in keys if k not in space.spaces]
        if missing:
            raise definition.error(
                f"observation.keys names {missing}, which the Dict space lacks "
                f"(it has {list(space.spaces)})",
                key="observation.keys",
            )
        sizes = tuple((k, _flat_size(space.spaces[k], f"entry {k!r}", definition)) for k in keys)
        layout = ObservationLayout("dict", sum(n for _, n in sizes), sizes, (), labels, constants)
    elif definition.observation_keys:
        raise definition.error(
            f"observation.keys is for a Dict space; the env's is {space}",
            key="observation.keys",
        )
    elif isinstance(space, gym.spaces.Discrete):
        grid = definition.observation_grid
        if grid and int(np.prod(grid)) != int(space.n):
            raise definition.error(
                f"observation.grid {list(grid)} has {int(np.prod(grid))} cells, the Discrete "
                f"space {int(space.n)}",
                key="observation.grid",
            )
        layout = ObservationLayout("discrete", max(len(grid), 1), (), grid, labels, constants)
    else:
        if definition.observation_grid:
            raise definition.error(
                f"observation.grid is for a Discrete space; the env's is {space}",
                key="observation.grid",
            )
        size = _flat_size(space, "the observation", definition)
        layout = ObservationLayout("box", size, (), (), labels, constants)
    declared = definition.observation_size
    if declared is not None and declared != layout.size:
        raise definition.error(
            f"observation.size is {declared}, but the env's observation gives {layout.size} values",
            key="observation.size",
        )
    return layout


def _bounds(space: gym.Space[Any]) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
    if isinstance(space, gym.spaces.Box):
        return space.low.reshape(-1).astype(np.float64), space.high.reshape(-1).astype(np.float64)
    if isinstance(space, gym.spaces.Discrete):
        lo = float(space.start)
        return np.array([lo]), np.array([lo + float(space.n) - 1])
    if isinstance(space, gym.spaces.MultiDiscrete):
        n = space.nvec.reshape(-1).astype(np.float64)
        return np.zeros_like(n), n - 1
    shape = int(np.prod(space.shape or (1,)))
    return np.zeros(shape), np.ones(shape)


def state_space(layout: ObservationLayout, space: gym.Space[Any]) -> gym.spaces.Box:
    """The Box of state vectors: the observation's bounds, unbounded label values, and the
    constants' own values."""
    if layout.passthrough and isinstance(space, gym.spaces.Box) and len(space.shape) == 1:
        return space
    if layout.kind == "dict":
        assert isinstance(space, gym.spaces.Dict)  # layout_of made a Dict layout of it
        parts = [_bounds(space.spaces[k]) for k, _ in layout.keys]
        low, high = np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
    elif layout.kind == "discrete" and layout.grid:
        low = np.zeros(len(layout.grid))
        high = np.asarray(layout.grid, dtype=np.float64) - 1
    else:
        low, high = _bounds(space)
    n_labels = len(layout.labels)
    consts = np.asarray(layout.constants, dtype=np.float64)
    low = np.concatenate([low, np.full(n_labels, -np.inf), consts])
    high = np.concatenate([high, np.full(n_labels, np.inf), consts])
    return gym.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
