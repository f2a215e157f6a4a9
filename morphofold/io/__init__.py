"""Output and checkpoint I/O: VTU frames and a ParaView PVD series, XDMF export, checkpoints,
run summary and log; every file written atomically (see ``morphofold.io.atomic``)."""

from morphofold.io.atomic import (
    OutputDirError,
    atomic_path,
    atomic_write_bytes,
    atomic_write_text,
    prepare_output_dir,
)
from morphofold.io.checkpoint import (
    CheckpointError,
    CheckpointStore,
    CorruptCheckpointError,
    CorruptCheckpointWarning,
    checkpoint_path,
    latest_checkpoint,
    list_checkpoints,
    load_checkpoint,
    prune_checkpoints,
    save_checkpoint,
)
from morphofold.io.series import Frame, SeriesWriter, export_xdmf, read_pvd
from morphofold.io.summary import RunLog, RunSummary, StepRecord
from morphofold.io.vtk import VTK_WEDGE_ORDER, prism_mesh_to_meshio, read_vtu, write_vtu

__all__ = [
    "OutputDirError",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "prepare_output_dir",
    "CheckpointError",
    "CheckpointStore",
    "CorruptCheckpointError",
    "CorruptCheckpointWarning",
    "checkpoint_path",
    "latest_checkpoint",
    "list_checkpoints",
    "load_checkpoint",
    "prune_checkpoints",
    "save_checkpoint",
    "Frame",
    "SeriesWriter",
    "export_xdmf",
    "read_pvd",
    "RunLog",
    "RunSummary",
    "StepRecord",
    "VTK_WEDGE_ORDER",
    "prism_mesh_to_meshio",
    "read_vtu",
    "write_vtu",
]
