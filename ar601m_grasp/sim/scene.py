"""Resetting the scene: which object, at which pose - checked before the old scene is touched.

The pose is explicit (x, y, yaw in base_link), random from a seed (inside the object's
reachable region), or the object's named default. Everything that can be wrong with a request
(unknown name, a URDF that does not parse or is not one rigid body, a pose off the table, a
user URDF without a pose) raises before anything in the world changes, so a failed reset
leaves the previous scene as it was.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.sim.config import RegionConfig
from ar601m_grasp.sim.execution import cancel_all
from ar601m_grasp.sim.objects import OBJECT_NAMES, SHIPPED_OBJECT_NAMES, ObjectInfo, object_info
from ar601m_grasp.sim.placement import TablePose, check_on_table, default_pose, random_pose
from ar601m_grasp.sim.world import SimWorld


@dataclass(frozen=True)
class SceneRequest:
    """What to put on the table: ``source`` (name or URDF path) and how to choose its pose.

    pose: an explicit pose (wins); else seed: a random reachable pose; else the default pose.
    """

    source: str
    pose: TablePose | None = None
    seed: int | None = None


@dataclass(frozen=True)
class PlacedObject:
    """The object after a reset: what it is, where it was put, and where it settled (4, 4)."""

    info: ObjectInfo
    pose: TablePose
    T_base_object: np.ndarray
    how: str


def choose_pose(world: SimWorld, request: SceneRequest, *,
                region: RegionConfig | None = None,
                accept: Callable[[TablePose], bool] | None = None
                ) -> tuple[ObjectInfo, TablePose, str]:
    """Validate a request and pick its pose, without touching the world's bodies (``accept``:
    a further test of random poses, see placement.random_pose).

    Raises:
        ObjectUrdfError (SimulationError): unknown name or unusable URDF.
        InvalidInputError: pose off the table, or no pose for a user URDF.
        UnreachableError: a random pose was asked for an object no table cell can be grasped at.
    """
    source = os.fspath(request.source).strip() if request.source is not None else ''
    if not source:
        raise InvalidInputError(f'no object given: name one of {", ".join(OBJECT_NAMES)} or '
                                'give the path of an object URDF')
    info = object_info(source)
    table = world.scene.table
    if request.pose is not None:
        pose, how = request.pose, 'the given pose'
    elif request.seed is not None:
        if request.seed < 0:
            raise InvalidInputError(f'seed must be >= 0, got {request.seed}')
        pose = random_pose(info, np.random.default_rng(request.seed), table=table,
                           region=region, model=world.model, accept=accept)
        how = f'a random reachable pose (seed {request.seed})'
    elif source in SHIPPED_OBJECT_NAMES:
        pose, how = default_pose(source), 'its default pose'
    else:
        raise InvalidInputError(f'{source!r} is not a shipped object, so it has no default '
                                'pose: give a pose (x, y, yaw) or a random seed')
    check_on_table(info, pose, table)
    return info, pose, how


def reset_scene(world: SimWorld, request: SceneRequest, *,
                region: RegionConfig | None = None,
                accept: Callable[[TablePose], bool] | None = None) -> PlacedObject:
    """Validate, then put the robot at home (hand open) and the object at its pose to settle."""
    info, pose, how = choose_pose(world, request, region=region, accept=accept)
    return place(world, request.source.strip(), pose, how=how)


def place(world: SimWorld, source: str, pose: TablePose, *, how: str = '') -> PlacedObject:
    """Robot home, hand open, object ``source`` placed at ``pose`` and settled."""
    cancel_all(world, 'the scene was reset')
    world.reset_robot()
    info = world.place_object(source, pose)
    return PlacedObject(info=info, pose=pose, T_base_object=world.object_pose(), how=how)
