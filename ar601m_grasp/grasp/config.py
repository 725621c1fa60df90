"""Parameters of the grasp synthesis: the hand target, the finger solver, the robot they use.

Each field carries its description and valid range (see ar601m_grasp.ros.parameter_schema);
the nodes declare them as ROS parameters, config/hand_target.yaml and
config/finger_solver.yaml hold the defaults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ar601m_grasp.errors import InvalidInputError
from ar601m_grasp.grasp.force_closure import DEFAULT_MU, DEFAULT_NUM_EDGES
from ar601m_grasp.robot.ik import IkConfig
from ar601m_grasp.robot.model import AR601M_PALM_FRAME, AR601M_TIP_FRAMES
from ar601m_grasp.scene import TABLE_TOP_Z_M

_IK = IkConfig()  # the IK module's defaults

TABLE_HEIGHT_BASE = TABLE_TOP_Z_M
"""Table top in base_link [m] (ar601m_grasp.scene: where the robot stands)."""


@dataclass(frozen=True)
class RobotConfig:
    """Which robot description the grasp nodes load, and the frame handles must come in."""

    urdf_path: str = field(default='', metadata={
        'description': 'URDF of the arm and hand; empty: the shipped AR-601M right arm',
        'read_only': True})
    palm_frame: str = field(default=AR601M_PALM_FRAME, metadata={
        'description': 'frame the hand target poses (the palm)', 'read_only': True})
    tip_frames: tuple[str, ...] = field(default=AR601M_TIP_FRAMES, metadata={
        'description': 'fingertip frames, thumb first and index second', 'read_only': True})
    base_frame: str = field(default='base_link', metadata={
        'description': "the URDF's root frame; handles must be expressed in it",
        'read_only': True})


@dataclass(frozen=True)
class FingerSolverConfig:
    """Thumb-index distance matching, closing of the other fingers, force closure."""

    friction: float = field(default=DEFAULT_MU, metadata={
        'description': 'Coulomb friction coefficient at the contacts [-]',
        'range': (0.0, 5.0)})
    num_edges: int = field(default=DEFAULT_NUM_EDGES, metadata={
        'description': 'edges of the linearised friction cones', 'range': (3, 64)})
    max_distance_error: float = field(default=0.002, metadata={
        'description': 'largest accepted |S - d| of the thumb-index pinch; beyond it the '
                       'diameter is too large or too small for the hand [m]',
        'range': (1e-6, 0.05)})
    squeeze_margin: float = field(default=0.002, metadata={
        'description': 'how far each finger is commanded past touching, into the surface, '
                       'so that it presses [m]', 'range': (0.0, 0.02)})
    contact_tolerance: float = field(default=0.005, metadata={
        'description': 'a thumb/index tip this close to the surface is a contact; a pinch '
                       'link deeper inside is reported [m]', 'range': (1e-4, 0.05)})
    scan_steps: int = field(default=24, metadata={
        'description': 'grid of a finger flexion scan before root refinement',
        'range': (4, 2000)})
    segment_samples: int = field(default=7, metadata={
        'description': 'points per phalanx segment for distances to the surface',
        'range': (2, 200)})
    angle_tolerance: float = field(default=4e-3, metadata={
        'description': 'bracket of a refined finger angle before the final linear '
                       'interpolation, whose error is far smaller [rad]',
        'range': (1e-9, 0.05)})
    taper_threshold: float = field(default=0.003, metadata={
        'description': "a handle whose shells' radius changes more than this over its extent "
                       'is treated as a cone [m]', 'range': (0.0, 1.0)})
    close_untouched: bool = field(default=True, metadata={
        'description': 'fingers that never touch the handle close fully (else stay open)'})


@dataclass(frozen=True)
class HandTargetConfig:
    """Candidate palm orientations, pre-grasp, and their ranking."""

    approach_step: float = field(default=math.radians(30.0), metadata={
        'description': 'spacing of the approach directions sampled around the handle axis '
                       '[rad]', 'range': (math.radians(1.0), math.pi)})
    tilt_fractions: tuple[float, ...] = field(default=(1.0, 0.5, 0.0), metadata={
        'description': "where the handle axis may lie in the palm frame: 0 = along the "
                       "fingers' flexion axis, 1 = perpendicular to the thumb-index line at "
                       'S = d, between = that fraction of the angle between them [-]',
        'range': (0.0, 1.0)})
    lying_tilt_fractions: tuple[float, ...] = field(default=(1.0, 0.75, 0.5), metadata={
        'description': 'tilt_fractions for a lying round handle. Measured (ladle, trial seeds '
                       '20-39): the 5 grasps at tilt 0 all let it pivot in the hand; without '
                       'tilt 0 it held in 17 of 20 (12 with), with (1, 0.75, 0.5) in 18; '
                       'seeds 0-19: 18 of 20 (19 with tilt 0) [-]',
        'range': (0.0, 1.0)})
    weight_untilted: float = field(default=0.05, metadata={
        'description': 'prior penalty of tilt 0 against tilt 1 (linear between) [-]',
        'range': (0.0, 100.0)})
    hand_centre: str = field(default='open_tips', metadata={
        'description': "the hand point put on the handle centre: 'open_tips' = the paper's B, "
                       "midpoint of the open thumb and index tips; 'pinch_tips' = their "
                       'midpoint at S = d (the tips then land on the surface)',
        'choices': ('open_tips', 'pinch_tips')})
    preshape_clearance: float = field(default=0.03, metadata={
        'description': 'the hand approaches with the thumb and index pre-closed to S = d + '
                       'this (open if wider); the table check uses that shape [m]',
        'range': (0.0, 1.0)})
    axial_step: float = field(default=0.02, metadata={
        'description': 'spacing of the alternative grasp points along the handle axis, B at '
                       "A + s axis (a low handle centre can be out of the wrist's reach) [m]",
        'range': (0.001, 1.0)})
    axial_margin: float = field(default=0.015, metadata={
        'description': "the grasp point stays this far inside the handle's ends (set it to "
                       'half the extent or more to grasp at the centre only) [m]',
        'range': (0.0, 1.0)})
    weight_axial: float = field(default=0.3, metadata={
        'description': 'score penalty of moving the grasp point from the centre to an end [-]',
        'range': (0.0, 100.0)})
    pregrasp_distance: float = field(default=0.08, metadata={
        'description': 'back-off of the pre-grasp pose along the approach [m]',
        'range': (0.0, 0.5)})
    max_approach_up: float = field(default=0.2, metadata={
        'description': 'largest upward component of the approach direction (approaches from '
                       'below the handle are dropped) [-]', 'range': (-1.0, 1.0)})
    min_approach_outward: float = field(default=-0.75, metadata={
        'description': 'smallest component of the approach along the horizontal shoulder-to-'
                       'handle direction (approaches from beyond the object, towards the torso,'
                       ' are dropped) [-]', 'range': (-1.0, 1.0)})
    weight_above: float = field(default=1.0, metadata={
        'description': 'score weight of approaching downwards, from above [-]',
        'range': (0.0, 100.0)})
    weight_outward: float = field(default=0.5, metadata={
        'description': 'score weight of approaching away from the shoulder [-]',
        'range': (0.0, 100.0)})
    weight_margin: float = field(default=0.5, metadata={
        'description': "score weight of the IK solutions' joint-limit margin [-]",
        'range': (0.0, 100.0)})
    table_height: float = field(default=TABLE_HEIGHT_BASE, metadata={
        'description': 'table top height in the base frame; the approaching (pre-shaped) hand '
                       'must stay above it (-10 disables) [m]', 'range': (-10.0, 10.0)})
    table_clearance: float = field(default=0.005, metadata={
        'description': 'margin of the approaching hand above the table [m]',
        'range': (0.0, 0.5)})
    max_reachable: int = field(default=3, metadata={
        'description': 'stop the IK checks after this many reachable candidates (0: no '
                       'limit)', 'range': (0, 1000)})
    max_ik_checks: int = field(default=8, metadata={
        'description': 'IK-check at most this many candidates (0: no limit)',
        'range': (0, 1000)})
    check_fingers: bool = field(default=True, metadata={
        'description': 'close the fingers at the reachable candidates, best first, until one '
                       'is force closure, and put that one first'})
    seed_samples: int = field(default=50_000, metadata={
        'description': 'sampled arm configurations in the IK seed table (built once, ~0.1 s '
                       'per 50k)', 'range': (100, 5_000_000)})
    seed_rotation_scale: float = field(default=0.1, metadata={
        'description': 'weight of orientation against position in the seed table: metres '
                       'per unit of rotation-matrix difference [m]', 'range': (0.0, 10.0)})
    seed_prior_weight: float = field(default=0.02, metadata={
        'description': 'IK checks go in the order of (distance to the nearest sampled arm '
                       'pose - this x prior): how much prior buys of distance [m]',
        'range': (0.0, 10.0)})
    seed_neighbours: int = field(default=1, metadata={
        'description': 'IK descents from this many nearest samples of the seed table (then '
                       'one from the current configuration) before a candidate counts as '
                       'unreachable; more find a collision-free solution more often',
        'range': (1, 64)})
    retry_seed_neighbours: int = field(default=0, metadata={
        'description': 'when no candidate is reachable from seed_neighbours samples, check '
                       'them again from this many nearest samples, those tried skipped (0: no '
                       'second pass); near the body most nearby samples lead the elbow into '
                       'the torso', 'range': (0, 256)})
    seed_gate: float = field(default=0.15, metadata={
        'description': 'candidates whose nearest sampled pose is farther than this are '
                       'taken as unreachable without IK [m]', 'range': (0.0, 10.0)})
    seed_rng: int = field(default=0, metadata={
        'description': 'seed of the seed table sampling', 'range': (0, 2**31 - 1)})
    workspace_margin: float = field(default=0.02, metadata={
        'description': 'handles farther than the arm reach plus this from the shoulder are '
                       'rejected without IK [m]', 'range': (0.0, 1.0)})
    ik_position_tolerance: float = field(default=_IK.position_tolerance, metadata={
        'description': 'accepted position error of the palm at the target and the pre-grasp '
                       '[m]', 'range': (1e-9, 0.05)})
    ik_orientation_tolerance: float = field(default=_IK.orientation_tolerance, metadata={
        'description': 'accepted orientation error of the palm [rad]', 'range': (1e-9, 0.5)})
    ik_max_iterations: int = field(default=_IK.max_iterations, metadata={
        'description': 'iterations of one IK descent from a seed (one from the seed table, '
                       'one from the current configuration)', 'range': (1, 1000)})

    def ik_config(self) -> IkConfig:
        """The IK solver's settings: these tolerances and iterations, its own defaults else."""
        return IkConfig(position_tolerance=self.ik_position_tolerance,
                        orientation_tolerance=self.ik_orientation_tolerance,
                        max_iterations=self.ik_max_iterations)

    def __post_init__(self) -> None:
        for name in ('tilt_fractions', 'lying_tilt_fractions'):
            if not getattr(self, name):
                raise InvalidInputError(f'{name} must name at least one tilt in [0, 1]')
        if self.weight_above + self.weight_outward <= 0.0:
            raise InvalidInputError('weight_above + weight_outward must be > 0 to rank the '
                                    'approach directions')


@dataclass(frozen=True)
class FingerSolverNodeConfig:
    """All parameters of the finger_solver node: robot.*, fingers.*, target.* (the palm
    orientation rule, without IK)."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    fingers: FingerSolverConfig = field(default_factory=FingerSolverConfig)
    target: HandTargetConfig = field(default_factory=HandTargetConfig)
