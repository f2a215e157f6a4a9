"""Which morphofold effects a TissueFolding modelinput switches on: the one mapping every
importer calls, so an imported scenario names exactly those effects and nothing else.

TissueFolding always computes packing (it has no switch for it); adhesion and node collapse
follow ThereIsAdhesion and ThereIsNodeCollapse. An effect that is off is left out of the
scenario (absent table = off), never written as a disabled table.
"""

from __future__ import annotations

from typing import Any

__all__ = ["contact_effects"]


def contact_effects(*, there_is_adhesion: bool, there_is_node_collapse: bool) -> dict[str, Any]:
    """The scenario's ``[contact]`` section for a modelinput: ``{"packing": True, ...}`` with only
    the effects that are on (``True`` switches an effect on with the paper's parameters)."""
    contact: dict[str, Any] = {"packing": True}  # always on in TissueFolding (spec 2.6.1)
    if there_is_adhesion:
        contact["adhesion"] = True
    if there_is_node_collapse:
        contact["collapse"] = True
    return contact
