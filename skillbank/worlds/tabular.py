"""A world's exact tabular model, from what its env publishes.

``[model] source = NAME`` names an attribute of the env (``env.unwrapped.NAME``):

* a toy-text transition table ``P[s][a] = [(probability, s', reward, done), ...]`` (FrozenLake,
  CliffWalking, Taxi), on a Discrete observation with a 2-D ``observation.grid``. The model's
  cells are numbered as the grid world's are (``x`` the first coordinate, ``y`` the second,
  cell ``y * width + x``), so every solver and tabular critic reads them alike; exact reports
  start from the env's own initial-state distribution (``initial_state_distrib``) and, under
  ``termination = "end"``, the cells whose entering transitions are marked done end the trace.
* or a method returning a model of that shape itself (the built-in grid world's
  ``exact_model``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from skillbank.errors import WorldError
from skillbank.layout import ObservationLayout
from skillbank.worlds.definition import WorldDefinition


@dataclass(frozen=True)
class TabularModel:
    """``P[s, a, s']`` over cells, ``cell_obs[s]`` each cell's state vector, the grid's
    ``width`` and ``height``, the initial distribution over cells (``None``: uniform) and the
    cells that end an episode when entered (``None``: none)."""

    P: NDArray[np.float64]
    cell_obs: NDArray[np.float32]
    width: int
    height: int
    initial: NDArray[np.float64] | None = None
    ends: NDArray[np.bool_] | None = None

    @property
    def n_cells(self) -> int:
        """Number of cells."""
        return int(self.P.shape[0])

    @property
    def n_actions(self) -> int:
        """Number of actions."""
        return int(self.P.shape[1])

    def obs_index(self, obs: NDArray[Any]) -> NDArray[np.int64]:
        """Cell indices of state vectors ``(..., dim)`` (rounded to the nearest cell)."""
        xy: NDArray[np.int64] = np.rint(np.asarray(obs)[..., :2]).astype(np.int64)
        return np.asarray(xy[..., 1] * self.width + xy[..., 0], dtype=np.int64)


def model_from_env(
    definition: WorldDefinition, env: gym.Env[Any, Any], layout: ObservationLayout
) -> Any:
    """The exact model ``definition``'s ``[model] source`` names (see the module docstring)."""
    source = definition.model_source
    raw = getattr(env.unwrapped, source, None)
    if raw is None:
        raise definition.error(f"the env has no attribute {source!r}", key="model.source")
    if callable(raw):
        return _with_constants(definition, layout, raw())
    if isinstance(raw, dict):
        return _from_toy_text(definition, env, layout, raw)
    raise definition.error(
        f"model.source {source!r} is a {type(raw).__name__}: expected a toy-text table "
        "P[s][a] = [(p, s', r, done)] or a method returning a model",
        key="model.source",
    )


def _with_constants(definition: WorldDefinition, layout: ObservationLayout, model: Any) -> Any:
    """An env's own model, its cells' observations followed by the world's constants (the
    state vectors the automaton reads)."""
    if not layout.constants and not layout.labels:
        return model
    if layout.labels:
        raise definition.error("an exact model needs a world without labels", key="model")
    cells = np.asarray(model.cell_obs)
    extra = np.broadcast_to(np.asarray(layout.constants), (len(cells), len(layout.constants)))
    return TabularModel(
        P=np.asarray(model.P, dtype=np.float64),
        cell_obs=np.concatenate([cells, extra], axis=1).astype(np.float32),
        width=int(model.width),
        height=int(model.height),
        initial=getattr(model, "initial", None),
        ends=getattr(model, "ends", None),
    )


def _from_toy_text(
    definition: WorldDefinition,
    env: gym.Env[Any, Any],
    layout: ObservationLayout,
    table: dict[int, dict[int, list[tuple[float, int, float, bool]]]],
) -> TabularModel:
    grid = layout.grid
    if layout.kind != "discrete" or len(grid) != 2:
        raise definition.error(
            "a toy-text model needs a Discrete observation with a 2-D observation.grid",
            key="model.source",
        )
    if not isinstance(env.action_space, gym.spaces.Discrete):
        raise definition.error("a toy-text model needs Discrete actions", key="model.source")
    rows, cols = int(grid[0]), int(grid[1])
    n, n_actions = rows * cols, int(env.action_space.n)
    # env index i = r * cols + c (row-major); model cell k = c * rows + r (x = r, y = c)
    env_of_cell = np.array([(k % rows) * cols + k // rows for k in range(n)], dtype=np.int64)
    cell_of_env = np.empty(n, dtype=np.int64)
    cell_of_env[env_of_cell] = np.arange(n)
    P = np.zeros((n, n_actions, n), dtype=np.float64)
    done_into = np.zeros(n, dtype=np.int8)  # 1: entered with done, 2: without, 3: both
    for i, actions in table.items():
        for a, outcomes in actions.items():
            for p, j, _reward, done in outcomes:
                P[cell_of_env[int(i)], int(a), cell_of_env[int(j)]] += float(p)
                done_into[cell_of_env[int(j)]] |= 1 if done else 2
    sums = P.sum(axis=2)
    if not np.allclose(sums, 1.0, atol=1e-9):
        raise WorldError(f"world {definition.id!r}: the model's rows do not sum to 1")
    ends = done_into == 1
    if definition.termination == "end" and np.any(done_into == 3):
        raise definition.error(
            "the model marks some cells done on one transition and not on another; exact "
            "reports need 'done' to depend on the cell entered",
            key="model.source",
        )
    isd = getattr(env.unwrapped, "initial_state_distrib", None)
    initial = None
    if isd is not None:
        initial = np.asarray(isd, dtype=np.float64)[env_of_cell]
    states = layout.grid_states()
    if states is None:
        raise definition.error("a toy-text model needs a world without labels", key="model")
    return TabularModel(
        P=P,
        cell_obs=states[env_of_cell].astype(np.float32),
        width=rows,
        height=cols,
        initial=initial,
        ends=ends if definition.termination == "end" else None,
    )
