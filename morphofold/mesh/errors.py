"""Errors and warnings raised while reading or building meshes."""

from __future__ import annotations

__all__ = ["MeshInputError", "MeshInputWarning"]


class MeshInputError(ValueError):
    """Bad mesh or outline input: the message names the file (and line) or key, and the fault."""


class MeshInputWarning(UserWarning):
    """Input accepted on request although it breaks a rule (e.g. mismatching reference
    coordinates in a TissueFolding mesh read with ``on_reference_mismatch="warn"``)."""
