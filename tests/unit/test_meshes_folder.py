"""meshes/: the project's own contours and small mesh are what meshes/make_meshes.py writes, the
contours read as TissueFolding outlines, and a contour file meshes like the generated shape."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import meshio
import numpy as np
import pytest

from morphofold.demos import apical_area_um2
from morphofold.mesh import build_outline_mesh
from morphofold.mesh.outline import read_outline

MESHES = Path(__file__).resolve().parents[2] / "meshes"


def make_meshes():
    spec = importlib.util.spec_from_file_location("make_meshes", MESHES / "make_meshes.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_regenerating_gives_the_same_files(tmp_path):
    make_meshes().write_all(tmp_path)
    for name in ("contours/ellipse_84x46um", "contours/rectangle_84x46um"):
        assert (tmp_path / name).read_text() == (MESHES / name).read_text(), name
    new, kept = meshio.read(tmp_path / "small_disc.vtu"), meshio.read(MESHES / "small_disc.vtu")
    np.testing.assert_array_equal(new.points, kept.points)
    np.testing.assert_array_equal(new.cells_dict["wedge"], kept.cells_dict["wedge"])
    for key in ("layer", "placement"):
        np.testing.assert_array_equal(new.cell_data[key][0], kept.cell_data[key][0])


def test_small_disc_is_a_half_disc_of_positive_prisms():
    mesh = meshio.read(MESHES / "small_disc.vtu")
    x, wedges = mesh.points, mesh.cells_dict["wedge"]
    assert x[:, 1].min() == 0.0 and x[:, 2].max() == pytest.approx(12.5)  # half y >= 0, 12.5 µm thick
    assert np.ptp(x[:, 0]) == pytest.approx(84.0) and x[:, 1].max() == pytest.approx(23.0)
    # every wedge: its two triangles one above the other, all turning the same way (none inverted)
    a, b, c, top = x[wedges[:, 0]], x[wedges[:, 1]], x[wedges[:, 2]], x[wedges[:, 3:]].mean(axis=1)
    signed = np.einsum("ij,ij->i", np.cross(b - a, c - a), top - a)  # (E,) 2 x triangle area x row height
    assert np.all(np.abs(signed) > 1.0) and (np.all(signed < 0) or np.all(signed > 0))


@pytest.mark.parametrize(("file", "shape"), [("ellipse_84x46um", "ellipse"), ("rectangle_84x46um", "rectangle")])
def test_contour_file_meshes_like_the_generated_shape(file, shape):
    outline = read_outline(MESHES / "contours" / file)
    assert outline.points.shape[0] == int((MESHES / "contours" / file).read_text().split()[0])
    kw = dict(length_x_um=84.0, width_y_um=46.0, target_side_um=4.0, half_domain=True)
    from_file, generated = build_outline_mesh(MESHES / "contours" / file, **kw), build_outline_mesh(shape, **kw)
    assert from_file.num_elements == generated.num_elements
    area = apical_area_um2(from_file, from_file.positions_um)
    assert area == pytest.approx(apical_area_um2(generated, generated.positions_um), rel=1e-3)
    half = np.pi * 42.0 * 23.0 / 2 if shape == "ellipse" else 84.0 * 23.0  # µm², the half domain
    assert area == pytest.approx(half, rel=5e-3)  # the boundary resampled at 4 µm cuts a little off
    np.testing.assert_allclose(from_file.positions_um.min(axis=0), generated.positions_um.min(axis=0), atol=1e-9)
    np.testing.assert_allclose(from_file.positions_um.max(axis=0), generated.positions_um.max(axis=0), atol=1e-9)


def test_readme_mesh_example_gives_the_prisms_it_says(monkeypatch):
    import re
    import tomllib

    from morphofold.config import scenario_from_dict
    from morphofold.simulation.runner import check_scenario

    block = re.search(r"```toml\n(.*?)```", (MESHES / "README.md").read_text(), flags=re.S).group(1)
    monkeypatch.chdir(MESHES.parent)  # the README's outline path is from the repository root
    check = check_scenario(scenario_from_dict({"scenario": {"name": "readme"}, **tomllib.loads(block)}, "meshes/README.md"))
    assert check.num_elements == 462
