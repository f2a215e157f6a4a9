import sys
from pathlib import Path

# tests/slab.py (structured meshes, test solver) is shared by the verification tests
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pytest  # noqa: E402


@pytest.fixture(scope="module", params=["bespoke", "fenicsx"])
def engine_class(request):
    """The engine a verification problem runs on: the bespoke TissueModel or the FEniCSx engine
    (same constructor keywords; the FEniCSx one needs DOLFINx, installed by `make test`)."""
    if request.param == "bespoke":
        from morphofold.bespoke.model import TissueModel

        return TissueModel
    # through the compat module: a plain `import dolfinx` makes its libraries RTLD_GLOBAL and
    # breaks pyvista later in the same process (morphofold/fenicsx/dolfinx_compat.py)
    pytest.importorskip("morphofold.fenicsx.dolfinx_compat", reason="the FEniCSx stack is installed by `make test`")
    from morphofold.fenicsx.engine import FenicsxEngine

    return FenicsxEngine
