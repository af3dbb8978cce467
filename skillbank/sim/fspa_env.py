"""The FSPA-augmented MDP (theory section 3) as a Gymnasium wrapper.

The augmented state is ``(s, q)``: the world's observation followed by the automaton's encoding
of ``q`` (a one-hot for an FSPA; concatenated one-hots for a product). The automaton reads
``s_0`` at reset, so ``q_t`` is the automaton state after reading ``s_0 .. s_t``. The reward of
a step ``(s_t, q_t) -> (s_{t+1}, q_{t+1})`` is the thesis' Eq. 6.3,

    r = 1( rho(s_{t+1}, D(q_t)) > 0 )        (``reward_mode="indicator"``)
    r = rho(s_{t+1}, D(q_t))                 (``reward_mode="dense"``)

minus ``step_penalty``, plus ``terminal_bonus`` on entering a final state and minus
``trap_penalty`` on entering the trap. The episode terminates on a final or trap state. With
``shaping`` (a :class:`~skillbank.automata.shaping.Potential`) the reward also gets the
potential-based term ``discount * Phi(s_{t+1}, q_{t+1}) - Phi(s_t, q_t)`` (``Phi = 0`` once the
episode terminates), which leaves the optimal policies unchanged and shifts the optimal critic by
exactly ``-Phi(s, q)`` (see :mod:`skillbank.automata.shaping`).

``info`` of every reset and step carries ``fspa_state`` (``q_t``), ``fspa_prev_state``
(``q_{t-1}``; at reset the state before ``s_0`` was read), ``d_robustness``
(``rho(s_t, D(q_{t-1}))``, the value the reward thresholds) and ``satisfied`` (``q_t`` accepting);
with shaping also ``potential`` (``Phi(s_t, q_t)``).

The env is the task's MDP; the training aids are hooks it calls, one concern each, as
Gymnasium's wrappers override one method each: where episodes start (the random automaton
reset and the reverse curriculum, :mod:`skillbank.sim.starts`), and the bonus, penalty and
shaping terms of the reward, assembled by the one reward function (:mod:`skillbank.sim.reward`)
for the step taken and for the counterfactual and relabelled steps read off it.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable, Mapping
from typing import Any, cast

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from skillbank.automata import to_fspa
from skillbank.automata.protocol import Automaton
from skillbank.automata.shaping import Potential
from skillbank.errors import ConfigError, UnknownPredicateError, WorldError
from skillbank.sim.reward import AugmentedReward, PotentialShaping
from skillbank.sim.starts import (
    AutomatonStart,
    CurriculumStarts,
    InitialAutomatonStart,
    RandomAutomatonStart,
    ReverseCurriculum,
)
from skillbank.sim.transition import RewardMode, make_transition
from skillbank.spec import StateSignature, parse
from skillbank.worlds import WorldDefinition, get_world

logger = logging.getLogger(__name__)

__all__ = ["FSPAEnv", "ReverseCurriculum", "fspa_env_factory", "make_fspa_env", "parse_for_world"]

Obs = NDArray[np.float32]
#: a world id, an alias, or a definition (what factories carry to worker processes)
WorldName = str | WorldDefinition


class FSPAEnv(gym.Wrapper[Obs, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """The product of a world and an automaton (an FSPA or a product FSPA).

    :param env: a world whose ``unwrapped.signature`` describes its (1-D Box) observation.
    :param automaton: the task; its signature must be the world's.
    :param reward_mode: ``"indicator"`` (the thesis' Eq. 6.3) or ``"dense"`` (robustness).
    :param step_penalty: subtracted from every step's reward.
    :param terminal_bonus: added when a final (accepting, absorbing) state is entered.
    :param trap_penalty: subtracted when the trap is entered.
    :param random_automaton_reset: start each episode from a uniformly drawn non-terminal
        automaton state ``q'`` instead of the initial one. The automaton still reads ``s_0``:
        ``q_0 = delta(q', s_0)``, exactly as if a prefix leading to ``q'`` had been seen.
    :param curriculum: a :class:`ReverseCurriculum`, or ``None``.
    :param max_start_tries: a start whose ``q_0`` is already terminal (the task was decided by
        ``s_0`` alone) is redrawn up to this many times; the last draw is kept regardless.
    :param shaping: weights of a shaping potential, or ``None`` for the plain reward.
    :param discount: the learner's discount; required with ``shaping`` (the shaping term must
        use the learner's own discount to leave its optimal policies unchanged).
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        automaton: Automaton,
        reward_mode: RewardMode = "indicator",
        step_penalty: float = 0.0,
        terminal_bonus: float = 0.0,
        trap_penalty: float = 0.0,
        random_automaton_reset: bool = False,
        curriculum: ReverseCurriculum | None = None,
        max_start_tries: int = 100,
        shaping: Potential | None = None,
        discount: float | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self,
            automaton=automaton,
            reward_mode=reward_mode,
            step_penalty=step_penalty,
            terminal_bonus=terminal_bonus,
            trap_penalty=trap_penalty,
            random_automaton_reset=random_automaton_reset,
            curriculum=curriculum,
            max_start_tries=max_start_tries,
            shaping=shaping,
            discount=discount,
        )
        gym.Wrapper.__init__(self, env)
        if reward_mode not in ("indicator", "dense"):
            raise ConfigError(f"reward_mode must be 'indicator' or 'dense', got {reward_mode!r}")
        self.automaton = automaton
        self.signature = _world_signature(env)
        self._n_world = int(self.signature.dim)
        _check_fits(self.signature, env, automaton)
        self.reward_mode: RewardMode = reward_mode
        self.step_penalty = float(step_penalty)
        self.max_start_tries = max(1, int(max_start_tries))
        # per automaton state: (code, terminal?, accepting?), and the augmented observation's
        # template (zeros, then the code); a lazy product's tables grow with it
        self._table: list[tuple[Obs, bool, bool]] = []
        self._templates: list[Obs] = []
        self._grow()
        # the training aids, one hook each (skillbank.sim.starts, skillbank.sim.reward)
        self.automaton_start: AutomatonStart = (
            RandomAutomatonStart(automaton)
            if random_automaton_reset
            else InitialAutomatonStart(automaton)
        )
        self.curriculum_starts = (
            CurriculumStarts(automaton, curriculum) if curriculum is not None else None
        )
        self.shaping = (
            PotentialShaping(automaton, shaping, discount, self._facts)
            if shaping is not None
            else None
        )
        self.reward = AugmentedReward(self._facts, terminal_bonus, trap_penalty, self.shaping)
        self._phi = 0.0
        self.observation_space = _augmented_space(
            cast(gym.spaces.Box, env.observation_space), int(automaton.encoding_dim)
        )
        self._rng = np.random.default_rng()
        self._q = int(automaton.initial)
        enumerate_states = getattr(env.unwrapped, "enumerate_states", None)
        finite = enumerate_states() if callable(enumerate_states) else None
        self._transition = make_transition(automaton, reward_mode, self.step_penalty, finite)

    # ---- helpers ------------------------------------------------------------------------------

    def _grow(self) -> None:
        """Extend the per-state tables to the automaton's states (all of them, or as many as a
        lazy product has materialised)."""
        a = self.automaton
        new = range(len(self._table), int(a.n_states))
        if not new:
            return
        codes = a.encode(np.asarray(new, dtype=np.int64)).astype(np.float32)
        for q, code in zip(new, codes, strict=True):
            self._table.append((code, bool(a.is_terminal(q)), bool(a.is_accepting(q))))
            template = np.zeros(self._n_world + len(code), dtype=np.float32)
            template[self._n_world :] = code
            self._templates.append(template)

    def _facts(self, q: int) -> tuple[Obs, bool, bool]:
        """``(code, terminal?, accepting?)`` of automaton state ``q``."""
        try:
            return self._table[q]
        except IndexError:
            self._grow()
            return self._table[q]

    def _augment(self, obs: NDArray[Any], q: int) -> Obs:
        try:
            template = self._templates[q]
        except IndexError:
            self._grow()
            template = self._templates[q]
        out = template.copy()
        out[: self._n_world] = obs
        return out

    def _info(self, info: dict[str, Any], q_prev: int, q: int, rho: float) -> dict[str, Any]:
        # the world's own dict, filled in (as Gymnasium's wrappers add their keys)
        info["fspa_state"] = q
        info["fspa_prev_state"] = q_prev
        info["d_robustness"] = rho
        info["satisfied"] = self._facts(q)[2]
        if self.shaping is not None:
            info["potential"] = self._phi
        return info

    def set_curriculum_episode(self, episode: int) -> None:
        """Set the episode count that drives the curriculum's radius (e.g. from a trainer)."""
        if self.curriculum_starts is not None:
            self.curriculum_starts.episode = int(episode)

    def counterfactuals(
        self, obs: NDArray[Any], next_obs: NDArray[Any], world_terminated: bool = False
    ) -> list[tuple[int, int, float, bool]]:
        """The world transition ``obs -> next_obs`` read from every other non-terminal
        automaton state (counterfactual experience, Toro Icarte et al. 2022).

        ``obs`` and ``next_obs`` are augmented observations as this wrapper returns them; for
        each non-terminal automaton state ``q`` other than the one ``obs`` encodes, the result
        holds ``(q, q', reward, terminated)``: exactly what :meth:`step` would have returned had
        the automaton been in ``q`` (same bonus, penalties and shaping). The automaton and the
        reward are known functions, so these transitions are as real as the one observed.
        """
        n_world = int(self.signature.dim)
        code = np.asarray(obs, dtype=np.float64)[n_world:]
        state = np.asarray(obs, dtype=np.float64)[:n_world]
        nxt = np.asarray(next_obs, dtype=np.float64)[:n_world]
        out: list[tuple[int, int, float, bool]] = []
        for q in self.automaton.non_terminal_states():
            q = int(q)
            if np.array_equal(self._facts(q)[0], code):
                continue  # the observed transition itself
            out.append((q, *self.transition_from(q, state, nxt, world_terminated)))
        return out

    def transition_from(
        self,
        q: int,
        state: NDArray[np.float64],
        next_state: NDArray[np.float64],
        world_terminated: bool = False,
    ) -> tuple[int, float, bool]:
        """``(q', reward, terminated)`` of the world step ``state -> next_state`` (world
        observations) taken in automaton state ``q``, exactly as :meth:`step` computes them."""
        q2, rho, reward = self._transition(q, next_state, None)
        phi = self.shaping.of_state(q, state) if self.shaping is not None else 0.0
        reward, terminated, _ = self.reward(q, q2, reward, rho, next_state, phi, world_terminated)
        return int(q2), float(reward), terminated

    def goal_slices(self) -> tuple[list[tuple[int, int]], tuple[int, int]] | None:
        """The world's relabelable goal fields and its achieved field, as state slices, or
        ``None`` when the world declares none (``goal_fields`` / ``achieved_field``)."""
        world = self.env.unwrapped
        names = getattr(world, "goal_fields", ())
        achieved = getattr(world, "achieved_field", None)
        if not names or achieved is None:
            return None
        slots = self.signature.field_slots

        def span(name: str) -> tuple[int, int]:
            start, stop = slots[name]
            return (start, start + 1) if stop is None else (start, stop)

        goals = [span(n) for n in names]
        reach = span(achieved)
        if any(stop - start != reach[1] - reach[0] for start, stop in goals):
            raise WorldError("goal fields and the achieved field must have the same size")
        return goals, reach

    def encode_state(self, world_obs: NDArray[Any], q: int) -> Obs:
        """The augmented observation of a world observation and an automaton state."""
        return self._augment(world_obs, q)

    # ---- gymnasium API ------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Obs, dict[str, Any]]:
        """Reset the world, let the automaton read ``s_0``; redraw starts decided by ``s_0``
        and curriculum starts that already made their progress."""
        if seed is not None:
            self._rng = np.random.default_rng(np.random.SeedSequence([seed, 0xF5FA]))
        curriculum = self.curriculum_starts
        for attempt in range(self.max_start_tries):
            q_pre = self.automaton_start.draw(self._rng)
            world_seed = seed if attempt == 0 else None
            start, placed = (
                (dict(options or {}), False)
                if curriculum is None
                else curriculum.options(q_pre, options, self._rng)
            )
            obs, info = self.env.reset(seed=world_seed, options=start)
            state = np.asarray(obs, dtype=np.float64)
            q0, rho, _ = self._transition(q_pre, state, info.get("state_index"))
            redraw = placed and curriculum is not None and curriculum.redraw(q_pre, q0)
            if not self._facts(q0)[1] and not redraw:
                break
        else:
            logger.warning("every start in %d tries was already decided by s_0", attempt + 1)
        if curriculum is not None:
            curriculum.episode += 1
        self._q = q0
        if self.shaping is not None:
            self._phi = self.shaping.at(q_pre, q0, rho, state)
        return self._augment(obs, q0), self._info(info, q_pre, q0, rho)

    def step(self, action: Any) -> tuple[Obs, float, bool, bool, dict[str, Any]]:
        """Step the world and the automaton; reward per theory section 3."""
        obs, _, world_terminated, truncated, info = self.env.step(action)
        q_prev = self._q
        # the observation as it came: its floats read as float64 are exactly those of the
        # float64 array, and the shaping potential, the one user of the array, converts it
        q, rho, reward = self._transition(q_prev, obs, info.get("state_index"))
        self._q = q
        reward, terminated, phi = self.reward(
            q_prev, q, reward, rho, obs, self._phi, world_terminated
        )
        if self.shaping is not None:
            self._phi = phi
        return (
            self._augment(obs, q),
            reward,
            terminated,
            bool(truncated),
            self._info(info, q_prev, q, rho),
        )


# ---- construction -----------------------------------------------------------------------------


def _augmented_space(world: gym.spaces.Box, n_code: int) -> gym.spaces.Box[np.float32]:
    """The world's Box followed by ``n_code`` one-hot entries in ``[0, 1]``."""
    return gym.spaces.Box(
        low=np.concatenate([world.low, np.zeros(n_code)]).astype(np.float32),
        high=np.concatenate([world.high, np.ones(n_code)]).astype(np.float32),
        dtype=np.float32,
    )


def _world_signature(env: gym.Env[Any, Any]) -> StateSignature:
    sig = getattr(env.unwrapped, "signature", None)
    if not isinstance(sig, StateSignature):
        raise WorldError(f"{env.unwrapped!r} publishes no StateSignature as `.signature`")
    return sig


def _check_fits(sig: StateSignature, env: gym.Env[Any, Any], automaton: Automaton) -> None:
    space = env.observation_space
    if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
        raise WorldError(f"the world's observation space must be a 1-D Box, got {space}")
    if space.shape[0] != sig.dim:
        raise WorldError(
            f"the world's observation has {space.shape[0]} values, its signature {sig.dim}"
        )
    theirs = getattr(automaton, "signature", None)
    if isinstance(theirs, StateSignature) and theirs.to_dict() != sig.to_dict():
        raise WorldError(
            "the automaton was built against another state signature than the world's "
            f"(world predicates: {', '.join(sig.predicate_names)}; automaton predicates: "
            f"{', '.join(theirs.predicate_names)})"
        )


def parse_for_world(
    world_id: WorldName, spec_text: str, signature: StateSignature | None = None
) -> Any:
    """Parse ``spec_text`` against a world's signature; unknown names are refused with the
    world's predicate names in the message (:class:`UnknownPredicateError`)."""
    world = get_world(world_id)
    wid = world.id
    sig = signature if signature is not None else world.signature
    try:
        return parse(spec_text, sig)
    except UnknownPredicateError as err:
        raise UnknownPredicateError(
            err.name, sig.predicate_names, kind=f"predicate for world {wid}:"
        ) from err


def make_fspa_env(
    world_id: WorldName,
    spec_text: str,
    *,
    world_kwargs: Mapping[str, Any] | None = None,
    **wrapper_kwargs: Any,
) -> FSPAEnv:
    """Parse ``spec_text`` against the world's signature, translate it (``to_fspa``), make the
    world and wrap it. The spec is checked before any simulator starts."""
    world = get_world(world_id)
    formula = parse_for_world(world.id, spec_text, world.signature)
    env = world.make(**dict(world_kwargs or {}))
    fspa = to_fspa(formula, _world_signature(env))
    return FSPAEnv(env, fspa, **wrapper_kwargs)


def _wrap_world(
    world_id: WorldName,
    automaton: Automaton,
    world_kwargs: Mapping[str, Any] | None,
    wrapper_kwargs: Mapping[str, Any],
) -> FSPAEnv:
    env = get_world(world_id).make(**dict(world_kwargs or {}))
    return FSPAEnv(env, automaton, **dict(wrapper_kwargs))


def fspa_env_factory(
    world_id: WorldName,
    spec_or_automaton: str | Automaton,
    *,
    world_kwargs: Mapping[str, Any] | None = None,
    **wrapper_kwargs: Any,
) -> Callable[[], FSPAEnv]:
    """A picklable zero-argument factory for vector envs (``AsyncVectorEnv([f] * n)``).

    The spec is checked here, once, so a bad spec fails before any worker starts; the factory
    carries the world's definition, so a worker process makes the same world whatever it
    has registered.
    """
    definition = get_world(world_id).definition
    if isinstance(spec_or_automaton, str):
        parse_for_world(world_id, spec_or_automaton)
        return functools.partial(
            make_fspa_env,
            definition,
            spec_or_automaton,
            world_kwargs=dict(world_kwargs or {}),
            **wrapper_kwargs,
        )
    return functools.partial(
        _wrap_world, definition, spec_or_automaton, dict(world_kwargs or {}), wrapper_kwargs
    )
