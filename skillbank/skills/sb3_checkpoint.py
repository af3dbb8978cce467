"""Checkpoints of a Stable-Baselines3 training (DQN, SAC, TD3, DDPG): saved at episode
boundaries, resumed to end where an uninterrupted run ends.

A checkpoint is taken where SB3's off-policy loop is between two rollouts and the last step
ended an episode (:class:`CheckpointCallback`, at ``on_rollout_start``): the last transition
is stored, the last gradient steps are done, and the vector env has just reset the world for
the next episode. Its :class:`~skillbank.skills.checkpoint.TrainerState` holds

* every network and optimiser SB3 itself saves (``_get_torch_save_params``: the policy with
  its target networks, the optimisers' moments and step counts, SAC's entropy coefficient),
* the replay buffer's filled rows and position, and its own random generator (the
  counterfactual/hindsight buffer's),
* the counters (steps, episodes, gradient updates, DQN's calls and exploration rate), the
  progress callback's return curve,
* the random generators' states: torch's, numpy's global one (SB3 samples batches and
  action noise from it), Python's, the action space's (SB3's warm-up actions),
* the episode seeds' position.

The env is the one part not saved: a world's state cannot be read off a Gymnasium env in
general. Instead every training episode starts from ``reset(seed=s_k)``, ``s_k`` drawn from
the run's seed and the episode's number (:class:`EpisodeSeeds`), so the episode a checkpoint
stops before is made again, in a fresh env, by resetting with its seed. That is exact when
the world's ``reset(seed=...)`` fixes its state, as Gymnasium's contract asks (the built-in
worlds do: a fresh env and one that ran episodes before give bit-equal trajectories); a resume
whose first observation differs from the saved one says so in the log and goes on from the
fresh env's. So does one whose torch thread count differs from the saving run's (torch orders
its sums by it; every Ray task of one CPU runs with one).
"""

from __future__ import annotations

import logging
import random
from collections.abc import Callable, Mapping, Sequence
from operator import attrgetter
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from skillbank.errors import ArtifactError
from skillbank.skills.checkpoint import Checkpointer, TrainerState
from skillbank.skills.config import DeepConfig
from skillbank.skills.sb3_env import EpisodeSeeds, wrapper_of

logger = logging.getLogger(__name__)

__all__ = [
    "CheckpointCallback",
    "Extra",
    "extra_of",
    "learn_resumable",
    "restore",
    "sb3_state",
    "trainer_name",
]

#: model attributes saved as numbers (those a model lacks are skipped)
_COUNTERS = ("num_timesteps", "_episode_num", "_n_updates", "_n_calls")
_FLOATS = ("exploration_rate", "_current_progress_remaining")


def trainer_name(config: DeepConfig) -> str:
    """The trainer a checkpoint of ``config``'s training names."""
    return f"sb3-{config.algorithm}"


def episode_seeds_of(env: Any) -> EpisodeSeeds:
    """The :class:`EpisodeSeeds` wrapper inside ``env`` (an SB3 vector env or a wrapper)."""
    found = wrapper_of(env, EpisodeSeeds)
    if found is None:
        raise ArtifactError("a checkpointed training needs its env's episode seeds")
    return found


# ---- the state --------------------------------------------------------------------------------


def _rows(buffer: Any) -> int:
    return int(buffer.buffer_size if buffer.full else buffer.pos)


def _buffer_arrays(buffer: Any) -> dict[str, NDArray[Any]]:
    """The buffer's per-row arrays (its filled rows only)."""
    n = _rows(buffer)
    return {
        f"buffer.{name}": value[:n].copy()
        for name, value in vars(buffer).items()
        if isinstance(value, np.ndarray) and value.ndim and len(value) == buffer.buffer_size
    }


def _torch_parts(model: Any) -> tuple[list[str], list[str]]:
    names, variables = model._get_torch_save_params()
    return list(names), list(variables or [])


def _optimizer_arrays(prefix: str, optimizer: torch.optim.Optimizer) -> dict[str, NDArray[Any]]:
    out: dict[str, NDArray[Any]] = {}
    for index, slots in optimizer.state_dict()["state"].items():
        for slot, value in slots.items():
            out[f"{prefix}.{index}.{slot}"] = torch.as_tensor(value).detach().cpu().numpy().copy()
    return out


#: what a trainer around SB3's loop adds to a state: arrays (saved as ``extra.<name>``) and
#: JSON facts (``meta["extra"]``)
Extra = Callable[[], tuple[dict[str, NDArray[Any]], dict[str, Any]]]


def sb3_state(
    model: Any,
    config: DeepConfig,
    curve: tuple[list[int], list[float]],
    extra: Extra | None = None,
    offset: int = 0,
) -> TrainerState:
    """``model``'s training state now (between two rollouts, at an episode boundary), with
    ``extra``'s arrays and facts; its step is the model's plus ``offset`` (steps done before
    SB3's loop began)."""
    arrays: dict[str, NDArray[Any]] = {}
    names, variables = _torch_parts(model)
    for name in names:
        part = attrgetter(name)(model)
        if isinstance(part, torch.optim.Optimizer):
            arrays.update(_optimizer_arrays(f"optim.{name}", part))
        else:
            for key, tensor in part.state_dict().items():
                arrays[f"module.{name}.{key}"] = tensor.detach().cpu().numpy().copy()
    for name in variables:
        arrays[f"variable.{name}"] = attrgetter(name)(model).detach().cpu().numpy().copy()
    buffer = model.replay_buffer
    arrays.update(_buffer_arrays(buffer))
    arrays["last_obs"] = np.asarray(model._last_obs).copy()
    arrays["curve.steps"] = np.asarray(curve[0], dtype=np.int64)
    arrays["curve.returns"] = np.asarray(curve[1], dtype=np.float64)
    arrays["rng.torch"] = torch.get_rng_state().numpy().copy()
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    arrays["rng.numpy"] = np.asarray(keys).copy()
    py_version, py_state, py_gauss = random.getstate()
    seeds = episode_seeds_of(model.env)
    meta: dict[str, Any] = {
        "config": config.to_dict(),
        "counters": {k: int(getattr(model, k)) for k in _COUNTERS if hasattr(model, k)},
        "floats": {k: float(getattr(model, k)) for k in _FLOATS if hasattr(model, k)},
        "rng": {
            "numpy": [kind, int(pos), int(has_gauss), float(gauss)],
            "python": [py_version, list(py_state), py_gauss],
            "action_space": model.action_space.np_random.bit_generator.state,
            "buffer": (
                buffer.rng.bit_generator.state
                if isinstance(getattr(buffer, "rng", None), np.random.Generator)
                else None
            ),
        },
        "buffer": {"pos": int(buffer.pos), "full": bool(buffer.full)},
        "episodes": {"base": seeds.base, "current": seeds.episode - 1},
        "optimizers": names,
        # torch's sums are ordered by its thread count: a resume with another count drifts
        "threads": torch.get_num_threads(),
    }
    if extra is not None:
        more, facts = extra()
        arrays.update({f"extra.{name}": value for name, value in more.items()})
        meta["extra"] = facts
    return TrainerState(trainer_name(config), int(model.num_timesteps) + offset, arrays, meta)


def extra_of(state: TrainerState) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
    """The arrays and facts an ``extra`` added to ``state`` (empty if none)."""
    more = {k[len("extra.") :]: v for k, v in state.arrays.items() if k.startswith("extra.")}
    return more, dict(state.meta.get("extra") or {})


def _load_optimizer(prefix: str, optimizer: torch.optim.Optimizer, arrays: Any) -> None:
    saved = optimizer.state_dict()
    state: dict[int, dict[str, torch.Tensor]] = {}
    for name, value in arrays.items():
        if name.startswith(prefix + "."):
            index, slot = name[len(prefix) + 1 :].split(".", 1)
            state.setdefault(int(index), {})[slot] = torch.from_numpy(np.array(value))
    saved["state"] = state
    optimizer.load_state_dict(saved)


def _load_torch(model: Any, arrays: Mapping[str, NDArray[Any]]) -> None:
    names, variables = _torch_parts(model)
    for name in names:
        part = attrgetter(name)(model)
        if isinstance(part, torch.optim.Optimizer):
            _load_optimizer(f"optim.{name}", part, arrays)
            continue
        prefix = f"module.{name}."
        weights = {
            k[len(prefix) :]: torch.from_numpy(np.array(v))
            for k, v in arrays.items()
            if k.startswith(prefix)
        }
        part.load_state_dict(weights, strict=True)
    with torch.no_grad():
        for name in variables:
            attrgetter(name)(model).copy_(torch.from_numpy(np.array(arrays[f"variable.{name}"])))


def _load_buffer(buffer: Any, arrays: Mapping[str, NDArray[Any]], facts: Mapping[str, Any]) -> None:
    n = int(buffer.buffer_size if facts["full"] else facts["pos"])
    for key, value in arrays.items():
        if key.startswith("buffer."):
            target = getattr(buffer, key[len("buffer.") :])
            if value.shape[1:] != target.shape[1:] or len(value) != n:
                raise ArtifactError(f"the checkpoint's {key} does not fit this buffer")
            target[:n] = value
    buffer.pos, buffer.full = int(facts["pos"]), bool(facts["full"])


def _load_rngs(model: Any, arrays: Mapping[str, NDArray[Any]], rng: Mapping[str, Any]) -> None:
    torch.set_rng_state(torch.from_numpy(np.array(arrays["rng.torch"])))
    kind, pos, has_gauss, gauss = rng["numpy"]
    np.random.set_state((kind, np.array(arrays["rng.numpy"]), pos, has_gauss, gauss))
    version, py_state, py_gauss = rng["python"]
    random.setstate((version, tuple(py_state), py_gauss))
    model.action_space.np_random.bit_generator.state = dict(rng["action_space"])
    if rng["buffer"] is not None:
        model.replay_buffer.rng.bit_generator.state = dict(rng["buffer"])


def restore(model: Any, state: TrainerState, config: DeepConfig) -> tuple[list[int], list[float]]:
    """Load ``state`` into a freshly built ``model`` of ``config``, and make again the episode
    it stopped before; the return curve so far.

    :class:`ArtifactError` when the state is of another training or does not fit the model.
    """
    meta = state.meta
    if state.trainer != trainer_name(config) or dict(meta.get("config", {})) != config.to_dict():
        raise ArtifactError("the checkpoint is of another training (trainer or config differ)")
    arrays = state.arrays
    try:
        _load_torch(model, arrays)
        _load_buffer(model.replay_buffer, arrays, meta["buffer"])
        _load_rngs(model, arrays, meta["rng"])
        for key, value in meta["counters"].items():
            setattr(model, key, int(value))
        for key, value in meta["floats"].items():
            setattr(model, key, float(value))
        seeds = episode_seeds_of(model.env)
        seeds.base, seeds.episode = int(meta["episodes"]["base"]), int(meta["episodes"]["current"])
        curve = arrays["curve.steps"].tolist(), arrays["curve.returns"].tolist()
    except (KeyError, RuntimeError, ValueError, TypeError) as exc:
        raise ArtifactError(f"the checkpoint does not fit this training: {exc}") from None
    model._last_obs = model.env.reset()
    model._last_episode_starts = np.ones((model.env.num_envs,), dtype=bool)
    if not np.array_equal(model._last_obs, arrays["last_obs"]):
        logger.warning(
            "the world's reset(seed) did not give the checkpoint's observation: the resumed run "
            "goes on from the fresh env's and will not end exactly where an uninterrupted one does"
        )
    saved_threads, threads = meta.get("threads"), torch.get_num_threads()
    if saved_threads is not None and int(saved_threads) != threads:
        logger.warning(
            "the checkpoint was saved with %d torch threads and this run has %d: the resumed "
            "run's sums may round otherwise, and it may not end exactly where an uninterrupted "
            "one does",
            int(saved_threads),
            threads,
        )
    return curve


class CheckpointCallback(BaseCallback):
    """Save the training's state at the first episode boundary after every
    ``checkpoints.every_steps`` environment steps (never at the last step: the run is over).

    :param checkpoints: where states go.
    :param config: the training's config (kept in each state, checked on resume).
    :param curve: the run's return curve so far (the progress callback's lists, read at each
        save).
    :param budget: the steps of SB3's loop.
    :param extra: what the trainer around SB3's loop adds to each state.
    :param offset: steps done before SB3's loop began (a state's step counts them).
    """

    def __init__(
        self,
        checkpoints: Checkpointer,
        config: DeepConfig,
        curve: tuple[list[int], list[float]],
        budget: int,
        extra: Extra | None = None,
        offset: int = 0,
    ) -> None:
        super().__init__()
        self.checkpoints = checkpoints
        self.config = config
        self.curve = curve
        self.budget = budget
        self.extra = extra
        self.offset = offset
        self.every = max(int(checkpoints.every_steps), 0)
        self._ended = False
        self._saved_at: int | None = None

    def _on_training_start(self) -> None:
        self._saved_at = int(self.model.num_timesteps)

    def _on_step(self) -> bool:
        self._ended = bool(np.any(self.locals.get("dones", False)))
        return True

    def _on_rollout_start(self) -> None:
        now = int(self.model.num_timesteps)
        if not self.every or not self._ended or now >= self.budget or self._saved_at is None:
            return
        if now // self.every <= self._saved_at // self.every:
            return
        model: Any = self.model
        if getattr(model.replay_buffer, "episode", None):
            return  # a hindsight buffer mid-episode: not a boundary of its own
        self.checkpoints.save(sb3_state(model, self.config, self.curve, self.extra, self.offset))
        self._saved_at = now


def learn_resumable(
    model: Any,
    config: DeepConfig,
    budget: int,
    progress: Any,
    checkpoints: Checkpointer | None,
    resumed: TrainerState | None,
    callbacks: Sequence[BaseCallback] = (),
    extra: Extra | None = None,
    offset: int = 0,
) -> None:
    """``model.learn`` for ``budget`` steps of SB3's loop with ``progress`` (the run's
    :class:`~skillbank.skills.sb3_progress.ProgressCallback`, whose curve the states keep) and
    ``callbacks``: from ``resumed`` when given (loaded into the model first), saving states
    to ``checkpoints`` when given (with ``extra``, their steps counted from ``offset``)."""
    if resumed is not None:
        progress.steps[:], progress.returns[:] = restore(model, resumed, config)
        progress.initial = int(model.num_timesteps)
    every: list[BaseCallback] = [progress, *callbacks]
    if checkpoints is not None:
        curve = (progress.steps, progress.returns)
        every.append(CheckpointCallback(checkpoints, config, curve, budget, extra, offset))
    left = budget - int(model.num_timesteps)
    if left > 0:
        model.learn(
            total_timesteps=left,
            callback=CallbackList(every),
            reset_num_timesteps=resumed is None,
        )
