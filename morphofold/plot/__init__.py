"""Pictures of a tissue.

3D views (pyvista, off screen): :mod:`morphofold.plot.views3d`, whose
:func:`~morphofold.plot.views3d.save_tissue_picture` is ``morphofold.save_tissue_picture``.
Charts and 2D figures (matplotlib, Agg renderer: no GUI needed): :mod:`morphofold.plot.tissue`
(midline sections, the timeline, the 2D top view + section figure ``plot_tissue``, saved with
``morphofold.plot.tissue.save_tissue_picture``), :mod:`morphofold.plot.folds` (indentation and
strain maps, kymograph), :mod:`morphofold.plot.run`, :mod:`morphofold.plot.sweep`.
"""

from morphofold.plot.tissue import (
    MidlineProfile,
    fold_depth_um,
    midline_profile,
    plot_timeline,
    plot_tissue,
    save_figure,
)
from morphofold.plot.views3d import save_tissue_picture

__all__ = [
    "MidlineProfile",
    "midline_profile",
    "fold_depth_um",
    "plot_tissue",
    "plot_timeline",
    "save_figure",
    "save_tissue_picture",
]
