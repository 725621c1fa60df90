"""The pipeline's own parameters, and the settings it gives the hand target."""

from __future__ import annotations

from dataclasses import dataclass, field

from ar601m_grasp.grasp.config import HandTargetConfig

# The pre-grasp back-off the pipeline uses (HandTargetConfig's default is 0.08 m): the planner
# checks the pre-grasp with the hand open, and at 0.08 m the open thumb's hull touched the
# bottle's padding at every IK solution (measured: 'pre-grasp in collision of
# thumb_hull-object'); at 0.12 m the bottle plans and lifts.
PREGRASP_DISTANCE_M = 0.12
# Where no preshape finds a pose with that pre-grasp, each is tried again with the pre-grasp
# this far back: at the short cans and tins (115-118 mm) IK reached the palm targets but no
# pre-grasp 0.12 m back (the wrist's yaw and the forearm's roll at their limits, ~45 mm short);
# tuning raw draws 200-209 of the soda can, food tin and wire-handle tin: 2 of 30 lifted,
# 10 of 30 with 0.05 m.
FALLBACK_PREGRASP_DISTANCE_M = 0.05
# The pipeline checks the hand target's IK solutions for collisions in the planner's scene
# (an IK solution through the torso is no grasp: measured on the boxes and the cup), so the
# first few reachable candidates are worth planning; the IK descends from several seed-table
# samples, since the nearest one's solution may be the colliding one.
TARGET_MAX_REACHABLE = 4
TARGET_MAX_IK_CHECKS = 0  # no limit
TARGET_SEED_NEIGHBOURS = 4
# When no candidate is reachable from 4 samples, a second pass from the next 28: near the
# body's midline the nearest samples' descents end with the elbow in the torso (measured on
# the 19 'target' failures of `bench --trials 20`: 4 samples planned 3, 32 planned 8, 64 12).
TARGET_RETRY_SEED_NEIGHBOURS = 32
# The target's table check uses the planner's table padding (planning SceneConfig.padding,
# 0.01 m) plus 5 mm, so that it drops the palm poses the planner would reject; the grasp
# point may come closer to the handle's ends (the cup's handle is 46 mm long: at the default
# 15 mm margin its grasp point could move only 8 mm up, and every pose stayed in the table's
# padding). Measured at the default poses: cup and ladle fail with HandTargetConfig's values
# (plan: palm_hull-table; lift: the ladle turned in the pinch), succeed with these.
TARGET_TABLE_CLEARANCE_M = 0.015
TARGET_AXIAL_MARGIN_M = 0.005


# The thumb and index approach pre-closed to S = d + clearance. At HandTargetConfig's 0.03 m
# the thumb's tip touched the bottle on the approach and pushed it 20-28 mm at two of six
# seeded poses (seeds 1 and 4); at 0.06 m seed 1 and the cup held, but the wider hand found no
# pose above the table for the ladle's low handle. So 0.06 m first, 0.03 m when the hand
# target finds nothing with it.
PRESHAPE_CLEARANCES_M = (0.06, 0.03)


def pipeline_target_config(preshape_clearance: float = PRESHAPE_CLEARANCES_M[0]
                           ) -> HandTargetConfig:
    """HandTargetConfig with the pipeline's choices (the module constants above)."""
    return HandTargetConfig(pregrasp_distance=PREGRASP_DISTANCE_M,
                            max_reachable=TARGET_MAX_REACHABLE,
                            max_ik_checks=TARGET_MAX_IK_CHECKS,
                            seed_neighbours=TARGET_SEED_NEIGHBOURS,
                            retry_seed_neighbours=TARGET_RETRY_SEED_NEIGHBOURS,
                            table_clearance=TARGET_TABLE_CLEARANCE_M,
                            axial_margin=TARGET_AXIAL_MARGIN_M,
                            preshape_clearance=preshape_clearance)


def pipeline_target_configs() -> tuple[HandTargetConfig, ...]:
    """The hand target's configs in the order the pipeline tries them until one finds a pose:
    one per PRESHAPE_CLEARANCES_M (the hand_target node tries the same)."""
    return tuple(pipeline_target_config(c) for c in PRESHAPE_CLEARANCES_M)


@dataclass(frozen=True)
class PipelineConfig:
    """What the composition itself decides (the stages' own parameters are theirs)."""

    lift_height: float = field(default=0.13, metadata={
        'description': "how far the palm rises after the grasp; above OBJECTS.md's 0.10 m so "
                       'that a little sag in the hand still passes [m]', 'range': (0.0, 0.5)})
    plan_timeout: float = field(default=2.0, metadata={
        'description': 'planning budget per palm candidate [s]', 'range': (0.01, 60.0)})
    max_plan_candidates: int = field(default=16, metadata={
        'description': 'reachable palm candidates tried, best first, until one plans',
        'range': (1, 100)})
    squeeze: float = field(default=0.3, metadata={
        'description': "added to the thumb's and index's commanded angles beyond the finger "
                       "solver's: a position servo presses only as hard as its target lies "
                       'past the contact. Measured (default poses, bottle seeds 1-6): 0.2 and '
                       '0.25 let the ladle slip, 0.35 let the cup and two bottles slip, 0.3 '
                       'held all of them [rad]', 'range': (0.0, 1.5)})
    wrap_squeeze: float = field(default=0.15, metadata={
        'description': "added to the middle, ring and little fingers' commanded angles on an "
                       'upright round handle (none on a box or a lying handle). Measured '
                       '(trial seeds 0-19): the cup, pinched at its rim, turned about the '
                       'pinch in 6 of 20 without it and in 0 of 20 with 0.15 (seeds 0-9: 2 of '
                       '10 with 0.08), the bottle slipped in 2 and 1; on the vitamin box 0.15 '
                       'let 2 of 10 slip, on the lying ladle 1 of 10, against none without '
                       '[rad]', 'range': (0.0, 1.5)})
    preshape_time: float = field(default=0.5, metadata={
        'description': 'time to move the fingers to their preshape [s]', 'range': (0.01, 10.0)})
    close_time: float = field(default=1.0, metadata={
        'description': 'time to close the fingers on the handle [s]', 'range': (0.01, 10.0)})
    settle_time: float = field(default=0.5, metadata={
        'description': "after the close, the fingers keep squeezing at their command this "
                       "long before the lift (the hand trajectory's last point is held): a "
                       'close that ends once the fingers have stopped leaves the object '
                       'settling in the grasp [s]', 'range': (0.0, 5.0)})
    max_trajectory_duration: float = field(default=20.0, metadata={
        'description': 'an arm plan that lasts longer is rejected and the next candidate '
                       'planned (measured: TOPP-RA timed one bottle plan at 149 s, the usual '
                       'being 3-6 s) [s]', 'range': (0.1, 3600.0)})
    hold_time: float = field(default=2.0, metadata={
        'description': "time the arm holds the lifted object still before the verdict "
                       "(OBJECTS.md), in the robot's time [s]", 'range': (0.0, 60.0)})
    check_contact: bool = field(default=True, metadata={
        'description': 'fail at close when the pinch fingers did not stop on something'})
    contact_margin: float = field(default=0.02, metadata={
        'description': "a finger that stopped at least this short of its command is held by "
                       "the object (the robot's own contact and hold sense) [rad]",
        'range': (0.0, 1.5)})
    slip_fraction: float = field(default=0.8, metadata={
        'description': "a finger the object held after the close that loses more than this "
                       "fraction of its shortfall during the hold says the object moved in the "
                       "hand (the robot's own slip sense) [-]", 'range': (0.0, 1.0)})
    slip_min_shortfall: float = field(default=0.1, metadata={
        'description': 'only fingers that stopped at least this short of their command after '
                       'the close count for the slip sense (held firmly, not grazing) [rad]',
        'range': (0.0, 1.5)})
    # Between what held and what slipped on the tuned bench: tips of holds that held moved
    # 1.6 mm at the median and 9.9 mm at most; clear slips 19-27 mm. At 10 mm three holds
    # were regrasped at 10.6-15.7 mm and each next attempt held (false alarms, most likely).
    slip_tip_travel: float = field(default=0.015, metadata={
        'description': 'a finger held firmly after the close (slip_min_shortfall) whose tip '
                       'then moved more than this in the palm frame by the end of the hold says '
                       "the object moved in the hand (the robot's own slip sense, from the "
                       'measured finger angles) [m]', 'range': (0.0, 0.2)})
    # Off by default: on the tuning seeds (large carton 200-209) it took two holds that held
    # for slips and their regrasps failed (2 of 10 successes to 0), and it changed no other
    # box trial; the in-process sequence only (the ROS graph's robot has no camera frames).
    slip_view: bool = field(default=False, metadata={
        'description': "the camera's slip sense: a depth frame after the close and one after "
                       'the hold, the object in each put into the palm frame, aligned (ICP): '
                       'how far it moved in the hand (pipeline.slip_view). A box turning in the '
                       "pinch leaves the fingers still; the camera sees it"})
    # Between what held and what slipped, estimated on the simulator's cartons, bottles and
    # boxes (pipeline.slip_view): holds that held 2.7-4.2 mm (true 0.7-6.2 mm); slips of 21-36
    # mm estimated at 16.1-32.5 mm (nearest points underestimate). At 12 mm a large carton's
    # second attempt that held (true 17.9 mm) was taken for a slip.
    slip_view_distance: float = field(default=0.015, metadata={
        'description': "the handle's centre moved more than this in the palm frame between "
                       "the camera's two frames: the object moved in the hand [m]",
        'range': (0.0, 0.2)})
    max_attempts: int = field(default=3, metadata={
        'description': "grasps tried in motion: when the robot's own senses say the hand closed "
                       'on nothing or lost the object, it backs out, perceives again and tries '
                       'another palm pose, up to this many in all', 'range': (1, 10)})
    try_other_handles: bool = field(default=True, metadata={
        'description': 'when no palm pose of a handle is reachable or plans, try the next '
                       'handle (best first), then each box across its other side'})
    fallback_budget: float = field(default=60.0, metadata={
        'description': 'wall time after which no further handle is tried before motion (the '
                       'target of a handle with no reachable palm pose took 4 s of CPU, 22 s '
                       'of wall time on a loaded machine) [s]', 'range': (0.0, 600.0)})
    require_force_closure: bool = field(default=False, metadata={
        'description': 'fail at the fingers stage unless the solver predicts force closure'})
