"""Many steps of the augmented MDP read off world steps at once (counterfactual and relabelled
experience), with the numbers :meth:`skillbank.sim.FSPAEnv.transition_from` gives one by one.

``transition_from`` is exact but pays, per transition, one numpy evaluation of ``rho(s, D(q))``
for the source's shaping potential and another for the target's where the automaton moved:
numpy's per-call cost on a single state is most of a counterfactual step's time. Here the
automaton steps stay on plain floats (the env's own transition) and the potentials' robustness
is evaluated for all rows in one call of ``d_robustness`` (row-wise, so each row's value is the
one the single-state call gives); the reward is assembled row by row with the operations of
:class:`skillbank.sim.reward.AugmentedReward`, in the same order.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray


def transitions_from(
    env: Any,
    qs: Sequence[int],
    states: NDArray[np.float64],
    next_states: NDArray[np.float64],
    world_terminated: Sequence[bool],
) -> tuple[list[int], list[float], list[bool]]:
    """``(q', reward, terminated)`` per row of the world steps ``states[i] -> next_states[i]``
    taken in automaton states ``qs[i]`` of the :class:`~skillbank.sim.FSPAEnv` ``env``;
    row ``i`` equals ``env.transition_from(qs[i], states[i], next_states[i],
    world_terminated[i])``."""
    n = len(qs)
    step = env._transition
    stepped = [step(int(q), next_states[i], None) for i, q in enumerate(qs)]
    shaping = env.shaping
    phi_src = [0.0] * n
    phi_next = [0.0] * n
    facts = env._facts
    terminated: list[bool] = []
    for i, (q2, _, _) in enumerate(stepped):
        terminated.append(bool(world_terminated[i]) or bool(facts(q2)[1]))
    if shaping is not None and n:
        potential = shaping.potential
        q_arr = np.asarray(qs, dtype=np.int64)
        rho_src = shaping.automaton.d_robustness(q_arr, states)
        phi_src = [
            potential.from_robustness(int(q), float(r))
            for q, r in zip(qs, rho_src.tolist(), strict=True)
        ]
        # Phi(s', q'): 0 once terminated; rho(s', D(q)) is the step's own when q' == q
        moved = [i for i in range(n) if not terminated[i] and stepped[i][0] != qs[i]]
        for i in range(n):
            if not terminated[i] and stepped[i][0] == qs[i]:
                phi_next[i] = potential.from_robustness(int(qs[i]), stepped[i][1])
        if moved:
            rows = np.asarray(moved, dtype=np.int64)
            targets = np.asarray([stepped[i][0] for i in moved], dtype=np.int64)
            rho_next = shaping.automaton.d_robustness(targets, next_states[rows])
            for i, q2, r in zip(moved, targets.tolist(), rho_next.tolist(), strict=True):
                phi_next[i] = potential.from_robustness(int(q2), float(r))
    reward_of = env.reward
    rewards: list[float] = []
    for i, (q2, _, r) in enumerate(stepped):
        _, done, accepted = facts(q2)
        reward = r
        if done and q2 != qs[i]:
            reward += reward_of.terminal_bonus if accepted else -reward_of.trap_penalty
        if shaping is not None:
            reward += shaping.discount * phi_next[i] - phi_src[i]
        rewards.append(float(reward))
    return [int(s[0]) for s in stepped], rewards, terminated
