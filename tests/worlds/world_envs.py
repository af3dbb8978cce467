"""Small Gymnasium envs of each observation kind, for the world layer's tests (importable as
``world_envs:NAME`` since pytest puts this folder on ``sys.path``)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np


class DictEnv(gym.Env[dict[str, Any], Any]):
    """A point moving in the plane: ``{"pos": (2,), "vel": (2,), "goal": (2,)}``."""

    def __init__(self, speed: float = 0.1) -> None:
        box = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_space = gym.spaces.Dict({"pos": box, "vel": box, "goal": box})
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.speed = speed
        self._pos = np.zeros(2, np.float32)
        self._vel = np.zeros(2, np.float32)

    def _obs(self) -> dict[str, Any]:
        return {
            "pos": self._pos.copy(),
            "vel": self._vel.copy(),
            "goal": np.full(2, 0.5, np.float32),
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        super().reset(seed=seed)
        self._pos = self.np_random.uniform(-0.5, 0.5, 2).astype(np.float32)
        self._vel = np.zeros(2, np.float32)
        return self._obs(), {}

    def step(self, action: Any) -> Any:
        self._vel = (np.clip(np.asarray(action, np.float32), -1, 1) * self.speed).astype(np.float32)
        self._pos = np.clip(self._pos + self._vel, -1, 1).astype(np.float32)
        return self._obs(), 0.0, False, False, {}


class CorridorEnv(gym.Env[int, int]):
    """A 3 x 4 grid as a Discrete(12) index; action 0 moves right, 1 down (row + 1); entering
    the last cell terminates."""

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Discrete(12)
        self.action_space = gym.spaces.Discrete(2)
        self._s = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        super().reset(seed=seed)
        self._s = 0
        return self._s, {}

    def step(self, action: Any) -> Any:
        r, c = divmod(self._s, 4)
        r, c = (r, min(c + 1, 3)) if int(action) == 0 else (min(r + 1, 2), c)
        self._s = r * 4 + c
        return self._s, 0.0, self._s == 11, False, {}


class ImageEnv(gym.Env[Any, int]):
    """An env whose observation is an RGB image."""

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Box(0, 255, (8, 8, 3), np.uint8)
        self.action_space = gym.spaces.Discrete(2)


class TextEnv(gym.Env[Any, int]):
    """An env whose observation is text."""

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Text(12)
        self.action_space = gym.spaces.Discrete(2)


class BrokenEnv(gym.Env[Any, int]):
    """An env that fails to construct."""

    def __init__(self, size: int = 3) -> None:
        raise RuntimeError(f"no simulator for size {size}")


def door_labels(state: np.ndarray) -> list[float]:
    """A label function: ``door_open`` while ``pos[0] > 0.2`` (robustness ``pos[0] - 0.2``)."""
    return [float(state[0]) - 0.2]


def place_near(env: Any, goal_test: Any, radius: float, rng: Any) -> dict[str, Any]:
    """A reset to chosen states: put the point at the origin."""
    env.unwrapped._pos = np.zeros(2, np.float32)
    return dict(env.unwrapped._obs())
