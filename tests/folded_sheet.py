"""Synthetic folded sheets with known folds for the fold-analysis tests.

A slab (tests/slab.py) of length L along x, thickness T and width W along y is bent along x
into a profile made of flat pieces and folds. The sheet's mid-surface follows a curve given by
its arc length s (= reference x) and heading angle theta(s); each fold is a U: a quarter bend
of radius RC down, a vertical wall of length WALL, a half circle of radius R at the bottom, a
wall up, a quarter bend up. A node at reference (s, y, z) goes to c(s) + (z - T/2) n(s), with
n = (-sin theta, cos theta) the apical-side normal, so reference z = T (apical) lies on the
inside of the fold: the apical walls of one fold face each other 2 (R - T/2) apart.

Known values: the fold centre (its deepest apical point) lies at x = start + RC + R; the
apical depth below the flat apical surface is RC + WALL + R.
"""

from __future__ import annotations

import numpy as np
from slab import slab_mesh

T, W = 3.0, 4.0
RC, R, WALL, FLAT = 2.0, 2.5, 6.0, 10.0
H = 0.5  # element size along x (µm)
FOLD_ARC = np.pi * RC + 2 * WALL + np.pi * R  # arc length of one fold
FOLD_WIDTH = 2 * RC + 2 * R  # its extent along x
FOLD_DEPTH = RC + WALL + R


def _curvature_pieces(n_folds: int, sign: float, formed: int, radii=None, flats=None):
    radii = [R] * n_folds if radii is None else list(radii)
    flats = [FLAT] * (n_folds + 1) if flats is None else list(flats)
    # the last flat piece takes up what the others gave, so the arc length (the mesh) stays
    flats[-1] += FLAT * (n_folds + 1) - sum(flats)
    pieces = [(flats[0], 0.0)]
    for k in range(n_folds):
        if k >= formed:  # not formed yet: flat, the same arc length
            pieces += [(FOLD_ARC, 0.0), (flats[k + 1], 0.0)]
            continue
        # a wider bottom (radius r) with shorter walls: the same arc length as a default fold
        r = radii[k]
        wall = WALL - np.pi * (r - R) / 2
        pieces += [(np.pi * RC / 2, -sign / RC), (wall, 0.0), (np.pi * r, sign / r), (wall, 0.0),
                   (np.pi * RC / 2, -sign / RC), (flats[k + 1], 0.0)]
    return pieces


def sheet_length(n_folds: int) -> float:
    return FLAT * (n_folds + 1) + n_folds * FOLD_ARC


def fold_centres_x(n_folds: int) -> np.ndarray:
    """Current x of each fold's centre."""
    return np.array([FLAT * (k + 1) + k * FOLD_WIDTH + RC + R for k in range(n_folds)])


def folded_sheet(n_folds: int, *, apical_inside: bool = True, half: bool = True, formed: int | None = None,
                 radii_um=None, flats_um=None):
    """(mesh, positions): the reference slab and its folded positions.

    ``apical_inside=False`` bends the other way (ridges of the apical surface, folds of the
    basal one). ``half=False`` centres the slab on y = 0 (a whole domain).
    ``formed``: only the first ``formed`` folds are made, the others stay flat (default: all).
    ``radii_um``: the bottom radius of each fold (default R; walls shortened to keep the arc
    length): the apical walls face each other 2 (r - T/2) apart. ``flats_um``: the n_folds + 1
    flat lengths before, between and after the folds (default FLAT each; the last one takes up
    the difference, so the mesh is the same for every choice).
    """
    length = sheet_length(n_folds)
    nx = int(round(length / H))
    mesh = slab_mesh(nx, 4, 2, lx=length, ly=W, lz=T)
    if not half:
        from dataclasses import replace

        p = mesh.positions_um.copy()
        p[:, 1] -= W / 2
        mesh = replace(mesh, positions_um=p, node_on_symmetry_line=np.zeros(mesh.num_nodes, bool))
    sign = 1.0 if apical_inside else -1.0
    pieces = _curvature_pieces(n_folds, sign, n_folds if formed is None else formed, radii_um, flats_um)
    # heading theta(s) piecewise linear (piecewise-constant curvature), the centre line by
    # integrating (cos, sin) exactly on each piece
    s_nodes = np.unique(mesh.positions_um[:, 0])
    edges = np.cumsum([0.0] + [L for L, _ in pieces])
    edges[-1] = max(edges[-1], s_nodes.max())

    def centre(s):
        s = np.asarray(s, float)
        x = np.zeros_like(s)
        z = np.zeros_like(s)
        th = np.zeros_like(s)
        x0 = z0 = t0 = 0.0
        for (L, k), a in zip(pieces, edges[:-1]):
            ds = np.clip(s - a, 0.0, L)
            inside = (s >= a) & (s <= a + L + 1e-12)
            if abs(k) < 1e-15:
                xs, zs, ts = x0 + ds * np.cos(t0), z0 + ds * np.sin(t0), t0 + 0 * ds
            else:
                ts = t0 + k * ds
                xs = x0 + (np.sin(ts) - np.sin(t0)) / k
                zs = z0 - (np.cos(ts) - np.cos(t0)) / k
            x = np.where(inside, xs, x)
            z = np.where(inside, zs, z)
            th = np.where(inside, ts, th)
            t_end = t0 + k * L
            if abs(k) < 1e-15:
                x0, z0 = x0 + L * np.cos(t0), z0 + L * np.sin(t0)
            else:
                x0, z0 = x0 + (np.sin(t_end) - np.sin(t0)) / k, z0 - (np.cos(t_end) - np.cos(t0)) / k
            t0 = t_end
        return x, z, th

    ref = mesh.positions_um
    cx, cz, th = centre(ref[:, 0])
    d = ref[:, 2] - T / 2
    pos = np.column_stack([cx - d * np.sin(th), ref[:, 1], cz + d * np.cos(th)])
    return mesh, pos


def write_fake_run(out, n_folds: int = 3, *, half: bool = True, stretch: float | None = None):
    """An output folder like ``morphofold run`` writes (series.pvd, frames, summary.json,
    scenario.toml, log.txt) whose frames form the folds one after the other: frame k at
    t = k h has the first k folds. ``elastic_strain`` is the exact Green strain of the frame.
    Returns the mesh and the list of frame positions."""
    import json
    from pathlib import Path

    from morphofold.analysis.strain import element_elastic_strain
    from morphofold.io.series import SeriesWriter

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    frames = []
    with SeriesWriter(out, resume=False) as series:
        for k in range(n_folds + 1):
            mesh, pos = folded_sheet(n_folds, half=half, formed=k)
            frames.append(pos)
            strain = element_elastic_strain(mesh.positions_um, pos, mesh.elements)
            series.write_frame(3600.0 * k, pos, mesh.elements, point_data={"displacement": pos - mesh.positions_um},
                               cell_data={"elastic_strain": strain, "layer": mesh.element_layer.astype(np.int32),
                                          "placement": mesh.element_placement.astype(np.int32)})
    (out / "summary.json").write_text(json.dumps({"format": "morphofold-run-summary", "status": "running",
                                                  "steps": [], "totals": {}}))
    (out / "scenario.toml").write_text(f'[scenario]\nname = "folded sheet"\n[mesh]\nhalf_domain = {str(half).lower()}\n')
    (out / "log.txt").write_text("x INFO started\nx INFO    layers (cell data 'layer'): 0 = columnar; "
                                 "compartments: 0 = tissue; placement: 0 = basal, 1 = apical, 2 = middle\n")
    return mesh, frames
