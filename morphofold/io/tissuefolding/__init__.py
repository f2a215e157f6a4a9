"""Import TissueFolding ``.modelinput`` files as morphofold scenarios.

:mod:`.parser` reads the file (FILE:LINE errors); :mod:`.converter` maps it, family by family
(:mod:`.map_setup`: mesh, time, materials, drag, boundary, output; :mod:`.map_growth`: growth
functions and clones; :mod:`.map_layers`: ECM, actin, contact), and lists every option it
does not map in one warning.
"""

from morphofold.io.tissuefolding.converter import convert_modelinput, write_scenario_toml
from morphofold.io.tissuefolding.parser import (
    UNIFORM_GROWTH_TYPE,
    ModelInput,
    ModelInputBlock,
    ModelInputEntry,
    ModelInputError,
    ModelInputSection,
    parse_modelinput,
)

__all__ = [
    "ModelInputError",
    "ModelInputEntry",
    "ModelInputBlock",
    "ModelInputSection",
    "ModelInput",
    "parse_modelinput",
    "convert_modelinput",
    "write_scenario_toml",
    "UNIFORM_GROWTH_TYPE",
]
