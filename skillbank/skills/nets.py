"""Plain-torch building blocks shared by critics and actors.

Networks are rebuilt from a JSON-able architecture description and float32 arrays alone, so a
stored skill can be evaluated without the library that trained it. Every loader validates the
arrays against the description before touching torch and raises :class:`ArtifactError` on any
mismatch: a missing or extra tensor, a wrong shape, a wrong dtype, a non-finite value.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from skillbank.arrays import Float32Array
from skillbank.errors import ArtifactError, ShapeError

IntArray = NDArray[np.int64]


def mlp(sizes: Sequence[int], output_tanh: bool = False, final_relu: bool = False) -> nn.Sequential:
    """``Linear -> ReLU -> ... -> Linear`` over ``sizes`` (SB3's ``create_mlp`` layout)."""
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2 or final_relu:
            layers.append(nn.ReLU())
    if output_tanh:
        layers.append(nn.Tanh())
    return nn.Sequential(*layers)


def linear_layers(seq: nn.Sequential) -> list[nn.Linear]:
    """The ``Linear`` modules of a sequential network, in order."""
    return [m for m in seq if isinstance(m, nn.Linear)]


def mlp_shapes(prefix: str, sizes: Sequence[int]) -> dict[str, tuple[int, ...]]:
    """Expected tensor names and shapes of :func:`mlp` stored under ``prefix``."""
    shapes: dict[str, tuple[int, ...]] = {}
    for i in range(len(sizes) - 1):
        shapes[f"{prefix}.l{i}.weight"] = (sizes[i + 1], sizes[i])
        shapes[f"{prefix}.l{i}.bias"] = (sizes[i + 1],)
    return shapes


def export_mlp(prefix: str, seq: nn.Sequential) -> dict[str, Float32Array]:
    """The weights of ``seq`` as float32 arrays named ``{prefix}.l{i}.weight|bias``."""
    out: dict[str, Float32Array] = {}
    for i, layer in enumerate(linear_layers(seq)):
        out[f"{prefix}.l{i}.weight"] = layer.weight.detach().cpu().numpy().astype(np.float32)
        out[f"{prefix}.l{i}.bias"] = layer.bias.detach().cpu().numpy().astype(np.float32)
    return out


def load_mlp(prefix: str, seq: nn.Sequential, tensors: Mapping[str, Float32Array]) -> None:
    """Copy validated arrays into ``seq`` (shapes were checked by :func:`check_tensors`)."""
    with torch.no_grad():
        for i, layer in enumerate(linear_layers(seq)):
            layer.weight.copy_(
                torch.from_numpy(np.ascontiguousarray(tensors[f"{prefix}.l{i}.weight"]))
            )
            layer.bias.copy_(torch.from_numpy(np.ascontiguousarray(tensors[f"{prefix}.l{i}.bias"])))


def check_tensors(
    what: str, tensors: Mapping[str, Any], expected: Mapping[str, tuple[int, ...]]
) -> dict[str, Float32Array]:
    """Validate names, dtypes, shapes and finiteness; return the arrays as float32 ndarrays."""
    missing = sorted(set(expected) - set(tensors))
    extra = sorted(set(tensors) - set(expected))
    if missing or extra:
        raise ArtifactError(
            f"{what}: tensors do not match the architecture "
            f"(missing: {', '.join(missing) or 'none'}; unexpected: {', '.join(extra) or 'none'})",
            missing=missing,
            unexpected=extra,
        )
    out: dict[str, Float32Array] = {}
    for name, shape in expected.items():
        arr = tensors[name]
        if not isinstance(arr, np.ndarray):
            raise ArtifactError(f"{what}: tensor {name!r} is not a numpy array")
        if arr.dtype != np.float32:
            raise ArtifactError(f"{what}: tensor {name!r} has dtype {arr.dtype}, expected float32")
        if tuple(arr.shape) != tuple(shape):
            raise ArtifactError(
                f"{what}: tensor {name!r} has shape {tuple(arr.shape)}, expected {tuple(shape)}"
            )
        if not np.all(np.isfinite(arr)):
            raise ArtifactError(f"{what}: tensor {name!r} holds non-finite values")
        out[name] = arr
    return out


def arch_int(arch: Mapping[str, Any], key: str, what: str, minimum: int = 1) -> int:
    """An integer entry of an architecture description, validated."""
    value = arch.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ArtifactError(f"{what}: arch[{key!r}] must be an integer >= {minimum}, got {value!r}")
    return value


def arch_ints(arch: Mapping[str, Any], key: str, what: str) -> list[int]:
    """A list of positive integers (hidden layer sizes), validated."""
    value = arch.get(key)
    if not isinstance(value, list) or not all(
        isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in value
    ):
        raise ArtifactError(f"{what}: arch[{key!r}] must be a list of positive integers")
    return list(value)


def arch_bounds(
    arch: Mapping[str, Any], what: str, action_dim: int
) -> tuple[Float32Array, Float32Array]:
    """Action bounds ``action_low``/``action_high`` (finite, low < high), validated."""
    try:
        low = np.asarray(arch["action_low"], dtype=np.float32)
        high = np.asarray(arch["action_high"], dtype=np.float32)
    except (KeyError, TypeError, ValueError) as exc:
        raise ArtifactError(f"{what}: arch needs numeric 'action_low' and 'action_high'") from exc
    if low.shape != (action_dim,) or high.shape != (action_dim,):
        raise ArtifactError(f"{what}: action bounds must have shape ({action_dim},)")
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(low < high)):
        raise ArtifactError(f"{what}: action bounds must be finite with low < high")
    return low, high


def augmented_input(
    obs: NDArray[Any], q: NDArray[Any], obs_dim: int, n_fspa_states: int
) -> torch.Tensor:
    """``obs ++ one_hot(q)`` as a float32 tensor: the input every network here reads."""
    obs_arr, q_arr = check_obs_q(obs, q, obs_dim, n_fspa_states)
    one_hot = np.zeros((len(q_arr), n_fspa_states), dtype=np.float32)
    one_hot[np.arange(len(q_arr)), q_arr] = 1.0
    return torch.from_numpy(np.concatenate([obs_arr.astype(np.float32), one_hot], axis=1))


def check_obs_q(
    obs: NDArray[Any], q: NDArray[Any], obs_dim: int, n_fspa_states: int
) -> tuple[NDArray[Any], IntArray]:
    """Validate a batch ``obs (n, obs_dim)`` and FSPA states ``q (n,)`` in ``0..n_states-1``."""
    obs_arr = np.asarray(obs)
    q_arr = np.asarray(q)
    if obs_arr.ndim != 2 or obs_arr.shape[1] != obs_dim:
        raise ShapeError(f"obs must have shape (n, {obs_dim}), got {obs_arr.shape}")
    if q_arr.shape != (obs_arr.shape[0],):
        raise ShapeError(f"q must have shape ({obs_arr.shape[0]},), got {q_arr.shape}")
    if q_arr.size and not np.issubdtype(q_arr.dtype, np.integer):
        raise ShapeError(f"q must hold integer FSPA states, got dtype {q_arr.dtype}")
    q_int = q_arr.astype(np.int64)
    if q_int.size and (q_int.min() < 0 or q_int.max() >= n_fspa_states):
        raise ShapeError(f"q holds states outside 0..{n_fspa_states - 1}")
    return obs_arr, q_int


def scale_to_bounds(unit: torch.Tensor, low: Float32Array, high: Float32Array) -> torch.Tensor:
    """Map ``[-1, 1]`` to ``[low, high]``: ``low + (u + 1) (high - low) / 2`` (SB3's unscale)."""
    lo = torch.from_numpy(low)
    hi = torch.from_numpy(high)
    return lo + 0.5 * (unit + 1.0) * (hi - lo)


def scale_to_unit(actions: torch.Tensor, low: Float32Array, high: Float32Array) -> torch.Tensor:
    """Map ``[low, high]`` to ``[-1, 1]``: ``2 (a - low) / (high - low) - 1`` (SB3's scale)."""
    lo = torch.from_numpy(low)
    hi = torch.from_numpy(high)
    return 2.0 * (actions - lo) / (hi - lo) - 1.0
