"""Contact and the layers on the FEniCSx engine (issue 13): packing forces and Jacobian blocks in
the SNES callbacks equal the bespoke engine's; adhesion/collapse bindings through the
prolongation P, rebuilt only when the binding set changes; two MPI ranks with masters and
slaves on different ranks give the serial positions; the compiled forms hold only elasticity
whatever the scene; ECM and actin layers get their own DG0 moduli."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
from jacobian_checks import central_difference_jacobian  # noqa: E402
from mpi_contact_scene import binding_scene, packing_scene  # noqa: E402

from morphofold.bespoke.engine import BespokeEngine  # noqa: E402
from morphofold.config.schema.contact import ContactSection  # noqa: E402
from morphofold.fenicsx import dolfinx_compat  # noqa: F401,E402  (DOLFINx through the compat module)
from morphofold.fenicsx.engine import FenicsxEngine  # noqa: E402

# through the compat module: a plain `import dolfinx` makes its libraries RTLD_GLOBAL and
# breaks pyvista later in the same process (morphofold/fenicsx/dolfinx_compat.py)
from morphofold.mpi_launch import mpirun_command, mpirun_environment  # noqa: E402
from tests.contact_meshes import facing_slab_engines, facing_slabs  # noqa: E402

HERE = Path(__file__).resolve().parent


def _pair_system():
    return facing_slab_engines(0.3, ContactSection(packing={"force_per_volume_pa_per_um": 200.0}))


def test_packing_residual_and_jacobian_equal_the_bespoke_engine_and_the_derivative():
    mesh, bespoke, fenicsx = _pair_system()
    fg = np.tile(np.eye(3), (mesh.num_elements, 1, 1))
    problem = bespoke.substep_system(mesh.positions_um, fg, 60.0)
    system = fenicsx.substep_system(mesh.positions_um, fg, 60.0)
    assert system.packing.num_pairs == problem.packing.num_pairs >= 6
    red = problem.reduced
    x0 = red.enforce(mesh.positions_um.reshape(-1) + 0.02 * np.random.default_rng(0).standard_normal(mesh.num_dofs))
    ev = problem.evaluate(x0, with_matrix=True)
    order = system.rl.petsc_index  # reduced unknown k is PETSc row order[k]
    g = system.reduced_residual(x0)[order]
    K = system.reduced_jacobian(x0).toarray()[np.ix_(order, order)]
    np.testing.assert_allclose(g, ev.residual, rtol=0, atol=1e-12 * np.abs(ev.residual).max())
    np.testing.assert_allclose(K, ev.matrix.toarray(), rtol=0, atol=1e-12 * np.abs(K).max())
    # and K is the derivative of g (central differences on the FEniCSx residual)
    fd = central_difference_jacobian(system, red, x0, h=1e-6, order=order)
    np.testing.assert_allclose(K, fd, rtol=0, atol=1e-6 * np.abs(K).max())
    # the pair blocks couple the two slabs (which share no element)
    n_a = mesh.num_nodes // 2
    own, cross = red.dof_map[: 3 * n_a], red.dof_map[3 * n_a:]
    assert np.abs(K[np.ix_(own[own >= 0], cross[cross >= 0])]).max() > 1e-3 * np.abs(K).max()


def _rows(pairs: np.ndarray) -> np.ndarray:
    return pairs[np.lexsort(pairs.T[::-1])] if pairs.size else pairs


def test_bindings_give_the_bespoke_positions_and_rebuild_p_only_when_they_change():
    xf, _, bf, fenicsx = binding_scene(FenicsxEngine)
    xb, _, bb, _ = binding_scene(BespokeEngine)
    assert bf.shape == (16, 2)  # the 4 x 4 facing apical nodes adhere
    np.testing.assert_array_equal(_rows(bf), _rows(bb))  # the same pairs (ties in distance: any order)
    np.testing.assert_array_equal(xf[bf[:, 0]], xf[bf[:, 1]])  # bound nodes move as one
    assert np.abs(xf - xb).max() < 1e-9
    # ten steps, one binding set: P (and K_r's PtAP pattern, the SNES) rebuilt once
    assert len(fenicsx.binding_rebuild_s) == 1 and fenicsx.binding_rebuild_s[0] < 5.0


def test_two_ranks_pack_and_bind_across_ranks_as_one(tmp_path):
    out = tmp_path / "contact.npz"
    env = mpirun_environment(python_path=[HERE.parents[1]])
    subprocess.run([*mpirun_command(2), sys.executable, str(HERE / "mpi_contact_scene.py"), str(out)],
                   check=True, env=env, timeout=300, capture_output=True)
    saved = np.load(out)
    for name, scene in (("packing", packing_scene), ("binding", binding_scene)):
        assert min(saved[f"{name}_owned_nodes"]) > 0  # the mesh is split
        serial, pairs, bindings, engine = scene()
        reference = engine.mesh.positions_um
        assert int(saved[f"{name}_packing_pairs"]) == pairs
        np.testing.assert_array_equal(_rows(saved[f"{name}_bindings"]), _rows(bindings))
        scale = np.abs(serial - reference).max()
        assert scale > 0.1
        assert np.abs(saved[f"{name}_positions_um"] - serial).max() <= 1e-9 * scale
    assert int(saved["packing_packing_pairs"]) == 25
    owners = saved["binding_binding_owners"]
    assert owners.shape == (16, 2) and np.any(owners[:, 0] != owners[:, 1])  # master and slave on two ranks


def test_the_forms_hold_elasticity_only_whatever_the_effects():
    # contact is no form term: packing goes into the assembled vectors, bindings into P
    mesh = facing_slabs(2, 2, 1, lx=2.0, ly=2.0, lz=1.0, gap_um=0.5)
    for contact in (None, ContactSection(packing=True, adhesion=True, collapse=True)):
        e = FenicsxEngine(mesh, youngs_modulus_pa=100.0, poisson_ratio=0.3, contact=contact)
        for form in (e.forms.residual, e.forms.jacobian):
            assert [t.name for t in form.integral_types] == ["cell"]
            assert [form.integral_ids(t) for t in form.integral_types] == [[-1]]  # one integral over all cells
            # u, Fg^-1, det Fg, mu, lambda
            mine = (e.u, e.growth_inverse_fn, e.growth_det_fn, e.shear_modulus_fn, e.lame_lambda_fn)
            held = [next(k for k, f in enumerate(mine) if np.shares_memory(c.x.array, f.x.array))
                    for c in form.coefficients]
            assert sorted(held) == [0, 1, 2, 3, 4]
        assert (e.contact is None) == (contact is None)
        assert (e.contact in e.state_updaters) == (contact is not None)


def test_ecm_and_actin_layers_get_their_own_dg0_moduli():
    from morphofold.config import scenario_from_dict
    from morphofold.physics.elastic_constants import lame_parameters
    from morphofold.simulation.setup import build_engine, build_mesh

    d = {
        "scenario": {"name": "layers"},
        "mesh": {"outline": "rectangle", "length_x_um": 12.0, "width_y_um": 6.0, "target_side_um": 3.0,
                 "half_domain": False, "layers": [{"name": "columnar", "thickness_um": 6.0, "rows": 3}]},
        "materials": [{"youngs_modulus_pa": 25.0, "poisson_ratio": 0.29}],
        "ecm": {"youngs_modulus_pa": 1600.0, "poisson_ratio": 0.3, "lateral": False},
        "actin": {"youngs_modulus_pa": 400.0, "poisson_ratio": 0.25},
        "solver": {"engine": "fenicsx"},
    }
    sc = scenario_from_dict(d)
    mesh = build_mesh(sc)
    engine = build_engine(sc, mesh)
    assert isinstance(engine, FenicsxEngine)
    mu = engine.shear_modulus_fn.x.array[engine._scalar_dofs]  # (local cells,) DG0, input element local_cells
    layer = np.asarray(mesh.layer_names)[mesh.element_layer[engine.local_cells]]
    for name, E, nu in (("basal_ecm", 1600.0, 0.3), ("apical_actin", 400.0, 0.25), ("columnar", 25.0, 0.29)):
        assert np.any(layer == name)
        np.testing.assert_allclose(mu[layer == name], lame_parameters(np.array([E]), np.array([nu]))[0][0], rtol=1e-14)
