"""Scenario -> model: TissueFolding meshes get materials and drag exactly by placement."""

import numpy as np
import pytest

from morphofold.config.loader import scenario_from_dict
from morphofold.mesh.prism_mesh import ElementPlacement
from morphofold.physics.drag import triangle_areas_um2
from morphofold.simulation.setup import build_engine, build_mesh


def _tf_scenario(data_dir, mesh_file):
    return scenario_from_dict(
        {
            "scenario": {"name": "tf", "data_dir": str(data_dir)},
            "mesh": {"file": f"tissuefolding/meshes/{mesh_file}", "symmetric_y": True},
            # morphogenesis_36h.modelinput: YoungsModulusApical 100, Basal 25, Mid 25; nu 0.29
            "materials": [
                {"youngs_modulus_pa": 25.0, "poisson_ratio": 0.29},
                {"placements": ["basal"], "youngs_modulus_pa": 25.0, "poisson_ratio": 0.29},
                {"placements": ["apical"], "youngs_modulus_pa": 100.0, "poisson_ratio": 0.29},
            ],
            "drag": {"apical_pa_s_per_um": 16000.0, "basal_pa_s_per_um": 10.0},
            "time": {"end_h": 1.0, "step_s": 900.0},
            "boundary": {"circumference_no_bending": True},  # TissueFolding's bindCircumferenceXYToBasal
        },
        "tf.toml",
    )


@pytest.mark.parametrize("mesh_file, n_apical", [("Exp48hr-noPeri_04.mesh", 102), ("Exp48hr-noPeri_06.mesh", 270)])
def test_tissuefolding_mesh_materials_and_drag_follow_placement(data_dir, mesh_file, n_apical):
    scenario = _tf_scenario(data_dir, mesh_file)
    mesh = build_mesh(scenario)
    model = build_engine(scenario, mesh)
    apical = mesh.element_placement == ElementPlacement.APICAL
    assert apical.sum() == n_apical
    assert np.all(model.youngs_modulus_pa[apical] == 100.0)
    assert np.all(model.youngs_modulus_pa[~apical] == 25.0)
    # drag acts on the exposed apical / basal triangles: total coefficient = eta * area
    c = model.drag_coefficients(mesh.positions_um)
    top = mesh.element_has_exposed_apical_face
    bottom = mesh.element_has_exposed_basal_face
    a_top = triangle_areas_um2(mesh.positions_um, mesh.elements[top][:, 3:]).sum()
    a_bottom = triangle_areas_um2(mesh.positions_um, mesh.elements[bottom][:, :3]).sum()
    assert top.sum() == bottom.sum() > 0 and a_top == pytest.approx(a_bottom, rel=1e-9)
    assert c.sum() == pytest.approx(16000.0 * a_top + 10.0 * a_bottom, rel=1e-12)
    # symmetry line fixed in y; circumference columns bound to their basal node
    red = model.reduced
    sym = np.flatnonzero(mesh.node_on_symmetry_line)
    assert np.all(red.dof_map[3 * sym + 1] == -1)
    assert red.slave_dofs.size > 0


def test_material_rules_apply_in_order_and_drag_overrides_per_compartment():
    d = {
        "scenario": {"name": "layers"},
        "mesh": {"outline": "rectangle", "length_x_um": 10.0, "width_y_um": 4.0, "target_side_um": 2.0,
                 "half_domain": False,
                 "layers": [{"name": "ecm", "thickness_um": 0.5}, {"name": "cells", "thickness_um": 5.0, "rows": 2}],
                 "compartments": [{"name": "left", "x_rel_max": 0.5}, {"name": "right", "x_rel_max": 1.0}]},
        "materials": [
            {"youngs_modulus_pa": 25.0, "poisson_ratio": 0.3},
            {"layers": ["ecm"], "youngs_modulus_pa": 1600.0, "poisson_ratio": 0.3},
            {"layers": ["cells"], "compartments": ["right"], "youngs_modulus_pa": 50.0, "poisson_ratio": 0.1},
        ],
        "drag": {"apical_pa_s_per_um": 100.0, "basal_pa_s_per_um": 1.0,
                 "compartments": [{"name": "right", "apical_pa_s_per_um": 7.0}]},
        "time": {"end_h": 1.0, "step_s": 900.0},
    }
    scenario = scenario_from_dict(d, "layers.toml")
    mesh = build_mesh(scenario)
    model = build_engine(scenario, mesh, "layers.toml")
    ecm, right = mesh.layer_mask("ecm"), mesh.compartment_mask("right")
    assert np.all(model.youngs_modulus_pa[ecm] == 1600.0)
    assert np.all(model.youngs_modulus_pa[~ecm & right] == 50.0)
    assert np.all(model.poisson_ratio[~ecm & right] == 0.1)
    assert np.all(model.youngs_modulus_pa[~ecm & ~right] == 25.0)
    assert np.all(model.apical_viscosity[right] == 7.0) and np.all(model.apical_viscosity[~right] == 100.0)
    assert np.all(model.basal_viscosity == 1.0)


def test_every_shipped_tissuefolding_mesh_loads_through_a_scenario(data_dir):
    """All six meshes; TwoPrisms.mesh (a node typo on line 12) needs on_reference_mismatch."""
    import warnings

    names = ["SinglePrism.mesh", "TwoPrisms.mesh", "Wind48hrSymY_02.mesh", "Exp48hr-noPeri_04.mesh",
             "Exp48hr-noPeri_06.mesh", "Exp48hr-noPeri_08.mesh"]
    expected = {"SinglePrism.mesh": (6, 1), "TwoPrisms.mesh": (8, 2), "Exp48hr-noPeri_04.mesh": (198, 204),
                "Exp48hr-noPeri_06.mesh": (652, 810), "Exp48hr-noPeri_08.mesh": (3576, 5440)}
    for name in names:
        d = {"scenario": {"name": "tf", "data_dir": str(data_dir)},
             "mesh": {"file": f"tissuefolding/meshes/{name}", "symmetric_y": name.startswith(("Exp", "Wind")),
                      "on_reference_mismatch": "warn"},
             "time": {"end_h": 1.0, "step_s": 900.0}}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scenario = scenario_from_dict(d, f"{name}.toml")
            mesh = build_mesh(scenario)
            model = build_engine(scenario, mesh)
        if name in expected:
            assert (mesh.num_nodes, mesh.num_elements) == expected[name]
        assert model.reduced.num_reduced > 0
