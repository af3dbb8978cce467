"""Values a training run produces besides weights: the replay arrays and the training record."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.errors import ArtifactError


@dataclass(frozen=True)
class TrainingProgress:
    """A progress report: ``step`` of ``total`` and the latest mean episode return."""

    step: int
    total: int
    mean_return: float | None = None
    success_rate: float | None = None


#: A progress hook. Trainers call it at their own fractions of the run and also at least every
#: :data:`HOOK_EVERY_S` seconds, and once more when the run is evaluated (with its success
#: rate). Whatever it raises stops the training and goes on to the caller of the trainer (a
#: job that was cancelled stops this way).
ProgressHook = Callable[[TrainingProgress], None]
#: The longest a trainer goes without calling its progress hook, in seconds.
HOOK_EVERY_S = 1.0

REPLAY_KEYS = ("obs", "actions", "rewards", "next_obs", "terminated", "fspa_q", "fspa_next_q")


@dataclass(frozen=True)
class Replay:
    """Transitions ``(s, q, a, r, s', q', terminated)`` of the augmented MDP.

    ``obs``/``next_obs`` are world observations (without the automaton encoding), ``fspa_q`` /
    ``fspa_next_q`` the automaton states. Actions are int64 (discrete) or float32 in world units.
    """

    obs: NDArray[np.float32]
    actions: NDArray[Any]
    rewards: NDArray[np.float32]
    next_obs: NDArray[np.float32]
    terminated: NDArray[np.bool_]
    fspa_q: NDArray[np.int64]
    fspa_next_q: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.obs.shape[0])

    def to_arrays(self) -> dict[str, NDArray[Any]]:
        """Safetensors-compatible arrays keyed by :data:`REPLAY_KEYS`."""
        return {k: np.ascontiguousarray(getattr(self, k)) for k in REPLAY_KEYS}

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, NDArray[Any]]) -> Replay:
        """Validated inverse of :meth:`to_arrays` (same length everywhere, known dtypes)."""
        missing = [k for k in REPLAY_KEYS if k not in arrays]
        extra = sorted(set(arrays) - set(REPLAY_KEYS))
        if missing or extra:
            raise ArtifactError(
                f"replay arrays: missing {missing or 'none'}, unexpected {extra or 'none'}"
            )
        n = int(np.asarray(arrays["obs"]).shape[0])
        for k in REPLAY_KEYS:
            if np.asarray(arrays[k]).shape[:1] != (n,):
                raise ArtifactError(
                    f"replay array {k!r} has {np.asarray(arrays[k]).shape[:1]} rows, not {n}"
                )
        if np.asarray(arrays["obs"]).shape != np.asarray(arrays["next_obs"]).shape:
            raise ArtifactError("replay arrays 'obs' and 'next_obs' differ in shape")
        actions = np.asarray(arrays["actions"])
        if actions.dtype.kind == "f":
            actions = actions.astype(np.float32, copy=False)
        else:
            actions = actions.astype(np.int64, copy=False)
        return cls(  # no copy of arrays already of the dtype (a replay can be large)
            obs=np.asarray(arrays["obs"], dtype=np.float32),
            actions=actions,
            rewards=np.asarray(arrays["rewards"], dtype=np.float32),
            next_obs=np.asarray(arrays["next_obs"], dtype=np.float32),
            terminated=np.asarray(arrays["terminated"]).astype(bool, copy=False),
            fspa_q=np.asarray(arrays["fspa_q"]).astype(np.int64, copy=False),
            fspa_next_q=np.asarray(arrays["fspa_next_q"]).astype(np.int64, copy=False),
        )


@dataclass(frozen=True)
class TrainingRecord:
    """What a run reached: evaluation success, returns, cost.

    :param budget: environment steps (deep RL) or single-transition updates (tabular).
    :param return_curve: ``(step, mean episode return)`` points over training (at most ~100).
    :param metrics: further figures, e.g. the exact success probability on a known model.
    """

    algorithm: str
    budget: int
    wall_time_s: float
    eval_episodes: int
    eval_success_rate: float
    eval_mean_return: float
    return_curve: tuple[tuple[int, float], ...] = ()
    metrics: Mapping[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form."""
        return {
            "algorithm": self.algorithm,
            "budget": self.budget,
            "wall_time_s": self.wall_time_s,
            "eval_episodes": self.eval_episodes,
            "eval_success_rate": self.eval_success_rate,
            "eval_mean_return": self.eval_mean_return,
            "return_curve": [[int(s), float(r)] for s, r in self.return_curve],
            "metrics": {k: float(v) for k, v in self.metrics.items()},
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TrainingRecord:
        """Inverse of :meth:`to_dict`; ArtifactError on malformed input."""
        try:
            return cls(
                algorithm=str(d["algorithm"]),
                budget=int(d["budget"]),
                wall_time_s=float(d["wall_time_s"]),
                eval_episodes=int(d["eval_episodes"]),
                eval_success_rate=float(d["eval_success_rate"]),
                eval_mean_return=float(d["eval_mean_return"]),
                return_curve=tuple((int(s), float(r)) for s, r in d.get("return_curve", [])),
                metrics={str(k): float(v) for k, v in dict(d.get("metrics", {})).items()},
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ArtifactError(f"malformed training record: {exc}") from exc


def summarise_curve(
    steps: list[int], returns: list[float], points: int = 100
) -> tuple[tuple[int, float], ...]:
    """Mean episode return over ``points`` consecutive chunks of finished episodes."""
    if not returns:
        return ()
    chunks = np.array_split(np.arange(len(returns)), min(points, len(returns)))
    r = np.asarray(returns, dtype=np.float64)
    return tuple((int(steps[c[-1]]), float(r[c].mean())) for c in chunks if len(c))


#: What a training supplement may add to a stored training record (:func:`check_supplement`).
SUPPLEMENT_KEYS = ("history", "command")
MAX_HISTORY_POINTS = 1024
_HISTORY_KEYS = {"steps", "return", "success", "wall_s"}


def _finite(value: Any, what: str, low: float | None = None, high: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise ArtifactError(f"{what} must be a finite number, got {value!r:.40}")
    if (low is not None and value < low) or (high is not None and value > high):
        raise ArtifactError(f"{what} must lie in [{low}, {high}], got {value}")
    return float(value)


def _history_point(i: int, point: Any) -> dict[str, Any]:
    what = f"training history point {i}"
    if not isinstance(point, Mapping) or not set(point) <= _HISTORY_KEYS or "steps" not in point:
        raise ArtifactError(
            f"{what} must be an object with 'steps' and any of 'return', 'success', 'wall_s'"
        )
    steps = point["steps"]
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
        raise ArtifactError(f"{what}: steps must be an integer >= 0, got {steps!r:.40}")
    out: dict[str, Any] = {"steps": steps}
    for key, low, high in (("return", None, None), ("success", 0.0, 1.0), ("wall_s", 0.0, None)):
        if key in point:
            out[key] = _finite(point[key], f"{what}: {key}", low, high)
    return out


def check_supplement(supplement: Mapping[str, Any], record: Mapping[str, Any]) -> dict[str, Any]:
    """A validated supplement of a training record: what a bundle's record lacks and its
    maker knows (the zoo's evaluation ``history``, the ``command`` that trained it).

    ``history`` is a list (at most :data:`MAX_HISTORY_POINTS`) of ``{"steps", "return",
    "success", "wall_s"}`` points, steps not decreasing; ``command`` a string or a list of
    strings. A supplement adds to the record and never replaces what it holds
    (:class:`ArtifactError`).
    """
    unknown = sorted(set(supplement) - set(SUPPLEMENT_KEYS))
    if unknown:
        raise ArtifactError(
            f"a training supplement holds {list(SUPPLEMENT_KEYS)}, not {unknown}", unknown=unknown
        )
    taken = sorted(k for k in supplement if record.get(k))
    if taken:
        raise ArtifactError(f"the bundle's training record already holds {taken}")
    out: dict[str, Any] = {}
    history = supplement.get("history")
    if history is not None:
        if not isinstance(history, list) or len(history) > MAX_HISTORY_POINTS:
            raise ArtifactError(
                f"training history must be a list of at most {MAX_HISTORY_POINTS} points"
            )
        points = [_history_point(i, p) for i, p in enumerate(history)]
        if any(b["steps"] < a["steps"] for a, b in itertools.pairwise(points)):
            raise ArtifactError("training history steps must not decrease")
        out["history"] = points
    command = supplement.get("command")
    if command is not None:
        parts = [command] if isinstance(command, str) else command
        if (
            not isinstance(parts, list)
            or not all(isinstance(p, str) for p in parts)
            or sum(len(p) for p in parts) > 4096
        ):
            raise ArtifactError("a training command must be text, or a list of texts (4096 chars)")
        out["command"] = command
    return out
