"""Many FEniCSx engines in one process: PETSc 3.18's options database (at most 512 entries, never
emptied) must not grow with every engine. With one prefix per engine, the 86th engine of a
process failed with PETSc error 55 ("Out of memory") once the FEniCSx engine became the default
and a test session, a sweep worker or a study built engine after engine (measured at 9ffabf2)."""

from __future__ import annotations

from morphofold.fenicsx import dolfinx_compat  # noqa: F401  (DOLFINx through the compat module first)

from petsc4py import PETSc  # noqa: E402

from morphofold.fenicsx.engine import FenicsxEngine  # noqa: E402
from slab import slab_mesh  # noqa: E402


def _entries() -> int:
    return len(PETSc.Options().getAll())


def test_engines_with_equal_options_share_their_database_entries():
    mesh = slab_mesh(1, 1, 1)
    first = FenicsxEngine(mesh, youngs_modulus_pa=10.0, poisson_ratio=0.3)
    after_first = _entries()
    for _ in range(100):  # more than the 85 a per-engine prefix allowed
        engine = FenicsxEngine(mesh, youngs_modulus_pa=10.0, poisson_ratio=0.3)
        assert engine._prefix == first._prefix
    assert _entries() == after_first
    # the options still reach the solver: a SNES made by the last engine reads them
    _, snes, _, _ = engine._solver(engine._reduced_layout)
    assert snes.getType() == "newtonls" and snes.getOptionsPrefix() == engine._prefix


def test_engines_with_other_options_get_their_own_prefix():
    mesh = slab_mesh(1, 1, 1)
    a = FenicsxEngine(mesh, youngs_modulus_pa=10.0, poisson_ratio=0.3)
    b = FenicsxEngine(mesh, youngs_modulus_pa=10.0, poisson_ratio=0.3, petsc_options={"snes_type": "newtontr"})
    assert a._prefix != b._prefix
    assert b._solver(b._reduced_layout)[1].getType() == "newtontr"
    assert a._solver(a._reduced_layout)[1].getType() == "newtonls"
