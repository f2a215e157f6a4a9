"""Shared pieces of the stability tests: the engine fixture (bespoke and FEniCSx) and checks."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/slab.py

import pytest  # noqa: E402


@pytest.fixture(scope="module", params=["bespoke", "fenicsx"])
def engine_class(request):
    """The engine class a stability case runs on (same constructor keywords)."""
    if request.param == "bespoke":
        from morphofold.bespoke.engine import BespokeEngine

        return BespokeEngine
    from morphofold.fenicsx import dolfinx_compat  # noqa: F401  (DOLFINx through the compat module: it keeps VTK working)
    from morphofold.fenicsx.engine import FenicsxEngine

    return FenicsxEngine
