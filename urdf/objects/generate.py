"""Write the URDFs of the five household test objects (shared OBJECTS.md) from primitives.

Run from anywhere: ``python urdf/objects/generate.py`` rewrites the five files next to this
script; ``--check`` only compares and exits 1 if a committed file differs from what this
script would write (the test suite runs the same comparison).

Every object is one link named after the object, with its origin at the bottom centre of its
resting footprint (z up), so that a pose (x, y, yaw) on a table top at height h places it with
z = h. Geometry is boxes, cylinders and spheres only. The inertial block is computed here for
the compound of solid primitives (mass, centre of mass, full inertia tensor about the centre
of mass in link axes): parallel-axis theorem plus rotation of each primitive's own tensor.

Friction is written as ``<contact>`` tags (pybullet reads lateral, rolling and spinning
friction from them). Bullet multiplies the two bodies' lateral coefficients, so the values
here are the object-on-rubber coefficients for a fingertip whose own lateral friction is 1.0.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
GENERATOR = 'urdf/objects/generate.py'

# Friction (dimensionless lateral; rolling and spinning in Bullet's units [m], the lever arm
# that turns a normal force into a resisting torque). Lateral: plastic and cardboard on rubber
# lie around 0.6-0.8 (engineering tables for dry contact). Spinning: a soft fingertip patch of
# a few millimetres times the lateral coefficient. Rolling: hard plastic on a hard top.
FRICTION_PLASTIC = 0.6
FRICTION_PET = 0.65
FRICTION_CARDBOARD = 0.75
ROLLING_FRICTION = 0.0002
SPINNING_FRICTION = 0.002

WATER_DENSITY = 1000.0  # [kg/m^3]
# Thin walls start this far above the bottom face so that only the bottom disc touches the
# table: with every wall segment's edge on it too, Bullet keeps one contact manifold per
# segment and a step of the cup or the ladle costs about ten times as much (measured).
WALL_LIFT = 0.001
# Below this a written number is floating-point round-off (sizes are >= 1e-3 m, inertias
# >= 1e-6 kg m^2), printed as 0 so that the files stay stable across platforms.
ROUND_OFF = 1e-12

# Bottle: a 0.5 l PET bottle (OBJECTS.md: body d 0.065, height 0.205, neck d 0.028, 0.30 kg).
BOTTLE_BODY_RADIUS = 0.065 / 2
BOTTLE_HEIGHT = 0.205
BOTTLE_BODY_TOP = 0.150  # where the shoulder begins [m]
BOTTLE_SHOULDER_TOP = 0.178
BOTTLE_SHOULDER_STEPS = 4
BOTTLE_NECK_RADIUS = 0.028 / 2
BOTTLE_CAP_RADIUS = 0.030 / 2  # a standard 28 mm PCO cap is about 30 mm across
BOTTLE_CAP_HEIGHT = 0.013
BOTTLE_MASS = 0.30
BOTTLE_SHELL_MASS = 0.022  # PET bottle with cap, typical for 0.5 l; the rest is water

# Boxes (OBJECTS.md), x by y by z with z up.
VITAMIN_BOX_SIZE = (0.060, 0.035, 0.110)
VITAMIN_BOX_MASS = 0.10
JUICE_BOX_SIZE = (0.063, 0.040, 0.105)
JUICE_BOX_MASS = 0.22

# Ladle (OBJECTS.md: handle d 0.018, length 0.26; bowl d 0.085, depth 0.04; 0.15 kg).
LADLE_HANDLE_RADIUS = 0.018 / 2
LADLE_HANDLE_LENGTH = 0.26
LADLE_BOWL_RADIUS = 0.085 / 2
LADLE_BOWL_DEPTH = 0.04
LADLE_BOWL_BOTTOM_RADIUS = 0.022  # the flat the bowl stands on
LADLE_BOWL_KNEE = (0.036, 0.016)  # (radius, height) where the bowl's two wall rings meet
LADLE_WALL = 0.003
LADLE_WALL_SEGMENTS = 16
LADLE_HANDLE_START = (0.034, 0.046)  # (x, z) of the handle's axis where it leaves the rim
LADLE_HANDLE_END_HEIGHT = 0.034  # z of the handle's axis at its far end, above the hook
LADLE_HOOK_RADIUS = 0.007  # the downturned hook at the handle's end that it rests on
LADLE_MASS = 0.15

# Cup (OBJECTS.md: top d 0.075, bottom d 0.050, height 0.095, wall 0.001, 0.012 kg).
CUP_TOP_RADIUS = 0.075 / 2
CUP_BOTTOM_RADIUS = 0.050 / 2
CUP_HEIGHT = 0.095
CUP_WALL = 0.001
# Bullet handles a 1 mm wall poorly (tunnelling, jitter): the collision wall is 3 mm thick,
# grown inwards so that the outer surface keeps the true size. Visuals keep 1 mm.
CUP_COLLISION_WALL = 0.003
CUP_WALL_SEGMENTS = 24
CUP_MASS = 0.012


@dataclass(frozen=True)
class Primitive:
    """A box, cylinder (axis = local z) or sphere placed in the link frame.

    size: box (x, y, z) [m]; cylinder (radius, length) [m]; sphere (radius,) [m].
    xyz [m] and rpy [rad] (URDF fixed-axis roll, pitch, yaw) place its centre.
    """

    kind: str
    size: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name: str = ''


@dataclass(frozen=True)
class MassElement:
    """A solid primitive of uniform density carrying ``mass`` [kg]."""

    primitive: Primitive
    mass: float


@dataclass(frozen=True)
class Friction:
    lateral: float
    rolling: float = ROLLING_FRICTION
    spinning: float = SPINNING_FRICTION


@dataclass(frozen=True)
class ObjectModel:
    """Everything one object's URDF says."""

    name: str
    notes: str
    visuals: tuple[Primitive, ...]
    collisions: tuple[Primitive, ...]
    masses: tuple[MassElement, ...]
    friction: Friction
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class Inertia:
    mass: float  # [kg]
    com: np.ndarray  # (3,) centre of mass in the link frame [m]
    tensor: np.ndarray  # (3, 3) about the centre of mass, link axes [kg m^2]


def rotation_from_rpy(rpy: Sequence[float]) -> np.ndarray:
    """URDF rpy [rad] -> rotation matrix (3, 3): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    roll, pitch, yaw = rpy
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    r_x = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    r_y = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    r_z = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return r_z @ r_y @ r_x


def volume(primitive: Primitive) -> float:
    """Volume of a primitive [m^3]."""
    if primitive.kind == 'box':
        return float(np.prod(primitive.size))
    if primitive.kind == 'cylinder':
        radius, length = primitive.size
        return math.pi * radius**2 * length
    if primitive.kind == 'sphere':
        return 4.0 / 3.0 * math.pi * primitive.size[0] ** 3
    raise ValueError(f'unknown primitive kind {primitive.kind!r}; valid: box, cylinder, sphere')


def local_inertia(primitive: Primitive, mass: float) -> np.ndarray:
    """Inertia tensor (3, 3) [kg m^2] of a solid primitive about its centre, in its own axes."""
    if primitive.kind == 'box':
        x, y, z = primitive.size
        return mass / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])
    if primitive.kind == 'cylinder':
        radius, length = primitive.size
        across = mass * (3.0 * radius**2 + length**2) / 12.0
        return np.diag([across, across, mass * radius**2 / 2.0])
    if primitive.kind == 'sphere':
        return np.eye(3) * 0.4 * mass * primitive.size[0] ** 2
    raise ValueError(f'unknown primitive kind {primitive.kind!r}; valid: box, cylinder, sphere')


def compound_inertia(elements: Sequence[MassElement]) -> Inertia:
    """Mass, centre of mass and inertia about it of a compound of solid primitives."""
    masses = np.array([element.mass for element in elements])
    centres = np.array([element.primitive.xyz for element in elements], dtype=float)
    total = float(masses.sum())
    com = masses @ centres / total
    tensor = np.zeros((3, 3))
    for element, centre in zip(elements, centres, strict=True):
        rotation = rotation_from_rpy(element.primitive.rpy)
        offset = centre - com
        tensor += rotation @ local_inertia(element.primitive, element.mass) @ rotation.T
        tensor += element.mass * (offset @ offset * np.eye(3) - np.outer(offset, offset))
    return Inertia(mass=total, com=com, tensor=tensor)


def uniform(primitives: Sequence[Primitive], mass: float) -> tuple[MassElement, ...]:
    """Spread ``mass`` [kg] over the primitives in proportion to their volumes."""
    volumes = np.array([volume(primitive) for primitive in primitives])
    shares = volumes / volumes.sum()
    return tuple(
        MassElement(primitive, float(mass * share))
        for primitive, share in zip(primitives, shares, strict=True))


def frustum_ring(
    *, radius_bottom: float, z_bottom: float, radius_top: float, z_top: float,
    thickness: float, segments: int, name: str,
) -> tuple[Primitive, ...]:
    """Thin boxes approximating a conical wall whose OUTER surface runs between two circles.

    The outer face of each box is tangent to the cone along its centre line, so the polygon
    circumscribes the true surface; each box is as wide as the polygon's side at the larger
    radius, so neighbours overlap (no slits) where the cone is narrower.
    """
    rise = z_top - z_bottom
    spread = radius_top - radius_bottom
    slant = math.hypot(rise, spread)
    tilt = math.atan2(spread, rise)  # top leaning outwards is positive
    width = 2.0 * max(radius_top, radius_bottom) * math.tan(math.pi / segments)
    # A wall leaning outwards pokes its inner top edge above z_top by thickness * sin(tilt):
    # trim that much off the top so the object's height stays the true one.
    trim = thickness * math.tan(max(tilt, 0.0))
    length = slant - trim
    # Outer face centre, then half a wall inwards along the face's normal.
    face_r = (radius_bottom + radius_top - trim * math.sin(tilt)) / 2.0
    face_z = (z_bottom + z_top - trim * math.cos(tilt)) / 2.0
    centre_r = face_r - thickness / 2.0 * math.cos(tilt)
    centre_z = face_z + thickness / 2.0 * math.sin(tilt)
    boxes = []
    for index in range(segments):
        azimuth = 2.0 * math.pi * index / segments
        boxes.append(Primitive(
            'box', (thickness, width, length),
            (centre_r * math.cos(azimuth), centre_r * math.sin(azimuth), centre_z),
            (0.0, tilt, azimuth), f'{name}_{index:02d}'))
    return tuple(boxes)


def bottle_profile(
    *, body_radius: float, body_top: float, shoulder_top: float, shoulder_steps: int,
    neck_radius: float, cap_radius: float, cap_height: float, height: float,
) -> tuple[Primitive, ...]:
    """An upright bottle's primitives, z up from the bottom centre: a cylindrical body up to
    body_top, a rounded shoulder of stacked discs up to shoulder_top, a neck, and a cap whose
    top is at height [m]."""
    parts = [Primitive('cylinder', (body_radius, body_top), (0.0, 0.0, body_top / 2),
                       name='body')]
    step = (shoulder_top - body_top) / shoulder_steps
    for index in range(shoulder_steps):
        # A quarter-cosine profile from the body's radius down to the neck's: a round shoulder.
        fraction = (index + 0.5) / shoulder_steps
        radius = neck_radius + (body_radius - neck_radius) * math.cos(fraction * math.pi / 2)
        parts.append(Primitive('cylinder', (radius, step),
                               (0.0, 0.0, body_top + (index + 0.5) * step),
                               name=f'shoulder_{index}'))
    cap_bottom = height - cap_height
    neck_length = cap_bottom - shoulder_top
    parts.append(Primitive('cylinder', (neck_radius, neck_length),
                           (0.0, 0.0, shoulder_top + neck_length / 2), name='neck'))
    parts.append(Primitive('cylinder', (cap_radius, cap_height),
                           (0.0, 0.0, cap_bottom + cap_height / 2), name='cap'))
    return tuple(parts)


def bottle() -> ObjectModel:
    """0.5 l PET bottle, part full: body, a rounded shoulder of stacked discs, neck, cap."""
    parts = bottle_profile(
        body_radius=BOTTLE_BODY_RADIUS, body_top=BOTTLE_BODY_TOP,
        shoulder_top=BOTTLE_SHOULDER_TOP, shoulder_steps=BOTTLE_SHOULDER_STEPS,
        neck_radius=BOTTLE_NECK_RADIUS, cap_radius=BOTTLE_CAP_RADIUS,
        cap_height=BOTTLE_CAP_HEIGHT, height=BOTTLE_HEIGHT)
    water = BOTTLE_MASS - BOTTLE_SHELL_MASS
    fill = water / (WATER_DENSITY * math.pi * BOTTLE_BODY_RADIUS**2)
    liquid = MassElement(
        Primitive('cylinder', (BOTTLE_BODY_RADIUS, fill), (0.0, 0.0, fill / 2), name='water'),
        water)
    notes = (
        f'0.5 l PET bottle, part full: {water:.3f} kg of water fills the body to {fill:.3f} m '
        '(rigid, no sloshing), the shell mass is spread over the solid primitives by volume.')
    return ObjectModel('bottle', notes, parts, parts,
                       (*uniform(parts, BOTTLE_SHELL_MASS), liquid),
                       Friction(FRICTION_PET), (0.55, 0.80, 0.95, 0.6))


def box(name: str, size: tuple[float, float, float], mass: float,
        rgba: tuple[float, float, float, float], notes: str) -> ObjectModel:
    """A uniform rectangular box standing on its largest-height face down."""
    part = Primitive('box', size, (0.0, 0.0, size[2] / 2), name='box')
    return ObjectModel(name, notes, (part,), (part,), uniform([part], mass),
                       Friction(FRICTION_CARDBOARD), rgba)


def ladle() -> ObjectModel:
    """A ladle lying on its bowl and the hook at the end of its raised, sloping handle."""
    bottom = Primitive('cylinder', (LADLE_BOWL_BOTTOM_RADIUS, LADLE_WALL),
                       (0.0, 0.0, LADLE_WALL / 2), name='bowl_bottom')
    knee_radius, knee_z = LADLE_BOWL_KNEE
    lower = frustum_ring(radius_bottom=LADLE_BOWL_BOTTOM_RADIUS, z_bottom=WALL_LIFT,
                         radius_top=knee_radius, z_top=knee_z, thickness=LADLE_WALL,
                         segments=LADLE_WALL_SEGMENTS, name='bowl_lower')
    upper = frustum_ring(radius_bottom=knee_radius, z_bottom=knee_z,
                         radius_top=LADLE_BOWL_RADIUS, z_top=LADLE_BOWL_DEPTH,
                         thickness=LADLE_WALL, segments=LADLE_WALL_SEGMENTS, name='bowl_upper')
    start_x, start_z = LADLE_HANDLE_START
    drop = start_z - LADLE_HANDLE_END_HEIGHT
    slope = math.asin(drop / LADLE_HANDLE_LENGTH)  # handle descends along +x
    end_x = start_x + LADLE_HANDLE_LENGTH * math.cos(slope)
    handle = Primitive(
        'cylinder', (LADLE_HANDLE_RADIUS, LADLE_HANDLE_LENGTH),
        ((start_x + end_x) / 2, 0.0, (start_z + LADLE_HANDLE_END_HEIGHT) / 2),
        (0.0, math.pi / 2 + slope, 0.0), name='handle')
    hook = Primitive('cylinder', (LADLE_HOOK_RADIUS, LADLE_HANDLE_END_HEIGHT),
                     (end_x - LADLE_HOOK_RADIUS, 0.0, LADLE_HANDLE_END_HEIGHT / 2), name='hook')
    parts = (bottom, *lower, *upper, handle, hook)
    notes = (
        'Frame: origin on the table under the bowl centre, z up, the handle along +x. '
        f'It rests on the bowl flat (r {LADLE_BOWL_BOTTOM_RADIUS} m) and on the hook at the '
        f'handle end (x {end_x - LADLE_HOOK_RADIUS:.4f} m); the handle axis falls from '
        f'z {start_z} m at the rim to {LADLE_HANDLE_END_HEIGHT} m, so its underside stays at '
        f'least {LADLE_HANDLE_END_HEIGHT - LADLE_HANDLE_RADIUS:.3f} m above the table. '
        'Uniform density (plastic) over all primitives.')
    return ObjectModel('ladle', notes, parts, parts, uniform(parts, LADLE_MASS),
                       Friction(FRICTION_PLASTIC), (0.85, 0.35, 0.15, 1.0))


def cup() -> ObjectModel:
    """A thin-walled open truncated cone: a bottom disc and a ring of tilted thin boxes."""
    def shell(wall: float, tag: str) -> tuple[Primitive, ...]:
        disc = Primitive('cylinder', (CUP_BOTTOM_RADIUS, wall), (0.0, 0.0, wall / 2),
                         name=f'bottom{tag}')
        ring = frustum_ring(radius_bottom=CUP_BOTTOM_RADIUS, z_bottom=WALL_LIFT,
                            radius_top=CUP_TOP_RADIUS, z_top=CUP_HEIGHT, thickness=wall,
                            segments=CUP_WALL_SEGMENTS, name=f'wall{tag}')
        return (disc, *ring)

    visuals = shell(CUP_WALL, '')
    collisions = shell(CUP_COLLISION_WALL, '')
    notes = (
        f'Plastic cup, no handle. Visual wall {CUP_WALL} m (the true one, which also carries '
        f'the mass); collision wall {CUP_COLLISION_WALL} m, thickened inwards because Bullet '
        'handles a 1 mm wall poorly; the outer surface is the true size in both.')
    return ObjectModel('cup', notes, visuals, collisions, uniform(visuals, CUP_MASS),
                       Friction(FRICTION_PLASTIC), (0.95, 0.95, 0.92, 1.0))


def models() -> dict[str, ObjectModel]:
    """The five objects by name, in OBJECTS.md's order."""
    return {
        'bottle': bottle(),
        'vitamin_box': box('vitamin_box', VITAMIN_BOX_SIZE, VITAMIN_BOX_MASS,
                           (0.95, 0.75, 0.20, 1.0),
                           'Cardboard box of vitamin tablets, uniform density.'),
        'juice_box': box('juice_box', JUICE_BOX_SIZE, JUICE_BOX_MASS, (0.30, 0.65, 0.25, 1.0),
                         '0.2 l juice carton, full, uniform density.'),
        'ladle': ladle(),
        'cup': cup(),
    }


def _number(value: float) -> str:
    if abs(value) < ROUND_OFF:
        return '0'
    return f'{value:.6g}'


def _numbers(values: Sequence[float] | np.ndarray) -> str:
    return ' '.join(_number(value) for value in values)


def _geometry(primitive: Primitive) -> str:
    if primitive.kind == 'box':
        return f'<box size="{_numbers(primitive.size)}"/>'
    if primitive.kind == 'cylinder':
        radius, length = primitive.size
        return f'<cylinder radius="{_number(radius)}" length="{_number(length)}"/>'
    return f'<sphere radius="{_number(primitive.size[0])}"/>'


def _element(tag: str, primitive: Primitive, material: str | None) -> list[str]:
    lines = [f'    <{tag} name="{primitive.name}">',
             f'      <origin xyz="{_numbers(primitive.xyz)}" rpy="{_numbers(primitive.rpy)}"/>',
             f'      <geometry>{_geometry(primitive)}</geometry>']
    if material is not None:
        lines.append(f'      <material name="{material}"/>')
    lines.append(f'    </{tag}>')
    return lines


def to_urdf(model: ObjectModel) -> str:
    """The URDF text of one object."""
    inertia = compound_inertia(model.masses)
    tensor = inertia.tensor
    material = f'{model.name}_colour'
    lines = [
        '<?xml version="1.0"?>',
        f'<!-- Generated by {GENERATOR}; edit that script, not this file. -->',
        f'<!-- {model.notes} -->',
        f'<robot name="{model.name}">',
        f'  <material name="{material}"><color rgba="{_numbers(model.rgba)}"/></material>',
        f'  <link name="{model.name}">',
        '    <contact>',
        f'      <lateral_friction value="{_number(model.friction.lateral)}"/>',
        f'      <rolling_friction value="{_number(model.friction.rolling)}"/>',
        f'      <spinning_friction value="{_number(model.friction.spinning)}"/>',
        '    </contact>',
        '    <inertial>',
        f'      <origin xyz="{_numbers(inertia.com)}" rpy="0 0 0"/>',
        f'      <mass value="{_number(inertia.mass)}"/>',
        f'      <inertia ixx="{_number(tensor[0, 0])}" ixy="{_number(tensor[0, 1])}"'
        f' ixz="{_number(tensor[0, 2])}" iyy="{_number(tensor[1, 1])}"'
        f' iyz="{_number(tensor[1, 2])}" izz="{_number(tensor[2, 2])}"/>',
        '    </inertial>',
    ]
    for primitive in model.visuals:
        lines += _element('visual', primitive, material)
    for primitive in model.collisions:
        lines += _element('collision', primitive, None)
    lines += ['  </link>', '</robot>', '']
    return '\n'.join(lines)


def generate() -> dict[str, str]:
    """File name -> URDF text for the five objects."""
    return {f'{name}.urdf': to_urdf(model) for name, model in models().items()}


def write_or_check(files: dict[str, str], out: Path, *, check: bool, generator: str) -> int:
    """Write ``files`` (name -> text) into ``out``, or with ``check`` only compare them with
    what is there; returns the exit code (1: some file is stale, named on stderr)."""
    stale = []
    for file_name, text in files.items():
        path = out / file_name
        if check:
            if not path.is_file() or path.read_text() != text:
                stale.append(file_name)
        else:
            out.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
    if stale:
        print(f'out of date (run {generator}): {", ".join(stale)}', file=sys.stderr)
        return 1
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--check', action='store_true',
                        help='compare with the files on disk instead of writing them')
    parser.add_argument('--out', type=Path, default=HERE, help='output folder')
    args = parser.parse_args(argv)
    return write_or_check(generate(), args.out, check=args.check, generator=GENERATOR)


if __name__ == '__main__':
    sys.exit(main())
