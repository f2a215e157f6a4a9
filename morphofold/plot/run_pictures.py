"""The pictures a run draws into its pictures/ folder while it goes, and their framing.

``tissue_NNNNNN.png`` per frame (the apical surface, 3D), ``tissue_final.png`` (the 3D views and
the fold regions of the last state) and ``tissue_timeline.png`` (midline sections, matplotlib).
The frames' pictures are drawn before the later states are known: their camera frames the first
state's box widened by :data:`FRAME_BOX_MARGIN` of its largest side (room for growth), and their
height colours span the first state's range widened by :data:`FRAME_HEIGHT_MARGIN` of the
tissue's thickness on either side; a state outside widens the part it leaves (a line in the
log), so frames before and after that line differ in framing or colour scale. The final picture
is framed and coloured over every state pictured.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

__all__ = ["RunPictures", "FRAME_BOX_MARGIN", "FRAME_HEIGHT_MARGIN"]

#: snapshots in the timeline picture
TIMELINE_SNAPSHOTS = 5
#: resolution of the timeline picture (dots per inch)
FINAL_DPI = 120
#: pixels of one view of tissue_final.png (four views, two per row) and of tissue_NNNNNN.png
FINAL_VIEW_PIXELS = (960, 600)
FRAME_VIEW_PIXELS = (800, 500)
#: widening of the frames' camera box (fraction of its largest side) and of their height colour
#: range (fraction of the tissue's thickness, on either side)
FRAME_BOX_MARGIN = 0.2
FRAME_HEIGHT_MARGIN = 0.5


class RunPictures:
    """The pictures of one run's process: one pyvista plotter for all its 3D pictures, the
    frames' camera and colour range, and the box and ranges of every state pictured so far.

    ``log`` has ``write(line)`` and ``warning(line)`` (a RunLog); a picture that cannot be made
    is a warning (in :attr:`warnings` and the log), never the end of the run.
    """

    def __init__(self, out: Path, mesh, *, name: str, fold_threshold_um: float, log) -> None:
        self.out = out
        self.mesh = mesh
        self.name = name
        self.fold_threshold_um = fold_threshold_um
        self.log = log
        self.paths: list[Path] = []
        self.warnings: list[str] = []
        self._renderer = None  # one pyvista plotter for all the run's 3D pictures
        self._frame_spec = None  # camera and colour range of the frames' pictures
        self._states_spec = None  # the box and ranges of every state pictured so far

    def draw(self, relative: Path, *, kind: str, state, frames=()) -> None:
        """Draw one picture of the TissueState into ``out / relative``: ``kind`` "frame" (the
        apical surface, 3D), "final" (the 3D views and the fold regions
        (``analysis.fold_distance_um``) of the last state) or "timeline" (of the series'
        ``frames``, read back from their .vtu files)."""
        path = self.out / relative
        try:
            if kind == "timeline":
                from morphofold.plot.tissue import plot_timeline, save_figure

                fig = plot_timeline(self.mesh, self._snapshots(frames), name=self.name)
                save_figure(fig, path, dpi=FINAL_DPI)
            else:
                self._picture_3d(path, state, final=kind == "final")
        except Exception as exc:  # a picture never costs the run
            message = f"picture {relative} not made: {type(exc).__name__}: {exc}"
            self.warnings.append(message)
            self.log.warning(message)
            return
        if path not in self.paths:
            self.paths.append(path)

    def _picture_3d(self, path: Path, state, *, final: bool) -> None:
        from morphofold.plot.views3d import TissueRenderer, ViewSpec, save_png

        mesh, name = self.mesh, self.name
        this = ViewSpec.from_states(mesh, [(state.positions_um, None)])
        self._states_spec = this if self._states_spec is None else self._states_spec.union(this)
        if final:
            spec = replace(self._states_spec, window_size=FINAL_VIEW_PIXELS)
        else:
            if self._frame_spec is None or not self._frame_spec.covers(mesh, state.positions_um):
                wide = ViewSpec.from_states(mesh, [(state.positions_um, None)], margin=FRAME_BOX_MARGIN,
                                            window_size=FRAME_VIEW_PIXELS)
                pad = FRAME_HEIGHT_MARGIN * float(np.ptp(mesh.positions_um[:, 2]))  # of the thickness
                wide = replace(wide, clim=(this.clim[0] - pad, this.clim[1] + pad),
                               basal_clim=(this.basal_clim[0] - pad, this.basal_clim[1] + pad))
                if self._frame_spec is None:
                    self._frame_spec = wide
                else:
                    self._frame_spec = self._frame_spec.widened_to(wide)
                    self.log.write(f"t = {state.time_s:.6g} s: the tissue left the frame pictures' box or "
                                   "colour range; widened from this frame on")
            spec = self._frame_spec
        if self._renderer is None:
            self._renderer = TissueRenderer(mesh, spec)
        self._renderer.spec = spec
        if final:
            from morphofold.analysis.folds import detect_folds

            threshold = self.fold_threshold_um
            folds = detect_folds(mesh, state.positions_um, threshold_um=threshold)
            image = self._renderer.sheet(state.positions_um, time_s=state.time_s, name=name,
                                         element_fold=folds.element_fold, fold_threshold_um=threshold)
        else:
            image = self._renderer.image("apical", state.positions_um, time_s=state.time_s, name=name)
        save_png(image, path)

    def close(self) -> None:
        """Free the plotter (its OpenGL context) of the 3D pictures."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def _snapshots(self, frames) -> list[tuple[float, np.ndarray]]:
        from morphofold.io.vtk import read_vtu

        frames = list(frames)
        if len(frames) > TIMELINE_SNAPSHOTS:
            pick = np.unique(np.round(np.linspace(0, len(frames) - 1, TIMELINE_SNAPSHOTS)).astype(int))
            frames = [frames[i] for i in pick]
        return [(f.time_s, read_vtu(self.out / f.file)[0]) for f in frames]
