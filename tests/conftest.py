"""Shared fixtures: the TissueFolding data directory is read in place, never copied."""

from __future__ import annotations

import pytest

from morphofold.datadir import find_data_dir


@pytest.fixture(scope="session")
def data_dir():
    """``.../shared/data`` (holding ``tissuefolding/``); tests needing it fail loudly if absent."""
    d = find_data_dir()
    assert d is not None and (d / "tissuefolding").is_dir(), (
        "TissueFolding data directory not found: set MORPHOFOLD_DATA_DIR to the folder holding "
        "tissuefolding/ (see docs/data.md)"
    )
    return d


@pytest.fixture(scope="session")
def tf_data(data_dir):
    """``.../shared/data/tissuefolding``."""
    return data_dir / "tissuefolding"
