"""Many FEniCSx engines in one process: PETSc 3.18's options database holds at most 512 entries,
and each engine adds its prefixed options. Since the FEniCSx engine is the default, a test
session, a sweep worker or a study builds engine after engine; before the engine deleted its
options when collected, the 86th engine of one process failed with PETSc error 55 ("Out of
memory", measured at 9ffabf2). tests/fenicsx/test_engine.py checks one engine's options go with
it; this checks that it holds at scale, with the collector running on its own."""

from __future__ import annotations

import gc

from petsc4py import PETSc  # noqa: E402
from slab import slab_mesh  # noqa: E402

from morphofold.fenicsx import dolfinx_compat  # noqa: F401  (DOLFINx through the compat module first)
from morphofold.fenicsx.engine import FenicsxEngine  # noqa: E402


def _entries() -> int:
    return len(PETSc.Options().getAll())


def test_a_hundred_engines_in_one_process_leave_the_options_database_as_it_was():
    mesh = slab_mesh(1, 1, 1)
    # engines of earlier tests that are garbage but not yet collected would drop their options
    # in the middle of the count below: collect them first
    gc.collect()
    before = _entries()
    for _ in range(100):  # more than the 85 the database took before
        engine = FenicsxEngine(mesh, youngs_modulus_pa=10.0, poisson_ratio=0.3)
        _, snes, _, _ = engine.solver_for(engine.reduced_layout)  # the SNES reads its options
        assert snes.getType() == "newtonls"
    assert _entries() - before == len(engine.petsc_options)  # only the last engine's are left
    del engine, snes
    gc.collect()
    assert _entries() == before
