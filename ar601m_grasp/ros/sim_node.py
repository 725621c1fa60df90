"""The ``sim`` node: the PyBullet world as a ROS 2 robot with a Kinect.

Publishes the Kinect's organised PointCloud2 and its CameraInfo (``cloud_rate``, and once
right after every scene reset, so that a client need not wait a period for a view of the new
scene), joint_states and the simulated time on ``clock`` (rosgraph_msgs/Clock, both at
``joint_state_rate``; relative, so /robot1/clock under /robot1: two sims keep two clocks;
``publish_clock`` false: none); executes arm and hand trajectories as ros2_control does, through
control_msgs/FollowJointTrajectory on ``arm_controller/follow_joint_trajectory`` and
``hand_controller/follow_joint_trajectory`` (ros.trajectory_controller: the goal checks,
tolerances, error codes and feedback of joint_trajectory_controller; a new goal on a
controller preempts its running one, which ends aborted, INVALID_GOAL); resets the scene
(ResetScene) and reports ground truth (GetGroundTruth). All numbers are parameters
(SimNodeConfig, config/sim.yaml); ``gui`` opens PyBullet's window.

Threads: a stepping thread advances the simulation at ``real_time_factor`` times wall time
while a trajectory runs, and at most at real time in between (nothing is commanded to move
then; a faster pace would only take the CPU from the nodes that perceive and plan), as far
as the CPU allows (a backlog beyond ``max_steps_per_cycle`` is dropped); timers publish;
an action's execute callback only starts a follower and waits for it, publishing feedback
every ``feedback_period`` (Reentrant group, so an arm and a hand trajectory run together).
One lock guards every PyBullet call. Stamps are wall time, or the simulated time when this
node runs with use_sim_time (its timers run on the wall clock either way: on the clock they
drive they would never fire). Nodes run with ``use_sim_time`` follow the absolute /clock:
under a namespace, give them -r /clock:=clock.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from ar601m_grasp_interfaces.srv import GetGroundTruth, ResetScene
from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, JointState, PointCloud2

from ar601m_grasp.errors import GraspError, InvalidInputError
from ar601m_grasp.ros.conversions import (
    arrays_to_joint_state,
    cloud_to_msg,
    matrix_to_pose_stamped,
    seconds_to_time,
)
from ar601m_grasp.ros.parameters import declare_from_dataclass
from ar601m_grasp.ros.safe_callbacks import goal_callback, service_callback
from ar601m_grasp.ros.spin import run_node
from ar601m_grasp.ros.trajectory_controller import (
    ERROR_NAMES,
    OUTCOME_CODES,
    ControllerSpec,
    GoalError,
    controller_specs,
    feedback_of,
    goal_to_follow,
    result_of,
)
from ar601m_grasp.sim.config import SimNodeConfig
from ar601m_grasp.sim.execution import TrajectoryFollower, start_following
from ar601m_grasp.sim.kinect import SimulatedKinect
from ar601m_grasp.sim.lift import ground_truth
from ar601m_grasp.sim.placement import TablePose
from ar601m_grasp.sim.scene import SceneRequest, choose_pose, place
from ar601m_grasp.sim.world import SimWorld

NODE_NAME = 'sim'
# CameraInfo's rectified projection has no distortion: the render is an ideal pinhole.
PLUMB_BOB_COEFFICIENTS = 5
# Executor threads of main(): two trajectories (arm, hand) may each hold one while they run,
# a preempting goal one more while the goal it replaces ends, and the timers and services need
# theirs.
EXECUTOR_THREADS = 8
# The cloud: reliable, the newest only. A best-effort cloud (the sensor QoS) of 3.7 MB in
# fragments between processes arrived 8 times in 31 here (2 Hz, 2 busy cores): a lost fragment
# loses the whole cloud, while a reliable writer repeats it. Best-effort readers (RViz's
# sensor QoS) match it too.
CLOUD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=qos_profile_sensor_data.durability)
# Simulated seconds per wall second at most while no trajectory runs.
IDLE_REAL_TIME_FACTOR = 1.0
# Why a goal ended early when another goal to its controller replaced it (as
# joint_trajectory_controller says it).
PREEMPTED = 'Current goal preempted by new incoming action.'
# Linux's limits.h: a path's longest component (NAME_MAX) and longest path (PATH_MAX)
# [bytes]. A longer object "path" made the file check raise OSError (found by the fuzz).
NAME_MAX, PATH_MAX = 255, 4096


def checked_object_source(text: str) -> str:
    """A ResetScene object (a name or a URDF path) that the file system can look up."""
    encoded = text.encode(errors='surrogateescape')
    if '\x00' in text or len(encoded) > PATH_MAX or any(
            len(part) > NAME_MAX for part in encoded.split(b'/')):
        raise InvalidInputError(
            f'object {text[:40]!r}... is no object name and no possible path (a NUL byte, '
            f'a path over {PATH_MAX} bytes or a part over {NAME_MAX}); valid: a shipped '
            'object name or the path of an object URDF')
    return text


class SimNode(Node):
    """Thin adapter around SimWorld; see the module docstring."""

    # The config dataclass its parameter file (graph.NodeSpec.params_file) mirrors.
    PARAMETERS: type = SimNodeConfig

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._started = False  # destroy_node of a node whose start failed frees the node only
        self.config: SimNodeConfig = declare_from_dataclass(self, SimNodeConfig)
        config = self.config
        self._lock = threading.RLock()  # around every PyBullet call
        # Held while publishing, so that destroy_node never pulls a publisher from under a
        # timer callback that is still rendering.
        self._publish_lock = threading.Lock()
        self._running = True  # False once destroy_node has begun
        try:
            self._world = SimWorld(scene=config.scene, physics=config.physics,
                                   home_arm=np.array(config.home_arm_positions), gui=config.gui)
        except GraspError:
            super().destroy_node()
            raise
        self._kinect = SimulatedKinect(config.kinect)
        self._noise = np.random.default_rng(config.noise_seed)
        if config.object:
            request = SceneRequest(config.object, seed=config.seed
                                   if config.random_initial_pose else None)
            try:
                self._reset(request)
            except GraspError as exc:
                self.get_logger().error(f'start-up object not placed, the table is empty: {exc}')

        self._cloud_pub = self.create_publisher(PointCloud2, config.cloud_topic, CLOUD_QOS)
        self._info_pub = self.create_publisher(CameraInfo, config.camera_info_topic,
                                               qos_profile_sensor_data)
        self._joint_pub = self.create_publisher(JointState, config.joint_states_topic, 10)
        self._clock_pub = (self.create_publisher(Clock, config.clock_topic, 10)
                           if config.publish_clock else None)
        # The timers run on the wall (steady) clock: with use_sim_time the node's own clock
        # follows /clock, which these timers drive; on that clock they would never fire.
        wall_clock = RosClock(clock_type=ClockType.STEADY_TIME)
        self._cloud_timer = self.create_timer(1.0 / config.cloud_rate, self._publish_cloud,
                                              MutuallyExclusiveCallbackGroup(), clock=wall_clock)
        self._joint_timer = self.create_timer(1.0 / config.joint_state_rate,
                                              self._publish_joint_states,
                                              MutuallyExclusiveCallbackGroup(), clock=wall_clock)
        services = MutuallyExclusiveCallbackGroup()
        self.create_service(ResetScene, config.reset_service, self._on_reset,
                            callback_group=services)
        self.create_service(GetGroundTruth, config.ground_truth_service, self._on_ground_truth,
                            callback_group=services)
        model = self._world.model
        arm, hand = controller_specs(config.execution, model.arm_joint_names,
                                     model.finger_active_names,
                                     allow_partial=config.allow_partial_joints_goal)
        # The running follower of each controller, which a new goal preempts.
        self._active: dict[str, TrajectoryFollower] = {}
        group = ReentrantCallbackGroup()
        self._arm_spec, self._hand_spec = arm, hand
        self._actions = [
            ActionServer(self, FollowJointTrajectory, name, execute_callback=callback,
                         goal_callback=lambda _goal: GoalResponse.ACCEPT,
                         cancel_callback=lambda _goal: CancelResponse.ACCEPT,
                         callback_group=group)
            for callback, name in ((self._on_arm_goal, config.arm_controller_action),
                                   (self._on_hand_goal, config.hand_controller_action))]
        self._stepper = threading.Thread(target=self._step_loop, name='sim-stepping',
                                         daemon=True)
        self._stepper.start()
        self._started = True
        self.get_logger().info(f'ready: {config.cloud_topic}, {config.joint_states_topic}, '
                               f'actions {config.arm_controller_action}, '
                               f'{config.hand_controller_action}')

    # --- lifetime -------------------------------------------------------------------------
    def destroy_node(self) -> None:
        if not self._started:
            super().destroy_node()
            return
        self._started = False
        with self._publish_lock:
            self._running = False
        self.destroy_timer(self._cloud_timer)
        self.destroy_timer(self._joint_timer)
        if self._stepper.is_alive():
            self._stepper.join(timeout=2.0)
        for action in self._actions:
            action.destroy()
        with self._lock:
            self._world.close()
        super().destroy_node()

    # --- stepping -------------------------------------------------------------------------
    def _step_loop(self) -> None:
        """Step the world: simulated time runs at real_time_factor x wall time while a
        trajectory runs, at most at real time while none does."""
        config, world = self.config, self._world
        dt = world.time_step
        idle_factor = min(config.real_time_factor, IDLE_REAL_TIME_FACTOR)
        owed, last = 0.0, time.monotonic()  # simulated time due [s], and since when
        while self._running:
            now = time.monotonic()
            moving = any(isinstance(hook, TrajectoryFollower) and hook.result is None
                         for hook in world.hooks)
            owed += (now - last) * (config.real_time_factor if moving else idle_factor)
            last = now
            steps = int(owed / dt)
            if steps > config.max_steps_per_cycle:
                # Behind (a render held the lock): drop the backlog instead of racing.
                steps = config.max_steps_per_cycle
                owed = steps * dt
            if steps > 0:
                with self._lock:
                    if not self._running:
                        break
                    world.step(steps)
                owed -= steps * dt
            time.sleep(config.step_period)

    # --- publishing -----------------------------------------------------------------------
    def _publish_cloud(self) -> None:
        config = self.config
        with self._lock:
            if not self._running:
                return
            T_world_optical = self._world.camera_pose_world()
            _, cloud = self._kinect.capture(self._world.client, T_world_optical, self._noise)
            sim_time = self._world.time
        stamp = self._stamp(sim_time)
        message = cloud_to_msg(cloud, frame_id=config.camera_frame, stamp=stamp)
        with self._publish_lock:
            if self._running:
                self._cloud_pub.publish(message)
                self._info_pub.publish(self._camera_info(stamp))

    def _camera_info(self, stamp) -> CameraInfo:
        kinect = self._kinect
        fx, fy, cx, cy = kinect.intrinsics
        info = CameraInfo()
        info.header.frame_id, info.header.stamp = self.config.camera_frame, stamp
        info.width, info.height = kinect.config.width, kinect.config.height
        info.distortion_model = 'plumb_bob'
        info.d = [0.0] * PLUMB_BOB_COEFFICIENTS
        info.k = kinect.intrinsics.matrix.ravel().tolist()
        info.r = np.eye(3).ravel().tolist()
        info.p = [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
        return info

    def _publish_joint_states(self) -> None:
        with self._lock:
            if not self._running:
                return
            names, positions, velocities, efforts = self._world.joint_state()
            sim_time = self._world.time
        message = arrays_to_joint_state(names, positions, velocities=velocities,
                                        efforts=efforts, stamp=self._stamp(sim_time))
        with self._publish_lock:
            if self._running:
                self._joint_pub.publish(message)
                if self._clock_pub is not None:
                    self._clock_pub.publish(Clock(clock=seconds_to_time(sim_time)))

    def _stamp(self, sim_time: float):
        """A header stamp: the simulated time ``sim_time`` [s] when this node runs with
        use_sim_time (it is the clock's source: no round trip through /clock, no remap
        needed), else the node clock's (wall) time."""
        if self.get_parameter('use_sim_time').value:
            return seconds_to_time(sim_time)
        return self.get_clock().now().to_msg()

    # --- services -------------------------------------------------------------------------
    def _reset(self, request: SceneRequest) -> str:
        # The pose is chosen outside the lock: a first random pose builds the reachable
        # region (seconds of IK), which needs no PyBullet.
        info, pose, how = choose_pose(self._world, request, region=self.config.region)
        with self._lock:
            placed = place(self._world, request.source.strip(), pose, how=how)
        x, y, z = placed.T_base_object[:3, 3]
        return (f'placed {info.name!r} at {how}: (x {pose.x:.3f}, y {pose.y:.3f}, yaw '
                f'{pose.yaw:.3f}); settled at ({x:.3f}, {y:.3f}, {z:.3f}) m in '
                f'{self.config.base_frame}')

    @service_callback  # any other failure is answered too: success = false and the reason
    def _on_reset(self, request: ResetScene.Request, response: ResetScene.Response
                  ) -> ResetScene.Response:
        try:
            pose = TablePose(request.x, request.y, request.yaw) if request.use_pose else None
            seed = int(request.seed) if request.random_pose and not request.use_pose else None
            response.message = self._reset(SceneRequest(checked_object_source(request.object),
                                                        pose=pose, seed=seed))
            with self._lock:
                T_base_object = self._world.object_pose()
            response.object_pose = matrix_to_pose_stamped(
                T_base_object, frame_id=self.config.base_frame,
                stamp=self._stamp(self._world.time))
            response.success = True
        except GraspError as exc:
            response.success, response.message = False, f'reset failed: {exc}'
        if response.success:
            self._publish_cloud()  # a view of the new scene now, before the answer goes out
        self.get_logger().info(response.message) if response.success else \
            self.get_logger().warning(response.message)
        return response

    @service_callback
    def _on_ground_truth(self, request: GetGroundTruth.Request,
                         response: GetGroundTruth.Response) -> GetGroundTruth.Response:
        try:
            with self._lock:
                truth = ground_truth(self._world)
                sim_time = self._world.time
        except GraspError as exc:
            response.success, response.message = False, f'no ground truth: {exc}'
            return response
        stamp, frame = self._stamp(sim_time), self.config.base_frame
        response.object = truth.object_source
        response.object_pose = matrix_to_pose_stamped(truth.T_base_object, frame_id=frame,
                                                      stamp=stamp)
        response.palm_pose = matrix_to_pose_stamped(truth.T_base_palm, frame_id=frame,
                                                    stamp=stamp)
        response.lift_height, response.slip = truth.lift_height, truth.slip
        response.lifted = truth.lifted
        slip = 'no grasp closed yet' if np.isnan(truth.slip) else f'slip {truth.slip:.4f} m'
        response.message = (f'simulated time {sim_time:.2f} s: lift {truth.lift_height:.3f} m, '
                            f'{slip}, in hand: {truth.in_hand}, on table: {truth.on_table}')
        response.success = True
        return response

    # --- actions --------------------------------------------------------------------------
    @goal_callback(FollowJointTrajectory)  # any other failure aborts the goal with the reason
    def _on_arm_goal(self, goal_handle) -> FollowJointTrajectory.Result:
        return self._follow(self._arm_spec, goal_handle)

    @goal_callback(FollowJointTrajectory)
    def _on_hand_goal(self, goal_handle) -> FollowJointTrajectory.Result:
        return self._follow(self._hand_spec, goal_handle)

    def _follow(self, spec: ControllerSpec, goal_handle) -> FollowJointTrajectory.Result:
        """One FollowJointTrajectory goal of controller ``spec``: checked, followed to its end
        with feedback, and answered as joint_trajectory_controller does."""
        try:
            trajectory, tolerances, delay = goal_to_follow(
                goal_handle.request, spec, now=self.get_clock().now().nanoseconds * 1e-9)
        except GoalError as exc:
            return self._abort(goal_handle, spec, exc.code, str(exc))
        if delay > 0.0 and not self._wait_start(goal_handle, delay):
            return self._end_unstarted(goal_handle, spec)
        try:
            with self._lock:
                previous = self._active.get(spec.name)
                if previous is not None and previous.result is None:
                    # A new goal replaces the running one (its callback ends it aborted).
                    previous.stop(self._world, PREEMPTED)
                follower = TrajectoryFollower(self._world, trajectory, self.config.execution,
                                              tolerances=tolerances)
                start_following(self._world, follower)
                self._active[spec.name] = follower
        except GraspError as exc:
            return self._abort(goal_handle, spec, FollowJointTrajectory.Result.INVALID_GOAL,
                               f'trajectory rejected: {exc}')
        while follower.result is None:
            if goal_handle.is_cancel_requested:
                follower.cancel('cancelled by the client')
            if not self._running:
                follower.cancel('the node is shutting down')
                break
            # Not under the lock: the follower's state arrays are replaced whole each step, and
            # waiting for the stepping thread's lock (up to max_steps_per_cycle steps) delayed
            # the feedback (in one process at load 20: 4 Hz instead of 20).
            feedback = feedback_of(follower)
            feedback.header.stamp = self._stamp(self._world.time)
            goal_handle.publish_feedback(feedback)
            time.sleep(self.config.feedback_period)
        outcome = follower.result
        with self._lock:
            if self._active.get(spec.name) is follower:
                del self._active[spec.name]
        if outcome is None or outcome.outcome == 'cancelled':
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
                return result_of(FollowJointTrajectory.Result.SUCCESSFUL,
                                 'cancelled by the client: holding where the joints are')
            why = outcome.message if outcome is not None else \
                'the node shut down during execution'
            return self._abort(goal_handle, spec, FollowJointTrajectory.Result.INVALID_GOAL, why)
        if outcome.success:
            goal_handle.succeed()
            return result_of(FollowJointTrajectory.Result.SUCCESSFUL, outcome.message)
        return self._abort(goal_handle, spec, OUTCOME_CODES[outcome.outcome], outcome.message)

    def _abort(self, goal_handle, spec: ControllerSpec, code: int,
               message: str) -> FollowJointTrajectory.Result:
        goal_handle.abort()
        self.get_logger().warning(f'{spec.name}: goal aborted, {ERROR_NAMES[code]}: {message}')
        return result_of(code, message)

    def _wait_start(self, goal_handle, delay: float) -> bool:
        """Wait ``delay`` [s] for a stamped start; False if cancelled or shut down meanwhile."""
        end = time.monotonic() + delay
        while time.monotonic() < end:
            if goal_handle.is_cancel_requested or not self._running:
                return False
            time.sleep(max(0.0, min(self.config.feedback_period, end - time.monotonic())))
        return True

    def _end_unstarted(self, goal_handle, spec: ControllerSpec) -> FollowJointTrajectory.Result:
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
            return result_of(FollowJointTrajectory.Result.SUCCESSFUL, 'cancelled before its '
                                                                      'start time')
        return self._abort(goal_handle, spec, FollowJointTrajectory.Result.INVALID_GOAL,
                           'the node shut down before the start time')


def main(args: list[str] | None = None) -> int:
    """``ros2 run ar601m_grasp sim``: spin the node until Ctrl-C."""
    return run_node(SimNode, args, threads=EXECUTOR_THREADS)


if __name__ == '__main__':
    raise SystemExit(main())
