"""The thesis' 8 x 10 grid world (thesis section 6.6.1), with its exact model.

The agent sits on an integer cell ``(x, y)``, ``x in 0..7``, ``y in 0..9``. Actions are
``0`` up (``y + 1``), ``1`` down (``y - 1``), ``2`` left (``x - 1``), ``3`` right (``x + 1``) and
``4`` stay. The thesis says the agent "follows that command with probability 0.8 or chooses a random
action with probability 0.2": with probability ``1 - slip`` the commanded action is taken, with
probability ``slip`` an action drawn uniformly from *all five* (so the random draw may equal the
command, and the command is executed with probability ``1 - slip + slip / 5``). A move off the
grid leaves the agent where it is.

Because the dynamics are known, :meth:`GridWorldEnv.exact_model` returns the transition tensor
``P[s, a, s'] = (1 - slip) 1[m(s, a) = s'] + (slip / 5) sum_b 1[m(s, b) = s']`` so that problems
on this world can be solved exactly by value iteration.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from skillbank.errors import WorldError
from skillbank.sim.drawing import draw_grid
from skillbank.sim.signatures import GRID_REGIONS, grid_signature
from skillbank.spec import compile_atoms
from skillbank.spec.ast import Atom
from skillbank.worlds import TabularModel

logger = logging.getLogger(__name__)

WIDTH = 8
HEIGHT = 10
N_ACTIONS = 5
ACTION_NAMES = ("up", "down", "left", "right", "stay")
# (dx, dy) per action, in the order of ACTION_NAMES.
MOVES: NDArray[np.int64] = np.array([(0, 1), (0, -1), (-1, 0), (1, 0), (0, 0)], dtype=np.int64)

REGION_COLORS: Mapping[str, tuple[int, int, int]] = {
    "r": (230, 80, 80),
    "g": (80, 190, 90),
    "b": (80, 120, 230),
}

#: A predicate over candidate start states: ``(k, dim) -> (k,) bool``.
GoalTest = Callable[[NDArray[np.float64]], NDArray[np.bool_]]


@dataclass(frozen=True)
class GridModel(TabularModel):
    """The exact model of a :class:`GridWorldEnv`: a :class:`~skillbank.worlds.TabularModel`
    (``P[s, a, s']`` over cells, ``cell_obs[s]`` the observation ``(x, y)`` of cell ``s``,
    cells numbered row by row, ``s = y * width + x``) that also looks cells up by position."""

    def cell_index(self, x: int, y: int) -> int:
        """The index ``y * width + x`` of cell ``(x, y)``."""
        if not (0 <= x < self.width and 0 <= y < self.height):
            raise WorldError(f"cell ({x}, {y}) is outside the {self.width} x {self.height} grid")
        return int(y) * self.width + int(x)


def _move_table(width: int, height: int) -> NDArray[np.int64]:
    """``next[s, a]``: the cell reached from ``s`` by action ``a`` when it is executed."""
    xs, ys = np.meshgrid(np.arange(width), np.arange(height))  # (height, width), row = y
    x = xs.reshape(-1, 1) + MOVES[None, :, 0]
    y = ys.reshape(-1, 1) + MOVES[None, :, 1]
    off = (x < 0) | (x >= width) | (y < 0) | (y >= height)
    stay = np.arange(width * height)[:, None].repeat(N_ACTIONS, axis=1)
    return np.where(off, stay, y * width + x)


def build_grid_model(width: int = WIDTH, height: int = HEIGHT, slip: float = 0.2) -> GridModel:
    """``P[s, a, s'] = (1 - slip) 1[m(s, a) = s'] + (slip / |A|) sum_b 1[m(s, b) = s']``."""
    nxt = _move_table(width, height)
    n = width * height
    executed = np.zeros((n, N_ACTIONS, n), dtype=np.float64)
    np.put_along_axis(executed, nxt[:, :, None], 1.0, axis=2)
    random_part = executed.mean(axis=1, keepdims=True)  # uniform over all actions
    P = (1.0 - slip) * executed + slip * random_part
    cells = np.arange(n)
    cell_obs = np.stack([cells % width, cells // width], axis=1).astype(np.float32)
    return GridModel(P=P, cell_obs=cell_obs, width=width, height=height)


class GridWorldEnv(gym.Env[NDArray[np.float32], np.int64]):
    """``skillbank/GridWorld-v0``: the thesis' grid world.

    :param slip: probability that the commanded action is replaced by one drawn uniformly from
        all five actions (the draw may equal the command). The thesis' value is 0.2.
    :param regions: predicate name -> definition over ``x`` and ``y`` (the thesis' r, g, b).
    :param horizon: steps after which an episode is truncated (the thesis' 200).
    :param render_mode: ``None`` or ``"rgb_array"``.

    Reset options: ``{"cell": (x, y)}`` starts on that cell; ``{"start_near": goal_test,
    "start_radius": k}`` starts on a cell within Manhattan distance ``k`` of a cell whose
    observation passes ``goal_test`` (the reverse curriculum's hook). Otherwise the start cell is
    uniform over the grid.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012

    def __init__(
        self,
        slip: float = 0.2,
        regions: Mapping[str, str] | None = None,
        horizon: int = 200,
        render_mode: str | None = None,
    ) -> None:
        if not 0.0 <= slip <= 1.0:
            raise WorldError(f"slip must lie in [0, 1], got {slip}")
        if horizon < 1:
            raise WorldError(f"horizon must be positive, got {horizon}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise WorldError(f"render_mode {render_mode!r} not supported (use 'rgb_array')")
        self.slip = float(slip)
        self.horizon = int(horizon)
        self.render_mode = render_mode
        self.regions: dict[str, str] = dict(GRID_REGIONS if regions is None else regions)
        self.signature = grid_signature(self.regions)
        self.model = build_grid_model(WIDTH, HEIGHT, self.slip)
        self._next = _move_table(WIDTH, HEIGHT)
        self.observation_space = gym.spaces.Box(
            low=np.zeros(2, dtype=np.float32),
            high=np.array([WIDTH - 1, HEIGHT - 1], dtype=np.float32),
            dtype=np.float32,
        )
        self.action_space = gym.spaces.Discrete(N_ACTIONS)
        self._cell = 0
        self._t = 0
        self._region_masks: dict[str, NDArray[np.bool_]] | None = None

    def exact_model(self) -> GridModel:
        """The transition tensor and cell observations of this world (see :class:`GridModel`)."""
        return self.model

    def enumerate_states(self) -> NDArray[np.float64]:
        """Every observation this world can produce, ``(n_cells, 2)``; ``info["state_index"]``
        of a reset or step is the row of the current one."""
        return self.model.cell_obs.astype(np.float64)

    def region_cells(self) -> dict[str, NDArray[np.bool_]]:
        """For each region predicate, a boolean mask over cells (index ``y * width + x``)."""
        if self._region_masks is None:
            names = sorted(self.regions)
            compiled = compile_atoms([Atom(n) for n in names], self.signature)
            truth = compiled.truth(self.model.cell_obs.astype(np.float64))
            self._region_masks = {n: truth[:, i] for i, n in enumerate(names)}
        return dict(self._region_masks)

    def _obs(self) -> NDArray[np.float32]:
        return np.array(self.model.cell_obs[self._cell], dtype=np.float32)

    def _start_cell(self, options: Mapping[str, Any]) -> int:
        if "cell" in options:
            x, y = options["cell"]
            return self.model.cell_index(int(x), int(y))
        goal_test: GoalTest | None = options.get("start_near")
        if goal_test is not None:
            cells = self.model.cell_obs.astype(np.float64)
            goals = cells[np.asarray(goal_test(cells), dtype=bool)]
            if len(goals):
                radius = float(options.get("start_radius", 0))
                dist = np.abs(cells[:, None, :] - goals[None, :, :]).sum(axis=2).min(axis=1)
                near = np.flatnonzero(dist <= radius)
                return int(self.np_random.choice(near))
            logger.debug("no cell passes the curriculum's goal test; starting uniformly")
        return int(self.np_random.integers(self.model.n_cells))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start an episode (see the class docstring for the options)."""
        super().reset(seed=seed)
        self._cell = self._start_cell(options or {})
        self._t = 0
        return self._obs(), {"cell": self._cell, "state_index": self._cell}

    def step(
        self, action: np.int64 | int
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Take ``action``; with probability ``slip`` a uniformly random action instead.

        The world itself gives no reward and never terminates: tasks come from the FSPA wrapper.
        """
        a = int(action)
        if not 0 <= a < N_ACTIONS:
            raise WorldError(f"action must be in 0..{N_ACTIONS - 1}, got {action!r}")
        if self.slip > 0.0 and self.np_random.random() < self.slip:
            a = int(self.np_random.integers(N_ACTIONS))
        self._cell = int(self._next[self._cell, a])
        self._t += 1
        truncated = self._t >= self.horizon
        info = {"cell": self._cell, "state_index": self._cell, "executed_action": a}
        return self._obs(), 0.0, False, truncated, info

    def render(self) -> NDArray[np.uint8] | None:
        """An RGB picture of the grid: regions in their colours, the agent as a dark disc."""
        if self.render_mode != "rgb_array":
            return None
        masks = self.region_cells()
        colors = {n: REGION_COLORS.get(n, (200, 170, 60)) for n in masks}
        x, y = (int(v) for v in self.model.cell_obs[self._cell])
        return draw_grid(WIDTH, HEIGHT, masks, colors, (x, y))
