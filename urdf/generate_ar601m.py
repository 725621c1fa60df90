#!/usr/bin/env python3
"""Write urdf/ar601m_right_arm.urdf: the AR-601M right arm and hand, from primitives.

Run `python urdf/generate_ar601m.py` after changing a number here; a test checks that the
committed URDF equals this script's output. Facts come from ../shared/ROBOT.md; every choice
beyond them is commented where it is made and summarised in the README.

Frames (REP-103): base_link is the torso's bottom centre, x forward, y left, z up; the right
arm hangs on the -y side. Zero pose: arm hanging down, palm facing the body's side (+y),
fingers open and pointing down, thumb forward (+x).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

OUTPUT = Path(__file__).with_name('ar601m_right_arm.urdf')

# --- Arm: offsets from ROBOT.md (a public CAD export), metres. ---------------------------
SHOULDER_LATERAL = 0.123      # shoulder from the torso's centre line
SHOULDER_HEIGHT = 0.255       # shoulder above the torso link
SHOULDER_PITCH_TO_ROLL = 0.07  # sideways (-y), the first of the two shoulder offsets
SHOULDER_ROLL_TO_YAW = 0.085   # downwards, the second
UPPER_ARM = 0.15               # upper-arm rotation to elbow
ELBOW_TO_FOREARM = 0.083       # elbow to forearm rotation
FOREARM_TO_WRIST = 0.124       # forearm rotation to wrist

# --- Hand (ROBOT.md, approximate). ---------------------------------------------------------
PALM_LENGTH = 0.12         # wrist to the proximal finger joints
PALM_WIDTH = 0.08          # across the four fingers (our choice)
PALM_THICKNESS = 0.03      # our choice
FINGER_RADIUS = 0.0085     # phalanx cylinders (our choice, an adult finger ~17 mm wide)
THUMB_OFFSET = 0.037       # thumb base off the palm's centre line (ROBOT.md: about 0.04)

# Finger positions across the palm (x in the hand frame; index towards the thumb, +x).
FINGER_X = {'index': 0.03, 'middle': 0.01, 'ring': -0.01, 'pinky': -0.03}
# Phalanx lengths: index from ROBOT.md; the others scaled like a human hand (our choice).
PHALANGES = {
    'index': (0.037, 0.027, 0.025),
    'middle': (0.041, 0.030, 0.026),
    'ring': (0.038, 0.028, 0.025),
    'pinky': (0.040, 0.030),        # proximal + 1 dependent (ROBOT.md)
}
THUMB_PHALANGES = (0.055, 0.050)    # proximal + 1 dependent (ROBOT.md); with the base below,
# the open thumb-index tip distance is 0.118 m (ROBOT.md) and the tips meet when closed.
# Mimic couplings, follower = multiplier * proximal: a tendon-driven finger curls its distal
# joints with the proximal one (human PIP/MCP ~1, DIP/PIP ~2/3); our choice.
MIMIC_MULTIPLIERS = {'thumb': (0.5,), 'index': (1.0, 0.7), 'middle': (1.0, 0.7),
                     'ring': (1.0, 0.7), 'pinky': (1.0,)}
PROXIMAL_CLOSED = 1.5       # rad: ROBOT.md, proximal joints 0 (open) to ~1.5 (closed)
THUMB_BASE = (THUMB_OFFSET, 0.030, -0.070)   # on the palm's side, in front of the palm
THUMB_OPEN_ANGLE = 0.92     # rad from -z towards +y: the opposed thumb, open
TIP_PAD_INSET = 0.004       # fingertip frame: this far back from the tip, on the pad

# --- Masses [kg] (ROBOT.md: upper arm ~2, forearm ~1.2, hand ~0.5, 65 kg humanoid). ---------
MASS = {
    'r_shoulder_pitch_link': 0.45, 'r_shoulder_roll_link': 0.45, 'r_upper_arm_link': 1.1,
    'r_elbow_link': 0.5, 'r_forearm_link': 0.7, 'r_wrist_roll_link': 0.08,
    'r_hand_link': 0.3, 'torso': 18.0, 'head': 2.5,
}
PHALANX_MASS = 0.015        # 13 phalanges + 0.3 palm ~ 0.5 kg hand
FRAME_MASS = 1e-5           # frames (tips, palm, camera): massless in effect
FRAME_INERTIA = 1e-9

# Joint limits: human-like ranges (our choice), never a placeholder +/-1.57 everywhere.
# (name, parent, child, xyz, axis, lower, upper, effort [N m], velocity [rad/s])
ARM_JOINTS = [
    ('r_shoulder_pitch', 'base_link', 'r_shoulder_pitch_link',
     (0.0, -SHOULDER_LATERAL, SHOULDER_HEIGHT), (0, -1, 0), -0.8, 2.8, 40.0, 2.0),
    ('r_shoulder_roll', 'r_shoulder_pitch_link', 'r_shoulder_roll_link',
     (0.0, -SHOULDER_PITCH_TO_ROLL, 0.0), (-1, 0, 0), -0.3, 1.9, 40.0, 2.0),
    ('r_shoulder_yaw', 'r_shoulder_roll_link', 'r_upper_arm_link',
     (0.0, 0.0, -SHOULDER_ROLL_TO_YAW), (0, 0, 1), -1.6, 1.6, 25.0, 2.5),
    ('r_elbow_pitch', 'r_upper_arm_link', 'r_elbow_link',
     (0.0, 0.0, -UPPER_ARM), (0, -1, 0), 0.0, 2.4, 25.0, 2.5),
    ('r_forearm_yaw', 'r_elbow_link', 'r_forearm_link',
     (0.0, 0.0, -ELBOW_TO_FOREARM), (0, 0, 1), -1.7, 1.7, 10.0, 3.0),
    ('r_wrist_roll', 'r_forearm_link', 'r_wrist_roll_link',
     (0.0, 0.0, -FOREARM_TO_WRIST), (1, 0, 0), -1.2, 1.2, 8.0, 3.0),
    ('r_wrist_yaw', 'r_wrist_roll_link', 'r_hand_link',
     (0.0, 0.0, 0.0), (0, 1, 0), -0.8, 0.8, 8.0, 3.0),
]
FINGER_EFFORT = 1.2         # N m at a proximal joint: ~10 N at the fingertip, tendon-like
FINGER_VELOCITY = 2.0       # rad/s
JOINT_DAMPING = 0.05         # arm joints [N m s/rad]
# Finger links weigh grams: PyBullet's explicit joint damping goes unstable once
# damping * dt exceeds the link's inertia, so the fingers get next to none.
FINGER_DAMPING = 1e-5
FINGER_FRICTION = 1.0       # rubber fingertips on plastic/cardboard


@dataclass(frozen=True)
class Box:
    size: tuple[float, float, float]


@dataclass(frozen=True)
class Cylinder:
    radius: float
    length: float


@dataclass(frozen=True)
class Sphere:
    radius: float


def fmt(values) -> str:
    return ' '.join(f'{v:.6g}' if abs(v) > 1e-12 else '0' for v in values)


def geometry_xml(shape) -> str:
    if isinstance(shape, Box):
        return f'<box size="{fmt(shape.size)}"/>'
    if isinstance(shape, Cylinder):
        return f'<cylinder radius="{shape.radius:.6g}" length="{shape.length:.6g}"/>'
    return f'<sphere radius="{shape.radius:.6g}"/>'


def inertia_of(shape, mass: float) -> tuple[float, float, float]:
    """Principal moments [kg m^2] of a solid primitive about its centre (cylinder along z)."""
    if isinstance(shape, Box):
        x, y, z = shape.size
        return (mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12,
                mass * (x * x + y * y) / 12)
    if isinstance(shape, Cylinder):
        r, h = shape.radius, shape.length
        side = mass * (3 * r * r + h * h) / 12
        return side, side, mass * r * r / 2
    moment = 0.4 * mass * shape.radius ** 2
    return moment, moment, moment


class Writer:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def add(self, text: str) -> None:
        self.lines.append(text)

    def link(self, name: str, shape=None, *, xyz=(0, 0, 0), rpy=(0, 0, 0), mass: float = 0.0,
             material: str = 'grey', extra_visuals=(), contact_friction: float | None = None,
             comment: str | None = None) -> None:
        if comment:
            self.add(f'  <!-- {comment} -->')
        self.add(f'  <link name={quoteattr(name)}>')
        if shape is None:
            # A frame. PyBullet gives a link without <inertial> 1 kg; give it next to nothing.
            inertia = f'{FRAME_INERTIA:g}'
            self.add(f'    <inertial><mass value="{FRAME_MASS:g}"/><inertia ixx="{inertia}" '
                     f'ixy="0" ixz="0" iyy="{inertia}" iyz="0" izz="{inertia}"/></inertial>')
        if shape is not None and mass > 0:
            ixx, iyy, izz = inertia_of(shape, mass)
            self.add('    <inertial>')
            self.add(f'      <origin xyz="{fmt(xyz)}" rpy="{fmt(rpy)}"/>')
            self.add(f'      <mass value="{mass:.6g}"/>')
            self.add(f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" '
                     f'iyz="0" izz="{izz:.6g}"/>')
            self.add('    </inertial>')
        if shape is not None:
            for tag in ('visual', 'collision'):
                self.add(f'    <{tag}>')
                self.add(f'      <origin xyz="{fmt(xyz)}" rpy="{fmt(rpy)}"/>')
                self.add(f'      <geometry>{geometry_xml(shape)}</geometry>')
                if tag == 'visual':
                    self.add(f'      <material name="{material}"/>')
                self.add(f'    </{tag}>')
        for v_shape, v_xyz, v_rpy in extra_visuals:
            self.add('    <visual>')
            self.add(f'      <origin xyz="{fmt(v_xyz)}" rpy="{fmt(v_rpy)}"/>')
            self.add(f'      <geometry>{geometry_xml(v_shape)}</geometry>')
            self.add(f'      <material name="{material}"/>')
            self.add('    </visual>')
        if contact_friction is not None:
            self.add(f'    <contact><lateral_friction value="{contact_friction:.6g}"/>'
                     '<rolling_friction value="0.0005"/><spinning_friction value="0.002"/>'
                     '</contact>')
        self.add('  </link>')

    def joint(self, name: str, kind: str, parent: str, child: str, *, xyz=(0, 0, 0),
              rpy=(0, 0, 0), axis=None, limits=None, mimic=None,
              damping: float = JOINT_DAMPING) -> None:
        self.add(f'  <joint name={quoteattr(name)} type="{kind}">')
        self.add(f'    <parent link="{parent}"/>')
        self.add(f'    <child link="{child}"/>')
        self.add(f'    <origin xyz="{fmt(xyz)}" rpy="{fmt(rpy)}"/>')
        if axis is not None:
            self.add(f'    <axis xyz="{fmt(axis)}"/>')
        if limits is not None:
            lower, upper, effort, velocity = limits
            self.add(f'    <limit lower="{lower:.6g}" upper="{upper:.6g}" effort="{effort:.6g}" '
                     f'velocity="{velocity:.6g}"/>')
            self.add(f'    <dynamics damping="{damping:g}" friction="0"/>')
        if mimic is not None:
            master, multiplier, offset = mimic
            self.add(f'    <mimic joint="{master}" multiplier="{multiplier:.6g}" '
                     f'offset="{offset:.6g}"/>')
        self.add('  </joint>')


def write_arm(w: Writer) -> None:
    w.link('base_link', Box((0.18, 0.28, 0.36)), xyz=(0, 0, 0.14), mass=MASS['torso'],
           material='white', comment='Torso; base_link at its bottom centre (fixed in the world).')
    w.joint('head_mount', 'fixed', 'base_link', 'head', xyz=(0.0, 0.0, SHOULDER_HEIGHT + 0.16))
    w.link('head', Sphere(0.09), mass=MASS['head'], material='white')
    # Kinect on the head, looking down at the table on the right arm's side (our choice):
    # yaw -20 deg towards the right arm, pitch 55 deg down, so that the table from 0.2 to
    # 0.6 m ahead lies 0.6-1.0 m away, inside the Kinect's 0.5-4 m range.
    w.joint('camera_mount', 'fixed', 'head', 'camera_link', xyz=(0.06, 0.0, 0.07),
            rpy=(0.0, math.radians(55.0), math.radians(-20.0)))
    w.link('camera_link', Box((0.04, 0.28, 0.04)), mass=0.3, material='black')  # Kinect v1
    # REP-103 optical frame: z forward, x right, y down.
    w.joint('camera_depth_optical_joint', 'fixed', 'camera_link', 'camera_depth_optical_frame',
            rpy=(-math.pi / 2, 0.0, -math.pi / 2))
    w.link('camera_depth_optical_frame')

    shapes = {
        'r_shoulder_pitch_link': (Cylinder(0.045, SHOULDER_PITCH_TO_ROLL),
                                  (0, -SHOULDER_PITCH_TO_ROLL / 2, 0), (math.pi / 2, 0, 0)),
        'r_shoulder_roll_link': (Cylinder(0.042, SHOULDER_ROLL_TO_YAW),
                                 (0, 0, -SHOULDER_ROLL_TO_YAW / 2), (0, 0, 0)),
        'r_upper_arm_link': (Cylinder(0.04, UPPER_ARM), (0, 0, -UPPER_ARM / 2), (0, 0, 0)),
        'r_elbow_link': (Cylinder(0.036, ELBOW_TO_FOREARM), (0, 0, -ELBOW_TO_FOREARM / 2),
                         (0, 0, 0)),
        'r_forearm_link': (Cylinder(0.033, FOREARM_TO_WRIST - 0.03),
                           (0, 0, -(FOREARM_TO_WRIST - 0.03) / 2), (0, 0, 0)),
        'r_wrist_roll_link': (Sphere(0.03), (0, 0, 0), (0, 0, 0)),
    }
    for name, parent, child, xyz, axis, lower, upper, effort, velocity in ARM_JOINTS:
        w.joint(name, 'revolute', parent, child, xyz=xyz, axis=axis,
                limits=(lower, upper, effort, velocity))
        if child in shapes:
            shape, s_xyz, s_rpy = shapes[child]
            w.link(child, shape, xyz=s_xyz, rpy=s_rpy, mass=MASS[child], material='grey')
    palm_centre = (0.0, 0.0, -PALM_LENGTH / 2)
    w.link('r_hand_link', Box((PALM_WIDTH, PALM_THICKNESS, PALM_LENGTH - 0.02)),
           xyz=(0.0, 0.0, -PALM_LENGTH / 2 - 0.01), mass=MASS['r_hand_link'], material='skin',
           contact_friction=FINGER_FRICTION, comment='The palm.')
    # r_palm: the palm's centre on its inner surface; z = palm normal (out of the palm),
    # x = finger direction, y = z cross x (towards the pinky). A grasp puts the handle's
    # axis along y and approaches along -z.
    w.joint('r_palm_joint', 'fixed', 'r_hand_link', 'r_palm',
            xyz=(palm_centre[0], PALM_THICKNESS / 2, palm_centre[2]),
            rpy=(-math.pi / 2, math.pi / 2, 0.0))
    w.link('r_palm')


def write_finger(w: Writer, finger: str, base_xyz, base_rpy, lengths, closing_axis) -> None:
    """A serial finger: proximal joint at base, dependent joints mimic it."""
    multipliers = (1.0, *MIMIC_MULTIPLIERS[finger])
    names = ['proximal', 'middle', 'distal'] if len(lengths) == 3 else ['proximal', 'distal']
    parent = 'r_hand_link'
    master = f'r_{finger}_proximal'
    for index, (phalanx, length, multiplier) in enumerate(zip(names, lengths, multipliers)):
        joint = f'r_{finger}_{phalanx}'
        link = f'{joint}_link'
        xyz = base_xyz if index == 0 else (0.0, 0.0, -lengths[index - 1])
        rpy = base_rpy if index == 0 else (0.0, 0.0, 0.0)
        upper = PROXIMAL_CLOSED * multiplier
        w.joint(joint, 'revolute', parent, link, xyz=xyz, rpy=rpy, axis=closing_axis,
                limits=(0.0, upper, FINGER_EFFORT, FINGER_VELOCITY * multiplier),
                mimic=None if index == 0 else (master, multiplier, 0.0),
                damping=FINGER_DAMPING)
        w.link(link, Cylinder(FINGER_RADIUS, length), xyz=(0, 0, -length / 2),
               mass=PHALANX_MASS, material='skin', contact_friction=FINGER_FRICTION)
        parent = link
    tip = f'r_{finger}_tip'
    w.joint(f'{tip}_joint', 'fixed', parent, tip,
            xyz=(0.0, FINGER_RADIUS * closing_axis[0], -lengths[-1] + TIP_PAD_INSET))
    w.link(tip)


def generate() -> str:
    w = Writer()
    w.add('<?xml version="1.0"?>')
    w.add('<!-- Generated by urdf/generate_ar601m.py: edit that script, not this file. -->')
    w.add('<!-- AR-601M right arm (7 DOF) and five-fingered hand (5 active + 8 mimic joints),')
    w.add('     modelled from primitives after ../shared/ROBOT.md. -->')
    w.add('<robot name="ar601m_right_arm">')
    for name, rgba in (('white', '0.9 0.9 0.9 1'), ('grey', '0.55 0.57 0.6 1'),
                       ('black', '0.1 0.1 0.1 1'), ('skin', '0.85 0.7 0.55 1')):
        w.add(f'  <material name="{name}"><color rgba="{rgba}"/></material>')
    write_arm(w)
    for finger, x in FINGER_X.items():
        # Fingers flex about +x, curling towards the palm normal (+y).
        write_finger(w, finger, (x, 0.0, -PALM_LENGTH), (0.0, 0.0, 0.0), PHALANGES[finger],
                     (1, 0, 0))
    # The thumb opposes the fingers: its base in front of the palm near the wrist, pointing
    # down and out when open; it flexes about -x, sweeping towards the curling index.
    write_finger(w, 'thumb', THUMB_BASE, (THUMB_OPEN_ANGLE, 0.0, 0.0), THUMB_PHALANGES,
                 (-1, 0, 0))
    w.add('</robot>')
    return '\n'.join(w.lines) + '\n'


def main() -> int:
    text = generate()
    if '--check' in sys.argv:
        return 0 if OUTPUT.read_text() == text else 1
    OUTPUT.write_text(text)
    print(f'wrote {OUTPUT}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
