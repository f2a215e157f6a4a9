"""3D pictures (``morphofold.plot.views3d``, pyvista off screen): the wedge grid, the midline cut,
each view's picture, one camera and scalar range over a time series, the GIF, and a reference
image of the default demo's final state.

The reference image ``tests/reference_images/default_final.png`` (and the final positions it
draws, ``default_final_positions.npz``) are made by
``tests/reference_images/make_reference_images.py``; run it again after a deliberate change of
the pictures and look at the PNG.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv  # noqa: E402

from morphofold.io.vtk import VTK_WEDGE_ORDER, installed_vtk_wedge_order
from morphofold.mesh import build_outline_mesh
from morphofold.mesh.prism_mesh import NodeSurface
from morphofold.plot.views3d import (
    FIELDS,
    VIEWS,
    TissueRenderer,
    ViewSpec,
    field_values,
    midline_cut,
    prism_grid,
    save_animation,
    save_png,
    save_tissue_picture,
)

LENGTH, WIDTH, THICK = 20.0, 10.0, 4.0
SMALL = (320, 200)  # pixels of one view in these tests
REFERENCE_DIR = Path(__file__).resolve().parents[1] / "reference_images"
# Mean absolute difference (0-255 per channel) a picture of the same state may show against the
# reference. Measured here (Mesa llvmpipe 22.3, VTK 9.7): the same state 0.0; the same state
# with VTK's anti-aliasing on (SSAA, supersampling the whole picture: a stand-in for a renderer
# that draws edges differently) 1.55; the fold at 90 % of its depth 0.96, at 80 % 1.74, at half
# its depth 4.4, the flat start 14.6.
REFERENCE_TOLERANCE = 2.0


@pytest.fixture(scope="module", params=[True, False], ids=["half", "whole"])
def mesh(request):
    return build_outline_mesh(
        "rectangle", length_x_um=LENGTH, width_y_um=WIDTH, target_side_um=2.0,
        layers=[("lower", 1.0, 1), ("upper", 3.0, 2)], half_domain=request.param,
    )


def dent(mesh, depth: float, width: float = 3.0) -> np.ndarray:
    x = mesh.positions_um.copy()
    x[:, 2] -= depth * np.exp(-((x[:, 0] - 2.0) / width) ** 2)
    return x


def fake_cell_data(mesh) -> dict[str, np.ndarray]:
    centre_x = mesh.positions_um[mesh.elements].mean(axis=1)[:, 0]  # (E,)
    strain = np.zeros((mesh.num_elements, 3, 3))
    strain[:, 0, 0] = 0.05 * np.sin(centre_x / 3.0)
    strain[:, 1, 1] = -0.02 * np.cos(centre_x / 4.0)
    return {"von_mises": 100.0 + 50.0 * np.cos(centre_x / 2.0), "growth_det": 1.0 + 0.01 * (centre_x + 10.0),
            "elastic_strain": strain.reshape(-1, 9)}


def distinct_colours(image: np.ndarray) -> int:
    return len(np.unique(image.reshape(-1, 3), axis=0))


def assert_not_blank(image: np.ndarray, *, size: tuple[int, int]) -> None:
    assert image.shape == (size[1], size[0], 3) and image.dtype == np.uint8
    assert image.std() > 15.0  # a blank (one-colour) picture has 0
    assert distinct_colours(image) > 40  # shading and a colour map, not a few flat fills


def test_wedge_grid_has_positive_volumes_summing_to_the_slab(mesh):
    grid = prism_grid(mesh)
    volume = np.asarray(grid.compute_cell_sizes(length=False, area=False).cell_data["Volume"])
    assert np.all(volume > 0)
    extent = np.ptp(mesh.positions_um, axis=0)
    assert volume.sum() == pytest.approx(extent[0] * extent[1] * THICK, rel=1e-9)
    # the other of VTK's two wedge orders turns every wedge inside out
    other = VTK_WEDGE_ORDER if np.array_equal(installed_vtk_wedge_order(), np.arange(6)) else np.arange(6)
    wrong = pv.UnstructuredGrid({pv.CellType.WEDGE: mesh.elements[:, other]}, mesh.positions_um)
    assert np.all(np.asarray(wrong.compute_cell_sizes(length=False, area=False).cell_data["Volume"]) < 0)


def test_midline_cut_tiles_the_section_by_layer(mesh):
    poly, on_cut, layer = midline_cut(mesh)
    area = np.asarray(poly.compute_cell_sizes(length=False, volume=False).cell_data["Area"])
    assert area[on_cut].sum() == pytest.approx(LENGTH * THICK, rel=1e-9)
    assert area[on_cut & (layer == 0)].sum() == pytest.approx(LENGTH * 1.0, rel=1e-9)
    assert area[on_cut & (layer == 1)].sum() == pytest.approx(LENGTH * 3.0, rel=1e-9)
    # a material cut: after a dent the cut follows the dented tissue, its deepest apical point
    # 3 µm lower at x = 2 µm
    poly, on_cut, _ = midline_cut(mesh, dent(mesh, 3.0))
    z = np.asarray(poly.points)[:, 2]
    assert z.max() == pytest.approx(THICK, abs=0.2) and z.min() == pytest.approx(-3.0, abs=0.1)


@pytest.mark.parametrize("field", sorted(FIELDS))
def test_field_values(mesh, field):
    values = field_values(mesh, dent(mesh, 1.0), fake_cell_data(mesh), field)
    assert values.shape == ((mesh.num_nodes,) if field == "height" else (mesh.num_elements,))
    spec = ViewSpec.from_states(mesh, [(dent(mesh, 1.0), fake_cell_data(mesh))], field=field)
    lo, hi = spec.clim
    assert lo < hi
    if FIELDS[field].symmetric:
        assert lo == pytest.approx(-hi)


def test_a_missing_field_is_named(mesh):
    with pytest.raises(ValueError, match="'von_mises' needs the element data 'von_mises'"):
        field_values(mesh, mesh.positions_um, {}, "von_mises")
    with pytest.raises(ValueError, match="unknown picture field 'speed'"):
        ViewSpec.from_states(mesh, [(mesh.positions_um, None)], field="speed")


def test_each_view_is_a_picture_of_the_asked_size(mesh):
    x = dent(mesh, 2.0)
    fold = np.where(np.abs(mesh.positions_um[mesh.elements].mean(axis=1)[:, 0] - 2.0) < 2.0, 0, -1)
    spec = ViewSpec.from_states(mesh, [(x, fake_cell_data(mesh))], field="von_mises", window_size=SMALL)
    with TissueRenderer(mesh, spec) as renderer:
        images = {v: renderer.image(v, x, fake_cell_data(mesh), time_s=3600.0, name="dent", element_fold=fold)
                  for v in VIEWS}
        with pytest.raises(ValueError, match="needs element_fold"):
            renderer.image("folds", x)
    for view, image in images.items():
        assert_not_blank(image, size=SMALL)
    # four different pictures, not one picture grabbed four times
    for a in VIEWS:
        for b in VIEWS:
            if a < b:
                assert np.abs(images[a].astype(int) - images[b].astype(int)).mean() > 5.0


def test_a_half_mesh_is_drawn_with_its_mirror_image(mesh):
    spec = ViewSpec.from_states(mesh, [(mesh.positions_um, None)])
    half = bool(np.any(mesh.node_on_symmetry_line))
    assert spec.mirror == half
    assert spec.bounds[2] == pytest.approx(-WIDTH / 2) and spec.bounds[3] == pytest.approx(WIDTH / 2)


def test_a_time_series_has_one_camera_and_one_scalar_range(mesh):
    depths = (0.0, 1.0, 3.0)
    states = [(dent(mesh, d), None) for d in depths]
    spec = ViewSpec.from_states(mesh, states, window_size=SMALL)
    apical = mesh.node_surface == NodeSurface.APICAL
    z_all = np.concatenate([x[apical, 2] for x, _ in states])
    assert spec.clim == (pytest.approx(z_all.min()), pytest.approx(z_all.max()))
    # each frame alone would have had another range: the flat one 0.5 µm around 4 µm
    assert ViewSpec.from_states(mesh, states[:1]).clim == pytest.approx((3.75, 4.25))
    ranges, cameras, images = [], [], []
    with TissueRenderer(mesh, spec) as renderer:
        for x, _ in states:
            images.append(renderer.image("apical", x, time_s=0.0))
            p = renderer._plotter
            (bar,) = p.scalar_bars.values()
            ranges.append(tuple(bar.GetLookupTable().GetRange()))
            cameras.append((tuple(p.camera.position), p.camera.parallel_scale))
    assert ranges[0] == ranges[1] == ranges[2] == pytest.approx(spec.clim, abs=0)
    assert cameras[0] == cameras[1] == cameras[2]
    # the same camera and range, a deepening dent: the pictures change from frame to frame
    assert np.abs(images[2].astype(int) - images[0].astype(int)).mean() > 1.0


def test_covers_and_union(mesh):
    flat = ViewSpec.from_states(mesh, [(mesh.positions_um, None)])
    deep = ViewSpec.from_states(mesh, [(dent(mesh, 3.0), None)])
    assert flat.covers(mesh, mesh.positions_um) and not flat.covers(mesh, dent(mesh, 3.0))
    both = flat.union(deep)
    assert both.covers(mesh, mesh.positions_um) and both.covers(mesh, dent(mesh, 3.0))
    # the union of the two ranges: the flat state's own range is 0.5 µm wide around 4 µm
    assert both.clim == (deep.clim[0], flat.clim[1]) == (pytest.approx(1.0, abs=0.05), pytest.approx(4.25))
    assert both.bounds == ViewSpec.from_states(mesh, [(mesh.positions_um, None), (dent(mesh, 3.0), None)]).bounds


def test_widened_to_changes_only_what_a_state_leaves(mesh):
    flat = ViewSpec.from_states(mesh, [(mesh.positions_um, None)])
    lifted = ViewSpec.from_states(mesh, [(mesh.positions_um + [0.0, 0.0, 0.1], None)])  # 0.1 µm higher
    grown = ViewSpec.from_states(mesh, [(mesh.positions_um * [1.5, 1.0, 1.0], None)])  # longer, same heights
    wide = flat.widened_to(grown)
    assert wide.clim == flat.clim and wide.basal_clim == flat.basal_clim  # heights fit: kept
    assert wide.bounds[0] == pytest.approx(-1.5 * LENGTH / 2) and wide.bounds[1] == pytest.approx(1.5 * LENGTH / 2)
    assert wide.widened_to(flat) == wide  # a state inside changes nothing
    higher = flat.widened_to(lifted)
    assert higher.clim == pytest.approx((3.75, 4.35)) and higher.bounds[5] == pytest.approx(THICK + 0.1)


def test_tissue_picture_and_animation_files(mesh, tmp_path):
    from PIL import Image

    import morphofold

    assert morphofold.save_tissue_picture is save_tissue_picture  # the public name draws in 3D
    path = save_tissue_picture(tmp_path / "pics" / "t.png", mesh, dent(mesh, 1.0), time_s=0.0,
                               window_size=SMALL)
    with Image.open(path) as img:
        assert img.size == (2 * SMALL[0], 2 * SMALL[1])  # three views, two per row
    states = [(3600.0 * k, dent(mesh, d), None) for k, d in enumerate((0.0, 1.5, 3.0))]
    gif = save_animation(tmp_path / "a.gif", mesh, states, window_size=SMALL)
    with Image.open(gif) as img:
        assert img.n_frames == 3 and img.size == SMALL
        frames = []
        for k in range(3):
            img.seek(k)
            frames.append(np.asarray(img.convert("RGB")).astype(int))
    assert np.abs(frames[2] - frames[0]).mean() > 1.0
    with pytest.raises(ValueError, match="GIF"):
        save_animation(tmp_path / "a.mp4", mesh, states)


def _reference_module():
    spec = importlib.util.spec_from_file_location("make_reference_images",
                                                  REFERENCE_DIR / "make_reference_images.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def mean_abs_difference(a: np.ndarray, b: np.ndarray) -> float:
    assert a.shape == b.shape
    return float(np.abs(a.astype(int) - b.astype(int)).mean())


def test_the_default_demo_final_state_matches_its_reference_image():
    from PIL import Image

    ref = _reference_module()
    mesh = ref.default_mesh()
    final = np.load(ref.POSITIONS)["positions_um"].astype(float)
    with Image.open(ref.IMAGE) as img:
        reference = np.asarray(img.convert("RGB"))
    image = ref.render(mesh, final)
    assert_not_blank(image, size=(2 * ref.VIEW_PIXELS[0], ref.VIEW_PIXELS[1]))
    assert mean_abs_difference(image, reference) < REFERENCE_TOLERANCE
    # the comparison can fail: a fold half as deep, and the flat start, are other pictures
    half_way = mesh.positions_um + 0.5 * (final - mesh.positions_um)
    assert mean_abs_difference(ref.render(mesh, half_way), reference) > REFERENCE_TOLERANCE
    assert mean_abs_difference(ref.render(mesh, mesh.positions_um), reference) > 2 * REFERENCE_TOLERANCE


def test_save_png_is_atomic_and_round_trips(tmp_path):
    from PIL import Image

    image = (np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3) * 10)
    path = save_png(image, tmp_path / "sub" / "x.png")
    assert [p.name for p in path.parent.iterdir()] == ["x.png"]
    with Image.open(path) as img:
        np.testing.assert_array_equal(np.asarray(img), image)
