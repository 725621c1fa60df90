"""The PyBullet world: floor, table, the AR-601M right arm and one object to grasp.

The world runs headless (DIRECT) by default, or in PyBullet's GUI window for a person
(``gui=True``, which needs a display); either way it steps as fast as it is stepped: whoever
owns it decides how simulated time relates to wall time. Its world frame is base_link shifted up by
``SceneConfig.base_height`` (floor at world z = 0); every pose this class hands out or takes
is in base_link, the world frame stays inside (camera_pose_world, for the renderer, is the
one exception).

Joints: the 7 arm joints and the 5 active finger joints are position servos (Bullet's
POSITION_CONTROL) whose force is the URDF's effort limit and whose speed is capped at the
URDF's velocity limit; the 8 mimic followers follow their masters through MimicController,
updated before every step. Friction: the fingers' and the palm's lateral friction comes from
the robot URDF (<contact>, 1.0), the objects' from theirs; Bullet multiplies the two. The
fingers' torsional and rolling friction are set here (PhysicsConfig), so that a pinch
resists the object turning about the contact normal like a soft fingertip pad does.

PyBullet is not thread-safe: a multi-threaded owner holds one lock around every call.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
import pybullet as pb

from ar601m_grasp.errors import InvalidInputError, SimulationError, check_finite
from ar601m_grasp.robot.model import AR601M_CAMERA_FRAME, RobotModel
from ar601m_grasp.sim.config import PhysicsConfig, SceneConfig
from ar601m_grasp.sim.mimic import MimicController, joint_indices
from ar601m_grasp.sim.objects import ObjectInfo, load_object, object_info, object_origin_pose
from ar601m_grasp.sim.placement import TablePose, check_on_table

# Colours (RGBA) of the scene's own bodies, for a GUI; the depth render sees only geometry.
TABLE_RGBA = (0.55, 0.4, 0.25, 1.0)
FLOOR_HALF_SIZE = 5.0  # [m] the floor's visual square; its collision plane is infinite
# The GUI's view at start: looking at the table from behind the robot's right shoulder
# (world frame: base_link raised by the base height). Distance [m], yaw and pitch [deg].
GUI_CAMERA_DISTANCE = 1.4
GUI_CAMERA_YAW_DEG = -60.0
GUI_CAMERA_PITCH_DEG = -35.0
GUI_CAMERA_TARGET_BASE = (0.4, -0.2, -0.1)  # [m] in base_link


class StepHook(Protocol):
    """Something that acts around every physics step (a trajectory follower, a monitor)."""

    def before_step(self, world: SimWorld) -> None: ...

    def after_step(self, world: SimWorld) -> bool:
        """Called after the step; True when the hook is finished and may be dropped."""
        ...


def pose_matrix(position: Sequence[float], quaternion_xyzw: Sequence[float]) -> np.ndarray:
    """Homogeneous transform (4, 4) of a PyBullet position [m] and quaternion (x, y, z, w)."""
    transform = np.eye(4)
    transform[:3, :3] = np.reshape(pb.getMatrixFromQuaternion(quaternion_xyzw), (3, 3))
    transform[:3, 3] = position
    return transform


def connect(gui: bool = False) -> int:
    """A new PyBullet client: DIRECT (headless), or the GUI window when ``gui``.

    Raises:
        SimulationError: no display for the GUI (on Linux: DISPLAY unset), or PyBullet refused
            the connection (it allows one GUI per process).
    """
    if not gui:
        client = pb.connect(pb.DIRECT)
        if client < 0:
            raise SimulationError('could not start a PyBullet DIRECT client')
        return client
    # PyBullet's X11 window on a machine without a display fails deep inside OpenGL (or exits
    # the process): check first, and say what to do.
    if sys.platform.startswith('linux') and not os.environ.get('DISPLAY'):
        raise SimulationError('the PyBullet GUI needs a display, but DISPLAY is not set (a '
                              'headless machine or an ssh session without X forwarding): run '
                              'without the GUI, or give it a display (e.g. xvfb-run)')
    client = pb.connect(pb.GUI)
    if client < 0:
        raise SimulationError('PyBullet could not open its GUI window (it allows one GUI per '
                              f"process; DISPLAY is {os.environ.get('DISPLAY')!r})")
    return client


class SimWorld:
    """One PyBullet client (DIRECT, or GUI) holding the scene; close() (or ``with``) releases
    it."""

    def __init__(self, model: RobotModel | None = None, *, scene: SceneConfig | None = None,
                 physics: PhysicsConfig | None = None,
                 home_arm: np.ndarray | None = None, gui: bool = False) -> None:
        """
        Args:
            model: the robot (default: the shipped AR-601M right arm).
            home_arm: arm configuration (7,) [rad] after construction and reset_robot();
                default: all zeros (hanging), clipped to the limits.
            gui: open PyBullet's GUI window (needs a display; SimulationError without one).
        """
        self.model = model or RobotModel()
        self.scene = scene or SceneConfig()
        self.physics = physics or PhysicsConfig()
        model = self.model
        self.home_arm = np.clip(np.zeros(model.n_arm) if home_arm is None else check_finite(
            'home_arm', home_arm, shape=(model.n_arm,)), model.arm_lower, model.arm_upper)
        self.T_world_base = self.scene.base_in_world
        self.T_base_world = np.linalg.inv(self.T_world_base)
        self.gui = gui
        self.client = connect(gui)
        try:
            if gui:
                self._configure_gui()
            self._configure_physics()
            self.floor = self._build_floor()
            self.table = self._build_table()
            self.robot = self._load_robot()
        except BaseException:
            pb.disconnect(physicsClientId=self.client)
            raise
        self.time = 0.0  # simulated time since construction [s]
        self.hooks: list[StepHook] = []
        self.object_body: int | None = None
        self.object: ObjectInfo | None = None
        self.object_source: str = ''
        # Ground-truth references: the object's resting pose (after it settled) and its pose
        # in the palm frame when the grasp closed (mark_grasp), for lift height and slip.
        self.T_base_object_rest: np.ndarray | None = None
        self.T_palm_object_grasp: np.ndarray | None = None
        self.arm_target = self.home_arm.copy()
        self.finger_target = self.model.open_hand()
        self.reset_robot()

    # --- construction ---------------------------------------------------------------------
    def _configure_physics(self) -> None:
        physics = self.physics
        pb.setGravity(0.0, 0.0, -physics.gravity, physicsClientId=self.client)
        pb.setTimeStep(physics.time_step, physicsClientId=self.client)
        pb.setPhysicsEngineParameter(numSolverIterations=physics.solver_iterations,
                                     physicsClientId=self.client)

    def _configure_gui(self) -> None:
        """The GUI's window: no side panels, the camera on the table."""
        pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=self.client)
        target = self.T_world_base[:3, :3] @ np.array(GUI_CAMERA_TARGET_BASE) \
            + self.T_world_base[:3, 3]
        pb.resetDebugVisualizerCamera(GUI_CAMERA_DISTANCE, GUI_CAMERA_YAW_DEG,
                                      GUI_CAMERA_PITCH_DEG, target.tolist(),
                                      physicsClientId=self.client)

    def _build_floor(self) -> int:
        collision = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=self.client)
        visual = pb.createVisualShape(pb.GEOM_BOX, halfExtents=(FLOOR_HALF_SIZE,
                                                                FLOOR_HALF_SIZE, 1e-3),
                                      rgbaColor=(0.8, 0.8, 0.8, 1.0), physicsClientId=self.client)
        return pb.createMultiBody(0.0, collision, visual, physicsClientId=self.client)

    def _build_table(self) -> int:
        """The table top (and legs) as one static body of box shapes, in the world frame."""
        table = self.scene.table
        top_world = self.scene.base_height + table.top_z  # height of the top face [m]
        centre = table.centre
        halves = [(table.size / 2).tolist()]
        offsets = [[0.0, 0.0, -table.thickness / 2]]
        if table.legs:
            leg_height = top_world - table.thickness
            half_leg = table.leg_width / 2
            for sx in (-1.0, 1.0):
                for sy in (-1.0, 1.0):
                    halves.append([half_leg, half_leg, leg_height / 2])
                    offsets.append([sx * (table.size[0] / 2 - half_leg),
                                    sy * (table.size[1] / 2 - half_leg),
                                    -table.thickness - leg_height / 2])
        kinds = [pb.GEOM_BOX] * len(halves)
        collision = pb.createCollisionShapeArray(kinds, halfExtents=halves,
                                                 collisionFramePositions=offsets,
                                                 physicsClientId=self.client)
        visual = pb.createVisualShapeArray(kinds, halfExtents=halves,
                                           visualFramePositions=offsets,
                                           rgbaColors=[TABLE_RGBA] * len(halves),
                                           physicsClientId=self.client)
        body = pb.createMultiBody(0.0, collision, visual,
                                  basePosition=[centre[0], centre[1], top_world],
                                  physicsClientId=self.client)
        pb.changeDynamics(body, -1, lateralFriction=table.lateral_friction,
                          physicsClientId=self.client)
        return body

    def _load_robot(self) -> int:
        model = self.model
        try:
            body = pb.loadURDF(str(model.path), basePosition=self.T_world_base[:3, 3].tolist(),
                               useFixedBase=True,
                               flags=pb.URDF_USE_INERTIA_FROM_FILE
                               | pb.URDF_USE_IMPLICIT_CYLINDER, physicsClientId=self.client)
        except pb.error as exc:
            raise SimulationError(f'PyBullet could not load the robot {model.path}: {exc}') \
                from exc
        self._joint_index = joint_indices(self.client, body)
        self._link_index = {pb.getJointInfo(body, i, physicsClientId=self.client)[12].decode(): i
                            for i in range(pb.getNumJoints(body, physicsClientId=self.client))}
        self._link_index[pb.getBodyInfo(body, physicsClientId=self.client)[0].decode()] = -1
        missing = [j for j in (*model.arm_joint_names, *model.finger_joint_names)
                   if j not in self._joint_index]
        if missing:
            raise SimulationError(f'PyBullet did not load joint(s) {missing} of {model.path}')
        self.mimic = MimicController(self.client, body, model.mimic,
                                     position_gain=self.physics.mimic_position_gain)
        self.arm_indices = [self._joint_index[j] for j in model.arm_joint_names]
        self.finger_active_indices = [self._joint_index[j] for j in model.finger_active_names]
        self.finger_indices = [self._joint_index[j] for j in model.finger_joint_names]
        self.joint_names = (*model.arm_joint_names, *model.finger_joint_names)
        self._all_indices = [*self.arm_indices, *self.finger_indices]
        # The hand: the link the palm frame is fixed to, and every link below it.
        self.hand_links = frozenset(self._descendants(body, self._palm_parent(body)))
        for link in self.hand_links:
            pb.changeDynamics(body, link, spinningFriction=self.physics.finger_spinning_friction,
                              rollingFriction=self.physics.finger_rolling_friction,
                              physicsClientId=self.client)
        self._camera_link = self._link_index.get(AR601M_CAMERA_FRAME)
        info = [pb.getJointInfo(body, i, physicsClientId=self.client) for i in self.arm_indices]
        self._arm_force = [i[10] for i in info]
        self._arm_velocity = [i[11] for i in info]
        info = [pb.getJointInfo(body, i, physicsClientId=self.client)
                for i in self.finger_active_indices]
        self._finger_force = [i[10] for i in info]
        self._finger_velocity = [i[11] for i in info]
        self.finger_velocity_limit = np.array(self._finger_velocity)  # (5,) [rad/s]
        return body

    def _palm_parent(self, body: int) -> int:
        """Index of the link the palm frame is fixed to (the hand)."""
        palm = self._link_index[self.model.palm_frame]
        return pb.getJointInfo(body, palm, physicsClientId=self.client)[16]

    def _descendants(self, body: int, root: int) -> set[int]:
        parent = {i: pb.getJointInfo(body, i, physicsClientId=self.client)[16]
                  for i in range(pb.getNumJoints(body, physicsClientId=self.client))}
        result = {root}
        changed = True
        while changed:
            changed = False
            for child, up in parent.items():
                if up in result and child not in result:
                    result.add(child)
                    changed = True
        return result

    # --- lifetime -------------------------------------------------------------------------
    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if self.client >= 0 and pb.isConnected(physicsClientId=self.client):
            pb.disconnect(physicsClientId=self.client)
        self.client = -1

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # --- stepping -------------------------------------------------------------------------
    @property
    def time_step(self) -> float:
        return self.physics.time_step

    def step(self, count: int = 1) -> None:
        """Advance the simulation by ``count`` physics steps, running the step hooks."""
        for _ in range(count):
            for hook in self.hooks:
                hook.before_step(self)
            self.mimic.update()
            pb.stepSimulation(physicsClientId=self.client)
            self.time += self.physics.time_step
            self.hooks = [hook for hook in self.hooks if not hook.after_step(self)]

    def run(self, seconds: float, until: Callable[[], bool] | None = None) -> float:
        """Step ``seconds`` [s] of simulated time or until ``until()``; returns the time run."""
        steps = int(round(seconds / self.physics.time_step))
        for index in range(steps):
            if until is not None and until():
                return index * self.physics.time_step
            self.step()
        return steps * self.physics.time_step

    # --- joints ---------------------------------------------------------------------------
    def _states(self, indices: Sequence[int]) -> list:
        return pb.getJointStates(self.robot, indices, physicsClientId=self.client)

    def arm_positions(self) -> np.ndarray:
        """Measured arm joint angles (7,) [rad], in RobotModel.arm_joint_names order."""
        return np.array([s[0] for s in self._states(self.arm_indices)])

    def finger_active_positions(self) -> np.ndarray:
        """Measured active finger angles (5,) [rad], in finger_active_names order."""
        return np.array([s[0] for s in self._states(self.finger_active_indices)])

    def finger_positions(self) -> np.ndarray:
        """Measured angles of all 13 finger joints [rad], in finger_joint_names order."""
        return np.array([s[0] for s in self._states(self.finger_indices)])

    def finger_active_states(self) -> tuple[np.ndarray, np.ndarray]:
        """Active finger angles (5,) [rad] and speeds (5,) [rad/s]."""
        states = self._states(self.finger_active_indices)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def joint_state(self) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
        """Names (20), positions [rad], velocities [rad/s], motor efforts [N m] of all joints."""
        states = self._states(self._all_indices)
        return (self.joint_names, np.array([s[0] for s in states]),
                np.array([s[1] for s in states]), np.array([s[3] for s in states]))

    def command_arm(self, positions: np.ndarray, velocities: np.ndarray | None = None) -> None:
        """Arm servo targets (7,) [rad], with feed-forward velocities (7,) [rad/s] if given."""
        self.arm_target = self._command(
            self.arm_indices, positions, velocities, self._arm_force, self._arm_velocity,
            self.physics.arm_position_gain, self.physics.arm_velocity_gain)

    def command_fingers(self, active: np.ndarray, velocities: np.ndarray | None = None) -> None:
        """Position targets (5,) [rad] of the active finger servos; the followers follow."""
        self.finger_target = self._command(
            self.finger_active_indices, active, velocities, self._finger_force,
            self._finger_velocity, self.physics.finger_position_gain,
            self.physics.finger_velocity_gain)

    def _command(self, indices: list[int], positions, velocities, forces: list[float],
                 max_velocities: list[float], position_gain: float,
                 velocity_gain: float) -> np.ndarray:
        targets = check_finite('joint targets', positions, shape=(len(indices),))
        speeds = np.zeros(len(indices)) if velocities is None else check_finite(
            'joint target velocities', velocities, shape=(len(indices),))
        for k, joint in enumerate(indices):
            # setJointMotorControl2: the array call has no maxVelocity (the URDF's limit).
            pb.setJointMotorControl2(self.robot, joint, pb.POSITION_CONTROL,
                                     targetPosition=float(targets[k]),
                                     targetVelocity=float(speeds[k]), force=forces[k],
                                     maxVelocity=max_velocities[k], positionGain=position_gain,
                                     velocityGain=velocity_gain, physicsClientId=self.client)
        return targets.copy()

    def reset_robot(self, q_arm: np.ndarray | None = None,
                    finger_active: np.ndarray | None = None) -> None:
        """Teleport the robot (default: home arm, open hand); the servos then hold it there."""
        model = self.model
        arm = self.home_arm if q_arm is None else check_finite('q_arm', q_arm,
                                                               shape=(model.n_arm,))
        active = model.open_hand() if finger_active is None else check_finite(
            'finger_active', finger_active, shape=(len(model.finger_names),))
        if not model.within_limits(arm, tolerance=1e-6):
            raise InvalidInputError(f'q_arm {np.round(arm, 4).tolist()} is outside the joint '
                                    f'limits [{model.arm_lower.tolist()}, '
                                    f'{model.arm_upper.tolist()}] rad')
        fingers = model.expand_fingers(active)
        for joint, value in zip([*self.arm_indices, *self.finger_indices],
                                [*arm, *fingers]):
            pb.resetJointState(self.robot, joint, float(value), 0.0, physicsClientId=self.client)
        self.command_arm(arm)
        self.command_fingers(active)

    # --- object ---------------------------------------------------------------------------
    def remove_object(self) -> None:
        """Take the object (if any) out of the scene."""
        if self.object_body is not None:
            pb.removeBody(self.object_body, physicsClientId=self.client)
        self.object_body, self.object, self.object_source = None, None, ''
        self.T_base_object_rest = self.T_palm_object_grasp = None

    def place_object(self, name_or_path: str | os.PathLike[str], pose: TablePose, *,
                     settle: bool = True) -> ObjectInfo:
        """Replace the object by ``name_or_path`` standing at ``pose``, and let it settle.

        Raises:
            ObjectUrdfError (SimulationError): unknown name, or a URDF that is not one body.
            InvalidInputError: the footprint at ``pose`` is off the table.
        """
        info = object_info(name_or_path)
        check_on_table(info, pose, self.scene.table)
        self.remove_object()
        T_world_object = self.T_world_base @ pose.pose_in_base(self.scene.table)
        body = load_object(self.client, info.path, position=T_world_object[:3, 3],
                           yaw=pose.yaw)
        self.object_body, self.object = body, info
        self.object_source = os.fspath(name_or_path) if not isinstance(name_or_path, Path) \
            else str(name_or_path)
        if settle:
            self.run(self.physics.settle_time)
        self.T_base_object_rest = self.object_pose()
        return info

    def mark_grasp(self) -> None:
        """Record the object's pose in the palm frame now: the reference of slip."""
        self.T_palm_object_grasp = np.linalg.inv(self.palm_pose()) @ self.object_pose()

    def clear_grasp(self) -> None:
        """Forget the grasp reference (the hand let go)."""
        self.T_palm_object_grasp = None

    # --- poses (base_link) ----------------------------------------------------------------
    def to_base(self, T_world: np.ndarray) -> np.ndarray:
        """A world pose (4, 4) in base_link."""
        return self.T_base_world @ T_world

    def link_pose(self, link: str) -> np.ndarray:
        """Pose (4, 4) of a robot link's URDF frame in base_link."""
        if link not in self._link_index:
            raise InvalidInputError(f'unknown link {link!r}; links: {sorted(self._link_index)}')
        index = self._link_index[link]
        if index < 0:  # PyBullet's base pose is the inertial frame's: undo its offset
            position, orientation = (v.tolist() for v in object_origin_pose(self.client,
                                                                             self.robot))
        else:
            state = pb.getLinkState(self.robot, index, computeForwardKinematics=True,
                                    physicsClientId=self.client)
            position, orientation = state[4], state[5]
        return self.to_base(pose_matrix(position, orientation))

    def palm_pose(self) -> np.ndarray:
        """The palm frame's pose in base_link (4, 4)."""
        return self.link_pose(self.model.palm_frame)

    def camera_pose_world(self) -> np.ndarray:
        """The head camera's optical frame in the simulator's world (4, 4), for rendering."""
        if self._camera_link is None:
            raise SimulationError(f'the robot has no {AR601M_CAMERA_FRAME!r} link')
        return self.T_world_base @ self.link_pose(AR601M_CAMERA_FRAME)

    def object_pose(self) -> np.ndarray:
        """The object's link origin pose in base_link (4, 4); SimulationError without one."""
        position, orientation = object_origin_pose(self.client, self.require_object())
        return self.to_base(pose_matrix(position.tolist(), orientation.tolist()))

    def object_com(self) -> np.ndarray:
        """(3,) the object's centre of mass in its link frame [m] (its URDF inertial origin)."""
        info = pb.getDynamicsInfo(self.require_object(), -1, physicsClientId=self.client)
        return np.array(info[3], dtype=float)

    def require_object(self) -> int:
        """The object's body id; SimulationError when the scene has none."""
        if self.object_body is None:
            raise SimulationError('the scene has no object: reset it with one first')
        return self.object_body

    # --- contacts -------------------------------------------------------------------------
    def contacts(self, body_a: int, body_b: int) -> list[tuple[int, int, float]]:
        """Contacts between two bodies: (link of a, link of b, normal force [N])."""
        points = pb.getContactPoints(bodyA=body_a, bodyB=body_b, physicsClientId=self.client)
        return [(p[3], p[4], p[9]) for p in points]

    def link_name(self, link: int) -> str:
        """Name of a robot link index (-1 = the base)."""
        for name, index in self._link_index.items():
            if index == link:
                return name
        return f'link {link}'
