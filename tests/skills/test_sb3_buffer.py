"""The counterfactual buffer's batched path stores what the per-transition path stores."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from skillbank.sim.relabel import transitions_from
from skillbank.skills.config import PLATES_SAC, DQNConfig, SACConfig
from skillbank.skills.sb3 import build_model, make_env
from skillbank.skills.sb3_buffer import fspa_env_of
from skillbank.skills.skill import build_fspa

_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


def _filled(world: str, spec: str, config: object, steps: int, batched: bool) -> object:
    _, _, fspa = build_fspa(world, spec)
    model = build_model(config, make_env(world, fspa, config))  # type: ignore[arg-type]
    model.replay_buffer.batched = batched
    model.learn(total_timesteps=steps)
    return model.replay_buffer


def _assert_same(a: object, b: object) -> None:
    assert a.pos == b.pos and a.full == b.full  # type: ignore[attr-defined]
    n = a.pos  # type: ignore[attr-defined]
    for name in (*_FIELDS, "observed"):
        np.testing.assert_array_equal(getattr(a, name)[:n], getattr(b, name)[:n], err_msg=name)
    # the relabelling's random numbers were drawn in the same order
    assert a.rng.integers(1 << 30) == b.rng.integers(1 << 30)  # type: ignore[attr-defined]


@pytest.mark.pybullet
@pytest.mark.parametrize(
    ("world", "spec"),
    [
        ("skillbank/PlatesEE-v0", "F(psi_r & F(psi_g & F psi_b))"),
        ("skillbank/PlatesEE-v0", "(hand_in_sight -> F psi_h) U psi_b"),
        ("skillbank/Plates-v0", "F(psi_r & F psi_g)"),
    ],
)
def test_batched_relabelling_stores_the_per_transition_buffer(world: str, spec: str) -> None:
    """Counterfactual states, one hindsight copy and shaping (the zoo's settings), with a
    terminal bonus and a trap penalty: the same rows, bit for bit, in the same order."""
    settings = {**PLATES_SAC, "trap_penalty": 1.0, "step_penalty": 0.01, "hindsight": 2}
    config = SACConfig(budget=600, learning_starts=1000, horizon=60, seed=5, **settings)
    per_transition = _filled(world, spec, config, 600, batched=False)
    batched = _filled(world, spec, config, 600, batched=True)
    _assert_same(per_transition, batched)


def test_batched_relabelling_wraps_around_the_ring_as_before() -> None:
    """A buffer smaller than the run: blocks that cross the end of the ring land where the
    one-by-one writes land."""
    config = DQNConfig(
        budget=300,
        learning_starts=1000,
        horizon=30,
        buffer_size=257,
        counterfactual=True,
        random_automaton_reset=True,
        terminal_bonus=2.0,
        trap_penalty=1.0,
        seed=1,
        net_arch=(8,),
    )
    grid = "skillbank/GridWorld-v0"
    a = _filled(grid, "F(r & F g)", config, 300, batched=False)
    b = _filled(grid, "F(r & F g)", config, 300, batched=True)
    assert a.full  # type: ignore[attr-defined]
    for name in (*_FIELDS, "observed"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.pybullet
def test_transitions_from_equals_transition_from_row_by_row() -> None:
    """Random states, every non-terminal automaton state, both termination flags."""
    world, spec = "skillbank/PlatesEE-v0", "F(psi_r & F(psi_g & F psi_b))"
    _, _, fspa = build_fspa(world, spec)
    config = SACConfig(**{**PLATES_SAC, "terminal_bonus": 3.0, "trap_penalty": 2.0})
    env = fspa_env_of(make_env(world, fspa, config))
    obs, _ = env.reset(seed=0)
    n = int(env.signature.dim)
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(40):
        nxt, *_ = env.step(env.action_space.sample())
        rows.append((obs[:n].astype(np.float64), nxt[:n].astype(np.float64)))
        obs = nxt
    states = np.asarray([s for s, _ in rows] * 2)
    nexts = np.asarray([s2 for _, s2 in rows] * 2)
    states[::3] += rng.normal(0.0, 0.3, states[::3].shape)  # off-trajectory sources too
    qs = rng.choice(fspa.non_terminal_states(), len(states)).tolist()
    ends = [i % 7 == 0 for i in range(len(states))]
    got = transitions_from(env, qs, states, nexts, ends)
    for i, q in enumerate(qs):
        want = env.transition_from(int(q), states[i], nexts[i], ends[i])
        assert (got[0][i], got[1][i], got[2][i]) == want
