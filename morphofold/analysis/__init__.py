"""Fold analysis of simulated tissues (specification section 3): fold detection, midline fold
positions and the fold-position score, fold tracking in time, elastic strain maps, kymographs,
and the readers of run output folders behind ``morphofold analyze``. Pure NumPy/SciPy on
arrays; no JAX."""

from morphofold.analysis.fold_tracks import FoldTracker, FoldTracks, TrackingParameters
from morphofold.analysis.folds import (
    DEFAULT_THRESHOLD_UM,
    LOOSE_THRESHOLD_UM,
    FoldDetection,
    MidlineFold,
    detect_folds,
    midline_apical_points,
    midline_folds,
)
from morphofold.analysis.run import (
    FOLDS_CSV,
    Kymograph,
    RunAnalysis,
    RunFolder,
    TimeAnalysis,
    analyze_run,
    folds_csv_text,
    kymograph,
    open_run,
    track_run,
    write_analysis,
)
from morphofold.analysis.score import FoldScore, fold_position_score, parse_positions
from morphofold.analysis.strain import StrainMaps, element_elastic_strain, strain_maps, strain_maps_from_cell_data
from morphofold.analysis.topology import element_columns, exposed_faces, face_normals, mesh_from_frame

__all__ = [
    "FoldTracker",
    "FoldTracks",
    "TrackingParameters",
    "track_run",
    "DEFAULT_THRESHOLD_UM",
    "LOOSE_THRESHOLD_UM",
    "FoldDetection",
    "MidlineFold",
    "detect_folds",
    "midline_apical_points",
    "midline_folds",
    "FOLDS_CSV",
    "Kymograph",
    "RunAnalysis",
    "RunFolder",
    "TimeAnalysis",
    "analyze_run",
    "folds_csv_text",
    "kymograph",
    "open_run",
    "write_analysis",
    "FoldScore",
    "fold_position_score",
    "parse_positions",
    "StrainMaps",
    "element_elastic_strain",
    "strain_maps",
    "strain_maps_from_cell_data",
    "element_columns",
    "exposed_faces",
    "face_normals",
    "mesh_from_frame",
]
