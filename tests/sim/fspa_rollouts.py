"""Seeded rollouts of the FSPA-augmented env with every training aid on, as plain numbers.

``fspa_rollouts.json`` holds what they gave before the reward, the curriculum, the random
automaton reset and the shaping moved out of :class:`FSPAEnv` into their own modules
(``python tests/sim/fspa_rollouts.py`` wrote it); ``test_fspa_rollouts.py`` checks that they
give the same numbers today, so trained bundles and stored training behaviour stay valid.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from skillbank.automata.shaping import Potential
from skillbank.sim import ReverseCurriculum, make_fspa_env

EXPECTED = Path(__file__).with_name("fspa_rollouts.json")

#: name -> (world, spec, world kwargs, wrapper kwargs, episodes)
CASES: dict[str, tuple[str, str, dict[str, Any], dict[str, Any], int]] = {
    "grid_aids": (
        "skillbank/GridWorld-v0",
        "F(r & F g) & G !b",
        {"horizon": 30},
        {
            "random_automaton_reset": True,
            "curriculum": ReverseCurriculum(1.0, 15.0, 4, 0.8),
            "step_penalty": 0.01,
            "terminal_bonus": 2.0,
            "trap_penalty": 1.0,
        },
        6,
    ),
    "grid_accepting": (
        "skillbank/GridWorld-v0",
        "F(r & F g)",
        {"horizon": 40},
        {
            "random_automaton_reset": True,
            "curriculum": ReverseCurriculum(1.0, 3.0, 3, 1.0),
            "terminal_bonus": 2.0,
            "step_penalty": 0.02,
        },
        8,
    ),
    "grid_dense": (
        "skillbank/GridWorld-v0",
        "F r & F g",
        {"horizon": 25},
        {"reward_mode": "dense", "step_penalty": 0.05, "terminal_bonus": 1.0},
        4,
    ),
    "grid_shaped": (
        "skillbank/GridWorld-v0",
        "F(r & F g) & G !b",
        {"horizon": 30},
        {
            "shaping": Potential(2.0, 0.5, 3.0),
            "discount": 0.9,
            "random_automaton_reset": True,
            "terminal_bonus": 2.0,
            "trap_penalty": 1.0,
        },
        4,
    ),
    "plates_shaped": (
        "skillbank/PlatesEE-v0",
        "F(psi_r & F(psi_g & F psi_b))",
        {"episode_steps": 15},
        {
            "shaping": Potential(5.0, 5.0, 1.0),
            "discount": 0.95,
            "terminal_bonus": 10.0,
            "random_automaton_reset": True,
            "curriculum": ReverseCurriculum(0.1, 0.6, 3, 0.8),
        },
        3,
    ),
}


def _floats(values: Any) -> list[float]:
    return [float(v) for v in np.asarray(values, dtype=np.float64).reshape(-1)]


def rollout(name: str) -> list[dict[str, Any]]:
    """Every reset and step of the case's seeded episodes (random actions), with the
    counterfactual transitions of each step, as JSON-able records."""
    world, spec, world_kwargs, kwargs, episodes = CASES[name]
    env = make_fspa_env(world, spec, world_kwargs=world_kwargs, **kwargs)
    env.action_space.seed(7)
    info_keys = ("fspa_state", "fspa_prev_state", "d_robustness", "satisfied", "potential")
    out: list[dict[str, Any]] = []
    try:
        for episode in range(episodes):
            seed = 100 + episode if episode % 2 == 0 else None
            if episode == 3 and "curriculum" in kwargs:
                env.set_curriculum_episode(1)
            obs, info = env.reset(seed=seed)
            out.append({"reset": _floats(obs), **{k: info[k] for k in info_keys if k in info}})
            done = False
            while not done:
                prev = obs
                obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
                done = terminated or truncated
                counterfactuals = env.counterfactuals(prev, obs, False)
                out.append(
                    {
                        "obs": _floats(obs),
                        "reward": float(reward),
                        "terminated": bool(terminated),
                        "truncated": bool(truncated),
                        **{k: info[k] for k in info_keys if k in info},
                        "counterfactuals": [
                            [int(q), int(q2), float(r), bool(t)] for q, q2, r, t in counterfactuals
                        ],
                    }
                )
    finally:
        env.close()
    return out


if __name__ == "__main__":
    EXPECTED.write_text(json.dumps({name: rollout(name) for name in CASES}) + "\n")
