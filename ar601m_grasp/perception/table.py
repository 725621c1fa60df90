"""The table plane (a seeded, vectorised RANSAC) and the objects on it (DBSCAN clusters).

Our own RANSAC rather than open3d's segment_plane: open3d draws from a global random state,
and we want the same cloud and seed to give the same plane. It only tries planes that are
nearly horizontal in base_link (z up), so a large box face or a wall is never taken for the
table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ar601m_grasp.perception.cloud import voxel_downsample
from ar601m_grasp.perception.neighbourhoods import build_tree
from ar601m_grasp.perception.vectors import cross

_UP = np.array([0.0, 0.0, 1.0])
_PLANE_REFITS = 2  # least-squares refits on the inliers after the RANSAC winner
_CELLS_PER_DISTANCE = 2.0  # clustering grid: two cells per DBSCAN distance


@dataclass(frozen=True)
class TablePlane:
    """A plane n . p + offset = 0 with unit normal n (3,) pointing up; num_inliers of the
    points it was fitted to lie on it."""

    normal: np.ndarray
    offset: float
    num_inliers: int

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed height [m] of points (N, 3) above the plane (NaN for NaN points)."""
        return self.height_of_columns(points.T)

    def height_of_columns(self, columns: np.ndarray) -> np.ndarray:
        """Signed height [m] of points given as (3, N) x, y, z rows."""
        n = self.normal
        return columns[0] * n[0] + columns[1] * n[1] + (columns[2] * n[2] + self.offset)


def _fit_plane(points: np.ndarray) -> tuple[np.ndarray, float]:
    center = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - center, full_matrices=False)
    normal = vt[-1] if vt[-1] @ _UP >= 0 else -vt[-1]
    return normal, float(-normal @ center)


def fit_table_plane(points: np.ndarray, *, distance: float, iterations: int,
                    sample_points: int, max_tilt_deg: float, min_fraction: float,
                    rng: np.random.Generator) -> TablePlane | None:
    """The dominant near-horizontal plane of points (N, 3) [m], or None if there is none.

    Args:
        distance: inlier distance [m].
        iterations: plane hypotheses (random point triples), all scored at once.
        sample_points: hypotheses are scored on this many random points.
        max_tilt_deg: largest angle between the plane normal and z [deg].
        min_fraction: least inlier fraction of the scored points for a table.
        rng: random source of the subset and the triples.
    """
    if len(points) < 3:
        return None
    subset = points if len(points) <= sample_points else points[
        rng.choice(len(points), sample_points, replace=False)]
    triples = subset[rng.integers(0, len(subset), size=(iterations, 3))]
    normals = cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    norms = np.linalg.norm(normals, axis=1)
    normals = normals / np.where(norms > 0, norms, 1.0)[:, None]
    normals *= np.where(normals @ _UP < 0, -1.0, 1.0)[:, None]
    ok = (norms > 0) & (normals @ _UP >= math.cos(math.radians(max_tilt_deg)))
    if not np.any(ok):
        return None
    normals = normals[ok]
    offsets = -np.einsum('ij,ij->i', normals, triples[ok, 0])
    # Three products of columns, not matmul (BLAS threads stall on a busy machine for a
    # product this shape) nor einsum (twice the time, measured: 0.54 against 1.06 ms for
    # 2,000 points x 100 planes); the distances agree to 1e-17 m.
    distances = subset[:, 0:1] * normals[:, 0]
    distances += subset[:, 1:2] * normals[:, 1]
    distances += subset[:, 2:3] * normals[:, 2]
    distances += offsets
    scores = np.count_nonzero(np.abs(distances, out=distances) <= distance, axis=0)
    best = int(np.argmax(scores))
    normal, offset = normals[best], float(offsets[best])
    for _ in range(_PLANE_REFITS):
        inliers = np.abs(subset @ normal + offset) <= distance
        if np.count_nonzero(inliers) < 3:
            return None
        normal, offset = _fit_plane(subset[inliers])
    count = int(np.count_nonzero(np.abs(subset @ normal + offset) <= distance))
    tilt_ok = normal @ _UP >= math.cos(math.radians(max_tilt_deg))
    if count < min_fraction * len(subset) or not tilt_ok:
        return None
    return TablePlane(normal, offset, count)


def cluster_points(points: np.ndarray, *, distance: float, min_neighbours: int,
                   min_points: int) -> np.ndarray:
    """DBSCAN cluster labels (N,) of points (N, 3) [m]: 0, 1, ... largest first, -1 noise.

    Args:
        distance: neighbour distance [m] (DBSCAN's eps).
        min_neighbours: core points have at least this many neighbours, themselves included.
        min_points: smaller clusters become noise.
    """
    n = len(points)
    labels = np.full(n, -1, dtype=np.int64)
    if n == 0:
        return labels
    pairs = build_tree(points).query_pairs(distance, output_type='ndarray')
    # The pairs' two columns, contiguous: each is read several times below.
    first, second = np.ascontiguousarray(pairs[:, 0]), np.ascontiguousarray(pairs[:, 1])
    degree = np.bincount(first, minlength=n) + np.bincount(second, minlength=n) + 1
    core = degree >= min_neighbours
    core_first, core_second = core[first], core[second]
    both = core_first & core_second
    graph = coo_matrix((np.ones(np.count_nonzero(both)), (first[both], second[both])),
                       shape=(n, n))
    _, component = connected_components(graph, directed=False)
    labels[core] = component[core]
    # Border points join the core neighbour of smallest label (deterministic).
    border = np.full(n, np.iinfo(np.int64).max)
    for core_a, core_b, a, b in ((core_first, core_second, first, second),
                                 (core_second, core_first, second, first)):
        link = core_a & ~core_b
        np.minimum.at(border, b[link], component[a[link]])
    attach = ~core & (border < np.iinfo(np.int64).max)
    labels[attach] = border[attach]
    # Relabel by size, largest first; ties by the lowest point index.
    found = labels >= 0
    ids, first, sizes = np.unique(labels[found], return_index=True, return_counts=True)
    first_index = np.flatnonzero(found)[first]
    order = np.lexsort((first_index, -sizes))
    keep = sizes[order] >= min_points
    remap = np.full(int(ids.max()) + 1 if len(ids) else 0, -1, dtype=np.int64)
    remap[ids[order][keep]] = np.arange(np.count_nonzero(keep))
    labels[found] = remap[labels[found]]
    return labels


def cluster_on_grid(points: np.ndarray, *, distance: float, min_neighbours: int,
                    min_points: int) -> np.ndarray:
    """DBSCAN labels (N,) of points (N, 3) [m], computed on a grid of distance / 2 cells.

    The coarse grid keeps the neighbour pairs few (a dozen per cell on a surface) whatever
    the input's density; each point takes its cell's label. Labels 0, 1, ... by size
    (points of the input), largest first; -1 for noise and clusters under min_points.
    """
    if len(points) == 0:
        return np.empty(0, dtype=np.int64)
    grid = voxel_downsample(points, distance / _CELLS_PER_DISTANCE)
    cell_labels = cluster_points(grid.points, distance=distance, min_neighbours=min_neighbours,
                                 min_points=1)
    labels = cell_labels[grid.index]
    found = labels >= 0
    if not found.any():
        return labels
    sizes = np.bincount(labels[found])
    order = np.lexsort((np.arange(len(sizes)), -sizes))
    remap = np.full(len(sizes), -1, dtype=np.int64)
    big = order[sizes[order] >= min_points]
    remap[big] = np.arange(len(big))
    labels[found] = remap[labels[found]]
    return labels
