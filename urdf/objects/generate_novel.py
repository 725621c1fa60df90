"""Write the URDFs of our novel-object set (issue 16) into ``urdf/objects/novel/``.

A held-out set beside the paper's five (generate.py): household objects that nothing was
tuned on. Same conventions and helpers as generate.py: one link named after the object, its
origin at the bottom centre of its resting footprint (z up), boxes, cylinders and spheres
only, the inertial block computed from the solid primitives, friction as ``<contact>`` tags
(object-on-rubber coefficients for a fingertip of lateral friction 1.0).

Run from anywhere: ``python urdf/objects/generate_novel.py`` rewrites the files;
``--check`` only compares (the test suite runs the same comparison). docs/objects.md
describes each object; test_novel_objects checks the table there against these URDFs.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:  # loaded by path (the tests): its sibling must be importable
    sys.path.insert(0, str(HERE))

from generate import (  # noqa: E402  (after the path fix above)
    FRICTION_PET,
    WALL_LIFT,
    WATER_DENSITY,
    Friction,
    MassElement,
    ObjectModel,
    Primitive,
    bottle_profile,
    box,
    frustum_ring,
    to_urdf,
    uniform,
    write_or_check,
)

GENERATOR = 'urdf/objects/generate_novel.py'
OUT = HERE / 'novel'

# Lateral friction on rubber (engineering tables for dry contact, as in generate.py):
# lacquered aluminium / tinplate, glass, glazed ceramic, varnished wood.
FRICTION_METAL = 0.5
FRICTION_GLASS = 0.6
FRICTION_CERAMIC = 0.6
FRICTION_WOOD = 0.7
QUARTER_TURN = math.pi / 2
# Thin-walled shells: walls as a ring of boxes (frustum_ring) this many segments round.
WALL_SEGMENTS = 24

# Mug: an 11 oz (0.33 l) glazed ceramic mug, empty; the handle a loop of three bars on +x.
MUG_RADIUS = 0.041  # [m] outer
MUG_HEIGHT = 0.095
MUG_WALL = 0.005
MUG_BOTTOM = 0.006
MUG_HANDLE_REACH = 0.032  # [m] from the body's outer wall to the handle's outer face
MUG_HANDLE_BAR = (0.010, 0.014)  # [m] the bars' section: thickness (x or z), width (y)
MUG_HANDLE_Z = (0.022, 0.080)  # [m] the loop's lower and upper bar centres
MUG_MASS = 0.35  # [kg] typical 11 oz ceramic mug

# A tin with a 4 mm wire handle on its side (a camping billy): the thin handle is too thin
# for the hand, the body beside it is not.
TIN_RADIUS = 0.037
TIN_HEIGHT = 0.110
TIN_MASS = 0.45  # [kg] full (a 0.45 l tin of food)
WIRE_RADIUS = 0.002  # [m] 4 mm steel wire
WIRE_REACH = 0.022  # [m] from the tin's wall to the wire's axis
WIRE_Z = (0.025, 0.095)  # [m] where the wire leaves and rejoins the tin
STEEL_DENSITY = 7850.0  # [kg/m^3]

# Drink cans and a food tin (full), radius 25, 33 and 45 mm: body, then a neck that steps in.
SLIM_CAN = dict(radius=0.025, height=0.134, mass=0.27)  # 250 ml slim can
SODA_CAN = dict(radius=0.033, height=0.115, mass=0.35)  # 330 ml can
FOOD_TIN = dict(radius=0.045, height=0.118, mass=0.80)  # 800 g tin
CAN_NECK_STEPS = ((0.003, 0.004), (0.006, 0.004))  # (radius less than the body, height) [m]

# Spray can: 400 ml aerosol, part used; a domed shoulder and a plastic cap.
SPRAY_RADIUS = 0.0265
SPRAY_BODY_TOP = 0.160
SPRAY_DOME = ((0.024, 0.003), (0.019, 0.003))  # (radius, height) [m] of the stacked discs
SPRAY_CAP_RADIUS = 0.025
SPRAY_CAP_HEIGHT = 0.050
SPRAY_BODY_MASS = 0.29
SPRAY_CAP_MASS = 0.012

# Bottles (bottle_profile): a wide 1 l PET bottle, part full; a narrow glass bottle.
WIDE_BOTTLE = dict(body_radius=0.040, body_top=0.190, shoulder_top=0.235, shoulder_steps=4,
                   neck_radius=0.014, cap_radius=0.015, cap_height=0.015, height=0.265)
WIDE_BOTTLE_WATER = 0.60  # [kg]
WIDE_BOTTLE_SHELL = 0.035  # [kg] 1 l PET bottle with cap
NARROW_BOTTLE = dict(body_radius=0.024, body_top=0.140, shoulder_top=0.175, shoulder_steps=4,
                     neck_radius=0.012, cap_radius=0.0135, cap_height=0.012, height=0.215)
NARROW_BOTTLE_WATER = 0.20
NARROW_BOTTLE_SHELL = 0.20  # [kg] a 0.25 l glass bottle

# Jar: a 370 ml glass jam jar with a screw lid, full (uniform density).
JAR_RADIUS = 0.0375
JAR_BODY_HEIGHT = 0.090
JAR_NECK = (0.033, 0.004)  # (radius, height) [m]
JAR_LID = (0.035, 0.012)
JAR_MASS = 0.55

# Cartons (x, y, z) [m] with z up, full: 125 ml, 0.5 l and 1 l drink cartons.
SMALL_CARTON = ((0.044, 0.028, 0.103), 0.135)
MEDIUM_CARTON = ((0.065, 0.055, 0.145), 0.53)
LARGE_CARTON = ((0.090, 0.060, 0.195), 1.04)

# Hammer standing on its head: a 16 oz steel head, a hickory handle; the mass sits 0.12 m
# below the handle's middle.
HAMMER_HEAD = (0.110, 0.026, 0.026)  # [m] along x (face to claw), y, z
HAMMER_HEAD_MASS = 0.45
HAMMER_HANDLE_RADIUS = 0.0135
HAMMER_HANDLE_LENGTH = 0.274
HAMMER_HANDLE_X = 0.010  # [m] the handle sits off the head's middle, towards the face
HAMMER_HANDLE_MASS = 0.12

# Saucepan: 1.1 l steel pan, its plastic handle sticking out level along +x at rim height.
PAN_RADIUS = 0.070
PAN_HEIGHT = 0.075
PAN_WALL = 0.003
PAN_BOTTOM = 0.004
PAN_BODY_MASS = 0.55
PAN_HANDLE_RADIUS = 0.011
PAN_HANDLE_LENGTH = 0.160
PAN_HANDLE_Z = 0.065
PAN_HANDLE_MASS = 0.08

# Lying bottle: a full 0.5 l PET bottle on its side, along +x, its profile the shipped one's.
LYING_BOTTLE = dict(body_radius=0.0325, body_top=0.150, shoulder_top=0.178, shoulder_steps=4,
                    neck_radius=0.014, cap_radius=0.015, cap_height=0.013, height=0.205)
LYING_BOTTLE_SHELL = 0.022

# Thin rod: a 12 mm aluminium rod 0.30 m long, lying along x.
ROD_RADIUS = 0.006
ROD_LENGTH = 0.30
ALUMINIUM_DENSITY = 2700.0


def mug() -> ObjectModel:
    """An open ceramic mug (bottom disc, ring wall) with a loop handle of three bars on +x."""
    bottom = Primitive('cylinder', (MUG_RADIUS, MUG_BOTTOM), (0.0, 0.0, MUG_BOTTOM / 2),
                       name='bottom')
    wall = frustum_ring(radius_bottom=MUG_RADIUS, z_bottom=WALL_LIFT, radius_top=MUG_RADIUS,
                        z_top=MUG_HEIGHT, thickness=MUG_WALL, segments=WALL_SEGMENTS,
                        name='wall')
    thickness, width = MUG_HANDLE_BAR
    low, high = MUG_HANDLE_Z
    outer = MUG_RADIUS + MUG_HANDLE_REACH
    # The struts start inside the wall so the loop is joined to it (one body either way).
    strut_start = MUG_RADIUS - MUG_WALL / 2
    strut_length = outer - strut_start
    struts = tuple(
        Primitive('box', (strut_length, width, thickness),
                  (strut_start + strut_length / 2, 0.0, z), name=f'handle_{tag}')
        for z, tag in ((low, 'lower'), (high, 'upper')))
    grip = Primitive('box', (thickness, width, high - low + thickness),
                     (outer - thickness / 2, 0.0, (low + high) / 2), name='handle_grip')
    parts = (bottom, *wall, *struts, grip)
    notes = ('11 oz glazed ceramic mug, empty, uniform density; the handle loop on +x, its '
             f'opening {MUG_HANDLE_REACH - thickness:.3f} m deep and '
             f'{high - low - thickness:.3f} m high.')
    return ObjectModel('mug', notes, parts, parts, uniform(parts, MUG_MASS),
                       Friction(FRICTION_CERAMIC), (0.20, 0.35, 0.70, 1.0))


def wire_handle_tin() -> ObjectModel:
    """A full tin with a 4 mm steel wire handle standing off its side on +x."""
    body = Primitive('cylinder', (TIN_RADIUS, TIN_HEIGHT), (0.0, 0.0, TIN_HEIGHT / 2),
                     name='body')
    low, high = WIRE_Z
    axis_x = TIN_RADIUS + WIRE_REACH
    upright = Primitive('cylinder', (WIRE_RADIUS, high - low), (axis_x, 0.0, (low + high) / 2),
                        name='wire_grip')
    # The arms run from inside the wall to the upright, so the wire is joined to the tin.
    arm_start = TIN_RADIUS - WIRE_RADIUS
    arm_length = axis_x - arm_start
    arms = tuple(
        Primitive('cylinder', (WIRE_RADIUS, arm_length),
                  (arm_start + arm_length / 2, 0.0, z), (0.0, QUARTER_TURN, 0.0),
                  name=f'wire_{tag}')
        for z, tag in ((low, 'lower'), (high, 'upper')))
    wire = (upright, *arms)
    wire_mass = [MassElement(part, STEEL_DENSITY * math.pi * WIRE_RADIUS**2 * part.size[1])
                 for part in wire]
    notes = (f'Tin of food, full ({TIN_MASS} kg, uniform), with a {2 * WIRE_RADIUS * 1e3:.0f} '
             f'mm steel wire handle {WIRE_REACH} m off its wall on +x: a handle too thin for the '
             'hand beside a body that is not.')
    parts = (body, *wire)
    return ObjectModel('wire_handle_tin', notes, parts, parts,
                       (MassElement(body, TIN_MASS), *wire_mass),
                       Friction(FRICTION_METAL), (0.75, 0.75, 0.72, 1.0))


def can(name: str, *, radius: float, height: float, mass: float,
        rgba: tuple[float, float, float, float], notes: str) -> ObjectModel:
    """A full can: a cylindrical body and a neck stepping in to the lid (uniform density)."""
    neck_height = sum(step for _, step in CAN_NECK_STEPS)
    body_top = height - neck_height
    parts = [Primitive('cylinder', (radius, body_top), (0.0, 0.0, body_top / 2), name='body')]
    z = body_top
    for index, (inset, step) in enumerate(CAN_NECK_STEPS):
        parts.append(Primitive('cylinder', (radius - inset, step), (0.0, 0.0, z + step / 2),
                               name=f'neck_{index}'))
        z += step
    return ObjectModel(name, notes, tuple(parts), tuple(parts), uniform(parts, mass),
                       Friction(FRICTION_METAL), rgba)


def spray_can() -> ObjectModel:
    """An aerosol can: body, a domed shoulder of two discs, a plastic cap on top."""
    body = Primitive('cylinder', (SPRAY_RADIUS, SPRAY_BODY_TOP),
                     (0.0, 0.0, SPRAY_BODY_TOP / 2), name='body')
    parts = [body]
    z = SPRAY_BODY_TOP
    for index, (radius, step) in enumerate(SPRAY_DOME):
        parts.append(Primitive('cylinder', (radius, step), (0.0, 0.0, z + step / 2),
                               name=f'dome_{index}'))
        z += step
    cap = Primitive('cylinder', (SPRAY_CAP_RADIUS, SPRAY_CAP_HEIGHT),
                    (0.0, 0.0, SPRAY_BODY_TOP + SPRAY_CAP_HEIGHT / 2), name='cap')
    # The cap fits over the dome: its skirt starts at the body's top.
    notes = (f'400 ml aerosol, part used ({SPRAY_BODY_MASS} kg, uniform over can and dome), '
             f'with a {SPRAY_CAP_MASS} kg plastic cap over the dome, a little narrower than '
             'the can.')
    masses = (*uniform(parts, SPRAY_BODY_MASS), MassElement(cap, SPRAY_CAP_MASS))
    return ObjectModel('spray_can', notes, (*parts, cap), (*parts, cap), masses,
                       Friction(FRICTION_METAL), (0.85, 0.15, 0.15, 1.0))


def liquid_bottle(name: str, profile: dict, *, water: float, shell: float, friction: float,
                  rgba: tuple[float, float, float, float], material: str) -> ObjectModel:
    """An upright bottle (generate.bottle_profile), the water a rigid column in its body."""
    parts = bottle_profile(**profile)
    body_radius = profile['body_radius']
    fill = water / (WATER_DENSITY * math.pi * body_radius**2)
    if fill > profile['body_top']:
        raise ValueError(f'{name}: {water} kg of water fills {fill:.3f} m, more than the body '
                         f'({profile["body_top"]} m); valid: at most the body\'s volume')
    liquid = MassElement(
        Primitive('cylinder', (body_radius, fill), (0.0, 0.0, fill / 2), name='water'), water)
    notes = (f'{material} bottle, part full: {water} kg of water fills the body to {fill:.3f} m '
             f'(rigid, no sloshing); the {shell} kg shell is spread over the primitives.')
    return ObjectModel(name, notes, parts, parts, (*uniform(parts, shell), liquid),
                       Friction(friction), rgba)


def jar() -> ObjectModel:
    """A full glass jam jar: body, a short neck, a screw lid a little narrower than the body."""
    body = Primitive('cylinder', (JAR_RADIUS, JAR_BODY_HEIGHT),
                     (0.0, 0.0, JAR_BODY_HEIGHT / 2), name='body')
    neck_radius, neck_height = JAR_NECK
    neck = Primitive('cylinder', (neck_radius, neck_height),
                     (0.0, 0.0, JAR_BODY_HEIGHT + neck_height / 2), name='neck')
    lid_radius, lid_height = JAR_LID
    lid_bottom = JAR_BODY_HEIGHT + neck_height
    lid = Primitive('cylinder', (lid_radius, lid_height),
                    (0.0, 0.0, lid_bottom + lid_height / 2), name='lid')
    parts = (body, neck, lid)
    notes = '370 ml glass jam jar with a steel screw lid, full, uniform density.'
    return ObjectModel('jar', notes, parts, parts, uniform(parts, JAR_MASS),
                       Friction(FRICTION_GLASS), (0.90, 0.55, 0.60, 0.8))


def hammer() -> ObjectModel:
    """A claw hammer standing on its head, the handle up: most of its mass at the bottom."""
    head_x, head_y, head_z = HAMMER_HEAD
    head = Primitive('box', HAMMER_HEAD, (0.0, 0.0, head_z / 2), name='head')
    handle = Primitive('cylinder', (HAMMER_HANDLE_RADIUS, HAMMER_HANDLE_LENGTH),
                       (HAMMER_HANDLE_X, 0.0, head_z + HAMMER_HANDLE_LENGTH / 2), name='handle')
    notes = (f'16 oz claw hammer standing on its steel head ({HAMMER_HEAD_MASS} kg, '
             f'{head_x} x {head_y} m footprint), a {HAMMER_HANDLE_MASS} kg hickory handle '
             f'{2 * HAMMER_HANDLE_RADIUS} m thick above it: the mass centre is far below the '
             "handle's middle.")
    parts = (head, handle)
    return ObjectModel('hammer', notes, parts, parts,
                       (MassElement(head, HAMMER_HEAD_MASS),
                        MassElement(handle, HAMMER_HANDLE_MASS)),
                       Friction(FRICTION_WOOD), (0.65, 0.45, 0.25, 1.0))


def saucepan() -> ObjectModel:
    """A steel saucepan (bottom disc, ring wall) with a level handle on +x at rim height."""
    bottom = Primitive('cylinder', (PAN_RADIUS, PAN_BOTTOM), (0.0, 0.0, PAN_BOTTOM / 2),
                       name='bottom')
    wall = frustum_ring(radius_bottom=PAN_RADIUS, z_bottom=WALL_LIFT, radius_top=PAN_RADIUS,
                        z_top=PAN_HEIGHT, thickness=PAN_WALL, segments=WALL_SEGMENTS,
                        name='wall')
    start = PAN_RADIUS - PAN_WALL  # from inside the wall: joined to it
    handle = Primitive('cylinder', (PAN_HANDLE_RADIUS, PAN_HANDLE_LENGTH),
                       (start + PAN_HANDLE_LENGTH / 2, 0.0, PAN_HANDLE_Z),
                       (0.0, QUARTER_TURN, 0.0), name='handle')
    body = (bottom, *wall)
    notes = (f'1.1 l steel saucepan, empty ({PAN_BODY_MASS} kg), with a {PAN_HANDLE_MASS} kg '
             f'plastic handle {2 * PAN_HANDLE_RADIUS} m thick sticking out level along +x at '
             f'z {PAN_HANDLE_Z} m: a graspable handle with the mass far off its middle.')
    return ObjectModel('saucepan', notes, (*body, handle), (*body, handle),
                       (*uniform(body, PAN_BODY_MASS), MassElement(handle, PAN_HANDLE_MASS)),
                       Friction(FRICTION_METAL), (0.70, 0.72, 0.75, 1.0))


def lying(primitive: Primitive, *, length: float, radius: float) -> Primitive:
    """An upright round part (axis z, bottom at z 0) laid on its side along +x: the object's
    axis at height ``radius``, its length centred on the origin."""
    _, _, z = primitive.xyz
    return Primitive(primitive.kind, primitive.size, (z - length / 2, 0.0, radius),
                     (0.0, QUARTER_TURN, 0.0), primitive.name)


def lying_bottle() -> ObjectModel:
    """The shipped bottle's profile, full of water, lying on its side along +x."""
    radius, length = LYING_BOTTLE['body_radius'], LYING_BOTTLE['height']
    upright = bottle_profile(**LYING_BOTTLE)
    parts = tuple(lying(part, length=length, radius=radius) for part in upright)
    water = WATER_DENSITY * math.pi * radius**2 * LYING_BOTTLE['body_top']
    liquid = MassElement(parts[0], water)  # the body, full
    notes = (f'0.5 l PET bottle, full ({water:.3f} kg of water in the body, rigid), lying on '
             'its side along +x; origin on the table under the middle of its length.')
    return ObjectModel('lying_bottle', notes, parts, parts,
                       (*uniform(parts, LYING_BOTTLE_SHELL), liquid),
                       Friction(FRICTION_PET), (0.45, 0.85, 0.55, 0.6))


def thin_rod() -> ObjectModel:
    """A solid aluminium rod lying along x."""
    rod = Primitive('cylinder', (ROD_RADIUS, ROD_LENGTH), (0.0, 0.0, ROD_RADIUS),
                    (0.0, QUARTER_TURN, 0.0), name='rod')
    mass = ALUMINIUM_DENSITY * math.pi * ROD_RADIUS**2 * ROD_LENGTH
    notes = (f'Solid aluminium rod, {2 * ROD_RADIUS} m thick and {ROD_LENGTH} m long '
             f'({mass:.4f} kg), lying along x.')
    return ObjectModel('thin_rod', notes, (rod,), (rod,), (MassElement(rod, mass),),
                       Friction(FRICTION_METAL), (0.80, 0.80, 0.85, 1.0))


def _carton(name: str, spec: tuple[tuple[float, float, float], float],
            rgba: tuple[float, float, float, float], what: str) -> Callable[[], ObjectModel]:
    size, mass = spec
    return lambda: box(name, size, mass, rgba, f'{what}, full, uniform density.')


def _can(name: str, spec: dict, rgba: tuple[float, float, float, float],
         what: str) -> Callable[[], ObjectModel]:
    return lambda: can(name, **spec, rgba=rgba,
                       notes=f'{what}, full, uniform density; the neck steps in to the lid.')


# Name -> builder, in docs/objects.md's order. The names are NOVEL_OBJECT_NAMES in
# ar601m_grasp/sim/objects.py (a test keeps the two equal).
BUILDERS: dict[str, Callable[[], ObjectModel]] = {
    'mug': mug,
    'wire_handle_tin': wire_handle_tin,
    'slim_can': _can('slim_can', SLIM_CAN, (0.95, 0.80, 0.10, 1.0), '250 ml slim drink can'),
    'soda_can': _can('soda_can', SODA_CAN, (0.80, 0.10, 0.10, 1.0), '330 ml drink can'),
    'food_tin': _can('food_tin', FOOD_TIN, (0.60, 0.65, 0.60, 1.0), '800 g food tin'),
    'spray_can': spray_can,
    'wide_bottle': lambda: liquid_bottle(
        'wide_bottle', WIDE_BOTTLE, water=WIDE_BOTTLE_WATER, shell=WIDE_BOTTLE_SHELL,
        friction=FRICTION_PET, rgba=(0.55, 0.75, 0.95, 0.6), material='1 l PET'),
    'narrow_bottle': lambda: liquid_bottle(
        'narrow_bottle', NARROW_BOTTLE, water=NARROW_BOTTLE_WATER, shell=NARROW_BOTTLE_SHELL,
        friction=FRICTION_GLASS, rgba=(0.35, 0.55, 0.25, 0.8), material='0.25 l glass'),
    'jar': jar,
    'small_carton': _carton('small_carton', SMALL_CARTON, (0.95, 0.55, 0.15, 1.0),
                            '125 ml drink carton'),
    'medium_carton': _carton('medium_carton', MEDIUM_CARTON, (0.25, 0.45, 0.85, 1.0),
                             '0.5 l drink carton'),
    'large_carton': _carton('large_carton', LARGE_CARTON, (0.95, 0.95, 0.95, 1.0),
                            '1 l milk carton'),
    'hammer': hammer,
    'saucepan': saucepan,
    'lying_bottle': lying_bottle,
    'thin_rod': thin_rod,
}


def models() -> dict[str, ObjectModel]:
    """The novel objects by name."""
    return {name: build() for name, build in BUILDERS.items()}


def generate() -> dict[str, str]:
    """File name -> URDF text for the novel objects."""
    return {f'{name}.urdf': to_urdf(model) for name, model in models().items()}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--check', action='store_true',
                        help='compare with the files on disk instead of writing them')
    parser.add_argument('--out', type=Path, default=OUT, help='output folder')
    args = parser.parse_args(argv)
    return write_or_check(generate(), args.out, check=args.check, generator=GENERATOR)


if __name__ == '__main__':
    sys.exit(main())
