"""Pictures: the midline section geometry, the fold depth, and the figures' labels and files."""

from __future__ import annotations

import numpy as np
import pytest

from morphofold.mesh import build_outline_mesh
from morphofold.plot.tissue import (
    fold_depth_um,
    midline_profile,
    plot_timeline,
    plot_tissue,
    save_figure,
    save_tissue_picture,
)

LENGTH, WIDTH, THICK = 20.0, 10.0, 4.0


@pytest.fixture(scope="module", params=[True, False], ids=["half", "whole"])
def mesh(request):
    return build_outline_mesh(
        "rectangle", length_x_um=LENGTH, width_y_um=WIDTH, target_side_um=2.0,
        layers=[("lower", 1.0, 1), ("upper", 3.0, 2)], half_domain=request.param,
    )


def polygon_area(p: np.ndarray) -> float:
    x, z = p[:, 0], p[:, 1]
    return 0.5 * abs(np.dot(x, np.roll(z, -1)) - np.dot(z, np.roll(x, -1)))


def test_reference_section_is_the_whole_rectangle(mesh):
    prof = midline_profile(mesh)
    np.testing.assert_allclose(prof.apical_z_um, THICK, atol=1e-12)
    np.testing.assert_allclose(prof.basal_z_um, 0.0, atol=1e-12)
    assert prof.apical_x_um.min() == pytest.approx(-LENGTH / 2) and prof.apical_x_um.max() == pytest.approx(LENGTH / 2)
    assert np.all(np.diff(prof.apical_x_um) > 0)
    # the section pieces tile the LENGTH x THICK rectangle, each in its layer
    assert sum(polygon_area(p) for p in prof.polygons_xz_um) == pytest.approx(LENGTH * THICK, rel=1e-9)
    lower = sum(polygon_area(p) for p, k in zip(prof.polygons_xz_um, prof.polygon_layers) if k == 0)
    assert lower == pytest.approx(LENGTH * 1.0, rel=1e-9)
    assert fold_depth_um(prof) == 0.0


def dent(mesh, depth: float, width: float = 3.0) -> np.ndarray:
    x = mesh.positions_um.copy()
    x[:, 2] -= depth * np.exp(-((x[:, 0] - 2.0) / width) ** 2)
    return x


def test_fold_depth_of_a_dent_a_dome_and_a_tilt(mesh):
    assert fold_depth_um(midline_profile(mesh, dent(mesh, 3.0))) == pytest.approx(3.0, abs=0.3)
    assert fold_depth_um(midline_profile(mesh, dent(mesh, -3.0))) == pytest.approx(0.0, abs=1e-12)
    tilted = mesh.positions_um + np.outer(mesh.positions_um[:, 0], [0.0, 0.0, 0.3])
    assert fold_depth_um(midline_profile(mesh, tilted)) == pytest.approx(0.0, abs=1e-9)
    assert fold_depth_um(np.array([5.0, 1.0, 4.0, 0.0, 6.0])) == pytest.approx(5.0)  # deepest trough


def test_tissue_figure_labels_and_mirror(mesh):
    x = dent(mesh, 2.0)
    fig = plot_tissue(mesh, x, time_s=7200.0, name="dent")
    top, section, bar = fig.axes[0], fig.axes[1], fig.axes[2]
    assert "t = 2.00 h" in fig._suptitle.get_text() and "dent" in fig._suptitle.get_text()
    assert "µm" in top.get_xlabel() and "µm" in top.get_ylabel() and "µm" in section.get_ylabel()
    assert bar.get_ylabel() == "apical height z (µm)"
    apical_triangles = int(mesh.element_has_exposed_apical_face.sum())
    drawn = top.collections[0]._triangulation.triangles.shape[0]
    half = bool(np.any(mesh.node_on_symmetry_line))
    assert drawn == (2 if half else 1) * apical_triangles  # a half domain is shown whole
    assert ("mirror" in top.get_title()) == half
    # equal scale: one µm is as long along x as along y / z in both views
    for ax in (top, section):
        bbox = ax.get_position()
        w, h = fig.get_size_inches()
        sx = bbox.width * w / np.ptp(ax.get_xlim())
        sy = bbox.height * h / np.ptp(ax.get_ylim())
        assert sx == pytest.approx(sy, rel=1e-6)


def test_field_colouring(mesh):
    values = np.linspace(0.0, 5.0, mesh.num_elements)
    fig = plot_tissue(mesh, cell_values=values, cell_label="von Mises stress (Pa)")
    assert fig.axes[2].get_ylabel() == "von Mises stress (Pa)"


def test_pictures_are_written_atomically(tmp_path, mesh):
    path = save_tissue_picture(tmp_path / "pictures" / "t.png", mesh, dent(mesh, 1.0), time_s=0.0)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    fig = plot_timeline(mesh, [(0.0, mesh.positions_um), (3600.0, dent(mesh, 1.0)), (7200.0, dent(mesh, 2.0))], name="d")
    assert len(fig.axes) == 3 and "t = 1.00 h" in [t.get_text() for t in fig.axes[1].texts]
    save_figure(fig, tmp_path / "pictures" / "timeline.png")
    assert sorted(p.name for p in (tmp_path / "pictures").iterdir()) == ["t.png", "timeline.png"]  # no temporaries
    assert type(fig.canvas).__name__ == "FigureCanvasAgg"
