"""The demo: one grasp in simulation, a short report, and the pictures a person looks at.

For now the grasp runs through the ROS-free pipeline in this process (issue 7 brings the
node-based run through grasp_server). Pictures: the camera's view before and after, the
point cloud with the detected handles drawn, and the planned arm path.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ar601m_grasp.pipeline import run_trial
from ar601m_grasp.pipeline.trial import TrialResult
from ar601m_grasp.scene import TABLE_TOP_Z_M, TABLE_X_MAX_M

PLOT_BELOW_TABLE = 0.02  # [m] points this far below the table top still drawn
STAGE_ORDER = ('capture', 'perceive', 'select', 'target', 'fingers', 'plan', 'approach',
               'close', 'lift', 'hold')


def report_lines(result: TrialResult, plan) -> list[str]:
    """The demo's report: handle, target, plan, fingers, force closure, lift, stage times."""
    lines = [f'object: {result.object_source} at x {result.pose.x:.3f} y {result.pose.y:.3f} '
             f'yaw {result.pose.yaw:.2f} (base_link)' if result.pose else '']
    handle = result.handle
    if handle is not None:
        lines.append(f'handle: {handle.kind}, centre {np.round(handle.center, 3).tolist()} m, '
                     f'axis {np.round(handle.axis, 2).tolist()}, radius '
                     f'{handle.radius * 1e3:.1f} mm, extent {handle.extent * 1e3:.0f} mm')
    if plan is not None:
        T = np.asarray(plan.candidate.T_base_palm)
        lines.append(f'target: palm at {np.round(T[:3, 3], 3).tolist()} m, approach '
                     f'{np.round(plan.candidate.approach, 2).tolist()}, displacement A - B '
                     f'{np.round(plan.target.displacement, 3).tolist()} m')
        trajectory = plan.arm.trajectory
        lines.append(f'plan: {len(plan.arm.segments)} segments '
                     f'({", ".join(s.name for s in plan.arm.segments)}), '
                     f'{trajectory.times[-1]:.1f} s of motion, planned in '
                     f'{plan.arm.planning_time * 1e3:.0f} ms')
        fingers = plan.fingers
        lines.append(f'fingers: S = {fingers.thumb_index_distance * 1e3:.1f} mm for d = '
                     f'{fingers.diameter * 1e3:.1f} mm (|S - d| '
                     f'{fingers.distance_error * 1e3:.2f} mm), {len(fingers.contacts)} '
                     f'contacts, untouched: {", ".join(fingers.untouched) or "none"}')
    if result.force_closure is not None:
        lines.append(f'force closure: {"yes" if result.force_closure else "NO"}, epsilon '
                     f'{result.epsilon:.3f}')
    lines.append(('LIFTED: ' if result.success else f'FAILED at {result.failed_stage}: ')
                 + result.message)
    if np.isfinite(result.lift_height):
        lines.append(f'lift: {result.lift_height * 1e3:.0f} mm held, slip '
                     f'{result.slip * 1e3:.1f} mm (OBJECTS.md: >= 100 mm, < 20 mm)')
    times = result.stage_times
    lines.append('time per stage: ' + ', '.join(
        f'{stage} {times[stage] * 1e3:.0f} ms' for stage in STAGE_ORDER if stage in times))
    return [line for line in lines if line]


def write_pictures(out: Path, record: dict) -> list[Path]:
    """PNG files of the camera views, the cloud with handles and the arm path."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    written = []
    for key in ('depth_before', 'depth_after'):
        if key in record:
            fig, ax = plt.subplots(figsize=(6.4, 4.8))
            image = ax.imshow(record[key], cmap='viridis')
            fig.colorbar(image, ax=ax, label='depth [m]')
            ax.set_title(f'head Kinect, {key.split("_")[1]} the grasp')
            ax.axis('off')
            written.append(_save(fig, out / f'camera_{key.split("_")[1]}.png'))
    plan = record.get('plan')
    if 'points_base' in record:
        points = record['points_base']
        points = points[np.all(np.isfinite(points), axis=1)]
        # The table and what stands on it; the floor beyond the table would dwarf them.
        points = points[(points[:, 2] > TABLE_TOP_Z_M - PLOT_BELOW_TABLE)
                        & (points[:, 0] < TABLE_X_MAX_M)]
        fig, axes = plt.subplots(1, 2, figsize=(12, 5))
        for ax, (i, j, name) in zip(axes, ((0, 1, 'top (x-y)'), (0, 2, 'side (x-z)'))):
            shown = points[:: max(1, len(points) // 40_000)]
            ax.scatter(shown[:, i], shown[:, j], s=0.5, c=shown[:, 2], cmap='viridis')
            handles = plan.handles if plan is not None else ()
            chosen = plan.handle if plan is not None else None
            for k, handle in enumerate(handles):
                half = 0.5 * handle.extent * np.asarray(handle.axis)
                ends = np.array([handle.center - half, handle.center + half])
                colour = 'tab:green' if handle is chosen else 'tab:orange'
                ax.plot(ends[:, i], ends[:, j], color=colour, linewidth=3,
                        label=f'handle {k}: {handle.kind} r {handle.radius * 1e3:.1f} mm')
            ax.set_xlabel('xyz'[i] + ' [m]')
            ax.set_ylabel('xyz'[j] + ' [m]')
            ax.set_title(f'Kinect cloud in base_link, {name}')
            ax.set_aspect('equal')
            if plan is not None:
                ax.legend(fontsize=8)
        written.append(_save(fig, out / 'cloud_handles.png'))
    if plan is not None:
        trajectory = plan.arm.trajectory
        fig, ax = plt.subplots(figsize=(8, 4.5))
        for column, name in enumerate(plan.arm.joint_names):
            ax.plot(trajectory.times, trajectory.positions[:, column], label=name)
        for segment in plan.arm.segments:
            ax.axvline(trajectory.times[segment.last_sample], color='grey', linestyle=':')
        ax.set_xlabel('time [s]')
        ax.set_ylabel('joint angle [rad]')
        ax.set_title('planned arm path (transit, approach, lift)')
        ax.legend(fontsize=7, ncol=2)
        written.append(_save(fig, out / 'arm_path.png'))
    return written


def run_demo(*, object_name: str, out: Path, gui: bool = False) -> int:
    """Grasp ``object_name`` at its default pose, print the report, write the pictures."""
    if gui:
        print('note: --gui is not supported yet; running headless')
    print(f'ar601m_grasp demo: grasping the {object_name} in simulation (a few seconds)...',
          flush=True)
    record: dict = {}
    result = run_trial(object_name, record=record)
    for line in report_lines(result, record.get('plan')):
        print(f'  {line}')
    for path in write_pictures(out / 'demo', record):
        print(f'  wrote {path}')
    return 0 if result.success else 1


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
