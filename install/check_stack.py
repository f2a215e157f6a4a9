"""Check that the venv sees the FEniCSx stack and the PyPI packages morphofold needs.

Run by ``make run`` and ``make test`` before anything else; prints one line naming what is
missing (and how to get it) and exits 1, so a broken install is not reported as failing tests.
"""

from __future__ import annotations

import importlib
import sys

# module -> where it comes from
REQUIRED = {
    "dolfinx": "Debian package python3-dolfinx-real",
    "gmsh": "Debian package python3-gmsh",
    "petsc4py": "Debian package python3-petsc4py-real (with python3-dolfinx-real)",
    "mpi4py": "Debian package python3-mpi4py",
    "pyvista": "PyPI (pip install -c install/constraints.txt -e .)",
    "numpy": "Debian package python3-numpy",
    "h5py": "Debian package python3-h5py",
}


def main() -> int:
    missing = []
    for module, source in REQUIRED.items():
        try:
            importlib.import_module(module)
        except Exception as exc:  # an ImportError, or numpy's "dtype size changed" ValueError
            missing.append(f"{module} ({source}: {type(exc).__name__}: {exc})")
    import numpy

    if not numpy.__version__.startswith("1.24."):
        missing.append(f"numpy {numpy.__version__} is not the system's 1.24 series (see install/constraints.txt)")
    if missing:
        print(f"morphofold: the FEniCSx stack is not usable from {sys.executable}: " + "; ".join(missing), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
