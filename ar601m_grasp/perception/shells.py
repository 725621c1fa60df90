"""Cylindrical shells: circle fits across the curvature axis and the clearance test.

A shell is a short piece of cylinder at one sample: its axis from the quadric's direction of
least curvature, its centre and radius from a circle fitted to the neighbourhood projected
onto the plane across that axis (Taubin's circle fit, in Chernov's Newton form, batched).
A shell is a handle candidate when the ring just outside it (the "affordance gap") is
nearly empty and enough points lie inside it: a hand can get around it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ar601m_grasp.perception.neighbourhoods import TABLE_LABEL, Neighbourhoods, ScaleLevel
from ar601m_grasp.perception.quadric import SurfacePatches
from ar601m_grasp.perception.vectors import cross

_NEWTON_ITERATIONS = 20
_MIN_DETERMINANT = 1e-14


@dataclass(frozen=True, eq=False)
class ShellArray:
    """S cylindrical shells as arrays [m] in base_link.

    center (S, 3): on the axis, level with the sample; axis (S, 3) unit; radius (S,);
    half_length (S,): the shell covers center +/- half_length along the axis; rms (S,):
    circle fit residual; num_points (S,): points in the fitted neighbourhood; cluster (S,).
    """

    center: np.ndarray
    axis: np.ndarray
    radius: np.ndarray
    half_length: np.ndarray
    rms: np.ndarray
    num_points: np.ndarray
    cluster: np.ndarray

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            array = np.array(getattr(self, name))  # a private, read-only copy
            array.setflags(write=False)
            object.__setattr__(self, name, array)

    def __len__(self) -> int:
        return len(self.radius)

    @property
    def extent(self) -> np.ndarray:
        """(S,) length [m] of each shell along its axis."""
        return 2.0 * self.half_length

    def take(self, index) -> ShellArray:
        """The shells at index (a boolean mask or integer indices)."""
        return ShellArray(*(getattr(self, name)[index] for name in self.__dataclass_fields__))

    @staticmethod
    def concatenate(parts: list[ShellArray]) -> ShellArray:
        """All shells of parts, in order."""
        if not parts:
            return ShellArray(np.empty((0, 3)), np.empty((0, 3)), *(np.empty(0),) * 4,
                              np.empty(0, dtype=np.int64))
        return ShellArray(*(np.concatenate([getattr(p, name) for p in parts])
                            for name in ShellArray.__dataclass_fields__))


def fit_circles_taubin(u: np.ndarray, v: np.ndarray, weights: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Taubin circle fits to S padded 2D point sets (S, K) (N. Chernov, Circular and Linear
    Regression, 2010, CircleFitByTaubin): centre u, v (S,), radius (S,), rms residual (S,).

    Degenerate sets (collinear, fewer than 3 points) give a NaN radius.
    """
    count = np.maximum(weights.sum(axis=1), 1.0)
    mu = (u * weights).sum(axis=1) / count
    mv = (v * weights).sum(axis=1) / count
    x = (u - mu[:, None]) * weights
    y = (v - mv[:, None]) * weights
    z = x * x + y * y
    Mxx, Myy, Mxy = ((a * b).sum(axis=1) / count for a, b in ((x, x), (y, y), (x, y)))
    Mxz, Myz, Mzz = ((a * b).sum(axis=1) / count for a, b in ((x, z), (y, z), (z, z)))
    Mz = Mxx + Myy
    cov_xy = Mxx * Myy - Mxy * Mxy
    var_z = Mzz - Mz * Mz
    A3 = 4 * Mz
    A2 = -3 * Mz * Mz - Mzz
    A1 = var_z * Mz + 4 * cov_xy * Mz - Mxz * Mxz - Myz * Myz
    A0 = Mxz * (Mxz * Myy - Myz * Mxy) + Myz * (Myz * Mxx - Mxz * Mxy) - var_z * cov_xy
    root = np.zeros_like(Mz)
    value = A0.copy()
    active = np.ones(len(Mz), dtype=bool)
    with np.errstate(divide='ignore', invalid='ignore'):
        for _ in range(_NEWTON_ITERATIONS):
            slope = A1 + root * (2 * A2 + root * 3 * A3)
            new_root = root - value / slope
            new_value = A0 + new_root * (A1 + new_root * (A2 + new_root * A3))
            step_ok = active & np.isfinite(new_root) & (np.abs(new_value) <= np.abs(value))
            root = np.where(step_ok, new_root, root)
            value = np.where(step_ok, new_value, value)
            active = step_ok
            if not active.any():  # every root has converged (or stalled)
                break
        det = root * root - root * Mz + cov_xy
        det = np.where(np.abs(det) > _MIN_DETERMINANT * np.maximum(Mz * Mz, 1e-300), det,
                       np.nan)
        cu = (Mxz * (Myy - root) - Myz * Mxy) / det / 2
        cv = (Myz * (Mxx - root) - Mxz * Mxy) / det / 2
        radius = np.sqrt(cu * cu + cv * cv + Mz)
        residual = (np.hypot(x - cu[:, None], y - cv[:, None]) - radius[:, None]) * weights
        rms = np.sqrt((residual * residual).sum(axis=1) / count)
    radius = np.where(weights.sum(axis=1) >= 3, radius, np.nan)
    return cu + mu, cv + mv, radius, rms


def fit_shells(neighbourhoods: Neighbourhoods, patches: SurfacePatches, centres: np.ndarray,
               clusters: np.ndarray) -> ShellArray:
    """Shells of S samples: circle fits across each patch's axis.

    Args:
        neighbourhoods: the samples' neighbourhoods (local, scaled coordinates).
        patches: the quadric geometry fitted to the same neighbourhoods.
        centres: (S, 3) [m] the samples (the neighbourhoods' origins).
        clusters: (S,) the samples' cluster labels.
    """
    axis, normal = patches.axis, patches.normal
    e1 = normal - np.einsum('si,si->s', normal, axis)[:, None] * axis
    e1 /= np.maximum(np.linalg.norm(e1, axis=1, keepdims=True), 1e-300)
    e2 = cross(axis, e1)
    q, w = neighbourhoods.local, neighbourhoods.weights
    u = np.einsum('ski,si->sk', q, e1)
    v = np.einsum('ski,si->sk', q, e2)
    cu, cv, radius, rms = fit_circles_taubin(u, v, w)
    rho = np.broadcast_to(np.asarray(neighbourhoods.radius, dtype=np.float64), radius.shape)
    center = centres + rho[:, None] * (cu[:, None] * e1 + cv[:, None] * e2)
    return ShellArray(center, axis, radius * rho, rho, rms * rho, neighbourhoods.count,
                      clusters)


def clearance(shells: ShellArray, level: ScaleLevel, *, gap: float, step: float,
              max_growth: float, max_gap_points: int, min_inner_points: int,
              table_exempt: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which shells a hand can get around: (clear (S,), inner (S,), in_gap (S,) counts).

    Over the shell's length, the points of the level (every object and the table near them)
    are counted inside the radius r_k and in the ring (r_k, r_k + gap], for
    r_k = r, r + step, ... r + max_growth (the growth absorbs depth noise and thin walls);
    a shell is clear if some r_k has at most max_gap_points in the ring and at least
    min_inner_points inside. The counts returned are those of the first clear r_k (else r).
    Shells marked in table_exempt (S,) do not count the table's points (TABLE_LABEL).
    """
    rule = _ClearanceRule(gap, step, max_growth, max_gap_points, min_inner_points)
    shell, excess, on_table = _shell_points(shells, level, rule)
    if table_exempt is not None:
        keep = ~(table_exempt[shell] & on_table)
        shell, excess = shell[keep], excess[keep]
    return rule.apply(shell, excess, len(shells))


def clearance_with_exemption(shells: ShellArray, level: ScaleLevel, *, gap: float,
                             step: float, max_growth: float, max_gap_points: int,
                             min_inner_points: int, table_exempt: np.ndarray
                             ) -> tuple[np.ndarray, np.ndarray]:
    """clearance() twice from one search of the level: (clear (S,) counting every point,
    clear (S,) with the shells marked in table_exempt (S,) ignoring the table's points)."""
    clear, exempt = clearance_of_levels(
        [shells], [level], gap=gap, step=step, max_growth=max_growth,
        max_gap_points=max_gap_points, min_inner_points=min_inner_points,
        table_exempt_by_level=[table_exempt])
    assert exempt is not None  # given an exemption, it gives both
    return clear[0], exempt[0]


def clearance_of_levels(shells_by_level: list[ShellArray], levels: list[ScaleLevel], *,
                        gap: float, step: float, max_growth: float, max_gap_points: int,
                        min_inner_points: int,
                        table_exempt_by_level: list[np.ndarray] | None = None
                        ) -> tuple[list[np.ndarray], list[np.ndarray] | None]:
    """clearance_with_exemption on each level's shells (clearance() if
    table_exempt_by_level is None), counted for all levels at once: (clear per level,
    clear with the exemption per level, or None). The counts are each shell's own, so they
    are those of a call per level; one call pays numpy's per-call cost of the growth steps
    once instead of once per level."""
    rule = _ClearanceRule(gap, step, max_growth, max_gap_points, min_inner_points)
    found = [_shell_points(s, level, rule) for s, level in zip(shells_by_level, levels,
                                                               strict=True)]
    sizes = [len(s) for s in shells_by_level]
    starts = np.cumsum([0, *sizes])
    shell = np.concatenate([np.zeros(0, dtype=np.int64),
                            *(f[0] + start for f, start in zip(found, starts, strict=False))])
    excess = np.concatenate([np.zeros(0), *(f[1] for f in found)])
    on_table = np.concatenate([np.zeros(0, dtype=bool), *(f[2] for f in found)])
    total = int(starts[-1])
    clear, _, _ = rule.apply(shell, excess, total)

    def split(values: np.ndarray) -> list[np.ndarray]:
        return [values[a:b] for a, b in zip(starts[:-1], starts[1:], strict=True)]

    if table_exempt_by_level is None:
        return split(clear), None
    table_exempt = np.concatenate([np.zeros(0, dtype=bool), *table_exempt_by_level])
    exempt = clear.copy()
    if table_exempt.any():
        mine = table_exempt[shell] & ~on_table
        exempt_clear, _, _ = rule.apply(shell[mine], excess[mine], total)
        exempt[table_exempt] = exempt_clear[table_exempt]
    return split(clear), split(exempt)


@dataclass(frozen=True)
class _ClearanceRule:
    """clearance()'s thresholds: ring width [m], growth step and maximum [m], counts."""

    gap: float
    step: float
    max_growth: float
    max_gap_points: int
    min_inner_points: int

    @property
    def steps(self) -> int:
        return int(np.floor(self.max_growth / self.step + 1e-9)) + 1

    @property
    def reach(self) -> float:
        """[m] beyond the shell's radius: farther points are in no ring."""
        return (self.steps - 1) * self.step + self.gap

    def apply(self, shell: np.ndarray, excess: np.ndarray, S: int
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(clear, inner, in_gap) of S shells from their points' radial excess [m] over
        the shell radius (shell (P,) indices, excess (P,)).

        Each point's first growth step that holds it inside (excess <= k step) and in its
        ring or inside (excess <= k step + gap) come from one binary search of the steps'
        radii (the same float comparisons as one pass per step); the counts of every
        shell and step from one bincount each: two passes over the P points instead of
        seven per step (P is 100,000-200,000 on a real scan's shells).
        """
        steps = self.steps
        growths = [k * self.step for k in range(steps)]
        inside_from = np.searchsorted(np.array(growths), excess, side='left')
        covered_from = np.searchsorted(np.array([g + self.gap for g in growths]), excess,
                                       side='left')

        def counts_by_step(first_step: np.ndarray) -> np.ndarray:
            """(S, steps): the points of each shell that count at each step (from their
            first one on; steps means never)."""
            table = np.bincount(shell * (steps + 1) + first_step,
                                minlength=S * (steps + 1)).reshape(S, steps + 1)
            return np.cumsum(table[:, :steps], axis=1)

        inner_by_step = counts_by_step(inside_from)
        ring_by_step = counts_by_step(covered_from) - inner_by_step  # inside implies covered
        clear = np.zeros(S, dtype=bool)
        inner_out, gap_out = np.zeros(S, dtype=np.int64), np.zeros(S, dtype=np.int64)
        for k in range(steps):
            inner, ring = inner_by_step[:, k], ring_by_step[:, k]
            ok = (ring <= self.max_gap_points) & (inner >= self.min_inner_points) & ~clear
            first = ok | ((k == 0) & ~clear)
            inner_out[first], gap_out[first] = inner[first], ring[first]
            clear |= ok
        return clear, inner_out, gap_out


def _shell_points(shells: ShellArray, level: ScaleLevel, rule: _ClearanceRule
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The level's points over each shell's length and within its radius plus rule.reach:
    shell index (P,), radial excess over the shell's radius [m] (P,), on the table (P,)."""
    if len(shells) == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, np.zeros(0), np.zeros(0, dtype=bool)
    reach = np.hypot(shells.radius + rule.reach, shells.half_length)
    pairs = cKDTree(shells.center).sparse_distance_matrix(
        level.tree, float(reach.max()), output_type='ndarray')
    # The fields one by one: selecting them is cheaper than selecting the structured rows.
    shell, index, distance = pairs['i'], pairs['j'], pairs['v']
    near = distance <= reach[shell]
    shell, index, distance = shell[near].astype(np.int64), index[near].astype(np.int64), \
        distance[near]
    d = level.points[index]
    d -= shells.center[shell]
    axial = np.einsum('ij,ij->i', d, shells.axis[shell])
    radial = np.sqrt(np.maximum(distance**2 - axial**2, 0.0))
    excess = radial - shells.radius[shell]
    # Points beyond the widest ring never count: dropped once, not at every growth step.
    keep = (np.abs(axial) <= shells.half_length[shell]) & (excess <= rule.reach)
    return shell[keep], excess[keep], level.labels[index[keep]] == TABLE_LABEL
