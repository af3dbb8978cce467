"""The training aids as hooks: one reward function for the step taken and the steps read off
it; automaton starts that draw from the env's generator only when they randomise."""

from __future__ import annotations

import numpy as np
import pytest

from skillbank.automata.shaping import Potential
from skillbank.sim import make_fspa_env
from skillbank.sim.starts import InitialAutomatonStart, RandomAutomatonStart

GRID = "skillbank/GridWorld-v0"


def test_transition_from_the_observed_state_is_the_step_taken() -> None:
    env = make_fspa_env(
        GRID,
        "F(r & F g) & G !b",
        world_kwargs={"horizon": 30},
        shaping=Potential(2.0, 0.5, 3.0),
        discount=0.9,
        terminal_bonus=2.0,
        trap_penalty=1.0,
        step_penalty=0.01,
        random_automaton_reset=True,
    )
    env.action_space.seed(3)
    n = int(env.signature.dim)
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        done = False
        while not done:
            q = int(info["fspa_state"])
            nxt, reward, terminated, truncated, info = env.step(env.action_space.sample())
            state, next_state = obs[:n].astype(np.float64), nxt[:n].astype(np.float64)
            q2, r, t = env.transition_from(q, state, next_state)
            assert (q2, t) == (info["fspa_state"], terminated)
            assert r == pytest.approx(float(reward), abs=1e-12)
            obs, done = nxt, terminated or truncated


def test_automaton_starts() -> None:
    env = make_fspa_env(GRID, "F(r & F g)")
    automaton = env.automaton
    rng = np.random.default_rng(0)
    before = rng.bit_generator.state
    assert InitialAutomatonStart(automaton).draw(rng) == automaton.initial
    assert rng.bit_generator.state == before  # the task as posed draws nothing
    drawn = {RandomAutomatonStart(automaton).draw(rng) for _ in range(100)}
    assert drawn == {int(q) for q in automaton.non_terminal_states()}
