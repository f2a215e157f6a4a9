"""Map a parsed TissueFolding ``.modelinput`` onto a morphofold scenario dict, with warnings.

:func:`convert_modelinput` maps what morphofold can express onto a scenario dict and returns,
beside it, warnings. Every option it cannot map goes, with its value and line, into ONE warning
string; nothing is dropped silently. Values that mean "off" in a way morphofold reproduces
exactly (no noise, zero internal viscosity, no fixed axis, zero peripodial/linker drag, ...)
count as mapped.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from morphofold.config.loader import format_toml, scenario_from_dict
from morphofold.config.schema.tissuefolding_compat import TISSUEFOLDING_COMPATIBLE
from morphofold.io.atomic import atomic_write_text
from morphofold.io.tissuefolding.map_growth import GrowthMapping
from morphofold.io.tissuefolding.map_layers import LayersAndContactMapping
from morphofold.io.tissuefolding.map_setup import SetupMapping
from morphofold.io.tissuefolding.parser import parse_modelinput

__all__ = ["convert_modelinput", "write_scenario_toml"]


class _Converter(SetupMapping, GrowthMapping, LayersAndContactMapping):
    """All option families together; :meth:`run` maps them in dependency order."""

    def run(self) -> tuple[dict[str, Any], list[str]]:
        stem = Path(self.parsed.path).stem
        self.scenario["scenario"] = {
            "name": stem,
            "description": f"Imported from the TissueFolding input {self.basename}.",
        }
        # TissueFolding's own rules beyond the specification (morphofold.config.schema.tissuefolding_compat)
        self.scenario["tissuefolding_compat"] = dict(TISSUEFOLDING_COMPATIBLE)
        self.map_mesh()
        self.map_time()
        self.map_materials()
        self.map_ecm_and_actin()
        self.map_drag()
        self.map_growth()
        self.map_clones()
        self.map_boundary()
        self.map_contact()
        self.map_output()
        self.finish_growth()
        self.collect_unmapped()
        warnings = list(self.warnings)
        if self.approximated:
            warnings.append(
                f"{self.basename}: mapped, but only approximated (TissueFolding's outputs are not reproduced "
                "exactly; docs/verification.md): " + "; ".join(dict.fromkeys(self.approximated))
            )
        if self.defaults_used:
            warnings.append(
                f"{self.basename}: not in the file, morphofold's defaults used: " + "; ".join(self.defaults_used)
            )
        if self.unmapped:
            groups = [f"{title}: " + ", ".join(self.show(e) for e in entries) for title, entries in self.unmapped]
            warnings.append(
                f"{self.basename}: not mapped (morphofold has no equivalent yet), left out of the "
                "scenario: " + "; ".join(groups)
            )
        return self.scenario, warnings


def convert_modelinput(
    path: str | os.PathLike[str],
    *,
    mesh_file: str | os.PathLike[str] | None = None,
    data_dir: str | os.PathLike[str] | None = None,
) -> tuple[dict[str, Any], list[str]]:
    """Map a TissueFolding ``.modelinput`` onto a morphofold scenario dict.

    Parameters
    ----------
    path
        The ``.modelinput`` file.
    mesh_file
        Mesh to use instead of the file's ``MeshFile`` (data-relative or absolute), which names
        a path on the author's machine.
    data_dir
        Data directory in which ``tissuefolding/meshes/<MeshFile's name>`` is looked up.

    Returns
    -------
    (dict, list of str)
        The scenario as nested dicts (validate with ``morphofold.config.scenario_from_dict``; write
        with :func:`write_scenario_toml`), and warnings: the mesh path kept as written, values
        changed to fit the schema, defaults used for absent options, and ONE string listing
        every option not mapped, with its value and line.

    Maps: MeshFile, symmetricInY (mesh and symmetry-line fixing), TimeStep and SimulationLength,
    YoungsModulusApical/Basal/Mid (material rules by placement) and PoissonsRatio, their Noise
    ([stiffness] noise_percent), ExplicitECMOptions ([ecm]: ECMColumnarYoungsModulus,
    ECMRemodellingHalfLife, AddLateralECM), ThereIsExplicitActin ([actin]), the disc
    proper apical/basal external viscosities, bindCircumferenceXYToBasal, NodeFixingOptions
    surface and circumference fixes without external viscosity, growth functions of type 1
    (uniform), 2 (ring: Centre, InnerRadius, OuterRadius) and 3 (grid map: Filename found as
    tissuefolding/growth_maps/<name> in the data directory, zRange) with their windows and
    ApplyTo* flags as layers (columnar, basal_ecm, lateral_ecm, where the mesh has them),
    GridGrowthsPinnedOnInitialMesh / PinningUpdateTimes / GridGrowthsInterpolationType, clones
    of MutationOptions with a relative centre in the tissue and a fold increase, SaveImages and
    DataSaveInterval.
    """
    parsed = parse_modelinput(path)
    return _Converter(parsed, mesh_file=None if mesh_file is None else str(mesh_file), data_dir=data_dir).run()


def write_scenario_toml(
    scenario_dict: dict[str, Any],
    path: str | os.PathLike[str],
    *,
    comment: str | None = None,
) -> Path:
    """Validate a scenario dict and write it as TOML, atomically (temporary file + os.replace).

    Data files are not checked (an imported scenario may name a mesh on another machine).
    ``comment`` (e.g. the import warnings) goes at the top, each line prefixed with ``# ``.

    Raises
    ------
    morphofold.config.ScenarioError
        The dict does not validate; nothing is written.
    """
    scenario_from_dict(scenario_dict, str(path), check_files=False)
    return atomic_write_text(path, format_toml(scenario_dict, comment=comment))
