"""The thesis' plates task (thesis section 6.6.2) on a simulated KUKA iiwa.

Three plates (red, green, blue) lie on a table in front of a 7-DoF arm; a tracked hand comes into
a "sight" box at a random step of the episode and then moves about inside it until the episode
ends. The state is exactly the thesis' 22 values::

    q (7 joint angles) | p_r | p_g | p_b | p_h | p_ee      (positions in metres, world frame)

``skillbank/Plates-v0`` takes joint velocities (20 Hz, action in ``[-1, 1]^7`` scaled by
``max_joint_velocity``); ``skillbank/PlatesEE-v0`` takes a Cartesian end-effector velocity
(action in ``[-1, 1]^3`` scaled by ``max_ee_speed``) and solves inverse kinematics inside the
env. Both integrate kinematically (see :mod:`skillbank.sim.plates_scene`): ``q_{t+1} = q_t +
dt * v`` clipped to the joint limits, with ``dt = 0.05`` s.

Every reset re-draws the joint angles, the plate positions and the hand's schedule from the
env's ``np_random``, so a seed fixes the whole episode given the actions.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from skillbank.errors import WorldError
from skillbank.sim.plates_scene import N_JOINTS, PLATE_Z, REST_POSE, PlatesScene
from skillbank.sim.signatures import SIGHT_HIGH, SIGHT_LOW, plates_signature

logger = logging.getLogger(__name__)

DT = 0.05
EPISODE_STEPS = 100
PLATE_LOW: tuple[float, float] = (0.40, -0.35)
PLATE_HIGH: tuple[float, float] = (0.70, 0.35)
MIN_PLATE_GAP = 0.15
#: Where the hand is while out of sight: far outside the sight box and out of the arm's reach.
HAND_PARKED: tuple[float, float, float] = (0.0, 1.5, 0.5)
EE_LOW: tuple[float, float, float] = (0.15, -0.6, 0.0)
EE_HIGH: tuple[float, float, float] = (0.85, 0.6, 0.75)
PLATE_NAMES = ("r", "g", "b")

GoalTest = Callable[[NDArray[np.float64]], NDArray[np.bool_]]


@dataclass(frozen=True)
class HandSchedule:
    """When the hand enters the sight box (``None``: not this episode) and how it moves there:
    ``p_h(t) = centre + amplitude * sin(omega * (t - enter_step) * dt + phase)``."""

    enter_step: int | None
    centre: tuple[float, float, float]
    amplitude: tuple[float, float, float]
    omega: tuple[float, float, float]
    phase: tuple[float, float, float]

    def in_sight(self, t: int) -> bool:
        """Whether the hand is inside the sight box at step ``t``."""
        return self.enter_step is not None and t >= self.enter_step

    def position(self, t: int) -> NDArray[np.float64]:
        """The hand's position at step ``t``."""
        if self.enter_step is None or t < self.enter_step:
            return np.array(HAND_PARKED, dtype=np.float64)
        tau = (t - self.enter_step) * DT
        wave = np.sin(np.asarray(self.omega) * tau + np.asarray(self.phase))
        out: NDArray[np.float64] = np.asarray(self.centre) + np.asarray(self.amplitude) * wave
        return out


class PlatesBaseEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """Shared scene, randomisation, observation and reset hooks of the two plates worlds.

    :param episode_steps: steps after which an episode is truncated (the thesis' 100).
    :param hand_enter_range: the hand enters at a step drawn uniformly from this inclusive
        range; a step at or after ``episode_steps`` means it stays away for the episode (with
        the default ``(10, 150)``, about a third of the episodes have no hand).
    :param joint_noise: half-width (rad) of the uniform noise added to the rest posture at reset.

    Reset options (all optional): ``"joints"`` (7 angles), ``"plates"`` (``{"r": (x, y), ...}``),
    ``"hand_enter_step"`` (an int, or ``None`` for no hand), ``"ee_position"`` (place the end
    effector there by IK), ``"start_near"`` + ``"start_radius"`` (the reverse curriculum's hook:
    a goal test over candidate states; the end effector is placed within ``start_radius`` of a
    plate, or of the hand if in sight, whose candidate state passes the test).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}  # noqa: RUF012
    #: Fields constant within an episode that no action or dynamics depend on (the plates):
    #: a learner may relabel them with positions the end effector reached (hindsight).
    goal_fields: tuple[str, ...] = ("p_r", "p_g", "p_b")
    #: The field whose values reach the goal fields.
    achieved_field = "p_ee"

    def __init__(
        self,
        episode_steps: int = EPISODE_STEPS,
        hand_enter_range: tuple[int, int] = (10, 150),
        joint_noise: float = 0.3,
        render_mode: str | None = None,
    ) -> None:
        if episode_steps < 1:
            raise WorldError(f"episode_steps must be positive, got {episode_steps}")
        if not 0 <= hand_enter_range[0] <= hand_enter_range[1]:
            raise WorldError(f"hand_enter_range must be 0 <= lo <= hi, got {hand_enter_range}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise WorldError(f"render_mode {render_mode!r} not supported (use 'rgb_array')")
        self.episode_steps = int(episode_steps)
        self.hand_enter_range = (int(hand_enter_range[0]), int(hand_enter_range[1]))
        self.joint_noise = float(joint_noise)
        self.render_mode = render_mode
        self.signature = plates_signature()
        self.scene = PlatesScene()
        pos_low = np.full(15, -2.0)
        pos_high = np.full(15, 2.0)
        self.observation_space = gym.spaces.Box(
            low=np.concatenate([self.scene.joint_low, pos_low]).astype(np.float32),
            high=np.concatenate([self.scene.joint_high, pos_high]).astype(np.float32),
            dtype=np.float32,
        )
        self.plates: dict[str, NDArray[np.float64]] = {}
        self._plates_flat = np.zeros(9)
        self.hand = HandSchedule(None, SIGHT_LOW, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3)
        self._t = 0
        self._ee = self.scene.ee_position()

    # ---- randomisation ------------------------------------------------------------------------

    def _draw_plates(self) -> dict[str, NDArray[np.float64]]:
        rng = self.np_random
        while True:  # rejection sampling; the box holds three plates MIN_PLATE_GAP apart easily
            xy = rng.uniform(PLATE_LOW, PLATE_HIGH, size=(3, 2))
            gaps = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2) + np.eye(3)
            if gaps.min() >= MIN_PLATE_GAP:
                return {k: np.array([*xy[i], PLATE_Z]) for i, k in enumerate(PLATE_NAMES)}

    def _draw_hand(self) -> HandSchedule:
        rng = self.np_random
        lo, hi = np.asarray(SIGHT_LOW), np.asarray(SIGHT_HIGH)
        half = (hi - lo) / 2.0
        amplitude = half * rng.uniform(0.2, 0.8, size=3)
        centre = lo + half + (half - amplitude) * rng.uniform(-0.9, 0.9, size=3)
        omega = 2.0 * np.pi / rng.uniform(5.0, 12.0, size=3)  # periods of 5 to 12 s
        phase = rng.uniform(0.0, 2.0 * np.pi, size=3)
        enter_step = int(rng.integers(self.hand_enter_range[0], self.hand_enter_range[1] + 1))
        return HandSchedule(
            enter_step=enter_step if 0 <= enter_step < self.episode_steps else None,
            centre=_triple(centre),
            amplitude=_triple(amplitude),
            omega=_triple(omega),
            phase=_triple(phase),
        )

    # ---- gymnasium API ------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Re-draw joints, plates and the hand's schedule; see the class docstring for options."""
        super().reset(seed=seed)
        opts = options or {}
        noise = self.np_random.uniform(-self.joint_noise, self.joint_noise, size=N_JOINTS)
        q = np.asarray(opts.get("joints", np.asarray(REST_POSE) + noise), dtype=np.float64)
        plates = self._draw_plates()
        for k, xy in dict(opts.get("plates", {})).items():
            plates[k] = np.array([float(xy[0]), float(xy[1]), PLATE_Z])
        self.plates = plates
        self._plates_flat = np.concatenate([plates[k] for k in PLATE_NAMES])
        self.hand = self._draw_hand()
        if "hand_enter_step" in opts:
            enter = opts["hand_enter_step"]
            self.hand = replace(self.hand, enter_step=None if enter is None else int(enter))
        self._t = 0
        self.scene.set_joints(q)
        if "ee_position" in opts:
            self.scene.move_ee_to(np.asarray(opts["ee_position"], dtype=np.float64))
        elif opts.get("start_near") is not None:
            self._start_near(opts["start_near"], float(opts.get("start_radius", 0.0)))
        self._ee = self.scene.ee_position()
        return self._obs(), self._info()

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Apply one 50 ms control step. The world gives no reward and never terminates."""
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != self.action_space.shape:
            raise WorldError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        self._apply(np.minimum(np.maximum(a, -1.0), 1.0))
        self._ee = self.scene.ee_position()
        self._t += 1
        return self._obs(), 0.0, False, self._t >= self.episode_steps, self._info()

    def _apply(self, action: NDArray[np.float64]) -> None:
        raise NotImplementedError

    def _obs(self) -> NDArray[np.float32]:
        parts = [self.scene.q, self._plates_flat, self.hand.position(self._t), self._ee]
        return np.concatenate(parts).astype(np.float32)

    def _info(self) -> dict[str, Any]:
        return {"t": self._t, "hand_in_sight": self.hand.in_sight(self._t)}

    def _start_near(self, goal_test: GoalTest, radius: float) -> None:
        """Reverse curriculum: place the end effector near an object whose reach makes progress."""
        anchors = [self.plates[k] for k in PLATE_NAMES]
        if self.hand.in_sight(0):
            anchors.append(self.hand.position(0))
        base = self._obs().astype(np.float64)
        candidates = np.repeat(base[None, :], len(anchors), axis=0)
        candidates[:, 19:22] = np.asarray(anchors)
        ok = np.flatnonzero(np.asarray(goal_test(candidates), dtype=bool))
        if len(ok) == 0:
            logger.debug("no object passes the curriculum's goal test; random start")
            return
        anchor = anchors[int(self.np_random.choice(ok))]
        direction = self.np_random.normal(size=3)
        direction /= max(float(np.linalg.norm(direction)), 1e-12)
        offset = direction * radius * float(self.np_random.random()) ** (1.0 / 3.0)
        target = np.clip(anchor + offset, EE_LOW, EE_HIGH)
        self.scene.move_ee_to(target)

    def render(self) -> NDArray[np.uint8] | None:
        """An RGB picture of the scene from a fixed camera (``render_mode="rgb_array"``)."""
        if self.render_mode != "rgb_array":
            return None
        self.scene.place_visuals(self.plates, self.hand.position(self._t))
        return self.scene.picture()

    def close(self) -> None:
        """Disconnect the physics client."""
        self.scene.close()
        super().close()


class PlatesEnv(PlatesBaseEnv):
    """``skillbank/Plates-v0``: joint-velocity control, ``q += dt * max_joint_velocity * a``.

    :param max_joint_velocity: rad/s commanded by an action component of 1.
    """

    def __init__(self, max_joint_velocity: float = 1.0, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.max_joint_velocity = float(max_joint_velocity)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(N_JOINTS,), dtype=np.float32)

    def _apply(self, action: NDArray[np.float64]) -> None:
        self.scene.set_joints(self.scene.q + DT * self.max_joint_velocity * action)


class PlatesEEEnv(PlatesBaseEnv):
    """``skillbank/PlatesEE-v0``: Cartesian end-effector velocity with IK inside the env.

    The target ``p_ee + dt * max_ee_speed * a`` (clipped to a workspace box above the table) is
    solved by one damped IK call from the current joints; the joints are set to the solution.

    :param max_ee_speed: m/s commanded by an action component of 1.
    :param ik_iterations: IK iterations per step (the step is short, so few are needed).
    """

    def __init__(self, max_ee_speed: float = 0.5, ik_iterations: int = 20, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.max_ee_speed = float(max_ee_speed)
        self.ik_iterations = int(ik_iterations)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)

    def _apply(self, action: NDArray[np.float64]) -> None:
        target = np.clip(self._ee + DT * self.max_ee_speed * action, EE_LOW, EE_HIGH)
        self.scene.set_joints(self.scene.solve_ik(target, iterations=self.ik_iterations))


def _triple(v: NDArray[np.float64]) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))
