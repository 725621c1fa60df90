"""Checks of the reachable region's random draws before a trial uses them.

``ViewCheck`` (the bench's default, raw draws): the object wholly in the head camera's view,
a geometric test of its bounding box against the camera's frustum (sim.placement.out_of_view),
independent of our perception and grasp search. With it the region is the issue's: the
object resting on the table where the palm can reach its centre (sim.reachability), the
whole object in the camera's view.

``GraspableCheck`` (``--graspable-poses``, labelled as conditional on our own search):

The region (sim.reachability) tests a few palm poses per approach direction with IK, the torso
and the table checked but not the object or the hand's closing; it admits poses where our
pipeline finds no grasp pose (measured on the tuning seeds: the cup near the body, the ladle
far out, where only an untilted hand reaches its handle). ``GraspableCheck`` looks for one the
way the pipeline would, but on a noise-free Kinect frame and with a search wider than the
pipeline's (64 seed-table samples per candidate, every candidate): a pose passes when the hand
target finds a collision-free grasp pose there. A pose where the Kinect sees (almost) none of
the object fails (measured: the region reaches to y -0.55 m at x 0.22-0.25 m, beyond the
camera's view), and so does one where part of the object is out of view (the planner cannot
know of what it does not see); one where the noise-free frame shows the object but no handle
passes (that failure is perception's, and is kept). The bench reports how many draws each
object's poses cost.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ar601m_grasp.errors import UnreachableError
from ar601m_grasp.grasp.fingers import HandleTooLargeError, HandleTooSmallError
from ar601m_grasp.perception import detect_handles
from ar601m_grasp.pipeline.selection import HandleSelection, StageError
from ar601m_grasp.pipeline.solvers import LocalSolvers
from ar601m_grasp.pipeline.target import checked_hand_target
from ar601m_grasp.sim.placement import CameraView, TablePose, out_of_view

# The check's IK search: up to this many seed-table samples per candidate.
SEARCH_SEED_NEIGHBOURS = 64
# A cloud point counts as the object's within this of its bounding box [m].
_VIEW_MARGIN = 0.005
# An object with fewer points than this on a noise-free frame is out of the camera's view
# (the bottle fully in view shows ~8,500; at the view's edge 1 and 68 were measured, where
# the detector saw nothing; 776, partly in view, is kept).
MIN_POINTS_IN_VIEW = 200


def camera_view(world, kinect_config=None) -> CameraView:
    """The head Kinect's view (sim.kinect.KinectConfig, default: the shipped one) from the
    robot's camera frame in ``world`` (a SimWorld; the head does not move)."""
    from ar601m_grasp.robot.model import AR601M_CAMERA_FRAME
    from ar601m_grasp.sim.kinect import KinectConfig, intrinsics

    config = kinect_config or KinectConfig()
    fx, fy, cx, cy = intrinsics(config)
    return CameraView(T_base_optical=np.array(world.link_pose(AR601M_CAMERA_FRAME)), fx=fx,
                      fy=fy, cx=cx, cy=cy, width=config.width, height=config.height,
                      min_range=config.min_range_m, max_range=config.max_range_m)


class ViewCheck:
    """A test of poses of ``source``: the object's box wholly in ``view`` (out_of_view);
    ``rejected`` counts the poses it turned down and ``reasons`` says why."""

    def __init__(self, view: CameraView, source: str, table) -> None:
        from ar601m_grasp.sim.objects import object_info

        self.view, self.info, self.table = view, object_info(source), table
        self.rejected = 0
        self.reasons: list[str] = []

    def __call__(self, pose: TablePose) -> bool:
        why = out_of_view(self.info, pose, self.table, self.view)
        if why:
            self.rejected += 1
            self.reasons.append(f'({pose.x:.3f}, {pose.y:.3f}, {pose.yaw:.2f}): {why}')
        return not why


class GraspableCheck:
    """A test of poses of ``source`` (accept= of sim.scene.reset_scene), in a SimWorld of
    its own; ``rejected`` counts the poses it turned down."""

    def __init__(self, solvers: LocalSolvers, source: str) -> None:
        self.solvers, self.source = solvers, source
        self.configs = tuple(replace(c, seed_neighbours=SEARCH_SEED_NEIGHBOURS,
                                     retry_seed_neighbours=0, max_reachable=1,
                                     check_fingers=False)
                             for c in solvers.target_configs)
        self.rejected = 0
        self.reasons: list[str] = []

    def __call__(self, pose: TablePose) -> bool:
        from ar601m_grasp.sim.kinect import KinectConfig, SimulatedKinect
        from ar601m_grasp.sim.robot import capture_cloud_base
        from ar601m_grasp.sim.scene import place
        from ar601m_grasp.sim.world import SimWorld

        solvers = self.solvers
        with SimWorld(solvers.model) as world:
            place(world, self.source, pose)
            kinect = SimulatedKinect(KinectConfig(noise=False))
            points = capture_cloud_base(world, None, kinect)
            q_arm = world.arm_positions()
            box = _object_box(world)
            seen = _points_on_object(world, box, points)
            outside = _corners_out_of_view(world, box, kinect)
        if seen < MIN_POINTS_IN_VIEW:
            return self._reject(pose, f"{seen} point(s) of the object in the camera's view "
                                      f'(fewer than {MIN_POINTS_IN_VIEW})')
        if outside:
            return self._reject(pose, f"{outside} of 8 points in the object's bounding box "
                                      "(its corners halfway to the centre) outside the "
                                      "camera's view")
        try:
            handle = HandleSelection().choose(detect_handles(points, solvers.detector_config,
                                                             rng=np.random.default_rng(0)))
            checked_hand_target(solvers.hand, handle, q_arm, configs=self.configs,
                                finger_config=solvers.finger_config,
                                fallback_pregrasp_distance=solvers.fallback_pregrasp_distance,
                                scene_for=lambda shape: solvers.planner_for(shape).scene)
        except StageError:  # no handle seen: perception's failure, the trial keeps it
            return True
        except (UnreachableError, HandleTooSmallError, HandleTooLargeError) as exc:
            return self._reject(pose, str(exc))
        return True

    def _reject(self, pose: TablePose, reason: str) -> bool:
        self.rejected += 1
        self.reasons.append(f'({pose.x:.3f}, {pose.y:.3f}, {pose.yaw:.2f}): {reason}')
        return False


def _object_box(world) -> tuple[np.ndarray, np.ndarray]:
    """The object's axis-aligned bounding box (low (3,), high (3,)) in the simulator's
    world [m]."""
    import pybullet as pb

    low, high = pb.getAABB(world.require_object(), physicsClientId=world.client)
    return np.array(low), np.array(high)


def _corners_out_of_view(world, box: tuple[np.ndarray, np.ndarray], kinect) -> int:
    """How many corners of the object's bounding box (the simulator's), each moved halfway
    to the box's centre, the camera cannot see: outside its image, or nearer or farther
    than its range. Halfway, an upright cylinder's corners lie inside it, at its bottom
    and top. Where part of the object is out of view its obstacle for the planner ends
    where the view does: the fingers passed through the unseen top of the bottle on the
    way in (a bench trial: the top 45 % of the bottle beyond the image's edge)."""
    from ar601m_grasp.sim.kinect import project

    low, high = box
    corners = np.array([[(low, high)[i][0], (low, high)[j][1], (low, high)[k][2]]
                        for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    corners = 0.5 * (corners + 0.5 * (low + high))
    T_optical_world = np.linalg.inv(world.camera_pose_world())
    optical = corners @ T_optical_world[:3, :3].T + T_optical_world[:3, 3]
    config, camera = kinect.config, kinect.intrinsics
    in_range = (optical[:, 2] >= config.min_range_m) & (optical[:, 2] <= config.max_range_m)
    if not np.all(in_range):
        return int(np.count_nonzero(~in_range))
    u, v = project(optical, camera).T
    return int(np.count_nonzero((u < 0) | (u > config.width) | (v < 0) | (v > config.height)))


def _points_on_object(world, box: tuple[np.ndarray, np.ndarray],
                      points_base: np.ndarray) -> int:
    """How many of the cloud's points (N, 3) [m] (base_link, NaN = no return) lie in the
    object's bounding box (the simulator's, 5 mm grown)."""
    low, high = box
    T = world.T_world_base
    finite = points_base[np.all(np.isfinite(points_base), axis=1)]
    world_points = finite @ T[:3, :3].T + T[:3, 3]
    margin = _VIEW_MARGIN
    return int(np.count_nonzero(np.all((world_points > low - margin)
                                       & (world_points < high + margin), axis=1)))
