"""Self-contact of the tissue surfaces (spec section 2.6): per-step packing pairs and the
between-step binding updates. Engine-neutral: both engines reach it through the problem
(``morphofold.problem.TissueProblem``); the settings are the scenario's ``[contact]`` section
(``morphofold.config.schema.ContactSection``).

Where each part happens (spec 2.8):

- ``ContactModel.before_step`` (a ``StateUpdater``): update node adhesion, then elemental
  collapse, at the start of every nominal step. New pairs move to their mid-points; all pairs are
  kept in ``TissueState.extras`` (``contact.adhesion_pairs``, ``contact.collapse_pairs``: (k, 2)
  int64 rows (master, slave)), so checkpoints keep them and a resumed run rebinds them; the
  bindings become constraints of the sub-step (``constraints_with_bindings``).
- With ``[contact.barrier]`` and κ "auto": the barrier's adaptive stiffness κ (pN/µm³) is kept in
  ``TissueState.extras`` too (``contact.barrier_stiffness``, written by ``after_step``, read back
  by ``before_step``), so a resumed run continues with the κ the run had reached.
- ``ContactModel.packing_terms`` (from the packing part, ``morphofold.contact.terms.PackingTerm``,
  prepared before the Newton loop): detect the packing pairs at x_{n-1}; the forces and
  Jacobian blocks of eq. (24)-(26) are then evaluated at every Newton iterate.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from morphofold.config.schema.contact import ContactSection
from morphofold.constraints import ReducedDofs
from morphofold.contact.binding import NodeElements, bind_pairs, binding_groups, collapse_candidates, element_edges
from morphofold.contact.packing import (
    element_sharing_keys,
    find_close_pairs,
    nodal_side_lengths,
    nodal_volumes_um3,
    packing_forces_and_blocks,
)
from morphofold.mesh.prism_mesh import NodeSurface, PrismMesh
from morphofold.state import TissueState

__all__ = ["ContactModel", "PackingTerms", "ADHESION_KEY", "COLLAPSE_KEY", "BARRIER_STIFFNESS_KEY"]

ADHESION_KEY = "contact.adhesion_pairs"
COLLAPSE_KEY = "contact.collapse_pairs"
BARRIER_STIFFNESS_KEY = "contact.barrier_stiffness"  # () float: the adaptive barrier κ, pN/µm³
_NO_PAIRS = np.zeros((0, 2), np.int64)


class PackingTerms:
    """The packing pairs of one step and their forces / Jacobian blocks at any iterate."""

    def __init__(self, pairs: np.ndarray, amplitude_pn: np.ndarray, threshold_um: np.ndarray,
                 saturation: float, midpoint_fraction: float):
        self.pairs = pairs  # (P, 2)
        self.amplitude_pn = amplitude_pn  # (P,) <m>
        self.threshold_um = threshold_um  # (P,) Δpack
        self.saturation = saturation  # s_sat of eq. (25)
        self.midpoint_fraction = midpoint_fraction  # d0 / Δpack

    @property
    def num_pairs(self) -> int:
        return int(self.pairs.shape[0])

    def forces(self, positions_um: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return packing_forces_and_blocks(positions_um, self.pairs, self.amplitude_pn, self.threshold_um,
                                         self.saturation, self.midpoint_fraction)

    def nodal_forces(self, positions_um: np.ndarray, f_i: np.ndarray) -> np.ndarray:
        """(N * 3,) packing force on every DOF (f_i on the first node, -f_i on the second), pN."""
        out = np.zeros(positions_um.shape)
        np.add.at(out, self.pairs[:, 0], f_i)
        np.add.at(out, self.pairs[:, 1], -f_i)
        return out.reshape(-1)

    @staticmethod
    def residual_blocks(B: np.ndarray) -> np.ndarray:
        """(P, 6, 6) derivative of the residual terms -f_i, -f_j w.r.t. (x_i, x_j): [[-B, B], [B, -B]]."""
        P = B.shape[0]
        out = np.empty((P, 2, 3, 2, 3))
        out[:, 0, :, 0, :] = -B
        out[:, 0, :, 1, :] = B
        out[:, 1, :, 0, :] = B
        out[:, 1, :, 1, :] = -B
        return out.reshape(P, 6, 6)


class ContactModel:
    """Packing, adhesion and node collapse of one mesh (built once per run)."""

    def __init__(self, mesh: PrismMesh, settings: ContactSection, base_reduced: ReducedDofs,
                 shape_gradients_ref: np.ndarray, reference_element_volumes_um3: np.ndarray):
        self.mesh = mesh
        self.settings = settings
        self._elements = mesh.elements.astype(np.int64)
        self._shape_gradients_ref = shape_gradients_ref
        self._ref_volumes = reference_element_volumes_um3
        N = mesh.num_nodes
        self._groups = [np.flatnonzero(mesh.node_surface == NodeSurface.APICAL),
                        np.flatnonzero(mesh.node_surface == NodeSurface.BASAL)]
        self._sharing_keys = element_sharing_keys(self._elements, N)
        self._node_elements = NodeElements(self._elements, N)
        self._edges = element_edges(self._elements)
        d = mesh.positions_um[self._edges[:, 0]] - mesh.positions_um[self._edges[:, 1]]
        self._edge_reference_squared = np.einsum("ki,ki->k", d, d)
        # nodes with a constraint of the boundary conditions (fixed DOF, slave or master of a
        # no-bending column): their partner moves onto them (see binding.py)
        constrained = np.zeros(3 * N, dtype=bool)
        constrained[base_reduced.fixed_dofs] = True
        constrained[base_reduced.slave_dofs] = True
        constrained[base_reduced.master_dofs] = True
        self._constrained = constrained.reshape(N, 3).any(axis=1)
        self._side_cache: tuple[np.ndarray, np.ndarray] | None = None
        # the barrier part (contact/barrier.py BarrierTerm) with [contact.barrier]: its adaptive κ
        # goes into the state (set by TissueProblem.build, which makes this model a state updater)
        self.barrier = None
        self._surface_triangles: np.ndarray | None = None  # the collision surface's, unwelded (barrier on)

    def _side_lengths(self, positions_um: np.ndarray) -> np.ndarray:
        """(N,) local side length per node, kept for the last positions seen: the adhesion search
        (before_step) and the packing search of the same step share it unless adhesion moved
        nodes (comparing the positions costs far less than the grid)."""
        if self._side_cache is None or not np.array_equal(self._side_cache[0], positions_um):
            self._side_cache = (np.array(positions_um, float), nodal_side_lengths(positions_um, self._elements))
        return self._side_cache[1]

    # --- bindings kept in the state ---------------------------------------------------------
    @staticmethod
    def pairs_in(extras: dict, key: str) -> np.ndarray:
        return np.asarray(extras.get(key, _NO_PAIRS), np.int64).reshape(-1, 2)

    def bindings(self, extras: dict) -> np.ndarray:
        """(k, 2) all contact bindings (master, slave) recorded in the state's extras."""
        return np.concatenate([self.pairs_in(extras, ADHESION_KEY), self.pairs_in(extras, COLLAPSE_KEY)])

    def counts(self, extras: dict) -> dict:
        """The binding counts of the state (packing_pairs 0: the packing part's count replaces it)."""
        return {
            "packing_pairs": 0,
            "adhesions": int(self.pairs_in(extras, ADHESION_KEY).shape[0]),
            "collapses": int(self.pairs_in(extras, COLLAPSE_KEY).shape[0]),
        }

    # --- StateUpdater: adhesion and collapse between steps (spec 2.8) -----------------------
    def before_step(self, model: Any, state: "TissueState", dt_s: float) -> "TissueState":
        s = self.settings
        self._restore_barrier_stiffness(state)
        if not (s.adhesion_on or s.collapse_on):
            return state
        bound = self.bindings(state.extras)
        eligible = np.ones(self.mesh.num_nodes, dtype=bool)
        eligible[bound.ravel()] = False
        x = state.positions_um
        updates = {}
        if s.adhesion_on:
            thresholds = s.adhesion.threshold_fraction * self._side_lengths(x)
            candidates, _ = find_close_pairs(x, self._groups, thresholds, self._sharing_keys)
            x, new = bind_pairs(x, candidates, eligible, self._node_elements, self._elements, self._shape_gradients_ref,
                                self._constrained, self._surface_stays_clean(bound, x))
            eligible[new.ravel()] = False
            bound = np.concatenate([bound, new])
            updates[ADHESION_KEY] = np.concatenate([self.pairs_in(state.extras, ADHESION_KEY), new])
        if s.collapse_on:
            candidates, _ = collapse_candidates(x, self.mesh.positions_um, self._edges, s.collapse.edge_fraction,
                                                self._edge_reference_squared)
            x, new = bind_pairs(x, candidates, eligible, self._node_elements, self._elements, self._shape_gradients_ref,
                                self._constrained, self._surface_stays_clean(bound, x))
            updates[COLLAPSE_KEY] = np.concatenate([self.pairs_in(state.extras, COLLAPSE_KEY), new])
        moved = TissueState(state.time_s, state.step_index, x, state.growth_gradients, state.extras)
        return moved.with_extras(**updates)

    def _surface_stays_clean(self, held: np.ndarray, positions_um: np.ndarray):
        """With [contact.barrier]: a binding is accepted only if, after its move, the boundary
        surface (the bindings welded, ``contact/surface.py``) does not intersect itself, since
        the barrier's collision-free steps start from an intersection-free x_{n-1}. Checked on the
        patch of faces the move touches (``BindingSurfaceCheck``). None otherwise."""
        if not self.settings.barrier_on:
            return None
        from morphofold.contact.surface import BindingSurfaceCheck, surface_triangles

        mesh = self.mesh
        if self._surface_triangles is None:
            self._surface_triangles = surface_triangles(self._elements, mesh.node_on_symmetry_line)
        check = BindingSurfaceCheck(mesh.positions_um, self._elements, mesh.node_on_symmetry_line, held, positions_um,
                                    triangles=self._surface_triangles)
        return check.admits

    def after_step(self, model: Any, previous: "TissueState", state: "TissueState") -> "TissueState":
        if self.barrier is None or not self.barrier.adaptive:
            return state
        return state.with_extras(**{BARRIER_STIFFNESS_KEY: np.array(float(self.barrier.stiffness))})

    def _restore_barrier_stiffness(self, state: "TissueState") -> None:
        """κ from the state (a checkpoint's, on resume; in a running run the value ``after_step``
        just wrote, so nothing changes); a state without it (the first step) keeps κ_min."""
        if self.barrier is not None and self.barrier.adaptive and BARRIER_STIFFNESS_KEY in state.extras:
            self.barrier.stiffness = float(np.asarray(state.extras[BARRIER_STIFFNESS_KEY]))

    # --- packing: once per step, before the Newton loop (spec 2.8) --------------------------
    def packing_terms(self, positions_um: np.ndarray, growth_gradients: np.ndarray,
                      bindings: np.ndarray) -> PackingTerms | None:
        """The packing pairs within Δpack at ``positions_um`` (x_{n-1}), or None when there are none."""
        if not self.settings.packing_on:
            return None
        s = self.settings.packing
        N = self.mesh.num_nodes
        thresholds = s.threshold_fraction * self._side_lengths(positions_um)
        groups = binding_groups(bindings, N) if bindings.size else None
        pairs, d = find_close_pairs(positions_um, self._groups, thresholds, self._sharing_keys, groups)
        if pairs.shape[0] == 0:
            return None
        vol = nodal_volumes_um3(self._ref_volumes, growth_gradients, self._elements, N)
        amplitude = s.force_per_volume_pa_per_um * 0.5 * (vol[pairs[:, 0]] + vol[pairs[:, 1]])
        threshold = 0.5 * (thresholds[pairs[:, 0]] + thresholds[pairs[:, 1]])
        return PackingTerms(pairs, amplitude, threshold, s.saturation, s.midpoint_fraction)
