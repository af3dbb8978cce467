"""The pybullet scene of the plates worlds: a KUKA iiwa on a table, three plates and a hand.

Each scene owns one physics client (``p.connect(p.DIRECT)``) and passes its id to every call, so
several scenes live side by side in one process. The arm is moved *kinematically*: joint angles
are written with ``resetJointState`` and the end effector is read back by forward kinematics.
Nothing in these tasks depends on dynamics (no contact, no load), and skipping physics substeps
makes a step cost a few tens of microseconds instead of milliseconds.

Plates and the hand are visual-only bodies; their poses are synchronised only when a picture is
taken, because nothing else reads them from the simulator.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Sequence

import numpy as np
import pybullet as p
import pybullet_data
from numpy.typing import NDArray

from skillbank.errors import WorldError

logger = logging.getLogger(__name__)

ARM_URDF = "kuka_iiwa/model.urdf"
N_JOINTS = 7
EE_LINK = 6
#: A comfortable posture with the end effector above the table in front of the robot.
REST_POSE: tuple[float, ...] = (0.0, 0.4, 0.0, -1.6, 0.0, 1.1, 0.0)
PLATE_RADIUS = 0.06
#: Height of a plate's centre point above the table top (z = 0): what ``p_r`` etc. report.
PLATE_Z = 0.02
HAND_RADIUS = 0.035
RGBA = {
    "r": (0.85, 0.2, 0.2, 1.0),
    "g": (0.2, 0.75, 0.3, 1.0),
    "b": (0.2, 0.35, 0.9, 1.0),
    "h": (0.95, 0.8, 0.6, 1.0),
}

Vec3 = NDArray[np.float64]


class PlatesScene:
    """One pybullet client holding the arm, the table, three plates and the hand."""

    def __init__(self) -> None:
        self.client = p.connect(p.DIRECT)
        if self.client < 0:
            raise WorldError("pybullet could not start a DIRECT physics client")
        cid = self.client
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
        self.arm = p.loadURDF(ARM_URDF, [0.0, 0.0, 0.0], useFixedBase=True, physicsClientId=cid)
        infos = [p.getJointInfo(self.arm, j, physicsClientId=cid) for j in range(N_JOINTS)]
        self.joint_low = np.array([i[8] for i in infos], dtype=np.float64)
        self.joint_high = np.array([i[9] for i in infos], dtype=np.float64)
        self._joint_indices = list(range(N_JOINTS))
        self._ik_limits = (
            self.joint_low.tolist(),
            self.joint_high.tolist(),
            (self.joint_high - self.joint_low).tolist(),
            list(REST_POSE),
        )
        self._table = self._visual_box((0.45, 0.0, -0.01), (0.55, 0.75, 0.01), (0.6, 0.45, 0.3, 1))
        self._plates = {k: self._visual_disc(RGBA[k]) for k in ("r", "g", "b")}
        self._hand = self._visual_sphere(RGBA["h"])
        self.q = np.array(REST_POSE, dtype=np.float64)
        self.set_joints(self.q)

    # ---- bodies -------------------------------------------------------------------------------

    def _visual_box(
        self, pos: Sequence[float], half: Sequence[float], rgba: Sequence[float]
    ) -> int:
        vis = p.createVisualShape(
            p.GEOM_BOX, halfExtents=list(half), rgbaColor=list(rgba), physicsClientId=self.client
        )
        return int(
            p.createMultiBody(0, -1, vis, basePosition=list(pos), physicsClientId=self.client)
        )

    def _visual_disc(self, rgba: Sequence[float]) -> int:
        vis = p.createVisualShape(
            p.GEOM_CYLINDER,
            radius=PLATE_RADIUS,
            length=0.01,
            rgbaColor=list(rgba),
            physicsClientId=self.client,
        )
        return int(p.createMultiBody(0, -1, vis, physicsClientId=self.client))

    def _visual_sphere(self, rgba: Sequence[float]) -> int:
        vis = p.createVisualShape(
            p.GEOM_SPHERE, radius=HAND_RADIUS, rgbaColor=list(rgba), physicsClientId=self.client
        )
        return int(p.createMultiBody(0, -1, vis, physicsClientId=self.client))

    # ---- kinematics ---------------------------------------------------------------------------

    def set_joints(self, q: NDArray[np.float64]) -> None:
        """Write joint angles (clipped to the joint limits) into the simulator."""
        self.q = np.minimum(np.maximum(q, self.joint_low), self.joint_high)
        # one call for all joints: a quarter of the cost of seven resetJointState calls
        p.resetJointStatesMultiDof(
            self.arm,
            self._joint_indices,
            targetValues=[[v] for v in self.q.tolist()],
            physicsClientId=self.client,
        )

    def ee_position(self) -> Vec3:
        """World position of the end-effector link, by forward kinematics."""
        state = p.getLinkState(
            self.arm, EE_LINK, computeForwardKinematics=True, physicsClientId=self.client
        )
        return np.asarray(state[4], dtype=np.float64)

    def solve_ik(self, target: Vec3, iterations: int = 20) -> NDArray[np.float64]:
        """Joint angles placing the end effector at ``target``, starting from the current ones.

        Null-space IK pulls the posture towards :data:`REST_POSE`, so repeated small moves do not
        drift into awkward configurations.
        """
        low, high, ranges, rest = self._ik_limits
        sol = p.calculateInverseKinematics(
            self.arm,
            EE_LINK,
            [float(v) for v in target],
            lowerLimits=low,
            upperLimits=high,
            jointRanges=ranges,
            restPoses=rest,
            maxNumIterations=iterations,
            residualThreshold=1e-4,
            physicsClientId=self.client,
        )
        return np.asarray(sol[:N_JOINTS], dtype=np.float64)

    def move_ee_to(self, target: Vec3, refinements: int = 3) -> Vec3:
        """Place the end effector as close to ``target`` as IK gets; returns where it ended."""
        for _ in range(refinements):
            self.set_joints(self.solve_ik(target, iterations=50))
        return self.ee_position()

    # ---- pictures -----------------------------------------------------------------------------

    def place_visuals(self, plates: dict[str, Vec3], hand: Vec3) -> None:
        """Move the visual plates and hand to where the world says they are."""
        quat = (0.0, 0.0, 0.0, 1.0)
        for k, body in self._plates.items():
            pos = [float(plates[k][0]), float(plates[k][1]), 0.005]
            p.resetBasePositionAndOrientation(body, pos, quat, physicsClientId=self.client)
        pos_h = [float(v) for v in hand]
        p.resetBasePositionAndOrientation(self._hand, pos_h, quat, physicsClientId=self.client)

    def picture(self, width: int = 160, height: int = 120) -> NDArray[np.uint8]:
        """An RGB picture from a fixed camera, with the CPU renderer."""
        view = p.computeViewMatrix(
            cameraEyePosition=[1.9, -1.3, 1.5],
            cameraTargetPosition=[0.35, 0.0, 0.35],
            cameraUpVector=[0, 0, 1],
            physicsClientId=self.client,
        )
        proj = p.computeProjectionMatrixFOV(
            fov=45, aspect=width / height, nearVal=0.05, farVal=5.0, physicsClientId=self.client
        )
        _, _, rgba, _, _ = p.getCameraImage(
            width,
            height,
            viewMatrix=view,
            projectionMatrix=proj,
            renderer=p.ER_TINY_RENDERER,
            physicsClientId=self.client,
        )
        img = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
        return np.ascontiguousarray(img[:, :, :3])

    def close(self) -> None:
        """Disconnect this scene's physics client (idempotent)."""
        if self.client >= 0:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:  # already gone
                logger.debug("pybullet client %d was already disconnected", self.client)
            self.client = -1

    def __del__(self) -> None:
        # an env dropped without close() must not leak its physics client; at interpreter
        # shutdown the pybullet module may already be torn down, hence the broad guard
        with contextlib.suppress(Exception):
            self.close()
