"""Force closure and the Ferrari-Canny quality of point contacts with Coulomb friction.

Each contact's friction cone is replaced by ``num_edges`` edges ``n + mu * t_k`` whose normal
component is 1 (the polygon is inscribed in the true cone, so the test is conservative). The
grasp wrench space (GWS) is the convex hull of all edge wrenches (the L1 GWS of Ferrari and
Canny, 1992: the wrenches reachable with a total normal force of at most 1). The grasp is
force closure iff the origin lies strictly inside that hull, and its quality epsilon is the
radius of the largest origin-centred ball inside it [N of wrench per N of total normal force].

Wrenches are ``(f, tau / L)``: torque about a reference point divided by a characteristic
length ``L`` [m]. Without ``L`` epsilon would compare newtons with newton-metres, and would
change with the unit of length and the size of the object; with the default ``L`` (the
largest distance of a contact from the reference point) a unit force at the farthest contact
gives at most unit torque, and epsilon is invariant to scaling the whole grasp. Whether the
grasp is force closure does not depend on the reference point nor on ``L`` (both map the
wrench space linearly and invertibly); epsilon does.

mu = 0 is the frictionless contact (the cone is the normal alone). Two point contacts are
never 3-D force closure (no force through them has torque about the line joining them); the
planar functions treat grasps in the xy plane with wrenches (fx, fy, tz).

The hull is built lazily, facets near the origin first (``_nearest_facet``): the whole 6-D
hull of 8 contacts x 8 edges has thousands of facets and takes qhull tens of ms.

The paper (Khusnutdinov et al., 2019) names force closure but not a test; this is ours.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import scipy.linalg
from scipy.spatial import ConvexHull, QhullError

from ar601m_grasp.arrays import frozen_array as _frozen
from ar601m_grasp.errors import InvalidInputError, check_finite

__all__ = [
    'DEFAULT_MU', 'DEFAULT_NUM_EDGES', 'Contact', 'GraspQuality', 'PlanarContact',
    'box_contact', 'contact_wrenches', 'cylinder_contact', 'evaluate_grasp',
    'evaluate_planar_grasp', 'friction_cone_edges', 'planar_contact_wrenches',
    'planar_friction_cone_edges',
]

DEFAULT_MU = 0.5
"""Coulomb friction coefficient [-]: the issue's default, a cautious value for finger pads on
plastic and cardboard (not measured for this hand; match the simulator's lateral friction)."""

DEFAULT_NUM_EDGES = 8
"""Edges of the linearised cone; the inscribed octagon keeps cos(pi/8) = 92 % of mu."""

MIN_NUM_EDGES = 3
"""Fewer edges than this do not enclose the cone's axis."""

DEFAULT_TOLERANCE = 1e-9
"""The origin must be farther than this from every hull facet to count as strictly inside."""

_CONVERGENCE = 1e-10
"""The lazy hull stops when no wrench lies farther than this beyond its nearest facet, so
epsilon is exact to this much, whatever the caller's tolerance."""

_RANK_RTOL = 1e-10
"""Singular values below this fraction of the largest count as zero in the rank check."""

_ZERO_NORM = 1e-12
"""A vector shorter than this has no direction [its own unit]."""

_ORTHONORMAL_ATOL = 1e-6
"""How far a rotation matrix may be from orthonormal [-]."""

_FACETS_PER_STEP = 4
_STEPS_BEFORE_DOUBLING = 5
"""The lazy hull adds the farthest wrench beyond each of its 4 nearest facets per step, and
doubles that after 5 steps, as symmetric grasps tie many facets. Measured (CPU, this repo's
test grasps): power grasp 8 x 8 edges 4.4 ms (1 facet per step: 6 ms, whole hull 25 ms);
three contacts x 16 edges 20 ms (without doubling: 58 ms, whole hull with 'QJ': 11 ms)."""

_FALLBACK_TORQUE_SCALE_M = 1.0
"""L when every contact sits on the reference point; their torques vanish, so any L will do."""



def _unit(name: str, value: object, dim: int) -> np.ndarray:
    vector = check_finite(name, value, shape=(dim,))
    norm = float(np.linalg.norm(vector))
    if norm < _ZERO_NORM:
        raise InvalidInputError(f'{name} must be a non-zero {dim}-vector, got {vector}')
    return vector / norm


@dataclass(frozen=True, eq=False)
class Contact:
    """A point contact with friction, in the frame of the whole grasp (e.g. base_link).

    Attributes:
        position: the contact point [m] (3,).
        normal: the inward surface normal (3,), pointing into the object, i.e. the direction
            the finger pushes; normalised on construction.
        tangent: optional direction (3,) of the friction cone's first edge; made unit and
            orthogonal to the normal on construction. With None the cone's orientation comes
            from the normal alone, so rotating a grasp rotates its cones only approximately.

    The arrays are read-only, which scipy's ``Rotation`` refuses: pass it ``np.array(...)``.
    """

    position: np.ndarray
    normal: np.ndarray
    tangent: np.ndarray | None = None

    def __post_init__(self) -> None:
        normal = _unit('Contact.normal', self.normal, 3)
        object.__setattr__(self, 'position',
                           _frozen(check_finite('Contact.position', self.position, shape=(3,))))
        object.__setattr__(self, 'normal', _frozen(normal))
        if self.tangent is not None:
            tangent = check_finite('Contact.tangent', self.tangent, shape=(3,))
            tangent = tangent - normal * float(tangent @ normal)
            if np.linalg.norm(tangent) < _ZERO_NORM:
                raise InvalidInputError(
                    f'Contact.tangent must not be parallel to the normal {normal}, '
                    f'got {self.tangent}')
            object.__setattr__(self, 'tangent', _frozen(tangent / np.linalg.norm(tangent)))


@dataclass(frozen=True, eq=False)
class PlanarContact:
    """A point contact with friction in the xy plane, for planar grasps (wrench fx, fy, tz).

    Attributes:
        position: the contact point [m] (2,).
        normal: the inward surface normal (2,); normalised on construction.
    """

    position: np.ndarray
    normal: np.ndarray

    def __post_init__(self) -> None:
        normal = _unit('PlanarContact.normal', self.normal, 2)
        object.__setattr__(
            self, 'position',
            _frozen(check_finite('PlanarContact.position', self.position, shape=(2,))))
        object.__setattr__(self, 'normal', _frozen(normal))


@dataclass(frozen=True, eq=False)
class GraspQuality:
    """The verdict on a grasp.

    Attributes:
        force_closure: the origin lies strictly inside the grasp wrench space.
        epsilon: Ferrari-Canny L1 quality [N per N of total normal force]; 0 unless closure.
        num_contacts: how many contacts were evaluated.
        message: what was found, in words (why not, when not force closure).
        weakest_direction: unit wrench (6,) or (3,) in scaled coordinates (f, tau / L) along
            which the grasp can exert the least; it exerts ``epsilon`` there if force closure,
            and nothing positive otherwise (None without contacts). A contact that can push
            along it improves the grasp.
        torque_scale: the characteristic length L that divided the torques [m].
    """

    force_closure: bool
    epsilon: float
    num_contacts: int
    message: str
    weakest_direction: np.ndarray | None = field(default=None, repr=False)
    torque_scale: float = _FALLBACK_TORQUE_SCALE_M


def _check_scalar(name: str, value: object, *, positive: bool, valid: str) -> float:
    """Return ``value`` as a finite float that is > 0 (``positive``) or >= 0."""
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f'{name} must be {valid}, got {value!r}') from exc
    if not math.isfinite(number) or number < 0.0 or (positive and number == 0.0):
        raise InvalidInputError(f'{name} must be {valid}, got {value!r}')
    return number


def _check_mu(mu: float) -> float:
    return _check_scalar('mu', mu, positive=False, valid='finite and >= 0 (0 = frictionless)')


def _check_num_edges(num_edges: int) -> int:
    if isinstance(num_edges, bool) or not isinstance(num_edges, int | np.integer) \
            or num_edges < MIN_NUM_EDGES:
        raise InvalidInputError(
            f'num_edges must be an integer >= {MIN_NUM_EDGES}, got {num_edges!r}')
    return int(num_edges)


def _default_tangents(normals: np.ndarray) -> np.ndarray:
    """Unit tangents (N, 3) for unit normals (N, 3), from the normal alone."""
    # The world axis least aligned with each normal gives a well-conditioned cross product.
    axes = np.zeros_like(normals)
    axes[np.arange(len(normals)), np.argmin(np.abs(normals), axis=1)] = 1.0
    tangents = np.cross(normals, axes)
    return tangents / np.linalg.norm(tangents, axis=1, keepdims=True)


def _cone_forces(normals: np.ndarray, tangents: np.ndarray, mu: float,
                 num_edges: int) -> np.ndarray:
    """Cone edges (N, E, 3) for unit normals and unit orthogonal tangents (N, 3); E=1 if mu=0."""
    if mu == 0.0:
        return normals[:, np.newaxis, :].copy()
    bitangents = np.cross(normals, tangents)
    angles = 2.0 * np.pi * np.arange(num_edges) / num_edges
    directions = (np.cos(angles)[:, np.newaxis] * tangents[:, np.newaxis, :]
                  + np.sin(angles)[:, np.newaxis] * bitangents[:, np.newaxis, :])
    return normals[:, np.newaxis, :] + mu * directions


def friction_cone_edges(normal: npt.ArrayLike, mu: float = DEFAULT_MU,
                        num_edges: int = DEFAULT_NUM_EDGES, *,
                        tangent: npt.ArrayLike | None = None) -> np.ndarray:
    """Return the edges ``n + mu * t_k`` of the linearised friction cone, (num_edges, 3).

    Each edge has unit normal component (the L1 convention: forces per newton of normal
    force), so a cone with larger mu contains the cone with smaller mu. With mu = 0 the cone
    is the normal alone, returned as (1, 3).

    Args:
        normal: inward surface normal (3,), any non-zero length.
        mu: Coulomb friction coefficient [-], >= 0.
        num_edges: edges of the polygonal cone, >= 3.
        tangent: direction of the first edge (3,); None chooses one from the normal.
    """
    contact = Contact(np.zeros(3), check_finite('normal', normal, shape=(3,)),
                      None if tangent is None else check_finite('tangent', tangent, shape=(3,)))
    return _wrenches_3d([contact], mu=mu, num_edges=num_edges, center=np.zeros(3),
                        torque_scale=None)[0][:, :3]


def planar_friction_cone_edges(normal: npt.ArrayLike, mu: float = DEFAULT_MU) -> np.ndarray:
    """Return the two edges ``n -/+ mu * t`` of a planar friction cone, (2, 2); (1, 2) if mu = 0.

    Args:
        normal: inward surface normal (2,), any non-zero length.
        mu: Coulomb friction coefficient [-], >= 0.
    """
    contact = PlanarContact(np.zeros(2), check_finite('normal', normal, shape=(2,)))
    return _wrenches_2d([contact], mu=mu, center=np.zeros(2), torque_scale=None)[0][:, :2]


def _check_contacts(contacts: Sequence[object], kind: type) -> list:
    contacts = list(contacts)
    for index, contact in enumerate(contacts):
        if not isinstance(contact, kind):
            raise InvalidInputError(
                f'contacts[{index}] must be a {kind.__name__}, got {type(contact).__name__}')
    return contacts


def _reference(positions: np.ndarray, center: npt.ArrayLike | None,
               torque_scale: float | None) -> tuple[np.ndarray, float]:
    """Return the torque reference point [m] and the characteristic length L [m]."""
    dim = positions.shape[1]
    if center is None:
        center_m = positions.mean(axis=0) if len(positions) else np.zeros(dim)
    else:
        center_m = check_finite('center', center, shape=(dim,))
    if torque_scale is None:
        farthest = float(np.max(np.linalg.norm(positions - center_m, axis=1), initial=0.0))
        return center_m, farthest if farthest > _ZERO_NORM else _FALLBACK_TORQUE_SCALE_M
    return center_m, _check_scalar('torque_scale', torque_scale, positive=True,
                                   valid='a finite length > 0 [m]')


def contact_wrenches(contacts: Sequence[Contact], *, mu: float = DEFAULT_MU,
                     num_edges: int = DEFAULT_NUM_EDGES, center: npt.ArrayLike | None = None,
                     torque_scale: float | None = None) -> np.ndarray:
    """Return the primitive wrenches (f, tau / L) of all cone edges, (N * num_edges, 6).

    With mu = 0 there is one wrench per contact, (N, 6).

    Args:
        contacts: the contacts, all in one frame.
        mu: Coulomb friction coefficient [-], >= 0.
        num_edges: edges per linearised cone, >= 3.
        center: torque reference point [m] (3,); None = the contacts' centroid. Pass the
            object's centre to make epsilon a property of the object and the grasp together.
        torque_scale: L [m]; None = the largest distance of a contact from ``center``.
    """
    return _wrenches_3d(_check_contacts(contacts, Contact), mu=mu, num_edges=num_edges,
                        center=center, torque_scale=torque_scale)[0]


def _wrenches_3d(contacts: list[Contact], *, mu: float, num_edges: int,
                 center: npt.ArrayLike | None,
                 torque_scale: float | None) -> tuple[np.ndarray, float]:
    mu = _check_mu(mu)
    num_edges = _check_num_edges(num_edges)
    positions = np.array([c.position for c in contacts]).reshape(-1, 3)
    center_m, scale = _reference(positions, center, torque_scale)
    if not contacts:
        return np.zeros((0, 6)), scale
    normals = np.array([c.normal for c in contacts])
    tangents = _default_tangents(normals)
    for index, contact in enumerate(contacts):
        if contact.tangent is not None:
            tangents[index] = contact.tangent
    forces = _cone_forces(normals, tangents, mu, num_edges)
    torques = np.cross((positions - center_m)[:, np.newaxis, :], forces) / scale
    return np.concatenate([forces, torques], axis=2).reshape(-1, 6), scale


def planar_contact_wrenches(contacts: Sequence[PlanarContact], *, mu: float = DEFAULT_MU,
                            center: npt.ArrayLike | None = None,
                            torque_scale: float | None = None) -> np.ndarray:
    """Return the primitive planar wrenches (fx, fy, tz / L), (N * 2, 3); (N, 3) if mu = 0.

    Args: as ``contact_wrenches``, with ``center`` (2,) [m].
    """
    return _wrenches_2d(_check_contacts(contacts, PlanarContact), mu=mu, center=center,
                        torque_scale=torque_scale)[0]


def _wrenches_2d(contacts: list[PlanarContact], *, mu: float, center: npt.ArrayLike | None,
                 torque_scale: float | None) -> tuple[np.ndarray, float]:
    mu = _check_mu(mu)
    positions = np.array([c.position for c in contacts]).reshape(-1, 2)
    center_m, scale = _reference(positions, center, torque_scale)
    if not contacts:
        return np.zeros((0, 3)), scale
    normals = np.array([c.normal for c in contacts])
    tangents = np.column_stack([-normals[:, 1], normals[:, 0]])
    signs = np.array([0.0]) if mu == 0.0 else np.array([-1.0, 1.0])
    forces = normals[:, np.newaxis, :] + mu * signs[:, np.newaxis] * tangents[:, np.newaxis, :]
    lever = (positions - center_m)[:, np.newaxis, :]
    torques = (lever[..., 0] * forces[..., 1] - lever[..., 1] * forces[..., 0]) / scale
    return np.concatenate([forces, torques[..., np.newaxis]], axis=2).reshape(-1, 3), scale


def _initial_simplex(wrenches: np.ndarray) -> list[int]:
    """Pick dim + 1 affinely independent rows (pivoted QR on differences from the longest)."""
    first = int(np.argmax(np.linalg.norm(wrenches, axis=1)))
    _, _, pivots = scipy.linalg.qr((wrenches - wrenches[first]).T, pivoting=True,
                                   mode='economic')
    others = [int(p) for p in pivots if p != first]
    return [first, *others[:wrenches.shape[1]]]


def _nearest_facet(wrenches: np.ndarray) -> tuple[float, np.ndarray]:
    """Return (d, u): a supporting plane u . w <= d of conv(wrenches) (M, dim), u unit.

    If d > 0, d is the distance from the origin to the nearest facet (the epsilon);
    if d <= 0, the origin lies outside the hull or on it. The hull is grown lazily from a
    simplex S, adding the wrenches farthest beyond its facets nearest the origin (or most
    violated), until the nearest facet supports the whole set W. Then it is exact: conv(S)
    lies inside conv(W), so a ball inside conv(S) is inside conv(W), and a plane that bounds
    W bounds conv(W). Only facets near the origin are built: a few ms in 6-D, where the
    whole hull of 8 contacts x 8 edges has thousands of facets and takes tens of ms.
    """
    chosen = _initial_simplex(wrenches)
    taken = np.zeros(len(wrenches), dtype=bool)
    taken[chosen] = True
    # Joggling ('QJ') moves the input by ~1e-11, far below any tolerance we use, and avoids
    # qhull's slow and fragile merging of the many coplanar facets that cones create.
    hull = ConvexHull(wrenches[chosen], incremental=True, qhull_options='QJ')
    step = 0
    try:
        while True:
            facets = _FACETS_PER_STEP * 2 ** max(0, step - _STEPS_BEFORE_DOUBLING)
            step += 1
            distances = -hull.equations[:, -1]
            nearest = np.argsort(distances)[:facets]
            normals = hull.equations[nearest, :-1]
            support = wrenches @ normals.T  # (M, facets)
            beyond = np.argmax(support, axis=0)
            gain = support[beyond, np.arange(len(nearest))] - distances[nearest]
            if gain[0] <= _CONVERGENCE or taken[beyond[0]]:
                return float(distances[nearest[0]]), normals[0].copy()
            new = np.unique(beyond[(gain > _CONVERGENCE) & ~taken[beyond]])
            hull.add_points(wrenches[new])
            taken[new] = True
    finally:
        hull.close()


def _hull_quality(wrenches: np.ndarray, *, num_contacts: int, tolerance: float,
                  torque_scale: float) -> GraspQuality:
    """Decide force closure and epsilon from primitive wrenches (M, d)."""
    count, dim = wrenches.shape
    if count == 0:
        return GraspQuality(False, 0.0, num_contacts, 'no contacts', None, torque_scale)
    # A hull of lower dimension has no interior; qhull would also refuse it ("flat simplex").
    mean = wrenches.mean(axis=0)
    # Only V is needed; the full U (M, M) would cost more than the hull for M ~ 100.
    _, singular, v_t = np.linalg.svd(wrenches - mean, full_matrices=count < dim)
    singular = np.concatenate([singular, np.zeros(dim - len(singular))])
    rank = int(np.sum(singular > _RANK_RTOL * max(float(singular[0]), _ZERO_NORM)))
    if rank < dim:
        # The set lies in a hyperplane u . w = c; orient u so that c <= 0.
        direction = v_t[-1] if float(mean @ v_t[-1]) <= 0.0 else -v_t[-1]
        why = (f'{count} wrench(es) span only {rank} of the {dim} affine dimensions, so some '
               f'wrench cannot be resisted (at least {dim + 1} affinely independent '
               'wrenches are needed)')
        return GraspQuality(False, 0.0, num_contacts, f'not force closure: {why}',
                            _frozen(direction), torque_scale)
    try:
        distance, normal = _nearest_facet(wrenches)
    except QhullError:
        try:  # the lazy hull met a precision problem: build the whole hull instead
            hull = ConvexHull(wrenches)
        except QhullError as exc:
            lines = str(exc).strip().splitlines()
            return GraspQuality(False, 0.0, num_contacts,
                                'not force closure: qhull found the wrench set degenerate '
                                f'({lines[0] if lines else "no reason given"})',
                                None, torque_scale)
        nearest = int(np.argmax(hull.equations[:, -1]))
        distance = float(-hull.equations[nearest, -1])
        normal = hull.equations[nearest, :-1]
    direction = _frozen(normal)
    if distance > tolerance:
        return GraspQuality(True, distance, num_contacts,
                            f'force closure, epsilon {distance:.6g}', direction, torque_scale)
    where = (f'on the boundary of (within {tolerance:.3g} of a facet of)'
             if distance >= -tolerance else f'{-distance:.3g} outside a facet of')
    return GraspQuality(False, 0.0, num_contacts,
                        f'not force closure: the origin lies {where} the wrench hull',
                        direction, torque_scale)


def evaluate_grasp(contacts: Sequence[Contact], *, mu: float = DEFAULT_MU,
                   num_edges: int = DEFAULT_NUM_EDGES, center: npt.ArrayLike | None = None,
                   torque_scale: float | None = None,
                   tolerance: float = DEFAULT_TOLERANCE) -> GraspQuality:
    """Test 3-D force closure (6-D wrenches) and compute the Ferrari-Canny L1 epsilon.

    Two point contacts are never 3-D force closure (no force through both points has torque
    about the line joining them); three non-collinear contacts with friction can be.

    Args: as ``contact_wrenches``, and
        tolerance: margin by which the origin must be inside every facet [scaled wrench].
    """
    contacts = _check_contacts(contacts, Contact)
    tolerance = _check_scalar('tolerance', tolerance, positive=False, valid='finite and >= 0')
    wrenches, scale = _wrenches_3d(contacts, mu=mu, num_edges=num_edges, center=center,
                                   torque_scale=torque_scale)
    return _hull_quality(wrenches, num_contacts=len(contacts), tolerance=tolerance,
                         torque_scale=scale)


def evaluate_planar_grasp(contacts: Sequence[PlanarContact], *, mu: float = DEFAULT_MU,
                          center: npt.ArrayLike | None = None, torque_scale: float | None = None,
                          tolerance: float = DEFAULT_TOLERANCE) -> GraspQuality:
    """Test planar force closure (wrenches fx, fy, tz) and compute the L1 epsilon.

    Args: as ``evaluate_grasp``, with ``center`` (2,) [m]; each planar cone has 2 edges.
    """
    contacts = _check_contacts(contacts, PlanarContact)
    tolerance = _check_scalar('tolerance', tolerance, positive=False, valid='finite and >= 0')
    wrenches, scale = _wrenches_2d(contacts, mu=mu, center=center, torque_scale=torque_scale)
    return _hull_quality(wrenches, num_contacts=len(contacts), tolerance=tolerance,
                         torque_scale=scale)


def cylinder_contact(point: npt.ArrayLike, *, cylinder_center: npt.ArrayLike,
                     cylinder_axis: npt.ArrayLike, radius: float) -> Contact:
    """Return the contact on a cylinder's lateral surface nearest a point (ends ignored).

    The normal points from the surface toward the axis; the cone's tangent is the axis.

    Args:
        point: a point near the surface, e.g. a fingertip [m] (3,).
        cylinder_center: a point on the axis [m] (3,).
        cylinder_axis: the axis direction (3,), any non-zero length.
        radius: the cylinder's radius [m], > 0.
    """
    point_m = check_finite('point', point, shape=(3,))
    center = check_finite('cylinder_center', cylinder_center, shape=(3,))
    axis = _unit('cylinder_axis', cylinder_axis, 3)
    radius = _check_scalar('radius', radius, positive=True, valid='a finite length > 0 [m]')
    relative = point_m - center
    on_axis = center + axis * float(relative @ axis)
    radial = point_m - on_axis
    distance = float(np.linalg.norm(radial))
    if distance < _ZERO_NORM:
        raise InvalidInputError(
            f'point {point_m} lies on the cylinder axis, so the nearest surface point is '
            'undefined; give a point off the axis')
    outward = radial / distance
    return Contact(on_axis + radius * outward, -outward, axis)


def box_contact(point: npt.ArrayLike, *, box_center: npt.ArrayLike, R_world_box: npt.ArrayLike,
                box_size: npt.ArrayLike) -> Contact:
    """Return the contact on an oriented box's surface nearest a point.

    Inside the box the nearest face wins; outside, the face the point lies farthest beyond
    (near an edge or corner the contact is the nearest surface point, on that face). The
    normal is that face's inward normal; the cone's tangent is the next box axis.

    Args:
        point: a point near the surface [m] (3,).
        box_center: the box's centre [m] (3,).
        R_world_box: rotation (3, 3) whose columns are the box's axes in the point's frame.
        box_size: full edge lengths along the box's axes [m] (3,), all > 0.
    """
    point_m = check_finite('point', point, shape=(3,))
    center = check_finite('box_center', box_center, shape=(3,))
    rotation = check_finite('R_world_box', R_world_box, shape=(3, 3))
    if not np.allclose(rotation.T @ rotation, np.eye(3), atol=_ORTHONORMAL_ATOL) \
            or np.linalg.det(rotation) <= 0.0:
        raise InvalidInputError(f'R_world_box must be a rotation matrix, got {rotation}')
    half = check_finite('box_size', box_size, shape=(3,)) / 2.0
    if np.any(half <= 0.0):
        raise InvalidInputError(f'box_size must be positive [m], got {2.0 * half}')
    local = rotation.T @ (point_m - center)
    beyond = np.abs(local) - half
    inside = bool(np.all(beyond <= 0.0))
    axis = int(np.argmax(beyond))  # inside: least depth; outside: farthest beyond
    side = 1.0 if local[axis] >= 0.0 else -1.0
    surface = local.copy() if inside else np.clip(local, -half, half)
    surface[axis] = side * half[axis]
    normal = np.zeros(3)
    normal[axis] = -side
    tangent = np.zeros(3)
    tangent[(axis + 1) % 3] = 1.0
    return Contact(center + rotation @ surface, rotation @ normal, rotation @ tangent)
