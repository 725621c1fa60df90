"""Scale levels: the object cloud on voxel grids whose cell grows with the neighbourhood.

A neighbourhood of radius rho on a level whose cell is rho / points_per_radius holds about
pi points_per_radius^2 points on a flat patch, whatever rho is: the cost of a fit and the
meaning of a point count stay the same at every scale, and coarse cells average the depth
noise of the many raw points they hold (a large radius needs that, to see a small curvature).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ar601m_grasp.perception.cloud import voxel_downsample

TABLE_LABEL = -1  # table points near objects: they count in the clearance test only


# Points per KD-tree leaf: a level is queried for 64 neighbours at a time, and leaves of 32
# build and search (k = 64) about 10 % faster than scipy's 16 (measured on the synthetic
# frame's levels); the neighbours found are the same, exact at any leaf size.
_LEAF_SIZE = 32


def build_tree(points: np.ndarray) -> cKDTree:
    """A KD-tree for a level's few queries: unbalanced and uncompacted nodes build about
    twice as fast (median splits and bounding-box shrinking are not worth it here)."""
    return cKDTree(points, leafsize=_LEAF_SIZE, balanced_tree=False, compact_nodes=False)


@dataclass(frozen=True)
class ScaleLevel:
    """Points (M, 3) [m] on a voxel grid, their cluster labels (M,), weights (M,) (raw
    points per cell), a KD-tree over them, and the neighbourhood radius [m] and cell [m]
    the grid is made for."""

    radius: float
    voxel: float
    points: np.ndarray
    labels: np.ndarray
    weights: np.ndarray
    tree: cKDTree


def build_level(points: np.ndarray, labels: np.ndarray, weights: np.ndarray, *,
                radius: float, points_per_radius: float, min_voxel: float) -> ScaleLevel:
    """The level of neighbourhood radius [m] from finer points (N, 3) weighted by counts.

    The cell is radius / points_per_radius, but never finer than min_voxel [m] (the finer
    grid's cell): below it the points are used as they are. Coarser levels can be built from
    finer ones (means of weighted means are means), which keeps each build small.
    """
    voxel = radius / points_per_radius
    if voxel <= min_voxel * (1 + 1e-9):
        return ScaleLevel(radius, min_voxel, points, labels, weights, build_tree(points))
    grid = voxel_downsample(points, voxel, labels, weights)
    return ScaleLevel(radius, voxel, grid.points, grid.labels, grid.counts,
                      build_tree(grid.points))


def level_radii(radius_min: float, radius_max: float, ratio: float) -> np.ndarray:
    """Geometric sequence of radii [m] from radius_min to radius_max (both included)."""
    steps = max(1, math.ceil(math.log(radius_max / radius_min) / math.log(ratio) - 1e-9))
    return radius_min * (radius_max / radius_min) ** (np.arange(steps + 1) / steps)


@dataclass(frozen=True)
class Neighbourhoods:
    """Padded neighbourhoods of S centres on one level, or on several (concatenate).

    local (S, K, 3): (point - centre) / radius, zero where padded; weights (S, K): 1 for a
    point, 0 for padding; count (S,): points per neighbourhood; radius [m] of the level, or
    (S,) the level of each neighbourhood.
    """

    local: np.ndarray
    weights: np.ndarray
    count: np.ndarray
    radius: float | np.ndarray

    @staticmethod
    def concatenate(parts: list[Neighbourhoods]) -> Neighbourhoods:
        """The neighbourhoods of several levels as one batch (radius (S,)): the fits that
        follow are per neighbourhood, and one call for all levels pays numpy's per-call
        cost once (it is most of a small level's time)."""
        k = max(p.local.shape[1] for p in parts)
        pad = [k - p.local.shape[1] for p in parts]  # a level with fewer than K points
        return Neighbourhoods(
            np.concatenate([np.pad(p.local, ((0, 0), (0, n), (0, 0))) if n else p.local
                            for p, n in zip(parts, pad, strict=True)]),
            np.concatenate([np.pad(p.weights, ((0, 0), (0, n))) if n else p.weights
                            for p, n in zip(parts, pad, strict=True)]),
            np.concatenate([p.count for p in parts]),
            np.concatenate([np.full(len(p.count), p.radius, dtype=np.float64)
                            for p in parts]))


def gather(level: ScaleLevel, centres: np.ndarray, labels: np.ndarray, *,
           max_neighbours: int) -> Neighbourhoods:
    """The nearest max_neighbours points within the level's radius of each centre (S, 3) [m]
    that carry the centre's cluster label (S,)."""
    k = max(1, min(max_neighbours, len(level.points)))
    dist, index = level.tree.query(centres, k=k, distance_upper_bound=level.radius)
    if k == 1:
        dist, index = dist[:, None], index[:, None]
    # A missing neighbour has index len(points): take's clip reads the last point for it,
    # and found drops it. In-place arithmetic and zeroing by a product (0 x a coordinate is
    # +-0) instead of a masked assignment: a third less time, the same values.
    found = index < len(level.points)
    same = found & (np.take(level.labels, index, mode='clip') == labels[:, None])
    local = np.take(level.points, index, axis=0, mode='clip')
    local -= centres[:, None, :]
    local /= level.radius
    local *= same[..., None]
    weights = same.astype(np.float64)
    return Neighbourhoods(local, weights, np.count_nonzero(same, axis=1), level.radius)
