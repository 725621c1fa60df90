"""Taubin quadric fits to many neighbourhoods at once, and the surface curvature they give.

A quadric f(q) = c . m(q), m = [1, x, y, z, x^2, y^2, z^2, xy, xz, yz], is fitted to each
neighbourhood by Taubin's method (G. Taubin, "Estimation of planar curves, surfaces and
nonplanar space curves defined by implicit equations", PAMI 1991): minimise
sum f^2 / sum |grad f|^2, the generalised eigenproblem M c = lambda N c with
M = sum m m^T and N = sum J^T J, J = dm/dq. All neighbourhoods are solved together: the
constant term is eliminated (N has no row for it), N is Cholesky-factored, and the smallest
eigenpair of the reduced 9x9 problem comes from one batched eigh.

The curvature at each sample comes from the quadric's shape operator at the sample projected
onto the surface: normal n = grad f / |grad f|, principal curvatures and directions from the
Hessian restricted to the tangent plane. A cylinder's axis is the direction of least
curvature.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ar601m_grasp.perception.vectors import cross

NUM_MONOMIALS = 10
_REGULARISATION = 1e-10  # relative ridge on N: planar patches make it nearly singular
_NEWTON_STEPS = 3  # projection of the sample onto its quadric
_MAX_PROJECTION = 0.5  # a projection farther than this (x the radius) is a failed fit
_MIN_GRADIENT = 1e-9
# |grad f| on the surface, for unit coefficients and coordinates in neighbourhood radii: a
# cylinder of radius R gives 2R / sqrt(2 + R^4) (0.2 at R = 10), a plane 1, and a double
# plane (z^2 - c, c ~ noise^2) 2 sqrt(c): below this the curvature is not to be trusted.
_MIN_CURVATURE_GRADIENT = 0.1


# Monomial index of the product of two of [1, x, y, z] (indices 0-3).
_PRODUCT = {(0, 0): 0, (0, 1): 1, (0, 2): 2, (0, 3): 3, (1, 1): 4, (2, 2): 5, (3, 3): 6,
            (1, 2): 7, (1, 3): 8, (2, 3): 9}


def _gradient_tensor() -> np.ndarray:
    """T (10, 10, 10) with N = T . sum(m): N's entries are linear in the moments of m."""
    # forms[k, a]: the linear form over [1, x, y, z] that is d m_a / d x_k.
    forms = np.zeros((3, NUM_MONOMIALS, 4))
    for k in range(3):
        forms[k, 1 + k, 0] = 1.0  # d x_k / d x_k
        forms[k, 4 + k, 1 + k] = 2.0  # d x_k^2 / d x_k
    for monomial, (i, j) in {7: (0, 1), 8: (0, 2), 9: (1, 2)}.items():  # xy, xz, yz
        forms[i, monomial, 1 + j] = 1.0
        forms[j, monomial, 1 + i] = 1.0
    tensor = np.zeros((NUM_MONOMIALS,) * 3)
    for i in range(4):
        for j in range(4):
            product = _PRODUCT[(min(i, j), max(i, j))]
            tensor[:, :, product] += np.einsum('ka,kb->ab', forms[:, :, i], forms[:, :, j])
    return tensor


_N_TENSOR = _gradient_tensor()
# (10, 100): N = (sum m) @ this, one BLAS product (einsum over the tensor is 10x slower).
_N_TENSOR_FLAT = np.ascontiguousarray(_N_TENSOR.reshape(NUM_MONOMIALS**2, NUM_MONOMIALS).T)


def monomials(q: np.ndarray) -> np.ndarray:
    """m(q) (..., 10) of points q (..., 3)."""
    x, y, z = q[..., 0], q[..., 1], q[..., 2]
    return np.stack([np.ones_like(x), x, y, z, x * x, y * y, z * z, x * y, x * z, y * z],
                    axis=-1)


def _monomials_transposed(q: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """m (S, 10, K) of q (S, K, 3), zero where weights (S, K) are 0; m[:, 0] = weights."""
    x, y, z = (np.where(weights > 0, q[..., axis], 0.0) for axis in range(3))
    m = np.empty((q.shape[0], NUM_MONOMIALS, q.shape[1]))
    m[:, 0] = weights > 0
    m[:, 1], m[:, 2], m[:, 3] = x, y, z
    for row, (a, b) in enumerate(((x, x), (y, y), (z, z), (x, y), (x, z), (y, z)), start=4):
        np.multiply(a, b, out=m[:, row])
    return m


def lower_triangular_inverse(L: np.ndarray) -> np.ndarray:
    """Inverses (S, n, n) of lower-triangular matrices L (S, n, n), by forward substitution.

    Vectorised over the batch: numpy's batched inv and eigh pay microseconds per matrix,
    n row operations on (S, n) arrays cost far less for thousands of small matrices.
    """
    n = L.shape[-1]
    X = np.zeros_like(L)
    for i in range(n):
        row = -np.einsum('sk,skj->sj', L[:, i, :i], X[:, :i, :]) if i else X[:, 0, :]
        row[:, i] += 1.0
        X[:, i, :] = row / L[:, i, i:i + 1]
    return X


def _dominant_eigenvectors(P: np.ndarray, squarings: int) -> np.ndarray:
    """Unit eigenvectors (S, n) of the largest eigenvalue of symmetric PSD matrices (S, n, n):
    P is squared repeatedly (power iteration of 2^squarings steps), then its largest column."""
    for _ in range(squarings):
        P = P / np.trace(P, axis1=1, axis2=2)[:, None, None]
        P = P @ P
    norms = np.linalg.norm(P, axis=1)
    column = np.take_along_axis(P, np.argmax(norms, axis=1)[:, None, None], axis=2)[..., 0]
    return column / np.linalg.norm(column, axis=1, keepdims=True)


_SQUARINGS = 7  # 128 power-iteration steps


def fit_quadrics_taubin(q: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Taubin quadric coefficients (S, 10), unit norm, of S padded neighbourhoods.

    Args:
        q: (S, K, 3) points of each neighbourhood, best centred and scaled to about unit size.
        weights: (S, K) 1 for a point, 0 for padding.

    The smallest eigenpair of M' b = lambda N b (M' = M with the constant term eliminated)
    is the largest of L^T M'^-1 L (N = L L^T), found by power iteration.
    """
    m = _monomials_transposed(q, weights)
    M = m @ np.swapaxes(m, 1, 2)
    N = (M[:, 0, :] @ _N_TENSOR_FLAT).reshape(-1, NUM_MONOMIALS, NUM_MONOMIALS)
    m00 = np.maximum(M[:, 0, 0], 1e-300)
    M_red = M[:, 1:, 1:] - M[:, 1:, :1] * M[:, :1, 1:] / m00[:, None, None]
    eye = np.eye(NUM_MONOMIALS - 1)
    L_N = np.linalg.cholesky(N[:, 1:, 1:] + _ridge(N[:, 1:, 1:]) * eye)
    L_M_inv = lower_triangular_inverse(np.linalg.cholesky(M_red + _ridge(M_red) * eye))
    G = L_M_inv @ L_N  # C^-1 = L_N^T M'^-1 L_N = G^T G
    y = _dominant_eigenvectors(np.swapaxes(G, 1, 2) @ G, _SQUARINGS)
    b = np.einsum('sji,sj->si', lower_triangular_inverse(L_N), y)  # b = L_N^-T y
    c0 = -np.einsum('si,si->s', M[:, 0, 1:], b) / m00
    coeffs = np.concatenate([c0[:, None], b], axis=1)
    return coeffs / np.linalg.norm(coeffs, axis=1, keepdims=True)


def _ridge(A: np.ndarray) -> np.ndarray:
    """A relative ridge (S, 1, 1) that keeps nearly singular PSD matrices factorable."""
    scale = np.trace(A, axis1=1, axis2=2) / A.shape[-1]
    return (_REGULARISATION * scale + 1e-300)[:, None, None]


def _value_gradient(coeffs: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    value = np.einsum('si,si->s', coeffs, monomials(q))
    c = coeffs
    x, y, z = q[:, 0], q[:, 1], q[:, 2]
    grad = np.stack([c[:, 1] + 2 * c[:, 4] * x + c[:, 7] * y + c[:, 8] * z,
                     c[:, 2] + 2 * c[:, 5] * y + c[:, 7] * x + c[:, 9] * z,
                     c[:, 3] + 2 * c[:, 6] * z + c[:, 8] * x + c[:, 9] * y], axis=1)
    return value, grad


def hessians(coeffs: np.ndarray) -> np.ndarray:
    """The constant Hessians (S, 3, 3) of quadrics (S, 10)."""
    c = coeffs
    return np.stack([np.stack([2 * c[:, 4], c[:, 7], c[:, 8]], axis=1),
                     np.stack([c[:, 7], 2 * c[:, 5], c[:, 9]], axis=1),
                     np.stack([c[:, 8], c[:, 9], 2 * c[:, 6]], axis=1)], axis=1)


@dataclass(frozen=True)
class SurfacePatches:
    """Local surface geometry at S samples, in the coordinates the quadrics were fitted in.

    point (S, 3): the sample projected onto its quadric; normal (S, 3) unit, sign arbitrary;
    curvature_max, curvature_min (S,): principal curvatures with |max| >= |min|, signed
    along normal; axis (S, 3): unit direction of the least curvature; valid (S,): the fit
    and its normal are sound; curvature_valid (S,): the curvatures are too (not a
    degenerate "double plane" fit of a flat patch, whose gradient vanishes on the data).
    """

    point: np.ndarray
    normal: np.ndarray
    curvature_max: np.ndarray
    curvature_min: np.ndarray
    axis: np.ndarray
    valid: np.ndarray
    curvature_valid: np.ndarray


def surface_patches(coeffs: np.ndarray) -> SurfacePatches:
    """Normals and principal curvatures of quadrics (S, 10) at the points nearest the origin."""
    q = np.zeros((len(coeffs), 3))
    for _ in range(_NEWTON_STEPS):
        value, grad = _value_gradient(coeffs, q)
        g2 = np.maximum(np.einsum('si,si->s', grad, grad), 1e-300)
        q = q - (value / g2)[:, None] * grad
    _, grad = _value_gradient(coeffs, q)
    g_norm = np.linalg.norm(grad, axis=1)
    normal = grad / np.maximum(g_norm, 1e-300)[:, None]
    # Tangent basis: t1 = the unit axis least aligned with n, made orthogonal.
    helper = np.eye(3)[np.argmin(np.abs(normal), axis=1)]
    t1 = helper - np.einsum('si,si->s', helper, normal)[:, None] * normal
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = cross(normal, t1)
    H = hessians(coeffs) / np.maximum(g_norm, 1e-300)[:, None, None]
    a = np.einsum('si,sij,sj->s', t1, H, t1)
    b = np.einsum('si,sij,sj->s', t1, H, t2)
    c = np.einsum('si,sij,sj->s', t2, H, t2)
    # Closed-form eigen of [[a, b], [b, c]]: theta is the direction of the larger eigenvalue.
    mean = (a + c) / 2
    half = np.hypot((a - c) / 2, b)
    theta = 0.5 * np.arctan2(2 * b, a - c)
    upper, lower = mean + half, mean - half
    dir_upper = np.cos(theta)[:, None] * t1 + np.sin(theta)[:, None] * t2
    dir_lower = cross(normal, dir_upper)
    upper_is_max = np.abs(upper) >= np.abs(lower)
    k_max = np.where(upper_is_max, upper, lower)
    k_min = np.where(upper_is_max, lower, upper)
    axis = np.where(upper_is_max[:, None], dir_lower, dir_upper)
    valid = (g_norm > _MIN_GRADIENT) & (np.linalg.norm(q, axis=1) < _MAX_PROJECTION)
    valid &= np.isfinite(k_max) & np.isfinite(k_min) & np.all(np.isfinite(axis), axis=1)
    curvature_valid = valid & (g_norm >= _MIN_CURVATURE_GRADIENT)
    return SurfacePatches(q, normal, k_max, k_min, axis, valid, curvature_valid)
