"""Point cloud checks and reductions: validation, workspace crop, voxel grid.

Points are (N, 3) x, y, z [m] in base_link; an organised (H, W, 3) cloud is accepted and
flattened, NaN marking pixels without a return.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ar601m_grasp.errors import PerceptionError

_XYZ = 3
_DENSE_CELLS_PER_POINT = 8  # bin on a dense grid when it has at most this many cells/point
_DENSE_MIN_CELLS = 1 << 16


def as_cloud_array(cloud) -> np.ndarray:
    """The cloud as an (N, 3) array of x, y, z [m] (a view where possible).

    Raises:
        PerceptionError: not a real-valued (N, 3) or (H, W, 3) array, or no points at all.
    """
    try:
        array = np.asarray(cloud)
    except (TypeError, ValueError) as exc:
        raise PerceptionError(
            f'a cloud must be an array of x, y, z [m], got {type(cloud).__name__}') from exc
    if array.dtype.kind not in 'fiu':
        raise PerceptionError(
            f'a cloud must hold real numbers (x, y, z [m]), got dtype {array.dtype}; '
            'unpack structured PointCloud2 fields first')
    if array.ndim not in (2, 3) or array.shape[-1] != _XYZ:
        raise PerceptionError(
            f'a cloud must have shape (N, 3) or (H, W, 3) of x, y, z [m], got {array.shape}; '
            'drop extra fields (rgb, intensity) first')
    flat = array.reshape(-1, _XYZ)
    if len(flat) == 0:
        raise PerceptionError('the cloud is empty: it has no points at all')
    return flat


def workspace_mask(columns: np.ndarray, *, lower, upper, max_range: float) -> np.ndarray:
    """Boolean (N,) of the points inside the box [lower, upper] (3,) [m] and within
    max_range [m] of the origin.

    Args:
        columns: (3, N) x, y, z rows (contiguous rows are read several times faster than
            the columns of an (N, 3) cloud).

    NaN and infinite points (pixels without a return) fail every comparison and drop out
    here, so a full frame is never copied point by point.
    """
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    x, y, z = columns
    # In place: one mask and one squared range, not a temporary per comparison and term.
    inside = x >= lo[0]
    for row, axis in ((x, 0), (y, 1), (z, 2)):
        if axis:
            inside &= row >= lo[axis]
        inside &= row <= hi[axis]
    corners = np.array(np.meshgrid(*zip(lo, hi, strict=True))).reshape(3, -1).T
    if np.max(np.einsum('ij,ij->i', corners, corners)) > max_range**2:
        squared = x * x
        squared += y * y
        squared += z * z
        inside &= squared <= max_range**2
    return inside


def check_some_finite(flat: np.ndarray) -> None:
    """Raise PerceptionError if no point of flat (N, 3) is finite."""
    if flat.dtype.kind == 'f' and not np.isfinite(flat).all(axis=1).any():
        raise PerceptionError(
            f'the cloud has no finite point: all {len(flat)} points are NaN or infinite')


def cap_points(mask: np.ndarray, max_points: int, rng: np.random.Generator) -> np.ndarray:
    """The mask (N,) with a random subset of max_points of its points if it has more."""
    index = np.flatnonzero(mask)
    if len(index) <= max_points:
        return mask
    capped = np.zeros_like(mask)
    capped[rng.choice(index, max_points, replace=False)] = True
    return capped


@dataclass(frozen=True)
class VoxelGrid:
    """Points reduced to one per occupied voxel cell (and label): the cell's mean.

    points (M, 3) [m], labels (M,) (the input's labels, each cell holds one), counts (M,) of
    input points per cell, and index (N,): the cell of each input point.
    """

    points: np.ndarray
    labels: np.ndarray
    counts: np.ndarray
    index: np.ndarray


def voxel_downsample(points: np.ndarray, voxel: float, labels: np.ndarray | None = None,
                     weights: np.ndarray | None = None) -> VoxelGrid:
    """Reduce points (N, 3) [m] to the mean of each voxel cell [m] (cells do not mix labels).

    Args:
        weights: (N,) point weights (e.g. the counts of an earlier, finer grid): the cells'
            means and counts are weighted by them.

    Deterministic: cells come out in the order of their integer keys. A compact cloud (few
    cells in its bounding box per point) is binned on a dense grid in O(N), others by sorting.
    """
    # Rows (3, N), contiguous: the per-axis passes below (cell, key, sums) read each
    # coordinate as one run instead of every third value, half the time of the (N, 3) form.
    return voxel_downsample_rows(np.ascontiguousarray(np.asarray(points).T),
                                 voxel, labels, weights)


def voxel_downsample_rows(rows: np.ndarray, voxel: float, labels: np.ndarray | None = None,
                          weights: np.ndarray | None = None) -> VoxelGrid:
    """voxel_downsample of points given as (3, N) x, y, z rows [m] (what the
    detector's frame passes hold: no transposed copy of them)."""
    if rows.shape[1] == 0:
        empty = np.empty(0, dtype=np.int64)
        return VoxelGrid(np.empty((0, _XYZ)), empty, empty, empty)
    cells = np.floor(rows / voxel).astype(np.int64)
    cells -= cells.min(axis=1)[:, None]
    span = cells.max(axis=1) + 1
    key = (cells[0] * span[1] + cells[1]) * span[2] + cells[2]
    num_keys = int(np.prod(span))
    if labels is not None:
        labels = np.asarray(labels, dtype=np.int64)
        label_span = int(labels.max()) - int(labels.min()) + 1
        key = key * label_span + (labels - labels.min())
        num_keys *= label_span
    if num_keys <= max(_DENSE_CELLS_PER_POINT * rows.shape[1], _DENSE_MIN_CELLS):
        occupancy = np.bincount(key, minlength=num_keys)
        # nonzero of a boolean array is 4x faster than of the int64 counts (measured: 0.2
        # against 0.8 ms for 280,000 keys): same indices.
        occupied = np.flatnonzero(occupancy != 0)
        remap = np.zeros(num_keys, dtype=np.int64)
        remap[occupied] = np.arange(len(occupied))
        index = remap[key]
        counts = occupancy[occupied]
    else:
        _, index, counts = np.unique(key, return_inverse=True, return_counts=True)
        index = index.reshape(-1)
    grid_labels = np.zeros(len(counts), dtype=np.int64)
    if labels is not None:
        grid_labels[index] = labels  # a cell holds one label only
    if weights is not None:
        weights = np.asarray(weights, dtype=np.float64)
        counts = np.bincount(index, weights=weights, minlength=len(counts))
        rows = rows * weights
    sums = np.stack([np.bincount(index, weights=row, minlength=len(counts)) for row in rows],
                    axis=1)
    return VoxelGrid(sums / counts[:, None], grid_labels, counts, index)
