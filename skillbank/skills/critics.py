"""Critics: Q-functions of the FSPA-augmented MDP, one interface for every kind.

A critic answers ``Q(s, q, a)`` for batches, where ``s`` is the world observation and ``q`` the
FSPA state (theory sec 3). Discrete critics return every action's value, ``(n, n_actions)``;
continuous ones the value of the given actions, ``(n,)``. Each kind is rebuilt by
:func:`critic_from_arrays` from its JSON-able ``arch()`` and ``state_dict()`` alone, in plain
torch/numpy (no Stable-Baselines3 at load time), validated against the description.

Network inputs are ``obs ++ one_hot(q)``, exactly what :class:`skillbank.sim.FSPAEnv` feeds a
learner, so weights trained on the wrapped env read the same vector here. Continuous critics
take actions in the world's units and rescale them to ``[-1, 1]`` internally, as SB3 stores them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from skillbank.arrays import Float32Array
from skillbank.errors import ArtifactError, ShapeError
from skillbank.skills.nets import (
    IntArray,
    arch_bounds,
    arch_int,
    arch_ints,
    augmented_input,
    check_obs_q,
    check_tensors,
    export_mlp,
    load_mlp,
    mlp,
    mlp_shapes,
    scale_to_unit,
)

CRITIC_KINDS = ("tabular", "mlp_q", "twin_q")
GRID_ORDERS = ("x_major", "y_major")


@runtime_checkable
class Critic(Protocol):
    """``Q(s, q, a)`` of one skill on its FSPA-augmented MDP."""

    @property
    def kind(self) -> str:
        """One of :data:`CRITIC_KINDS`."""
        ...

    @property
    def discrete(self) -> bool:
        """True when ``q_values`` returns every action's value."""
        ...

    def q_values(
        self, obs: NDArray[Any], q: NDArray[Any], actions: NDArray[Any] | None = None
    ) -> NDArray[np.float64]:
        """Discrete: ``(n, n_actions)``; continuous: ``(n,)`` for the given actions."""
        ...

    def arch(self) -> dict[str, Any]:
        """JSON-able architecture description (enough to rebuild with the tensors)."""
        ...

    def state_dict(self) -> dict[str, Float32Array]:
        """Float32 arrays, safetensors-compatible."""
        ...


class TabularCritic:
    """A table ``Q[cell, q, a]`` on a width x height integer grid.

    ``cell`` is ``x * height + y`` (``order="x_major"``) or ``y * width + x`` (``"y_major"``),
    from observations ``(x, y)`` that must be integer-valued cells of the grid.
    """

    kind = "tabular"
    discrete = True

    def __init__(self, table: NDArray[Any], width: int, height: int, order: str) -> None:
        if order not in GRID_ORDERS:
            raise ArtifactError(f"tabular critic: unknown grid order {order!r} (use {GRID_ORDERS})")
        if table.ndim != 3 or table.shape[0] != width * height:
            raise ArtifactError(
                f"tabular critic: table shape {table.shape} does not fit a {width}x{height} grid"
            )
        self.table: Float32Array = np.asarray(table, dtype=np.float32)
        self.width = width
        self.height = height
        self.order = order

    @property
    def n_fspa_states(self) -> int:
        """Automaton states the table covers (its second axis)."""
        return int(self.table.shape[1])

    @property
    def n_actions(self) -> int:
        """Discrete actions the table covers (its third axis)."""
        return int(self.table.shape[2])

    def cell_index(self, obs: NDArray[Any]) -> IntArray:
        """Cell ids of ``obs (n, 2)``; refuses points that are not cells of the grid."""
        xy = np.rint(np.asarray(obs, dtype=np.float64)).astype(np.int64)
        if not np.allclose(xy, obs) or np.any(xy < 0) or np.any(xy[:, 0] >= self.width):
            raise ShapeError(f"obs are not cells of the {self.width}x{self.height} grid")
        if np.any(xy[:, 1] >= self.height):
            raise ShapeError(f"obs are not cells of the {self.width}x{self.height} grid")
        if self.order == "x_major":
            return xy[:, 0] * self.height + xy[:, 1]
        return xy[:, 1] * self.width + xy[:, 0]

    def q_values(
        self, obs: NDArray[Any], q: NDArray[Any], actions: NDArray[Any] | None = None
    ) -> NDArray[np.float64]:
        """``Q[cell(obs), q, :]``, shape ``(n, n_actions)``."""
        obs_arr, q_arr = check_obs_q(obs, q, 2, self.n_fspa_states)
        values = self.table[self.cell_index(obs_arr), q_arr].astype(np.float64)
        if actions is None:
            return values
        return _take_actions(values, actions)

    def arch(self) -> dict[str, Any]:
        """The table's sizes and the grid's shape and cell order."""
        return {
            "n_cells": self.width * self.height,
            "n_fspa_states": self.n_fspa_states,
            "n_actions": self.n_actions,
            "width": self.width,
            "height": self.height,
            "order": self.order,
        }

    def state_dict(self) -> dict[str, Float32Array]:
        """``{"table": Q}``, a copy of the ``(n_cells, n_fspa_states, n_actions)`` table."""
        return {"table": self.table.copy()}


def _take_actions(values: NDArray[np.float64], actions: NDArray[Any]) -> NDArray[np.float64]:
    """``values[i, actions[i]]`` for a discrete critic asked about given actions."""
    a = np.asarray(actions).reshape(-1).astype(np.int64)
    if a.shape != (values.shape[0],) or a.min(initial=0) < 0 or a.max(initial=0) >= values.shape[1]:
        raise ShapeError(f"actions must be {values.shape[0]} ints in 0..{values.shape[1] - 1}")
    return values[np.arange(len(a)), a]


class MLPQCritic:
    """DQN's network: ``obs ++ one_hot(q) -> (n_actions,)`` values."""

    kind = "mlp_q"
    discrete = True

    def __init__(self, obs_dim: int, n_fspa_states: int, n_actions: int, hidden: list[int]) -> None:
        self.obs_dim = obs_dim
        self.n_fspa_states = n_fspa_states
        self.n_actions = n_actions
        self.hidden = list(hidden)
        self.net = mlp([obs_dim + n_fspa_states, *hidden, n_actions])
        self.net.eval()

    def torch_q(self, x: torch.Tensor) -> torch.Tensor:
        """All actions' values of augmented inputs ``x = obs ++ one_hot(q)`` (differentiable)."""
        out: torch.Tensor = self.net(x)
        return out

    def q_values(
        self, obs: NDArray[Any], q: NDArray[Any], actions: NDArray[Any] | None = None
    ) -> NDArray[np.float64]:
        """``(n, n_actions)`` values, or ``(n,)`` for the given actions."""
        with torch.no_grad():
            x = augmented_input(obs, q, self.obs_dim, self.n_fspa_states)
            values = self.net(x).numpy().astype(np.float64)
        return values if actions is None else _take_actions(values, actions)

    def arch(self) -> dict[str, Any]:
        """Input, output and hidden sizes of the network (ReLU activations)."""
        return {
            "obs_dim": self.obs_dim,
            "n_fspa_states": self.n_fspa_states,
            "n_actions": self.n_actions,
            "hidden": list(self.hidden),
            "activation": "relu",
        }

    def state_dict(self) -> dict[str, Float32Array]:
        """The network's weights and biases as float32 arrays (prefix ``q``)."""
        return export_mlp("q", self.net)


class TwinQCritic:
    """Continuous critics ``Q_k(obs ++ one_hot(q) ++ a)``; the value is ``min_k Q_k``.

    SAC and TD3 keep two (the min counters over-estimation); DDPG keeps one.
    """

    kind = "twin_q"
    discrete = False

    def __init__(
        self,
        obs_dim: int,
        n_fspa_states: int,
        action_dim: int,
        hidden: list[int],
        action_low: NDArray[Any],
        action_high: NDArray[Any],
        n_critics: int = 2,
    ) -> None:
        self.obs_dim = obs_dim
        self.n_fspa_states = n_fspa_states
        self.action_dim = action_dim
        self.hidden = list(hidden)
        self.n_critics = n_critics
        self.action_low: Float32Array = np.asarray(action_low, dtype=np.float32).reshape(-1)
        self.action_high: Float32Array = np.asarray(action_high, dtype=np.float32).reshape(-1)
        sizes = [obs_dim + n_fspa_states + action_dim, *hidden, 1]
        self.nets = nn.ModuleList([mlp(sizes) for _ in range(n_critics)])
        self.nets.eval()

    def torch_q(self, x: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """``min_k Q_k`` of augmented inputs and world-unit actions, shape ``(n,)``.

        Differentiable in ``actions``: policy extraction ascends it.
        """
        unit = scale_to_unit(actions, self.action_low, self.action_high)
        xa = torch.cat([x, unit], dim=1)
        values = torch.stack([net(xa).squeeze(-1) for net in self.nets], dim=0)
        return values.min(dim=0).values

    def q_values(
        self, obs: NDArray[Any], q: NDArray[Any], actions: NDArray[Any] | None = None
    ) -> NDArray[np.float64]:
        """``min_k Q_k(obs, q, actions)``, shape ``(n,)``; ``actions`` in world units."""
        if actions is None:
            raise ShapeError("a continuous critic needs the actions to evaluate")
        a = np.asarray(actions, dtype=np.float32)
        if a.ndim != 2 or a.shape[1] != self.action_dim or a.shape[0] != np.asarray(obs).shape[0]:
            raise ShapeError(f"actions must have shape (n, {self.action_dim}), got {a.shape}")
        with torch.no_grad():
            x = augmented_input(obs, q, self.obs_dim, self.n_fspa_states)
            return self.torch_q(x, torch.from_numpy(a)).numpy().astype(np.float64)

    def arch(self) -> dict[str, Any]:
        """Sizes, number of critics and action bounds (ReLU activations)."""
        return {
            "obs_dim": self.obs_dim,
            "n_fspa_states": self.n_fspa_states,
            "action_dim": self.action_dim,
            "hidden": list(self.hidden),
            "activation": "relu",
            "n_critics": self.n_critics,
            "action_low": [float(v) for v in self.action_low],
            "action_high": [float(v) for v in self.action_high],
        }

    def state_dict(self) -> dict[str, Float32Array]:
        """Each critic ``Q_k``'s weights and biases as float32 arrays (prefix ``q{k}``)."""
        out: dict[str, Float32Array] = {}
        for k, net in enumerate(self.nets):
            out.update(export_mlp(f"q{k}", net))  # type: ignore[arg-type]
        return out


def critic_from_arrays(kind: str, arch: Mapping[str, Any], tensors: Mapping[str, Any]) -> Critic:
    """Rebuild a critic from its description and float32 arrays; ArtifactError on mismatch."""
    if kind == "tabular":
        return _tabular_from_arrays(arch, tensors)
    if kind == "mlp_q":
        return _mlp_q_from_arrays(arch, tensors)
    if kind == "twin_q":
        return _twin_q_from_arrays(arch, tensors)
    raise ArtifactError(f"unknown critic kind {kind!r} (known: {', '.join(CRITIC_KINDS)})")


def _tabular_from_arrays(arch: Mapping[str, Any], tensors: Mapping[str, Any]) -> TabularCritic:
    what = "tabular critic"
    width = arch_int(arch, "width", what)
    height = arch_int(arch, "height", what)
    n_q = arch_int(arch, "n_fspa_states", what)
    n_actions = arch_int(arch, "n_actions", what)
    if arch_int(arch, "n_cells", what) != width * height:
        raise ArtifactError(f"{what}: n_cells must equal width * height")
    order = arch.get("order")
    if order not in GRID_ORDERS:
        raise ArtifactError(f"{what}: arch['order'] must be one of {GRID_ORDERS}, got {order!r}")
    arrays = check_tensors(what, tensors, {"table": (width * height, n_q, n_actions)})
    return TabularCritic(arrays["table"].copy(), width, height, str(order))


def _mlp_q_from_arrays(arch: Mapping[str, Any], tensors: Mapping[str, Any]) -> MLPQCritic:
    what = "mlp_q critic"
    obs_dim = arch_int(arch, "obs_dim", what)
    n_q = arch_int(arch, "n_fspa_states", what)
    n_actions = arch_int(arch, "n_actions", what)
    hidden = arch_ints(arch, "hidden", what)
    _check_activation(arch, what)
    arrays = check_tensors(what, tensors, mlp_shapes("q", [obs_dim + n_q, *hidden, n_actions]))
    critic = MLPQCritic(obs_dim, n_q, n_actions, hidden)
    load_mlp("q", critic.net, arrays)
    return critic


def _twin_q_from_arrays(arch: Mapping[str, Any], tensors: Mapping[str, Any]) -> TwinQCritic:
    what = "twin_q critic"
    obs_dim = arch_int(arch, "obs_dim", what)
    n_q = arch_int(arch, "n_fspa_states", what)
    action_dim = arch_int(arch, "action_dim", what)
    n_critics = arch_int(arch, "n_critics", what)
    hidden = arch_ints(arch, "hidden", what)
    _check_activation(arch, what)
    low, high = arch_bounds(arch, what, action_dim)
    sizes = [obs_dim + n_q + action_dim, *hidden, 1]
    expected: dict[str, tuple[int, ...]] = {}
    for k in range(n_critics):
        expected.update(mlp_shapes(f"q{k}", sizes))
    arrays = check_tensors(what, tensors, expected)
    critic = TwinQCritic(obs_dim, n_q, action_dim, hidden, low, high, n_critics)
    for k, net in enumerate(critic.nets):
        load_mlp(f"q{k}", net, arrays)  # type: ignore[arg-type]
    return critic


def _check_activation(arch: Mapping[str, Any], what: str) -> None:
    if arch.get("activation", "relu") != "relu":
        raise ArtifactError(f"{what}: only 'relu' activations are supported")
