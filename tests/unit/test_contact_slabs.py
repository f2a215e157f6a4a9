"""Two slabs pushed together by applied forces through drag (spec 2.6.1): packing keeps them
apart, on both engines (the FEniCSx engine adds the pair forces and blocks in its SNES callbacks)."""

from __future__ import annotations

import numpy as np
import pytest

from morphofold.bespoke.engine import BespokeEngine
from morphofold.config.schema.contact import ContactSection
from morphofold.constraints import DofConstraints
from morphofold.contact.packing import packing_thresholds
from morphofold.simulation.stepper import advance
from morphofold.state import TissueState
from tests.contact_meshes import facing_slabs
from tests.slab import SuperLUSolver

PUSH_PN = 2.0  # per node, slab A up and slab B down
DT_S = 0.1
STEPS = 60


@pytest.fixture(scope="module", params=["bespoke", "fenicsx"])
def engine_class(request):
    if request.param == "bespoke":
        return BespokeEngine
    # through the compat module: a plain `import dolfinx` makes its libraries RTLD_GLOBAL and
    # breaks pyvista later in the same process (morphofold/fenicsx/dolfinx_compat.py)
    from morphofold.fenicsx import dolfinx_compat  # noqa: F401,E402  (DOLFINx through the compat module)
    from morphofold.fenicsx.engine import FenicsxEngine

    return FenicsxEngine


def _run(packing: bool, engine_class=BespokeEngine, steps: int = STEPS):
    mesh = facing_slabs(4, 4, 1, lx=4.0, ly=4.0, lz=1.0, gap_um=1.0)
    n_a = mesh.num_nodes // 2
    forces = np.zeros((mesh.num_nodes, 3))
    forces[:n_a, 2] = PUSH_PN
    forces[n_a:, 2] = -PUSH_PN
    # the basal faces are held in-plane (x, y fixed) so that the motion is the normal approach;
    # free, the two node lattices would slide sideways into each other's gaps
    basal = np.flatnonzero(mesh.node_surface == 0)
    constraints = DofConstraints(mesh.num_dofs)
    for k in (0, 1):
        constraints = constraints.fix(3 * basal + k, mesh.positions_um[basal, k])
    model = engine_class(
        mesh, youngs_modulus_pa=100.0, poisson_ratio=0.3, apical_viscosity_pa_s_per_um=10.0,
        basal_viscosity_pa_s_per_um=10.0, constraints=constraints, applied_forces_pn=forces,
        contact=ContactSection(packing={"force_per_volume_pa_per_um": 100.0}) if packing else None,
    )
    state = TissueState.initial(mesh.positions_um, mesh.num_elements)
    apical = mesh.node_surface == 1
    a_top = np.flatnonzero(apical[:n_a])
    b_bottom = n_a + np.flatnonzero(apical[n_a:])
    min_gap, pairs = [], []
    for _ in range(steps):
        state, report = advance(model, state, DT_S, linear_solver=SuperLUSolver())
        x = state.positions_um
        d = np.linalg.norm(x[a_top][:, None] - x[b_bottom][None], axis=-1).min()
        min_gap.append(d)
        pairs.append(report.counts.get("packing_pairs", 0))
    penetration = (x[a_top, 2].mean() - x[b_bottom, 2].mean())  # > 0: A's apical face above B's
    delta = packing_thresholds(x, mesh.elements, 0.4)[apical].min()
    return np.array(min_gap), penetration, delta, pairs


def test_packing_keeps_the_surfaces_apart_and_without_it_they_interpenetrate(engine_class):
    gaps, penetration, delta, pairs = _run(packing=True, engine_class=engine_class)
    # in-plane sides 1, 1, sqrt 2 µm: Δpack = 0.4 (2 + sqrt 2) / 3 = 0.455 µm
    assert delta == pytest.approx(0.4 * (2 + np.sqrt(2)) / 3, rel=1e-2)  # at the final, slightly compressed state
    assert gaps.min() > 0.5 * delta  # the hard wall holds: the equilibrium gap is ~0.65-0.85 Δpack
    assert penetration < 0
    assert max(pairs) >= 25  # every one of the 5 x 5 facing node pairs interacts
    free_gaps, free_penetration, _, free_pairs = _run(packing=False, engine_class=engine_class)
    assert max(free_pairs) == 0
    assert free_penetration > 1.0  # the apical faces passed through each other by > 1 µm
    assert free_gaps.min() < 0.1 * delta
