"""What computed a run: engine, linear solver, PETSc options or solver backend, MPI ranks, versions.

Recorded in ``summary.json`` (``provenance``, and in each segment: a run resumed on another
engine or rank count says so), in the first line of ``log.txt``, and in a small caption line
of the pictures ``morphofold plot`` draws. Two runs of one scene on the two engines have the
same scenario hash (the engine is not hashed, ``morphofold.config.loader.scenario_hash``), so
this is what tells their results apart.

The record, a JSON-able dict::

    {"engine": "fenicsx",                 # [solver] engine
     "linear_solver": "mumps",            # FEniCSx: the resolved fenicsx_linear_solver;
                                          # bespoke: the sparse direct backend (pardiso, superlu, ...)
     "petsc_options": {"snes_type": ...}, # FEniCSx only: every PETSc option the engine set
     "mpi_ranks": 2,                      # ranks the mesh is distributed over (bespoke: 1)
     "versions": {"morphofold": ..., "python": ..., "numpy": ..., "dolfinx": ..., "petsc": ...,
                  "gmsh": ...}}           # bespoke: jax and scipy instead of dolfinx and petsc

Versions are read from modules already imported where possible (the engine imported them), else
from the installed distributions' metadata, so a bespoke run does not import DOLFINx for this.
"""

from __future__ import annotations

import json
import platform
import sys
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

from morphofold.io.summary import SUMMARY_NAME, package_version

__all__ = ["collect_provenance", "provenance_of", "provenance_line", "provenance_caption", "read_provenance", "versions_for"]

# module name -> distribution name, for the metadata fallback
_DISTRIBUTIONS = {"dolfinx": "fenics-dolfinx", "petsc4py": "petsc4py", "gmsh": "gmsh", "jax": "jax",
                  "scipy": "scipy", "numpy": "numpy"}
# the libraries each engine computes with, besides numpy, Python and morphofold
_ENGINE_LIBRARIES = {"fenicsx": ("dolfinx", "petsc", "gmsh"), "bespoke": ("jax", "scipy", "gmsh")}
# how the caption and the log name them
_LABELS = {"dolfinx": "DOLFINx", "petsc": "PETSc", "gmsh": "gmsh", "jax": "JAX", "scipy": "SciPy",
           "numpy": "numpy", "python": "Python", "morphofold": "morphofold"}


def _module_version(name: str) -> str | None:
    module = sys.modules.get(name)
    version = getattr(module, "__version__", None) if module is not None else None
    if version is None:
        try:
            version = importlib_metadata.version(_DISTRIBUTIONS.get(name, name))
        except importlib_metadata.PackageNotFoundError:
            return None
    return str(version)


def _petsc_version() -> str | None:
    """The PETSc library's version (petsc4py's ``Sys.getVersion``) when petsc4py is loaded,
    else petsc4py's distribution version (it matches the PETSc it was built for)."""
    petsc = sys.modules.get("petsc4py.PETSc")
    if petsc is not None:
        return ".".join(str(v) for v in petsc.Sys.getVersion())
    return _module_version("petsc4py")


def versions_for(engine: str) -> dict[str, str | None]:
    """Versions of what a run on ``engine`` computes with (None: not installed)."""
    out: dict[str, str | None] = {"morphofold": package_version(), "python": platform.python_version(),
                                  "numpy": _module_version("numpy")}
    for name in _ENGINE_LIBRARIES.get(engine, ()):
        out[name] = _petsc_version() if name == "petsc" else _module_version(name)
    return out


def _engine_of(model: Any) -> Any:
    # a model that wraps the engine (contact, remodelling) exposes it as .engine
    seen = 0
    while model is not None and not hasattr(model, "petsc_options") and hasattr(model, "engine") and seen < 4:
        model, seen = model.engine, seen + 1
    return model


def collect_provenance(engine: str, *, model: Any = None, linear_solver: Any = None) -> dict[str, Any]:
    """The record of the module docstring.

    ``engine``: the scenario's ``[solver] engine``; ``model``: the built engine (FEniCSx: its
    ``linear_solver_name``, ``petsc_options`` and ``comm`` are read); ``linear_solver``: the
    bespoke engine's sparse solver (its ``name``)."""
    record: dict[str, Any] = {"engine": engine}
    fem = _engine_of(model)
    if engine == "fenicsx":
        record["linear_solver"] = getattr(fem, "linear_solver_name", None)
        record["petsc_options"] = {str(k): str(v) for k, v in sorted((getattr(fem, "petsc_options", None) or {}).items())}
        comm = getattr(fem, "comm", None)
        record["mpi_ranks"] = int(comm.size) if comm is not None else 1
    else:
        record["linear_solver"] = getattr(linear_solver, "name", None)
        record["mpi_ranks"] = 1  # the bespoke engine runs on one process
    record["versions"] = versions_for(engine)
    return record


def provenance_of(simulation: Any) -> dict[str, Any]:
    """The record of a built ``morphofold.simulation.simulation.Simulation``."""
    return collect_provenance(simulation.scenario.solver.engine, model=simulation.model,
                              linear_solver=getattr(simulation, "linear_solver", None))


def _versions_text(versions: dict[str, Any]) -> str:
    return ", ".join(f"{_LABELS.get(k, k)} {v}" for k, v in versions.items() if v is not None)


def _ranks_text(n: int) -> str:
    return f"{n} MPI rank" + ("" if n == 1 else "s")


def provenance_line(record: dict[str, Any]) -> str:
    """One line for the log: engine, linear solver, PETSc options, ranks, versions."""
    parts = [f"engine {record['engine']}", f"linear solver {record.get('linear_solver') or '?'}"]
    if record.get("petsc_options"):
        parts.append("PETSc options " + " ".join(f"-{k} {v}" for k, v in record["petsc_options"].items()))
    parts.append(_ranks_text(int(record.get("mpi_ranks", 1))))
    return "; ".join(parts) + "; " + _versions_text(record.get("versions", {}))


def provenance_caption(record: dict[str, Any] | None) -> str:
    """The short line under a picture: engine (linear solver), ranks, versions; "" without a record."""
    if not record:
        return ""
    head = f"computed by morphofold's {record['engine']} engine ({record.get('linear_solver') or '?'}), " \
           f"{_ranks_text(int(record.get('mpi_ranks', 1)))}"
    versions = {k: v for k, v in record.get("versions", {}).items() if k != "morphofold"}
    morphofold = record.get("versions", {}).get("morphofold")
    return f"{head}; {_versions_text(versions)}" + (f"; morphofold {morphofold}" if morphofold else "")


def read_provenance(run_dir: str | Path) -> dict[str, Any] | None:
    """The record of a run folder's ``summary.json`` (None for a run written before it existed,
    or without a readable summary)."""
    try:
        doc = json.loads((Path(run_dir) / SUMMARY_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    record = doc.get("provenance") if isinstance(doc, dict) else None
    return record if isinstance(record, dict) and "engine" in record else None
