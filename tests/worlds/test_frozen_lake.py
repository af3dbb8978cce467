"""FrozenLake 8 x 8 (slippery) as a world whose exact model is the env's own table ``P``.

Tabular skills are trained on the world file ``examples/worlds/frozen_lake.toml``, uploaded
and composed (``ne & goal``) through the REST API, and the composition's exact report is
checked against value iteration written here from ``gymnasium.make("FrozenLake-v1",
...).unwrapped.P``, over (env state, automaton state) pairs, with hand-written automaton
tables (checked against the specs' automata through their transition function only).

How this test treats holes and the goal: the world says ``termination = "end"``, so an episode
ends on entering a hole or the goal (the cells whose letter in the env's map is ``H`` or
``G``): the automaton reads that cell, and the episode succeeds iff the automaton accepts
then. ``P`` makes those cells absorbing; the recursion here never looks past them. An episode
also ends once the automaton accepts (the specs' accepting states are final), it starts in a
state drawn from the env's start cells (``S``), and it lasts at most ``episode_steps`` steps
after the first state is read.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from backends import migrate_fresh
from fastapi import FastAPI
from fastapi.testclient import TestClient
from numpy.typing import NDArray

from skillbank.api import create_app
from skillbank.config import Settings
from skillbank.registry import tokens
from skillbank.runtime import load_policy
from skillbank.skills.bundle import save_bundle
from skillbank.skills.config import TabularQConfig, ValueIterationConfig
from skillbank.skills.skill import TrainedSkill, to_bundle, train_skill
from skillbank.worlds import World, get_world

# the module trains its skills once: its tests run in one xdist worker
pytestmark = pytest.mark.xdist_group("frozen-lake")

WORLD_FILE = Path(__file__).parents[2] / "examples" / "worlds" / "frozen_lake.toml"
V1 = "/api/v1"
HORIZON = 200  # the world's episode_steps
SHORT = 20  # the exact report's short horizon
DISCOUNT = 0.99
#: Value iteration in the report stops when an update moves Q by under 1e-10; a
#: DISCOUNT-contraction is then within 1e-10 * DISCOUNT / (1 - DISCOUNT) of its fixed point.
VALUE_TOLERANCE = 1e-10 * DISCOUNT / (1 - DISCOUNT)


# ---- the env's own MDP, read off env.unwrapped.P ----------------------------------------------


class Lake:
    """FrozenLake's table as arrays in the env's own state order ``i = row * 8 + col``."""

    def __init__(self) -> None:
        env = gym.make("FrozenLake-v1", map_name="8x8", is_slippery=True).unwrapped
        desc = np.asarray(env.desc).ravel()  # type: ignore[attr-defined]
        table: dict[int, dict[int, list[tuple[float, int, float, bool]]]] = env.P  # type: ignore[attr-defined]
        self.n = len(desc)
        self.T = np.zeros((self.n, 4, self.n))
        for i, actions in table.items():
            for a, outcomes in actions.items():
                for p, j, _reward, _done in outcomes:
                    self.T[i, a, j] += p
        self.stops = np.isin(desc, [b"H", b"G"])
        self.start = (desc == b"S").astype(np.float64) / np.sum(desc == b"S")
        self.rows, self.cols = np.divmod(np.arange(self.n), 8)
        self.states = np.stack([self.rows, self.cols], axis=1).astype(np.float64)
        env.close()

    def cell(self, row: int, col: int) -> NDArray[np.bool_]:
        """The mask of one cell."""
        return np.asarray((self.rows == row) & (self.cols == col))


@pytest.fixture(scope="module")
def lake() -> Lake:
    return Lake()


class Automaton:
    """A hand-written deterministic automaton read after every state: ``step[m, i]``,
    ``accepting[m]``, ``initial`` (before the first state is read)."""

    def __init__(self, step: NDArray[np.int64], accepting: NDArray[np.bool_]) -> None:
        self.step, self.accepting, self.initial = step, accepting, 0


def reach(mask: NDArray[np.bool_]) -> Automaton:
    """``F x``: 0 until a state in ``mask`` is read, then 1 (accepting, final)."""
    step = np.stack([mask.astype(np.int64), np.ones(len(mask), dtype=np.int64)])
    return Automaton(step, np.array([False, True]))


def both(first: NDArray[np.bool_], second: NDArray[np.bool_]) -> Automaton:
    """``F x & F y``: bit 0 ``x`` seen, bit 1 ``y`` seen; accepting with both."""
    step = np.array([m | first * 1 | second * 2 for m in range(4)], dtype=np.int64)
    return Automaton(step, np.array([False, False, False, True]))


def success_within(
    lake: Lake, automaton: Automaton, horizon: int, policy: NDArray[np.int64] | None = None
) -> float:
    """``P(accepted within horizon steps)``, by backward induction over ``(i, m)``: the optimum
    over every (time-dependent) policy, or that of ``policy[i, m]``.

    ``V_0(i, m) = accepting(m)``; ``V_k(i, m) = 1`` if ``m`` accepts (the episode is over),
    else ``[max_a] sum_j T(i, a, j) W(m, j)`` with ``m' = step(m, j)`` and
    ``W = accepting(m')`` where ``j`` is a hole or the goal (the episode is over), else
    ``V_{k-1}(j, m')``.
    """
    nxt, acc = automaton.step, automaton.accepting.astype(np.float64)
    values = np.tile(acc, (lake.n, 1))  # (i, m)
    for _ in range(horizon):
        w = np.where(lake.stops[None, :], acc[nxt], values[np.arange(lake.n)[None, :], nxt])
        by_action = np.einsum("iaj,mj->ima", lake.T, w)
        if policy is None:
            new = by_action.max(axis=2)
        else:
            new = np.take_along_axis(by_action, policy[:, :, None], axis=2)[:, :, 0]
        values = np.where(automaton.accepting[None, :], 1.0, new)
    m0 = nxt[automaton.initial]  # the automaton reads s_0
    return float(lake.start @ values[np.arange(lake.n), m0])


def optimal_reach_value(lake: Lake, mask: NDArray[np.bool_], discount: float) -> float:
    """``E[V*(s_0)]`` of ``F x`` with reward 1 on entering ``mask`` (the indicator reward of
    leaving the automaton's first state), by value iteration to machine precision:
    ``V(i) = max_a sum_j T(i, a, j) (1[j in mask] + discount (1 - stop(j)) V(j))``."""
    values = np.zeros(lake.n)
    stop = lake.stops | mask
    for _ in range(100_000):
        new = (lake.T @ (mask + discount * ~stop * values)).max(axis=1)
        if np.array_equal(new, values):
            break
        values = new
    return float(lake.start @ np.where(mask, 0.0, values))


# ---- the world, its skills, the server ----------------------------------------------------------


@pytest.fixture(scope="module")
def world() -> World:
    return get_world(str(WORLD_FILE), files=True)


@pytest.fixture(scope="module")
def skills(world: World) -> dict[str, TrainedSkill]:
    config = TabularQConfig(discount=DISCOUNT, n_updates=2_000_000, eval_episodes=200)
    return {name: train_skill(world.id, f"F {name}", config) for name in ("ne", "goal")}


def test_the_model_is_the_envs_table_in_cell_order(world: World, lake: Lake) -> None:
    env = world.make()
    try:
        model = env.exact_model()
    finally:
        env.close()
    cells = model.obs_index(lake.states)  # the model's cell of each env state [row, col]
    assert sorted(cells.tolist()) == list(range(lake.n))
    np.testing.assert_array_equal(model.cell_obs[cells], lake.states)
    np.testing.assert_array_equal(
        model.P[cells[:, None], np.arange(4)[None, :]][..., cells], lake.T
    )
    assert model.initial is not None and model.ends is not None
    np.testing.assert_array_equal(model.initial[cells], lake.start)
    np.testing.assert_array_equal(model.ends[cells], lake.stops)
    assert int(lake.stops.sum()) == 11  # ten holes and the goal


def test_the_hand_written_automata_are_the_specs(
    skills: dict[str, TrainedSkill], lake: Lake
) -> None:
    masks = {"ne": lake.cell(0, 7), "goal": lake.cell(7, 7)}
    for name, skill in skills.items():
        fspa = skill.fspa
        (final,) = fspa.final
        q0 = np.full(lake.n, fspa.initial)
        entered = np.asarray(fspa.step_batch(q0, lake.states)) == final
        np.testing.assert_array_equal(entered, masks[name])
        assert set(np.asarray(fspa.step_batch(np.full(lake.n, final), lake.states))) == {final}


def test_q_learning_finds_a_policy_as_good_as_value_iteration(
    world: World, skills: dict[str, TrainedSkill]
) -> None:
    solved = train_skill(world.id, "F goal", ValueIterationConfig(discount=DISCOUNT, tol=1e-10))
    learned = skills["goal"].record.metrics["exact_success_probability"]
    exact = solved.record.metrics["exact_success_probability"]
    assert learned >= exact - 0.01
    assert exact > 0.8  # the slippery lake's goal is reachable most of the time
    # the sampled figure starts where the env starts: within a few standard errors
    rate = skills["goal"].record.eval_success_rate
    assert abs(rate - learned) < 4 * np.sqrt(learned * (1 - learned) / 200)


@pytest.fixture
def served(database_url: str) -> Iterator[tuple[FastAPI, TestClient, dict[str, str]]]:
    """The app on a fresh database with one in-process worker, and a write token."""
    migrate_fresh(database_url)
    app = create_app(Settings(database_url=database_url, workers=1, chunk_size=64 * 1024))
    with TestClient(app) as client:
        secret = tokens.create_token(app.state.registry.db, ["write"], "lake")[0]
        yield app, client, {"Authorization": f"Bearer {secret}"}
    app.state.registry.db.dispose()


def wait(client: TestClient, url: str, timeout: float = 120.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        body: dict[str, Any] = client.get(url).json()
        if body["status"] in ("succeeded", "failed"):
            return body
        time.sleep(0.05)
    raise AssertionError(f"{url} did not finish")


def composed_policy_table(
    policy: Any, skills: dict[str, TrainedSkill], lake: Lake
) -> NDArray[np.int64]:
    """The downloaded policy's greedy action at every (env state, hand-written AND state):
    bit 0 of ``m`` picks the ``ne`` automaton's final state, bit 1 the ``goal`` one's."""
    (ne_final,) = skills["ne"].fspa.final
    (goal_final,) = skills["goal"].fspa.final
    ne0, goal0 = skills["ne"].fspa.initial, skills["goal"].fspa.initial
    table = np.zeros((lake.n, 4), dtype=np.int64)
    for m in range(4):
        qs = np.tile([ne_final if m & 1 else ne0, goal_final if m & 2 else goal0], (lake.n, 1))
        table[:, m] = np.argmax(policy.q_values(lake.states, qs), axis=1)
    return table


def own_policy_table(skill: TrainedSkill, lake: Lake) -> NDArray[np.int64]:
    """A skill's greedy action at every (env state, hand-written ``F x`` state)."""
    (final,) = skill.fspa.final
    table = np.zeros((lake.n, 2), dtype=np.int64)
    for m, q in enumerate((skill.fspa.initial, final)):
        values = skill.critic.q_values(lake.states, np.full(lake.n, q))
        table[:, m] = np.argmax(values, axis=1)
    return table


def test_an_and_composed_through_the_api_matches_value_iteration_from_p(
    served: tuple[FastAPI, TestClient, dict[str, str]],
    skills: dict[str, TrainedSkill],
    lake: Lake,
    tmp_path: Path,
) -> None:
    _, client, headers = served
    for name, skill in skills.items():
        path = tmp_path / f"{name}.zip"
        save_bundle(to_bundle(skill, name), path)
        with open(path, "rb") as fh:
            answer = client.post(f"{V1}/skills", files={"bundle": (path.name, fh)}, headers=headers)
        assert answer.status_code == 201, answer.text
    posted = client.post(
        f"{V1}/compositions",
        json={"formula": "ne & goal", "validate": {"episodes": 200, "seed": 0}},
        headers=headers,
    )
    assert posted.status_code == 202, posted.text
    job = wait(client, f"{V1}/jobs/{posted.json()['job']['id']}")
    assert job["status"] == "succeeded", job["error"]
    cid = posted.json()["composition"]["id"]
    exact = client.get(f"{V1}/compositions/{cid}").json()["record"]["exact"]
    report, own = exact["composed"], exact["skills"]
    assert report["horizon"] == HORIZON and report["short_horizon"] == SHORT

    download = client.get(f"{V1}/compositions/{cid}/policy")
    assert download.status_code == 200
    policy = composed_policy_table(load_policy(download.content), skills, lake)
    task = both(lake.cell(0, 7), lake.cell(7, 7))
    expected = {
        "success": success_within(lake, task, HORIZON, policy),
        "optimal_success": success_within(lake, task, HORIZON),
        "success_short": success_within(lake, task, SHORT, policy),
        "optimal_success_short": success_within(lake, task, SHORT),
    }
    for key, value in expected.items():
        assert abs(report[key] - value) < 1e-9, (key, report[key], value)
    assert 0.8 < expected["success"] < expected["optimal_success"]  # a gap, as theory allows

    for (name, skill), mine in zip(skills.items(), own, strict=True):
        mask = lake.cell(0, 7) if name == "ne" else lake.cell(7, 7)
        pi = own_policy_table(skill, lake)
        assert abs(mine["success"] - success_within(lake, reach(mask), HORIZON, pi)) < 1e-9
        assert abs(mine["optimal_success"] - success_within(lake, reach(mask), HORIZON)) < 1e-9
        optimal_value = optimal_reach_value(lake, mask, DISCOUNT)
        assert abs(mine["optimal_value"] - optimal_value) < VALUE_TOLERANCE

    validation = wait(client, f"{V1}/validations/{job['result']['validation_id']}")
    assert validation["status"] == "succeeded", validation["error"]
    sampled = validation["report"]
    assert abs(sampled["exact_success"] - expected["success"]) < 1e-9
    # 200 rollouts of the env itself, from its own start: within four standard errors
    p = expected["success"]
    assert abs(sampled["success_rate"] - p) < 4 * np.sqrt(p * (1 - p) / 200)
