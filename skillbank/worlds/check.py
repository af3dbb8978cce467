"""``skillbank world check``: does a world file make an env skillbank can train on?

:func:`check_world` makes the world's env, runs Gymnasium's ``check_env``
(:mod:`gymnasium.utils.env_checker`, render check skipped) on the env the trainers see, the
world wrapped with a spec's FSPA (by default ``F p`` for each actionable predicate ``p``, one
check each), then takes random actions and counts how often each predicate held. A predicate
that never holds under random actions is the usual mistake in a world file (a wrong field, a
sign, a unit), and the report says so.

The FSPA wrapper (:class:`skillbank.sim.FSPAEnv`) sits in the layer above this one, so the
caller passes it in (``wrap``); the CLI and the tests pass ``FSPAEnv``.

>>> from skillbank.sim import FSPAEnv
>>> report = check_world_file("lab/reach.toml", wrap=FSPAEnv)  # doctest: +SKIP
>>> report.never_held  # doctest: +SKIP
('near_c',)
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

from skillbank.automata import to_fspa
from skillbank.errors import WorldError
from skillbank.spec import Atom, compile_atoms, parse
from skillbank.worlds.catalog import World
from skillbank.worlds.files import load_world_file

#: ``wrap(world_env, fspa)``: the world env as the trainers see it (``FSPAEnv``).
FSPAWrap = Callable[[gym.Env[Any, Any], Any], gym.Env[Any, Any]]
DEFAULT_STEPS = 1000
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
# check_env warns that it was given a wrapper; checking the wrapped env is the point here
_WRAPPED = "is different from the unwrapped version"
# a constant's values are the state's (bounds equal by design): said only of other values
_EQUAL_BOUNDS = "maximum and minimum values are equal"


@dataclass(frozen=True)
class EnvCheck:
    """One ``check_env`` run: on the world wrapped with ``spec``'s FSPA (or the bare world
    env when ``spec`` is empty), its warnings, and the failure that stopped it (empty when it
    passed)."""

    spec: str
    warnings: tuple[str, ...] = ()
    error: str = ""

    @property
    def passed(self) -> bool:
        """Whether ``check_env`` finished without an error."""
        return not self.error


@dataclass(frozen=True)
class PredicateFrequency:
    """How often a predicate held in the random steps' states (reset states included), and
    the largest robustness it reached (how close it came when it never held)."""

    name: str
    definition: str
    actionable: bool
    held: int
    states: int
    max_robustness: float

    @property
    def rate(self) -> float:
        """The fraction of states where the predicate held."""
        return self.held / self.states if self.states else 0.0


@dataclass(frozen=True)
class WorldCheckReport:
    """What :func:`check_world` found."""

    world_id: str
    source: str
    world_fingerprint: str
    observation: str
    action_space: str
    checks: tuple[EnvCheck, ...]
    frequencies: tuple[PredicateFrequency, ...]
    steps: int
    episodes: int

    @property
    def passed(self) -> bool:
        """Whether every ``check_env`` run passed."""
        return all(c.passed for c in self.checks)

    @property
    def never_held(self) -> tuple[str, ...]:
        """The predicates that held in none of the random steps' states."""
        return tuple(f.name for f in self.frequencies if f.held == 0)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe form (``world check --json``)."""
        out = asdict(self)
        out["passed"] = self.passed
        out["never_held"] = list(self.never_held)
        for check, item in zip(self.checks, out["checks"], strict=True):
            item["passed"] = check.passed
        for freq, item in zip(self.frequencies, out["frequencies"], strict=True):
            item["rate"] = freq.rate
        return out


def default_specs(world: World) -> list[str]:
    """``F p`` for each actionable predicate ``p`` of the world."""
    sig = world.signature
    return [f"F {p.name}" for p in sig.predicates if p.actionable]


def check_world_file(
    path: str | Path,
    *,
    wrap: FSPAWrap,
    specs: Sequence[str] | None = None,
    steps: int = DEFAULT_STEPS,
    seed: int = 0,
) -> WorldCheckReport:
    """:func:`check_world` on the world file ``path``.

    :raises WorldDefinitionError: the file, or the env it makes, is wrong (file, key, line).
    """
    return check_world(
        World(load_world_file(path), f"file {path}"),
        wrap=wrap,
        specs=specs,
        steps=steps,
        seed=seed,
    )


def check_world(
    world: World,
    *,
    wrap: FSPAWrap,
    specs: Sequence[str] | None = None,
    steps: int = DEFAULT_STEPS,
    seed: int = 0,
) -> WorldCheckReport:
    """Check ``world``: ``check_env`` on the world wrapped with each spec's FSPA (default
    :func:`default_specs`; with no actionable predicate, on the bare world env), then
    ``steps`` random steps counting where each predicate held.

    :raises WorldDefinitionError: the definition does not fit the env, or the env does not
        construct.
    :raises SpecError: a spec does not parse on the world.
    :raises WorldError: the env raised during the random steps.
    """
    if steps < 1:
        raise WorldError(f"steps must be positive, got {steps}")
    env = world.make()  # construction errors first, with the file, key and line
    try:
        observation = (
            f"{env.layout.kind} layout, {env.layout.size} values -> {env.observation_space}"
        )
        action_space = str(env.action_space)
        frequencies, episodes = _frequencies(world, env, steps, seed)
    finally:
        env.close()
    texts = list(default_specs(world) if specs is None else specs)
    automata = [(text, to_fspa(parse(text, world.signature), world.signature)) for text in texts]
    checks = [_check_env(world, text, fspa, wrap) for text, fspa in automata] or [
        _check_env(world, "", None, wrap)
    ]
    return WorldCheckReport(
        world_id=world.id,
        source=world.source,
        world_fingerprint=world.fingerprint,
        observation=observation,
        action_space=action_space,
        checks=tuple(checks),
        frequencies=frequencies,
        steps=steps,
        episodes=episodes,
    )


def _check_env(world: World, spec: str, fspa: Any, wrap: FSPAWrap) -> EnvCheck:
    """``check_env`` on a new env of the world, wrapped with ``fspa`` unless it is None."""
    env: gym.Env[Any, Any] = world.make()
    expected = [_WRAPPED]
    if _only_constants_fixed(world, env.observation_space):
        expected.append(_EQUAL_BOUNDS)
    error = ""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            if fspa is not None:
                env = wrap(env, fspa)
            check_env(env, skip_render_check=True)
        except Exception as exc:  # a user's env failing the checker: the report says how
            error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        finally:
            env.close()
    return EnvCheck(spec, _warning_texts(caught, expected), error)


def _only_constants_fixed(world: World, space: gym.Space[Any]) -> bool:
    """Whether the state values whose bounds are equal are all the constants'."""
    if not isinstance(space, gym.spaces.Box):
        return False
    fixed = set(np.flatnonzero(space.low.reshape(-1) == space.high.reshape(-1)).tolist())
    constants: set[int] = set()
    for name, _ in world.definition.constants:
        start, stop = world.signature.field_slots[name]
        constants.update(range(start, start + 1 if stop is None else stop))
    return fixed <= constants


def _warning_texts(
    caught: Sequence[warnings.WarningMessage], expected: Sequence[str]
) -> tuple[str, ...]:
    out: list[str] = []
    for item in caught:
        text = _ANSI.sub("", str(item.message)).strip()
        text = text.removeprefix("WARN:").strip()
        if text and text not in out and not any(e in text for e in expected):
            out.append(text)
    return tuple(out)


def _frequencies(
    world: World, env: gym.Env[Any, Any], steps: int, seed: int
) -> tuple[tuple[PredicateFrequency, ...], int]:
    """Random steps on ``env``: each predicate's count of states where it held."""
    states, episodes = _random_states(world, env, steps, seed)
    sig = world.signature
    compiled = compile_atoms([Atom(p.name) for p in sig.predicates], sig)
    truth = compiled.truth(states)
    with np.errstate(invalid="ignore"):
        rho = compiled.robustness(states)
    out = tuple(
        PredicateFrequency(
            name=p.name,
            definition=p.text,
            actionable=p.actionable,
            held=int(truth[:, i].sum()),
            states=len(states),
            max_robustness=float(np.nanmax(rho[:, i])) if np.isfinite(rho[:, i]).any() else 0.0,
        )
        for i, p in enumerate(sig.predicates)
    )
    return out, episodes


def _random_states(
    world: World, env: gym.Env[Any, Any], steps: int, seed: int
) -> tuple[np.ndarray[Any, Any], int]:
    """The states of ``steps`` uniformly random actions (and of each reset), and the number
    of episodes they took."""
    env.action_space.seed(seed)
    try:
        obs, _ = env.reset(seed=seed)
        states, episodes = [np.asarray(obs, dtype=np.float64)], 1
        for step in range(1, steps + 1):
            obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
            states.append(np.asarray(obs, dtype=np.float64))
            if (terminated or truncated) and step < steps:
                obs, _ = env.reset()
                states.append(np.asarray(obs, dtype=np.float64))
                episodes += 1
    except Exception as exc:  # a user's env: say which world and what it raised
        raise WorldError(
            f"world {world.id!r} ({world.source}): the env raised during random steps: "
            f"{type(exc).__name__}: {exc}",
            world_id=world.id,
        ) from exc
    return np.stack(states), episodes
