"""The one-call builder (outline -> scaled -> half -> gmsh prism layers): half domains, data-relative
outlines, compartments, layer and argument validation, and build times on the 48 h half disc.

gmsh's own mesh (geometry, order, tags, quality) is tested in test_mesh_gmsh.py.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from morphofold.datadir import resolve_data_path
from morphofold.mesh import (
    MeshInputError,
    build_outline_mesh,
    compartment_rule,
    normalize_layers,
    reference_jacobian_determinants,
)
from morphofold.physics.prism import GAUSS_WEIGHTS

DISC = "tissuefolding/outlines/48hrDiscSymmetricOutline"  # relative to the data directory


@pytest.fixture(scope="module")
def disc(tf_data):
    return tf_data / "outlines" / "48hrDiscSymmetricOutline"


def _volume_um3(mesh) -> float:
    det = reference_jacobian_determinants(mesh.positions_um, mesh.elements)  # (E, Q)
    return float((det @ GAUSS_WEIGHTS).sum())


# --- half domain ---------------------------------------------------------------------------
def test_half_ellipse_mesh_area_symmetry_and_corner_tags():
    a, b, h = 10.0, 6.0, 0.5
    mesh = build_outline_mesh(
        "ellipse", length_x_um=2 * a, width_y_um=2 * b, target_side_um=h, half_domain=True, layers=[("t", 2.0, 1)]
    )
    y = mesh.positions_um[:, 1]
    assert y.min() == 0.0
    sym = mesh.node_on_symmetry_line
    np.testing.assert_array_equal(sym, y == 0.0)  # symmetry nodes at y = 0, and only those
    # 2 * a / h = 40 pieces on the cut: 41 nodes per level, 2 levels
    assert sym.sum() == 2 * 41
    area = _volume_um3(mesh) / 2.0
    assert area == pytest.approx(0.5 * np.pi * a * b, rel=1e-3)
    # the two ends of the cut are on both lines; the inside of the cut is not circumference
    both = sym & mesh.node_on_circumference
    assert both.sum() == 2 * 2
    np.testing.assert_array_equal(np.sort(np.abs(mesh.positions_um[both, 0])), [a, a, a, a])
    r = np.hypot(mesh.positions_um[:, 0] / a, y / b)
    circ = mesh.node_on_circumference
    assert np.all(r[circ] > 1 - 1e-3) and np.all(r[~circ] < 1 - 1e-3)


def test_full_and_half_disc_bounding_boxes(tf_data):
    # the builder resolves a data-relative name the same way as the tf_data fixture
    assert resolve_data_path(DISC) == (tf_data / "outlines" / "48hrDiscSymmetricOutline").resolve()
    full = build_outline_mesh(DISC, length_x_um=84.0, width_y_um=46.0, target_side_um=2.0, layers=[("t", 1.0, 1)])
    half = build_outline_mesh(
        DISC, length_x_um=84.0, width_y_um=46.0, target_side_um=2.0, half_domain=True, layers=[("t", 1.0, 1)]
    )
    lo, hi = full.positions_um.min(axis=0), full.positions_um.max(axis=0)
    assert tuple(lo) == (-42.0, -23.0, 0.0) and tuple(hi) == (42.0, 23.0, 1.0)
    lo, hi = half.positions_um.min(axis=0), half.positions_um.max(axis=0)
    assert tuple(lo) == (-42.0, 0.0, 0.0) and tuple(hi) == (42.0, 23.0, 1.0)
    assert _volume_um3(half) == pytest.approx(0.5 * _volume_um3(full), rel=2e-3)


# --- compartments --------------------------------------------------------------------------
def test_default_single_compartment():
    mesh = build_outline_mesh("circle", length_x_um=4.0, width_y_um=4.0, target_side_um=1.0, layers=[("t", 1.0, 1)])
    assert mesh.compartment_names == ("tissue",)
    assert np.all(mesh.element_compartment == 0)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ([], "at least one"),
        ([("a", 0.5), ("b", 0.4), ("c", 1.0)], r"compartments\[1\] \('b'\): upper bound 0.4 must be greater"),
        ([("a", 0.5), ("b", 0.9)], r"compartments\[1\] \('b'\): the last upper bound must be >= 1"),
        ([("a", 1.0), ("b", 2.0)], r"compartments\[0\] \('a'\): upper bound 1 >= 1 leaves"),
        ([("a", 0.5), ("a", 1.0)], "unique, repeated: a"),
        ([("", 1.0)], "non-empty string"),
        ([("a", "x")], "must be a number"),
        ([("a", 0.5, 3)], r"compartments\[0\]: expected a \(name, x_rel_upper_bound\) pair"),
        ("pouch", "expected a list"),
    ],
)
def test_compartment_rule_validation(spec, message):
    with pytest.raises(MeshInputError, match=message):
        compartment_rule(spec)


# --- layer validation ----------------------------------------------------------------------
@pytest.mark.parametrize(
    ("layers", "message"),
    [
        ([], "non-empty list"),
        ([("a", -1.0, 1)], r"layers\[0\] \('a'\): thickness_um must be a positive number"),
        ([("a", 1.0, 0)], r"layers\[0\] \('a'\): rows must be an integer >= 1"),
        ([("a", 1.0, 1.5)], "rows must be an integer"),
        ([("a", 1.0, 1), ("a", 2.0, 1)], "unique, repeated: a"),
        ([("a",)], r"layers\[0\]: expected \(name, thickness_um, rows\)"),
    ],
)
def test_layer_validation(layers, message):
    with pytest.raises(MeshInputError, match=message):
        normalize_layers(layers)
    with pytest.raises(MeshInputError, match=message):  # the builder checks before meshing
        build_outline_mesh("rectangle", length_x_um=2.0, width_y_um=1.0, target_side_um=0.5, layers=layers)


def test_builder_rejects_bad_outline_argument():
    with pytest.raises(MeshInputError, match="expected an Outline"):
        build_outline_mesh(3, length_x_um=1.0, width_y_um=1.0, target_side_um=0.5)
    with pytest.raises(FileNotFoundError, match="no_such_outline"):
        build_outline_mesh("no_such_outline", length_x_um=1.0, width_y_um=1.0, target_side_um=0.5)
    with pytest.raises(MeshInputError, match="target_side_um must be a positive"):
        build_outline_mesh("ellipse", length_x_um=1.0, width_y_um=1.0, target_side_um=0.0)


def test_the_removed_generator_argument_is_refused():
    # Triangle and the generator choice are gone (issue 12): a caller passing it learns at once
    with pytest.raises(TypeError, match="generator"):
        build_outline_mesh("circle", length_x_um=2.0, width_y_um=2.0, target_side_um=0.5, generator="triangle")


# --- speed: the 48 h half wing disc --------------------------------------------------------
def _build_disc(disc, h):
    return build_outline_mesh(
        disc,
        length_x_um=84.0,
        width_y_um=46.0,
        target_side_um=h,
        half_domain=True,
        compartments=[("notum", 0.3), ("hinge", 0.5), ("pouch", 1.0)],
    )


def test_half_wing_disc_12k_prisms_builds_fast(disc):
    _build_disc(disc, 2.0)  # warm imports and caches
    t0 = time.perf_counter()
    mesh = _build_disc(disc, 1.1)
    elapsed = time.perf_counter() - t0
    assert 11_000 < mesh.num_elements < 13_500  # measured 11 872
    assert elapsed < 2.0, f"{mesh.num_elements} prisms took {elapsed:.2f} s"  # measured 0.96 s (2 busy cores)
    assert set(np.unique(mesh.element_compartment)) == {0, 1, 2}


def test_half_wing_disc_200k_prisms_builds_in_time(disc):
    t0 = time.perf_counter()
    mesh = _build_disc(disc, 1.1 / 4)
    elapsed = time.perf_counter() - t0
    assert 180_000 < mesh.num_elements < 215_000  # measured 191 492
    assert elapsed < 30.0, f"{mesh.num_elements} prisms took {elapsed:.2f} s"  # measured 12 s (2 busy cores)
