"""The demo: one grasp through the ROS 2 nodes, a progress display, a short report, pictures.

Every node of the graph runs in this process (``graph.start_in_process``, the embedded
default), with the demo's own client node beside them: it resets the sim's scene to the
object at its default pose (ResetScene), waits until the detector has seen it, sends a Grasp
goal (the best handle, lift) and prints a line as each stage starts and ends (the action's
feedback), then the report from the Grasp result (handle, target, plan, fingers, force
closure, lift, time per stage). Pictures (``<out>/demo/*.png``), all from what the nodes
publish: the camera's view before and after (the depth channel of the sim's organised
PointCloud2), the cloud in base_link with the detected handles (the detector's answer; the
chosen one from the result), and the planned arm path (the result's trajectory, the palm
through forward kinematics). With ``record``, the demo node also records the graph's topics
and the planned trajectory into an MCAP file (ros.recording, docs/recording.md).

Headless, nobody watches the simulation, so it runs as fast as the CPU allows
(``graph.UNWATCHED_PARAMETERS``); with ``gui`` it opens PyBullet's window and runs in real
time, with the sim's and the detector's own defaults.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ar601m_grasp.errors import GraspError
from ar601m_grasp.scene import TABLE_TOP_Z_M, TABLE_X_MAX_M

PLOT_BELOW_TABLE = 0.02  # [m] points this far below the table top still drawn
PLOT_MAX_POINTS = 40_000  # points drawn per view (the cloud has 307,200)
DEPTH_COLOUR_PERCENTILES = (0.0, 70.0)  # depth range the camera pictures' colours span
STARTUP = 60.0  # every node up [s]
VIEW_TIMEOUT = 30.0  # a reset and the detector seeing it; a cloud for a picture [s]
GOAL_TIMEOUT = 180.0  # the whole grasp, a bound on hanging [s]
GUI_LINGER = 3.0  # wall time the GUI stays open after the grasp, for the person [s]
# Exit statuses, as `ar601m-grasp trial` has them.
EXIT_LIFTED, EXIT_FAILED, EXIT_ERROR = 0, 1, 2


def run_demo(*, object_name: str, out: Path, gui: bool = False,
             record: Path | None = None) -> int:
    """Grasp ``object_name`` at its default pose through the nodes; report; write pictures.

    Args:
        record: an MCAP file to record the graph's topics and the planned trajectory into
            (ros.recording; created before the nodes start, so a bad path fails first).
    Returns:
        0 when the object was lifted and held, 1 when the grasp failed, 2 when the demo could
        not run (a bad object name, no display for the GUI, a node that did not answer, a
        recording that cannot be created).
    """
    import rclpy
    from ar601m_grasp_interfaces.action import Grasp
    from ar601m_grasp_interfaces.srv import ResetScene

    from ar601m_grasp.ros.graph import UNWATCHED_PARAMETERS, start_in_process
    from ar601m_grasp.ros.grasp_client import GraspClient

    parameters = {'sim': {'gui': True}} if gui else UNWATCHED_PARAMETERS
    recording = None
    try:
        if record is not None:
            from ar601m_grasp.ros.recording import GraspRecording

            recording = GraspRecording(record, metadata={'command': 'demo',
                                                         'object': object_name,
                                                         'clock': 'ROS time'})
        print(f'ar601m_grasp demo: grasping the {object_name} in simulation, every node in '
              f'this process{" (PyBullet window, real time)" if gui else ""}...', flush=True)
        started = time.monotonic()
        with start_in_process(parameters=parameters) as graph:
            node = rclpy.create_node('demo', context=graph.context)
            views = _Views(node)
            if recording is not None:
                from ar601m_grasp.ros.recording import record_graph

                record_graph(node, recording)
            graph.add_node(node)
            client = GraspClient(node)
            client.wait_for_servers(STARTUP)
            print(f'  nodes up after {time.monotonic() - started:.1f} s', flush=True)
            reset = client.reset(ResetScene.Request(object=object_name), timeout=VIEW_TIMEOUT)
            handles = client.wait_for_view(reset, timeout=VIEW_TIMEOUT)
            before = views.after(_stamp(reset.object_pose.header.stamp), VIEW_TIMEOUT)
            progress = _Progress(node.get_clock, recording)
            outcome = client.grasp(Grasp.Goal(mode=Grasp.Goal.MODE_BEST, lift=True),
                                   timeout=GOAL_TIMEOUT, on_feedback=progress.feedback)
            progress.finish(outcome.result)
            truth = client.ground_truth(timeout=VIEW_TIMEOUT)  # the sim's, for the report
            after = views.after(progress.hold_began or _now(node), VIEW_TIMEOUT)
            if gui:
                time.sleep(GUI_LINGER)
    except GraspError as exc:
        print(f'error: {type(exc).__name__}: {exc}')
        return EXIT_ERROR
    finally:
        # After the graph has stopped: no callback writes into a closed file.
        if recording is not None:
            recording.close()
    result = outcome.result
    for line in report_lines(object_name, reset, result, outcome.seconds, truth):
        print(f'  {line}')
    if recording is not None:
        print(f'  {recording.summary()}')
    shown = {'cloud_before': before, 'cloud_after': after, 'handles': handles,
             'result': result}
    for path in write_pictures(out / 'demo', shown):
        print(f'  wrote {path}')
    return EXIT_LIFTED if result.success else EXIT_FAILED


# --- talking to the nodes --------------------------------------------------------------------

def _stamp(stamp) -> float:
    from ar601m_grasp.ros.conversions import time_to_seconds

    return time_to_seconds(stamp)


def _now(node) -> float:
    return node.get_clock().now().nanoseconds * 1e-9


class _Views:
    """The sim's latest cloud (its topic), for pictures; ``after`` waits for a newer one."""

    def __init__(self, node) -> None:
        from sensor_msgs.msg import PointCloud2

        from ar601m_grasp.ros.sim_node import CLOUD_QOS

        self._latest = None
        self._arrived = threading.Condition()
        node.create_subscription(PointCloud2, 'camera/depth/points', self._on_cloud, CLOUD_QOS)

    def _on_cloud(self, msg) -> None:
        with self._arrived:
            self._latest = msg
            self._arrived.notify_all()

    def after(self, stamp: float, timeout: float):
        """The first cloud rendered at ``stamp`` [s, ROS time] or later; GraspError if none
        comes within ``timeout`` [s]."""
        def fresh() -> bool:
            return self._latest is not None and _stamp(self._latest.header.stamp) >= stamp

        with self._arrived:
            if not self._arrived.wait_for(fresh, timeout):
                raise GraspError(f'no camera cloud rendered after {stamp:.2f} s arrived within '
                                 f'{timeout:.1f} s (is the sim publishing?)')
            return self._latest


class _Progress:
    """A line as each stage of the goal starts and ends (from the action's feedback); with a
    recording, each stage as it begins and, at the end, the planned arm trajectory (at the
    ROS time 'plan' ended)."""

    def __init__(self, clock: Callable, recording=None) -> None:
        self._clock, self._recording = clock, recording
        self._stage, self._began = '', 0.0
        self.hold_began: float | None = None  # ROS time the 'hold' stage began [s]
        self._plan_ended: int | None = None  # ROS time 'plan' last ended [ns]

    def feedback(self, seconds: float, feedback) -> None:
        if feedback.stage == self._stage:
            return
        now_ns = self._clock().now().nanoseconds
        if self._stage:
            print(f'  [{seconds:5.1f} s]   {self._stage} done ({seconds - self._began:.2f} s)',
                  flush=True)
        if self._stage == 'plan':
            self._plan_ended = now_ns
        self._stage, self._began = feedback.stage, seconds
        if feedback.stage == 'hold':
            self.hold_began = now_ns * 1e-9
        print(f'  [{seconds:5.1f} s] {feedback.stage}: {feedback.detail}', flush=True)
        if self._recording is not None:
            from std_msgs.msg import String

            from ar601m_grasp.ros.recording import GRASP_STAGE_TOPIC

            self._recording.write(GRASP_STAGE_TOPIC,
                                  String(data=f'{feedback.stage}: {feedback.detail}'),
                                  time_ns=now_ns)

    def finish(self, result) -> None:
        """The last stage's end, from the result (and its planned trajectory, recorded)."""
        last = result.timings[-1] if result.timings else None
        if last is not None:
            verdict = 'done' if last.success else 'FAILED'
            print(f'  {"":9} {last.stage} {verdict} ({last.seconds:.2f} s)', flush=True)
        if self._recording is not None and self._plan_ended is not None \
                and result.arm_trajectory.points:
            from ar601m_grasp.ros.recording import PLANNED_TRAJECTORY_TOPIC

            self._recording.write(PLANNED_TRAJECTORY_TOPIC, result.arm_trajectory,
                                  time_ns=self._plan_ended)


# --- the report ------------------------------------------------------------------------------

def report_lines(object_name: str, reset, result, seconds: float, truth=None) -> list[str]:
    """The demo's report from a ResetScene answer, a Grasp result and the sim's ground truth
    after it (GetGroundTruth, or None): handle, target, plan, fingers, force closure, the
    robot's verdict, the lift as the sim saw it, time per stage."""
    from ar601m_grasp_interfaces.msg import Handle as HandleMsg

    from ar601m_grasp.ros.conversions import (
        msg_to_trajectory,
        point_to_array,
        vector3_to_array,
    )

    p = point_to_array(reset.object_pose.pose.position)
    lines = [f'object: {object_name} at x {p[0]:.3f} y {p[1]:.3f} (base_link, its default pose)']
    timings = {t.stage: t for t in result.timings}
    if 'select' in timings:
        handle = result.handle
        kind = 'box' if handle.kind == HandleMsg.KIND_BOX else 'cylinder'
        centre = np.round(point_to_array(handle.center), 3).tolist()
        lines.append(f'handle: {kind}, centre {centre} m, axis '
                     f'{np.round(vector3_to_array(handle.axis), 2).tolist()}, radius '
                     f'{handle.radius * 1e3:.1f} mm, extent {handle.extent * 1e3:.0f} mm')
    if 'target' in timings and timings['target'].success:
        target = result.target
        palm = point_to_array(target.palm_target.pose.position)
        pregrasp = point_to_array(target.palm_pregrasp.pose.position)
        lines.append(f'target: palm at {np.round(palm, 3).tolist()} m, pre-grasp '
                     f'{np.linalg.norm(pregrasp - palm) * 1e3:.0f} mm back, displacement A - B '
                     f'{np.round(vector3_to_array(target.displacement), 3).tolist()} m')
    if 'plan' in timings and timings['plan'].success:
        trajectory = msg_to_trajectory(result.arm_trajectory)
        lines.append(f'plan: {trajectory.times[-1]:.1f} s of arm motion in '
                     f'{len(trajectory.times)} points, planned in {timings["plan"].seconds:.2f} s')
    if 'fingers' in timings and timings['fingers'].success:
        fingers = result.fingers
        lines.append(f'fingers: active {np.round(fingers.active_angles, 2).tolist()} rad, S = '
                     f'{fingers.thumb_index_distance * 1e3:.1f} mm (|S - d| '
                     f'{fingers.distance_error * 1e3:.2f} mm), contacts: '
                     f'{", ".join(fingers.contact_links) or "none"}')
        lines.append(f'force closure: {"yes" if fingers.force_closure else "NO"}, epsilon '
                     f'{fingers.epsilon:.3f}')
    lines.append(('LIFTED: ' if result.success else f'FAILED at {result.failed_stage}: ')
                 + result.message)
    if 'hold' in timings and truth is not None:
        lines.append(f"the sim's ground truth: lift {truth.lift_height * 1e3:.0f} mm, slip "
                     f'{truth.slip * 1e3:.1f} mm, lifted: {truth.lifted} (OBJECTS.md: '
                     '>= 100 mm, < 20 mm)')
    lines.append('time per stage: ' + ', '.join(
        f'{t.stage} {t.seconds:.2f} s' for t in result.timings) + f'; the goal {seconds:.1f} s')
    return lines


# --- the pictures ----------------------------------------------------------------------------

def _cloud_in_base(msg) -> np.ndarray:
    """An organised cloud message (camera frame, fixed to the base) as (N, 3) [m] in base_link,
    NaN rows dropped."""
    from ar601m_grasp.robot.model import RobotModel
    from ar601m_grasp.ros.conversions import msg_to_cloud

    model = RobotModel()
    T_base_camera = model.forward_kinematics(np.zeros(model.n_arm), frame=msg.header.frame_id)
    points = msg_to_cloud(msg).reshape(-1, 3).astype(np.float64)
    points = points[np.all(np.isfinite(points), axis=1)]
    return points @ T_base_camera[:3, :3].T + T_base_camera[:3, 3]


def _palm_path(result) -> np.ndarray:
    """The palm's positions (K, 3) [m] along the result's arm trajectory (forward kinematics)."""
    from ar601m_grasp.robot.model import RobotModel
    from ar601m_grasp.ros.conversions import msg_to_trajectory

    model = RobotModel()
    trajectory = msg_to_trajectory(result.arm_trajectory)
    columns = [list(trajectory.joint_names).index(name) for name in model.arm_joint_names]
    return np.array([model.forward_kinematics(q)[:3, 3]
                     for q in trajectory.positions[:, columns]])


def write_pictures(out: Path, record: dict) -> list[Path]:
    """PNG files: the camera views, the cloud with the handles, the planned arm path.

    record: 'cloud_before', 'cloud_after' (PointCloud2), 'handles' (HandleArray, the
    detector's answer), 'result' (Grasp result).
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from ar601m_grasp.ros.conversions import msg_to_cloud

    out.mkdir(parents=True, exist_ok=True)
    written = []
    for when in ('before', 'after'):
        msg = record.get(f'cloud_{when}')
        if msg is None:
            continue
        depth = msg_to_cloud(msg)[:, :, 2]  # the optical frame's z: the depth image
        fig, ax = plt.subplots(figsize=(6.4, 4.8))
        # The colours span the near part (table, objects, hand): the floor beyond would take
        # most of them.
        finite = depth[np.isfinite(depth)]
        limits = np.percentile(finite, DEPTH_COLOUR_PERCENTILES) if finite.size else (None, None)
        image = ax.imshow(depth, cmap='viridis', vmin=limits[0], vmax=limits[1])
        fig.colorbar(image, ax=ax, label='depth [m]')
        ax.set_title(f'head Kinect, {when} the grasp')
        ax.axis('off')
        written.append(_save(fig, out / f'camera_{when}.png'))
    result = record['result']
    points = _cloud_in_base(record['cloud_before'])
    # The table and what stands on it; the floor beyond the table would dwarf them.
    points = points[(points[:, 2] > TABLE_TOP_Z_M - PLOT_BELOW_TABLE)
                    & (points[:, 0] < TABLE_X_MAX_M)]
    shown = points[:: max(1, len(points) // PLOT_MAX_POINTS)]
    handles = list(record['handles'].handles)
    timings = {t.stage: t for t in result.timings}
    path = _palm_path(result) if 'plan' in timings and timings['plan'].success else None
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    for ax, (i, j, name) in zip(axes, ((0, 1, 'top (x-y)'), (0, 2, 'side (x-z)'))):
        ax.scatter(shown[:, i], shown[:, j], s=0.5, c=shown[:, 2], cmap='viridis')
        _draw_handles(ax, handles, result.handle if 'select' in timings else None, i, j)
        ax.set_xlabel('xyz'[i] + ' [m]')
        ax.set_ylabel('xyz'[j] + ' [m]')
        ax.set_title(f'Kinect cloud in base_link, {name}')
        ax.set_aspect('equal')
        if handles or 'select' in timings:
            ax.legend(fontsize=8)
    written.append(_save(fig, out / 'cloud_handles.png'))
    if path is not None:
        written.append(_arm_path_picture(plt, out, result, path, shown))
    return written


def _draw_handles(ax, handles: list, chosen, i: int, j: int) -> None:
    """The detector's handles of this cloud (orange), and the one the goal grasped (green: the
    goal detects again, on a later cloud)."""
    from ar601m_grasp.ros.conversions import point_to_array, vector3_to_array

    drawn = [(f'detected {k}', 'tab:orange', 5, h) for k, h in enumerate(handles)]
    if chosen is not None:
        drawn.append(('grasped', 'tab:green', 2, chosen))
    for name, colour, width, handle in drawn:
        centre, axis = point_to_array(handle.center), vector3_to_array(handle.axis)
        ends = np.array([centre - 0.5 * handle.extent * axis, centre + 0.5 * handle.extent * axis])
        ax.plot(ends[:, i], ends[:, j], color=colour, linewidth=width,
                label=f'{name}: r {handle.radius * 1e3:.1f} mm, {handle.extent * 1e3:.0f} mm')


def _arm_path_picture(plt, out: Path, result, palm: np.ndarray, cloud: np.ndarray) -> Path:
    """The palm's planned path over the cloud (top, side) and the joint angles over time."""
    from ar601m_grasp.ros.conversions import msg_to_trajectory

    trajectory = msg_to_trajectory(result.arm_trajectory)
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.8))
    for ax, (i, j, name) in zip(axes[:2], ((0, 1, 'top (x-y)'), (0, 2, 'side (x-z)'))):
        ax.scatter(cloud[:, i], cloud[:, j], s=0.3, c='lightgrey')
        line = ax.scatter(palm[:, i], palm[:, j], s=4, c=trajectory.times, cmap='plasma')
        ax.plot(palm[[0, -1], i], palm[[0, -1], j], 'k.', markersize=8)
        ax.set_xlabel('xyz'[i] + ' [m]')
        ax.set_ylabel('xyz'[j] + ' [m]')
        ax.set_title(f'planned palm path (r_palm, FK), {name}')
        ax.set_aspect('equal')
    fig.colorbar(line, ax=axes[1], label='time [s]')
    for column, name in enumerate(trajectory.joint_names):
        axes[2].plot(trajectory.times, trajectory.positions[:, column], label=name)
    axes[2].set_xlabel('time [s]')
    axes[2].set_ylabel('joint angle [rad]')
    axes[2].set_title('planned arm joints (transit, approach, lift)')
    axes[2].legend(fontsize=7, ncol=2)
    return _save(fig, out / 'arm_path.png')


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
