import sys
from pathlib import Path

# tests/slab.py (structured meshes, test solver) is shared by the verification tests
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pytest  # noqa: E402


@pytest.fixture(scope="module", params=["bespoke", "fenicsx"])
def engine_class(request):
    """The engine a verification problem runs on: the bespoke BespokeEngine or the FEniCSx engine
    (same constructor keywords; the FEniCSx one needs DOLFINx, installed by `make test`)."""
    if request.param == "bespoke":
        from morphofold.bespoke.engine import BespokeEngine

        return BespokeEngine
    from morphofold.fenicsx import dolfinx_compat  # noqa: F401  (DOLFINx through the compat module)
    from morphofold.fenicsx.engine import FenicsxEngine

    return FenicsxEngine
