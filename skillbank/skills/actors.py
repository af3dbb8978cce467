"""Actors: deterministic policies ``a = pi(s, q)`` for continuous worlds, rebuilt from arrays.

``DeterministicActor`` is TD3/DDPG's ``tanh(mu(obs ++ one_hot(q)))``; ``GaussianActor`` is SAC's
squashed Gaussian, of which ``act`` returns the mean action ``tanh(mu(latent(x)))``. Both are
scaled from ``[-1, 1]`` to the action bounds, as SB3 unscales its actions.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from skillbank.arrays import Float32Array
from skillbank.errors import ArtifactError
from skillbank.skills.nets import (
    arch_bounds,
    arch_int,
    arch_ints,
    augmented_input,
    check_tensors,
    export_mlp,
    load_mlp,
    mlp,
    mlp_shapes,
    scale_to_bounds,
)

ACTOR_KINDS = ("deterministic", "gaussian")


@runtime_checkable
class Actor(Protocol):
    """A deterministic policy of the augmented MDP."""

    @property
    def kind(self) -> str:
        """One of :data:`ACTOR_KINDS`."""
        ...

    def act(self, obs: NDArray[Any], q: NDArray[Any]) -> Float32Array:
        """Actions ``(n, action_dim)`` in world units for ``obs (n, obs_dim)``, ``q (n,)``."""
        ...

    def torch_act(self, x: torch.Tensor) -> torch.Tensor:
        """Differentiable actions of augmented inputs ``x = obs ++ one_hot(q)``."""
        ...

    def arch(self) -> dict[str, Any]:
        """JSON-able architecture description (enough to rebuild with the tensors)."""
        ...

    def state_dict(self) -> dict[str, Float32Array]:
        """Float32 arrays by name, safetensors-compatible."""
        ...


class _BoundedActor:
    """Shared bookkeeping: sizes, bounds, numpy entry point."""

    kind = ""

    def __init__(
        self,
        obs_dim: int,
        n_fspa_states: int,
        action_dim: int,
        hidden: list[int],
        action_low: NDArray[Any],
        action_high: NDArray[Any],
    ) -> None:
        self.obs_dim = obs_dim
        self.n_fspa_states = n_fspa_states
        self.action_dim = action_dim
        self.hidden = list(hidden)
        self.action_low: Float32Array = np.asarray(action_low, dtype=np.float32).reshape(-1)
        self.action_high: Float32Array = np.asarray(action_high, dtype=np.float32).reshape(-1)

    def unit_action(self, x: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def torch_act(self, x: torch.Tensor) -> torch.Tensor:
        return scale_to_bounds(self.unit_action(x), self.action_low, self.action_high)

    def act(self, obs: NDArray[Any], q: NDArray[Any]) -> Float32Array:
        with torch.no_grad():
            x = augmented_input(obs, q, self.obs_dim, self.n_fspa_states)
            return self.torch_act(x).numpy().astype(np.float32)

    def arch(self) -> dict[str, Any]:
        return {
            "obs_dim": self.obs_dim,
            "n_fspa_states": self.n_fspa_states,
            "action_dim": self.action_dim,
            "hidden": list(self.hidden),
            "activation": "relu",
            "action_low": [float(v) for v in self.action_low],
            "action_high": [float(v) for v in self.action_high],
        }


class DeterministicActor(_BoundedActor):
    """``a = scale(tanh(mu(obs ++ one_hot(q))))`` (TD3, DDPG)."""

    kind = "deterministic"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.mu = mlp([self.obs_dim + self.n_fspa_states, *self.hidden, self.action_dim])
        self.mu.eval()

    def unit_action(self, x: torch.Tensor) -> torch.Tensor:
        """``tanh(mu(x))`` in ``[-1, 1]``, before scaling to the action bounds."""
        return torch.tanh(self.mu(x))

    def state_dict(self) -> dict[str, Float32Array]:
        """The ``mu`` network's weights and biases as float32 arrays."""
        return export_mlp("mu", self.mu)


class GaussianActor(_BoundedActor):
    """SAC's squashed Gaussian; ``act`` is its mean ``scale(tanh(mu(latent(x))))``."""

    kind = "gaussian"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        sizes = [self.obs_dim + self.n_fspa_states, *self.hidden]
        self.latent = mlp(sizes, final_relu=True) if self.hidden else nn.Sequential()
        last = self.hidden[-1] if self.hidden else sizes[0]
        self.mu = nn.Sequential(nn.Linear(last, self.action_dim))
        self.log_std = nn.Sequential(nn.Linear(last, self.action_dim))
        for module in (self.latent, self.mu, self.log_std):
            module.eval()

    def unit_action(self, x: torch.Tensor) -> torch.Tensor:
        """The mean action ``tanh(mu(latent(x)))`` in ``[-1, 1]``, before scaling."""
        return torch.tanh(self.mu(self.latent(x)))

    def state_dict(self) -> dict[str, Float32Array]:
        """The ``latent``, ``mu`` and ``log_std`` networks' weights as float32 arrays."""
        out = export_mlp("latent", self.latent)
        out.update(export_mlp("mu", self.mu))
        out.update(export_mlp("log_std", self.log_std))
        return out


def actor_from_arrays(kind: str, arch: Mapping[str, Any], tensors: Mapping[str, Any]) -> Actor:
    """Rebuild an actor from its description and float32 arrays; ArtifactError on mismatch."""
    if kind not in ACTOR_KINDS:
        raise ArtifactError(f"unknown actor kind {kind!r} (known: {', '.join(ACTOR_KINDS)})")
    what = f"{kind} actor"
    obs_dim = arch_int(arch, "obs_dim", what)
    n_q = arch_int(arch, "n_fspa_states", what)
    action_dim = arch_int(arch, "action_dim", what)
    hidden = arch_ints(arch, "hidden", what)
    if arch.get("activation", "relu") != "relu":
        raise ArtifactError(f"{what}: only 'relu' activations are supported")
    low, high = arch_bounds(arch, what, action_dim)
    n_in = obs_dim + n_q
    if kind == "deterministic":
        arrays = check_tensors(what, tensors, mlp_shapes("mu", [n_in, *hidden, action_dim]))
        det = DeterministicActor(obs_dim, n_q, action_dim, hidden, low, high)
        load_mlp("mu", det.mu, arrays)
        return det
    last = hidden[-1] if hidden else n_in
    expected = mlp_shapes("latent", [n_in, *hidden])
    expected.update(mlp_shapes("mu", [last, action_dim]))
    expected.update(mlp_shapes("log_std", [last, action_dim]))
    arrays = check_tensors(what, tensors, expected)
    gauss = GaussianActor(obs_dim, n_q, action_dim, hidden, low, high)
    load_mlp("latent", gauss.latent, arrays)
    load_mlp("mu", gauss.mu, arrays)
    load_mlp("log_std", gauss.log_std, arrays)
    return gauss
