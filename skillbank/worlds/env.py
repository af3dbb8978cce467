"""The world layer's environment: a Gymnasium env seen as a skillbank world.

:class:`WorldEnv` makes the definition's env and gives its observations as state vectors
(:mod:`skillbank.layout`), with the definition's episode handling: an episode is truncated
after ``episode_steps`` steps, and the env's own ``terminated`` either ends it
(``termination = "end"``) or is ignored (``"ignore"``: the spec decides; the env's value is
kept as ``info["env_terminated"]``). It publishes what the FSPA wrapper and the trainers read
off a world: ``signature``, ``episode_steps``, ``exact_model()`` and ``enumerate_states()``
where the world has a finite model, ``goal_fields`` and ``achieved_field`` where it declares
them. Anything else is read through to the env it wraps (``env.unwrapped.scene`` of the
plates world keeps working).

A WorldEnv is an env of its own, not a wrapper: ``gymnasium.make(world_id)`` returns one, so
``env.unwrapped`` is the world layer, whatever Gymnasium wrappers the inner env carries.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from skillbank.errors import WorldError, close_matches
from skillbank.layout import LabelFunction, ObservationLayout
from skillbank.spec import StateSignature
from skillbank.worlds.definition import WorldDefinition
from skillbank.worlds.spaces import layout_of, state_space
from skillbank.worlds.tabular import TabularModel, model_from_env

__all__ = ["WorldEnv", "import_named", "make_inner_env"]


def import_named(name: str, what: str) -> Any:
    """The object ``module:attribute`` names (operator-configured code only)."""
    module_name, _, attr = name.partition(":")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise WorldError(f"{what} {name!r}: cannot import {module_name!r} ({exc})") from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise WorldError(f"{what} {name!r}: {module_name!r} has no {attr!r}") from None
    return obj


def _import_modules(definition: WorldDefinition) -> None:
    for module in definition.imports:
        try:
            importlib.import_module(module)
        except ImportError as exc:
            raise definition.error(
                f"cannot import {module!r} ({exc}); is its package installed?", key="imports"
            ) from None


def make_inner_env(
    definition: WorldDefinition, episode_steps: int, **overrides: Any
) -> gym.Env[Any, Any]:
    """The definition's own env, made with its kwargs (and ``overrides``), its time limit
    replaced by ``episode_steps``."""
    _import_modules(definition)
    kwargs = {**definition.kwargs, **overrides}
    if definition.episode_steps_kwarg:
        kwargs[definition.episode_steps_kwarg] = episode_steps
    try:
        if definition.entry_point:
            try:
                factory = import_named(definition.entry_point, "entry_point")
            except WorldError as exc:
                raise definition.error(exc.message, key="entry_point") from None
            env: gym.Env[Any, Any] = factory(**kwargs)
            return env
        if definition.env not in gym.registry and ":" not in definition.env:
            known = list(gym.registry)
            matches = close_matches(definition.env, known)
            hint = f"; did you mean {', '.join(map(repr, matches))}?" if matches else ""
            tried = (
                f" (imports tried: {', '.join(definition.imports)})" if definition.imports else ""
            )
            raise definition.error(
                f"Gymnasium does not know the env {definition.env!r}{tried}{hint}", key="env"
            )
        return gym.make(
            definition.env, max_episode_steps=episode_steps, disable_env_checker=True, **kwargs
        )
    except WorldError:
        raise
    except Exception as exc:  # a user's env: report whatever it raised
        what = definition.entry_point or definition.env
        raise definition.error(
            f"the env {what!r} failed to construct: {type(exc).__name__}: {exc}",
            key="entry_point" if definition.entry_point else "env",
        ) from exc


class WorldEnv(gym.Env[NDArray[Any], Any]):
    """A definition's env as a world (see the module docstring).

    :param definition: the world.
    :param episode_steps: the episode length (default: the definition's).
    :param labels: the label function, when the definition names one (made by the catalog
        from operator configuration; never from a bundle).
    :param kwargs: overrides of the definition's env kwargs (``render_mode`` among them).
    """

    def __init__(
        self,
        definition: WorldDefinition,
        episode_steps: int | None = None,
        labels: LabelFunction | None = None,
        **kwargs: Any,
    ) -> None:
        own = definition.episode_steps_kwarg
        if own and own in kwargs:  # the env's own name for the episode length
            given = kwargs.pop(own)
            episode_steps = given if episode_steps is None else episode_steps
        steps = int(definition.episode_steps if episode_steps is None else episode_steps)
        if steps < 1:
            raise WorldError(f"episode_steps must be positive, got {steps}")
        self.definition = definition
        self.world_id = definition.id
        self.episode_steps = steps
        self.inner = make_inner_env(definition, steps, **kwargs)
        self.layout: ObservationLayout = layout_of(definition, self.inner.observation_space)
        self.signature: StateSignature = definition.signature_for(self.layout.size)
        self._labels = labels
        if self.layout.labels and labels is None:
            self._labels = import_named(definition.labels_function, "labels.function")
        self.observation_space = state_space(self.layout, self.inner.observation_space)
        self.action_space = self.inner.action_space
        self.metadata = dict(getattr(self.inner, "metadata", {}))
        self.render_mode = getattr(self.inner, "render_mode", None)
        self._passthrough = self.layout.passthrough
        self._end = definition.termination == "end"
        self._discrete = self.layout.kind == "discrete"
        states = self.layout.grid_states() if self._discrete else None
        # a finite world's state vectors, made once (a step then only copies one row)
        self._grid_table = None if states is None else states.astype(np.float32)
        self._t = 0
        self._model: TabularModel | None = None
        self._reset_fn: Callable[..., Any] | None = None
        reset = definition.training.reset
        if reset and reset != "options":
            self._reset_fn = import_named(reset, "training.reset")

    # ---- what the world layer publishes -------------------------------------------------------

    @property
    def horizon(self) -> int:
        """The episode length (the name exact evaluation reads)."""
        return self.episode_steps

    @property
    def goal_fields(self) -> tuple[str, ...]:
        """Fields hindsight relabelling may rewrite (empty: relabelling is off)."""
        return self.definition.training.goal_fields

    @property
    def achieved_field(self) -> str | None:
        """The field whose values reach the goal fields."""
        return self.definition.training.achieved_field or None

    @property
    def curriculum_capable(self) -> bool:
        """Whether the reverse curriculum can place starts in this world."""
        return bool(self.definition.training.reset)

    def exact_model(self) -> TabularModel:
        """The world's exact tabular model (:class:`WorldError` when it declares none)."""
        if self._model is None:
            if not self.definition.model_source:
                raise WorldError(f"world {self.world_id!r} declares no exact model")
            self._model = model_from_env(self.definition, self.inner, self.layout)
        return self._model

    def enumerate_states(self) -> NDArray[np.float64] | None:
        """Every state vector of a finite world, row ``info["state_index"]`` for the current
        one; ``None`` when the world is not finite."""
        if self._discrete:
            return self.layout.grid_states()
        inner = getattr(self.inner.unwrapped, "enumerate_states", None)
        if self._passthrough and callable(inner):
            states: NDArray[np.float64] = inner()
            return states
        return None

    def __getattr__(self, name: str) -> Any:
        # only called for names the world layer lacks: read them off the env it wraps
        if name.startswith("_") or name == "inner":
            raise AttributeError(name)
        return getattr(self.inner.unwrapped, name)

    # ---- gymnasium API ------------------------------------------------------------------------

    def _state(self, obs: Any) -> NDArray[Any]:
        if self._passthrough:
            return np.asarray(obs)
        if self._grid_table is not None:
            row: NDArray[np.float32] = self._grid_table[int(obs)].copy()
            return row
        return self.layout.state(obs, self._labels).astype(np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[Any], dict[str, Any]]:
        """Reset the env; a curriculum start goes to the world's declared reset."""
        super().reset(seed=seed)
        self._t = 0
        options = dict(options or {})
        start = None
        if self._reset_fn is not None and "start_near" in options:
            start = (options.pop("start_near"), float(options.pop("start_radius", 0.0)))
        obs, info = self.inner.reset(seed=seed, options=options or None)
        if start is not None and self._reset_fn is not None:
            obs = self._reset_fn(self.inner, start[0], start[1], self.np_random)
        if self._discrete:
            info["state_index"] = int(obs)
        return self._state(obs), info

    def step(self, action: Any) -> tuple[NDArray[Any], float, bool, bool, dict[str, Any]]:
        """Step the env with the world's episode handling."""
        obs, reward, terminated, truncated, info = self.inner.step(action)
        self._t += 1
        if self._discrete:
            info["state_index"] = int(obs)
        if not self._end:
            if terminated:
                info["env_terminated"] = True
            terminated = False
        truncated = bool(truncated) or self._t >= self.episode_steps
        return self._state(obs), float(reward), bool(terminated), truncated, info

    def render(self) -> Any:
        """The env's own rendering."""
        return self.inner.render()

    def close(self) -> None:
        """Close the env."""
        self.inner.close()
