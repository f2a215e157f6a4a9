"""The DOLFINx 0.5 compatibility layer: a morphofold prism mesh becomes a DOLFINx mesh whose
UFL-integrated volume, node positions and input indices match the bespoke mesh exactly."""

from __future__ import annotations

import dolfinx  # noqa: E402
import numpy as np
import pytest
import ufl  # noqa: E402

from morphofold.fenicsx import dolfinx_compat as compat  # first: DOLFINx with its libraries kept local
from morphofold.mesh import build_outline_mesh  # noqa: E402
from morphofold.mesh.prism_mesh import reference_jacobian_determinants  # noqa: E402
from morphofold.physics.prism import GAUSS_WEIGHTS  # noqa: E402


@pytest.fixture(scope="module")
def disc():
    return build_outline_mesh("ellipse", length_x_um=20.0, width_y_um=12.0, target_side_um=3.0,
                              layers=[("columnar", 4.0, 2)], half_domain=True)


def test_version_is_the_one_the_calls_are_written_for():
    compat.check_version()
    assert compat.DOLFINX_VERSION.startswith("0.5.")


def test_prism_mesh_volume_and_positions_match(disc):
    mesh = compat.create_prism_mesh(disc.positions_um, disc.elements)
    assert mesh.topology.cell_type == dolfinx.mesh.CellType.prism
    num_cells = mesh.topology.index_map(3).size_local
    assert num_cells == disc.num_elements  # serial: every cell local
    # geometry nodes keep their positions; input indices say which input node each one is
    ids = compat.input_node_indices(mesh)
    assert sorted(ids.tolist()) == list(range(disc.num_nodes))
    np.testing.assert_array_equal(mesh.geometry.x[:, :3], disc.positions_um[ids])
    cells = compat.original_cell_indices(mesh)
    assert sorted(cells[:num_cells].tolist()) == list(range(disc.num_elements))
    # the UFL volume (degree 4: exact for the prisms' det J) equals the 6-point rule's volume
    volume = dolfinx.fem.assemble_scalar(dolfinx.fem.form(1.0 * ufl.dx(domain=mesh, metadata={"quadrature_degree": 4})))
    det = reference_jacobian_determinants(disc.positions_um, disc.elements)  # (E, 6) at the Gauss points
    expected = float(np.sum(det * GAUSS_WEIGHTS))
    assert volume == pytest.approx(expected, rel=1e-12)
    assert volume > 0


def test_vector_p1_space_has_three_dofs_per_node(disc):
    mesh = compat.create_prism_mesh(disc.positions_um, disc.elements)
    V = compat.vector_p1_space(mesh)
    assert V.dofmap.index_map.size_local * V.dofmap.index_map_bs == disc.num_dofs


def test_importing_dolfinx_through_compat_keeps_dlopen_flags_and_pyvista_renders():
    """DOLFINx 0.5 leaves RTLD_GLOBAL set; without the compat module's restore, VTK's first
    scalar bar after a DOLFINx import aborted the process (std::bad_alloc in std::regex). In a
    subprocess, since the failure is an abort."""
    import subprocess
    import sys

    code = """
import sys
before = sys.getdlopenflags()
from morphofold.fenicsx import dolfinx_compat
assert sys.getdlopenflags() == before, (before, sys.getdlopenflags())
from morphofold.plot.views3d import TissueRenderer  # noqa: F401  (sets up off-screen VTK)
import pyvista as pv
p = pv.Plotter(off_screen=True, window_size=(120, 90))
p.add_mesh(pv.Sphere(), scalars=pv.Sphere().points[:, 2], show_scalar_bar=True)
img = p.screenshot(return_img=True)
print("rendered", img.shape[0], img.shape[1], float(img.std()) > 1.0)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "rendered 90 120 True"
