"""Verification 1: prism shape functions and the 6-point Gauss rule (Supplementary Tables 1-2)."""

import numpy as np
import pytest

from morphofold.bespoke.elasticity import reference_geometry
from morphofold.physics.prism import (
    GAUSS_WEIGHTS,
    NODE_PARAMETRIC_COORDINATES,
    shape_function_gradients_np,
    shape_functions_np,
)

rng = np.random.default_rng(1)


def random_parametric_points(n):
    u = rng.random((n, 2))
    flip = u.sum(1) > 1
    u[flip] = 1 - u[flip]
    return np.column_stack([u, rng.uniform(-1, 1, n)])


def test_shape_functions_partition_of_unity_and_nodal_delta():
    p = random_parametric_points(200)
    assert np.allclose(shape_functions_np(p).sum(axis=1), 1.0, atol=1e-15)
    assert np.allclose(shape_function_gradients_np(p).sum(axis=1), 0.0, atol=1e-15)
    assert np.allclose(shape_functions_np(NODE_PARAMETRIC_COORDINATES), np.eye(6), atol=1e-15)


def test_shape_function_gradients_equal_finite_differences():
    p = random_parametric_points(20)
    h = 1e-6
    fd = np.stack(
        [(shape_functions_np(p + h * e) - shape_functions_np(p - h * e)) / (2 * h) for e in np.eye(3)], axis=-1
    )
    assert np.allclose(shape_function_gradients_np(p), fd, atol=1e-9)


def test_gauss_rule_weights_and_linear_reproduction():
    assert GAUSS_WEIGHTS.sum() == pytest.approx(1.0, abs=1e-15)  # reference volume 1/2 * 2
    # x = sum N_a X_a reproduces the affine map exactly at every point
    A = rng.normal(size=(3, 3))
    X = NODE_PARAMETRIC_COORDINATES @ A.T
    p = random_parametric_points(10)
    assert np.allclose(shape_functions_np(p) @ X, p @ A.T, atol=1e-14)


def _exact_volume(X):
    """Volume of a prism with bilinear lateral faces by a high-order collapsed Gauss rule."""
    g, w = np.polynomial.legendre.leggauss(8)
    # Duffy map of the triangle: xi = (1+u)/2, eta = (1-xi)(1+v)/2
    pts, wts = [], []
    for ui, wu in zip(g, w):
        for vi, wv in zip(g, w):
            for zi, wz in zip(g, w):
                xi = 0.5 * (1 + ui)
                eta = (1 - xi) * 0.5 * (1 + vi)
                pts.append((xi, eta, zi))
                wts.append(wu * wv * wz * 0.25 * (1 - xi))
    pts, wts = np.array(pts), np.array(wts)
    dN = shape_function_gradients_np(pts)
    J = np.einsum("qai,aj->qji", dN, X)
    return np.sum(wts * np.linalg.det(J))


@pytest.mark.parametrize("seed", range(5))
def test_gauss_rule_integrates_distorted_prism_volume_exactly(seed):
    r = np.random.default_rng(seed)
    X = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1.0]])
    X = X + 0.25 * r.uniform(-1, 1, X.shape)  # non-planar quads, tilted, tapered
    geom = reference_geometry(X, np.arange(6)[None])
    assert geom.element_volumes_um3[0] == pytest.approx(_exact_volume(X), rel=1e-13)


def test_volume_of_right_prism_is_area_times_height():
    X = np.array([[0, 0, 0], [3, 0, 0], [0, 2, 0], [0, 0, 5], [3, 0, 5], [0, 2, 5.0]])
    geom = reference_geometry(X, np.arange(6)[None])
    assert geom.element_volumes_um3[0] == pytest.approx(0.5 * 3 * 2 * 5, rel=1e-14)
    assert np.all(geom.quadrature_volumes_um3 > 0)
