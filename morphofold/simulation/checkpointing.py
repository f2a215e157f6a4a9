"""A run's state as a checkpoint and back: what is stored (positions, growth gradients, the
state's extras, the scenario and mesh hashes) and the checks a resume makes before using one."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from morphofold.io.checkpoint import CheckpointError, CheckpointStore
from morphofold.io.summary import package_version
from morphofold.mesh.prism_mesh import PrismMesh

__all__ = ["EXTRA_PREFIX", "CHECKPOINTS_KEPT", "mesh_hash", "save_state", "checkpoint_to_resume", "restored_state"]

#: checkpoint member names of TissueState.extras: "extra.<owner>.<name>"
EXTRA_PREFIX = "extra."
#: checkpoints a run keeps (older ones are deleted as new ones are written)
CHECKPOINTS_KEPT = 3


def mesh_hash(mesh: PrismMesh) -> str:
    """SHA-256 of the mesh's node positions (µm) and connectivity: a checkpoint belongs to one mesh."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.positions_um, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(mesh.elements, dtype="<i8").tobytes())
    return h.hexdigest()


def save_state(store: CheckpointStore, state, *, scenario_hash: str, mesh_digest: str) -> Path:
    """Write the TissueState as the checkpoint of its step."""
    return store.save(
        state.step_index,
        arrays={
            "positions_um": state.positions_um,
            "growth_gradients": state.growth_gradients,
            **{EXTRA_PREFIX + k: v for k, v in state.extras.items()},
        },
        metadata={
            "time_s": state.time_s,
            "step_index": state.step_index,
            "scenario_hash": scenario_hash,
            "mesh_hash": mesh_digest,
            "version": package_version(),
        },
    )


def checkpoint_to_resume(store: CheckpointStore, *, scenario_file: Path, scenario_hash: str):
    """(path, arrays, metadata) of the newest readable checkpoint, written for this scenario.

    Raises CheckpointError when there is none or when it belongs to another scenario.
    """
    found = store.load_latest()
    if found is None:
        raise CheckpointError(
            f"{store.checkpoint_dir}: no readable checkpoint to resume from; start the run again with --overwrite"
        )
    path, arrays, meta = found
    if meta.get("scenario_hash") != scenario_hash:
        raise CheckpointError(f"{path}: written for another scenario than {scenario_file} (hash differs)")
    return path, arrays, meta


def restored_state(path: Path, arrays: dict, meta: dict, mesh: PrismMesh, *, scenario_file: Path):
    """The TissueState of a checkpoint, checked against the mesh the scenario builds now."""
    from morphofold.state import TissueState

    if meta.get("mesh_hash") != mesh_hash(mesh):
        raise CheckpointError(
            f"{path}: written for another mesh than the one {scenario_file} builds now "
            "(changed mesh file or mesh generator?)"
        )
    positions, fg = arrays.get("positions_um"), arrays.get("growth_gradients")
    if positions is None or fg is None or positions.shape != mesh.positions_um.shape or fg.shape != (mesh.num_elements, 3, 3):
        raise CheckpointError(f"{path}: arrays positions_um / growth_gradients missing or of the wrong shape")
    extras = {k[len(EXTRA_PREFIX):]: v for k, v in arrays.items() if k.startswith(EXTRA_PREFIX)}
    return TissueState(
        time_s=float(meta["time_s"]), step_index=int(meta["step_index"]), positions_um=positions, growth_gradients=fg,
        extras=extras,
    )
