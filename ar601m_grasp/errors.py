"""The package's exception hierarchy: every failure names what was wrong and what is valid."""


# |R^T R - I|, |det R - 1| and the last row's deviation from 0 0 0 1 accepted in a rigid
# transform computed in float64.
RIGID_TOLERANCE = 1e-6


class GraspError(Exception):
    """Base class of every error this package raises on purpose."""


class InvalidInputError(GraspError, ValueError):
    """An argument has the wrong shape, type, value or frame."""


class UrdfError(GraspError):
    """A URDF file is missing, malformed, or lacks a joint or frame we need."""


class UnreachableError(GraspError):
    """A pose lies outside what the arm can reach (IK found no solution within budget)."""


class EmptyRegionError(UnreachableError):
    """No table pose of an object lies in its reachable region (sim.reachability): there is
    no pose to draw, whatever the grasp search would do."""


class PlanningError(GraspError):
    """No collision-free motion was found within the time allowed."""


class PerceptionError(GraspError):
    """A point cloud could not be processed (empty, all NaN, wrong fields, unknown frame)."""


class SimulationError(GraspError):
    """The simulator could not load, place or execute what was asked."""


def check_finite(name: str, value, *, shape: tuple[int, ...] | None = None,
                 max_abs: float | None = None, max_size: int | None = None):
    """``value`` as a float64 array; InvalidInputError if it holds NaN/inf, is misshaped,
    holds an element larger than ``max_abs`` in magnitude or more than ``max_size`` elements.

    Args:
        name: the argument's name, for the message.
        value: anything numpy can turn into a float array.
        shape: the required shape; -1 in a position accepts any length there.
        max_abs: the largest magnitude accepted (None: any finite value). Finite is not
            enough where values are squared, summed or divided by small steps: 1e200 squared
            overflows to inf.
        max_size: the most elements accepted (None: any number), checked before converting.
    """
    import numpy as np

    if max_size is not None:
        # len() of a flat sequence (a message's array field) costs nothing; an array knows.
        size = value.size if isinstance(value, np.ndarray) else (
            len(value) if hasattr(value, '__len__') else 1)
        if size > max_size:
            raise InvalidInputError(f'{name} has {size} elements; at most {max_size} accepted')
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InvalidInputError(f'{name} must be numeric, got {value!r}') from exc
    if shape is not None:
        ok = array.ndim == len(shape) and all(
            want in (-1, got) for want, got in zip(shape, array.shape))
        if not ok:
            raise InvalidInputError(f'{name} must have shape {shape}, got {array.shape}')
    if not np.all(np.isfinite(array)):
        raise InvalidInputError(f'{name} contains NaN or infinite values: {array}')
    if max_abs is not None and array.size and float(np.abs(array).max()) > max_abs:
        raise InvalidInputError(f'{name} must lie within [-{max_abs:g}, {max_abs:g}], got '
                                f'{array}')
    return array


def check_rigid(name: str, value):
    """``value`` as a float64 (4, 4) rigid transform (orthonormal rotation, det +1, last row
    0 0 0 1, each within RIGID_TOLERANCE); InvalidInputError saying what is wrong otherwise.
    The array is ``value`` itself when that is already a float64 array (copy it to keep it)."""
    import numpy as np

    T = check_finite(name, value, shape=(4, 4))
    R = T[:3, :3]
    error = max(float(np.abs(R.T @ R - np.eye(3)).max()), abs(float(np.linalg.det(R)) - 1.0),
                float(np.abs(T[3] - (0.0, 0.0, 0.0, 1.0)).max()))
    if error > RIGID_TOLERANCE:
        raise InvalidInputError(f'{name} must be a rigid transform (orthonormal rotation, det '
                                f'+1, last row 0 0 0 1; off by {error:.3g} > '
                                f'{RIGID_TOLERANCE:g}), got {np.round(T, 4).tolist()}')
    return T
