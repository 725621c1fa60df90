"""An independent collision check for planned arm motions: PyBullet on a DIRECT client of its
own, with the URDF's true link shapes (no hulls, no padding), the table and the object.

It shares nothing with ar601m_grasp.planning but the URDF and the stage semantics: in the
approach the fingers may touch the object, in the lift the object is not checked. Link pairs
left out: links joined by a joint, pairs within the hand (palm and fingers: they keep one
configuration while the arm moves), and the fixed torso, head and camera among themselves.
The tests at the end check the oracle itself.
"""

from __future__ import annotations

import itertools

import numpy as np
import pybullet
import pytest
from scipy.spatial.transform import Rotation

from ar601m_grasp.planning.geometry import SceneObject
from ar601m_grasp.robot.model import RobotModel
from ar601m_grasp.scene import TableConfig

# Bullet's closest-point distances of convex primitives are exact to about this [m].
DISTANCE_TOLERANCE = 1e-4


class PybulletOracle:
    """Minimum distances [m] between the robot's true shapes, the table and the object."""

    def __init__(self, model: RobotModel, table: TableConfig,
                 target_object: SceneObject | None = None) -> None:
        self.model = model
        self.client = pybullet.connect(pybullet.DIRECT)
        self.robot = pybullet.loadURDF(str(model.path), useFixedBase=True,
                                       physicsClientId=self.client)
        joints = {}
        parent_link = {}
        link_names = {-1: pybullet.getBodyInfo(self.robot, physicsClientId=self.client)[0]
                      .decode()}
        for j in range(pybullet.getNumJoints(self.robot, physicsClientId=self.client)):
            info = pybullet.getJointInfo(self.robot, j, physicsClientId=self.client)
            joints[info[1].decode()] = j
            link_names[j] = info[12].decode()
            parent_link[j] = info[16]
        self._arm = [joints[name] for name in model.arm_joint_names]
        self._fingers = [joints[name] for name in model.finger_joint_names]
        hand_link = self._arm[-1]
        self.finger_links = set(self._fingers)
        hand = self.finger_links | {hand_link}
        static = {k for k in link_names if k == -1 or (k >= 0 and self._is_fixed_to_base(k))}
        shaped = [k for k in link_names if pybullet.getCollisionShapeData(
            self.robot, k, physicsClientId=self.client)]
        self.link_names = link_names
        self.self_pairs = [
            (a, b) for a, b in itertools.combinations(shaped, 2)
            if parent_link.get(b) != a and parent_link.get(a) != b
            and not ({a, b} <= hand) and not ({a, b} <= static)]
        size = np.array([table.x_max - table.x_min, table.y_max - table.y_min, table.thickness])
        center = [(table.x_min + table.x_max) / 2, (table.y_min + table.y_max) / 2,
                  table.top_z - table.thickness / 2]
        self.table = self._static_body(pybullet.createCollisionShape(
            pybullet.GEOM_BOX, halfExtents=(size / 2).tolist(), physicsClientId=self.client),
            center, np.eye(3))
        self.object = None
        if target_object is not None:
            if target_object.kind == 'cylinder':
                shape = pybullet.createCollisionShape(
                    pybullet.GEOM_CYLINDER, radius=float(target_object.size[0]) / 2,
                    height=float(target_object.size[2]), physicsClientId=self.client)
            else:
                shape = pybullet.createCollisionShape(
                    pybullet.GEOM_BOX, halfExtents=(np.asarray(target_object.size) / 2).tolist(),
                    physicsClientId=self.client)
            self.object = self._static_body(shape, target_object.center,
                                            target_object.rotation)

    def _is_fixed_to_base(self, link: int) -> bool:
        while link >= 0:
            info = pybullet.getJointInfo(self.robot, link, physicsClientId=self.client)
            if info[2] != pybullet.JOINT_FIXED:
                return False
            link = info[16]
        return True

    def _static_body(self, shape: int, center, rotation) -> int:
        xyzw = Rotation.from_matrix(np.asarray(rotation)).as_quat()  # scipy order: x, y, z, w
        return pybullet.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=shape,
                                        basePosition=list(center),
                                        baseOrientation=xyzw.tolist(),
                                        physicsClientId=self.client)

    def close(self) -> None:
        pybullet.disconnect(self.client)

    def set_state(self, q_arm: np.ndarray, finger_active: np.ndarray | None = None) -> None:
        active = self.model.open_hand() if finger_active is None else finger_active
        for joint, value in zip(self._arm, q_arm):
            pybullet.resetJointState(self.robot, joint, float(value),
                                     physicsClientId=self.client)
        for joint, value in zip(self._fingers, self.model.expand_fingers(active)):
            pybullet.resetJointState(self.robot, joint, float(value),
                                     physicsClientId=self.client)

    def contacts(self, q_arm: np.ndarray, stage: str = 'transit',
                 threshold: float = 0.0) -> list[tuple[str, str, float]]:
        """Pairs (names, distance [m]) closer than ``threshold`` at ``q_arm``, in a stage
        ('transit', 'approach': fingers may touch the object, 'lift': object ignored)."""
        self.set_state(q_arm)
        found = []
        client = self.client
        for a, b in self.self_pairs:
            for point in pybullet.getClosestPoints(self.robot, self.robot, threshold, a, b,
                                                   physicsClientId=client):
                found.append((self.link_names[a], self.link_names[b], point[8]))
        bodies = [(self.table, 'table')]
        if self.object is not None and stage != 'lift':
            bodies.append((self.object, 'object'))
        for body, name in bodies:
            for point in pybullet.getClosestPoints(self.robot, body, threshold,
                                                   physicsClientId=client):
                link = point[3]
                if name == 'object' and stage == 'approach' and link in self.finger_links:
                    continue
                found.append((self.link_names[link], name, point[8]))
        return [c for c in found if c[2] < threshold - DISTANCE_TOLERANCE]

    def first_collision(self, states: np.ndarray, stage: str = 'transit'):
        """(index, contacts) of the first of ``states`` (M, n) in collision, or None."""
        for k, q in enumerate(states):
            hits = self.contacts(q, stage)
            if hits:
                return k, hits
        return None


def dense(path: np.ndarray, resolution: float) -> np.ndarray:
    """The polyline ``path`` (N, n) with no joint moving more than ``resolution`` per step."""
    rows = [path[:1]]
    for a, b in itertools.pairwise(path):
        steps = max(1, int(np.ceil(np.abs(b - a).max() / resolution)))
        rows.append(a + (np.arange(1, steps + 1)[:, None] / steps) * (b - a))
    return np.vstack(rows)


# --- the oracle's own tests ------------------------------------------------------------------

@pytest.fixture(scope='module')
def oracle(robot_model):
    table = TableConfig()
    obj = SceneObject.cylinder([0.3, -0.2, table.top_z + 0.08], [0, 0, 1], 0.03, 0.16)
    instance = PybulletOracle(robot_model, table, obj)
    yield instance
    instance.close()


def test_oracle_sees_the_hanging_arm_free(oracle, robot_model):
    assert oracle.contacts(np.zeros(robot_model.n_arm)) == []


def test_oracle_sees_a_folded_elbow(oracle, robot_model):
    q = np.zeros(robot_model.n_arm)
    q[robot_model.arm_joint_names.index('r_elbow_pitch')] = robot_model.arm_upper[3]
    names = {(a, b) for a, b, _ in oracle.contacts(q)}
    assert ('r_upper_arm_link', 'r_forearm_link') in names


def test_oracle_sees_the_table_and_the_object(oracle, robot_model):
    # Shoulder pitched forward: the hand sweeps through the table top.
    hits_table = []
    for pitch in np.linspace(0.0, 1.5, 31):
        q = np.zeros(robot_model.n_arm)
        q[0] = pitch
        hits_table += [c for c in oracle.contacts(q) if c[1] == 'table']
    assert hits_table
    # The object moved onto the palm is found, except in the lift stage.
    palm = robot_model.forward_kinematics(np.zeros(robot_model.n_arm))[:3, 3]
    local = PybulletOracle(robot_model, TableConfig(),
                           SceneObject.cylinder(palm, [1, 0, 0], 0.02, 0.1))
    try:
        assert any(c[1] == 'object' for c in local.contacts(np.zeros(robot_model.n_arm)))
        assert not any(c[1] == 'object'
                       for c in local.contacts(np.zeros(robot_model.n_arm), 'lift'))
    finally:
        local.close()
