"""Pictures of a tissue (matplotlib, Agg renderer: no GUI needed)."""

from morphofold.plot.tissue import (
    MidlineProfile,
    fold_depth_um,
    midline_profile,
    plot_timeline,
    plot_tissue,
    save_figure,
    save_tissue_picture,
)

__all__ = [
    "MidlineProfile",
    "midline_profile",
    "fold_depth_um",
    "plot_tissue",
    "plot_timeline",
    "save_figure",
    "save_tissue_picture",
]
