"""The panda-gym world's reset to chosen states (``panda/Reach-v3``, ``skillbank[panda]``).

panda-gym resets its arm to one neutral posture: every episode starts with the end effector
at the same place. The reverse curriculum needs other starts, and composition needs critics
that know the states between the targets, so the world declares
``[training] reset = "skillbank.sim.panda:start_near"``: after the env's own reset, the world
layer calls :func:`start_near`, which puts the end effector within a radius of a state that
makes the automaton progress (an end-effector position near a target), by inverse kinematics.

Nothing here changes the env or its dynamics; the arm is put in a posture the env's own
controller can reach, with zero velocity.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.layout import ObservationLayout
from skillbank.worlds import get_world
from skillbank.worlds.spaces import layout_of

logger = logging.getLogger(__name__)

__all__ = [
    "WORKSPACE_HIGH",
    "WORKSPACE_LOW",
    "WORLD_ID",
    "move_ee_to",
    "random_start",
    "start_near",
]

#: The world whose state vectors the goal tests read.
WORLD_ID = "panda/Reach-v3"
#: The box starts are drawn in (metres, panda-gym's world frame): inside the reach of the arm
#: with the gripper pointing down, above the table.
WORKSPACE_LOW = np.array([-0.20, -0.22, 0.02])
WORKSPACE_HIGH = np.array([0.20, 0.22, 0.30])
#: Candidate end-effector positions tried against the goal test, besides the constants.
CANDIDATES = 512
_DOWN = np.array([1.0, 0.0, 0.0, 0.0])  # the gripper's orientation panda-gym's IK holds

GoalTest = Callable[[NDArray[np.float64]], NDArray[np.bool_]]


def _world_facts(space: Any) -> tuple[ObservationLayout, slice, list[Any]]:
    """The world's layout, the end effector's slice of the state vector and the 3-vector
    constants (candidate positions that are the targets themselves)."""
    world = get_world(WORLD_ID)
    definition = world.definition
    layout = layout_of(definition, space)
    start, stop = world.signature.field_slots[definition.training.path_field or "p_ee"]
    assert stop is not None  # p_ee is a vector field
    targets = [np.asarray(v) for _, v in definition.constants if np.size(v) == 3]
    return layout, slice(start, stop), targets


def move_ee_to(env: Any, target: NDArray[np.float64], iterations: int = 5) -> NDArray[np.float64]:
    """Put the arm of panda-gym env ``env`` (its unwrapped env) in the posture that puts the
    end effector at ``target``, gripper down, at rest; returns where the end effector is."""
    robot = env.robot
    for _ in range(iterations):  # IK from the posture before converges in a few calls
        angles = robot.inverse_kinematics(link=robot.ee_link, position=target, orientation=_DOWN)
        robot.set_joint_angles(angles)
    position: NDArray[np.float64] = np.asarray(robot.get_ee_position(), dtype=np.float64)
    return position


def _draw_near(anchor: NDArray[np.float64], radius: float, rng: np.random.Generator) -> Any:
    """A point uniform in the ball of ``radius`` around ``anchor`` and inside the workspace
    (rejection; the anchor's clipped draw when the box leaves little of the ball)."""
    point = anchor
    for _ in range(32):
        direction = rng.normal(size=3)
        direction /= max(float(np.linalg.norm(direction)), 1e-12)
        point = anchor + direction * radius * float(rng.random()) ** (1.0 / 3.0)
        if np.all(point >= WORKSPACE_LOW) and np.all(point <= WORKSPACE_HIGH):
            return point
    return np.clip(point, WORKSPACE_LOW, WORKSPACE_HIGH)


def start_near(
    inner_env: Any, goal_test: GoalTest, radius: float, rng: np.random.Generator
) -> dict[str, Any]:
    """The reverse curriculum's start (the world layer's ``training.reset`` hook).

    Tries the targets and :data:`CANDIDATES` positions drawn in the workspace as end-effector
    positions of the current state; among those ``goal_test`` passes, picks one and moves the
    end effector to a point drawn uniformly within ``radius`` of it (inside the workspace).
    Returns the env's new observation; without a passing candidate the start is left as it is.
    """
    env = inner_env.unwrapped
    layout, ee, targets = _world_facts(inner_env.observation_space)
    base = layout.state(env._get_obs())
    drawn = rng.uniform(WORKSPACE_LOW, WORKSPACE_HIGH, size=(CANDIDATES, 3))
    positions = np.concatenate([np.asarray(targets).reshape(-1, 3), drawn])
    candidates = np.repeat(base[None, :], len(positions), axis=0)
    candidates[:, ee] = positions
    ok = np.flatnonzero(np.asarray(goal_test(candidates), dtype=bool))
    if len(ok) == 0:
        logger.debug("no candidate passes the curriculum's goal test; the env's own start")
        return dict(env._get_obs())
    anchor = positions[int(ok[int(rng.integers(len(ok)))])]
    move_ee_to(env, _draw_near(anchor, float(radius), rng))
    return dict(env._get_obs())


def random_start(
    inner_env: Any, rng: np.random.Generator, clearance: float = 0.1
) -> dict[str, Any]:
    """Move the end effector to a point drawn uniformly in the workspace, at least
    ``clearance`` from every target (a start from which no reach is already done); returns the
    env's new observation. Validations from such starts test a policy away from panda-gym's
    one start."""
    env = inner_env.unwrapped
    _, _, targets = _world_facts(inner_env.observation_space)
    points = np.asarray(targets).reshape(-1, 3)
    point = rng.uniform(WORKSPACE_LOW, WORKSPACE_HIGH)
    for _ in range(100):
        if len(points) == 0 or np.linalg.norm(points - point, axis=1).min() >= clearance:
            break
        point = rng.uniform(WORKSPACE_LOW, WORKSPACE_HIGH)
    move_ee_to(env, point)
    return dict(env._get_obs())
