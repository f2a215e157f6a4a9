"""Intersection-free self-contact: the Incremental Potential Contact barrier (Li et al., ACM TOG
2020) through the IPC Toolkit (``ipctk``), as one part of a sub-step's problem
(``morphofold.physics.terms``). Engine-neutral: imports neither engine.

The barrier energy B(x) = κ Σ_k b(d_k², d̂²) over the active pairs k of the boundary surface
(vertex-face and edge-edge pairs closer than the activation distance d̂, IPC's clamped log
barrier b(s, ŝ) = -(s - ŝ)² ln(s/ŝ) of the squared distance s = d²) enters each backward-Euler
sub-step's incremental potential:

- residual += ∇B (pN), tangent += the Hessian of B (ipctk's sum of the pairs' 12 x 12 Hessians,
  handed on as 2 x 2 blocks in input DOFs, ``hessian_blocks``), each pair's Hessian projected
  with ``PSDProjectionMethod.CLAMP`` until Newton has settled, exact from
  then on (``PreparedBarrier._settled``: the projection drops the barrier's negative curvature
  and makes Newton converge linearly; the exact Hessian far from the solution sends updates into
  the barrier). The block pattern changes from one iterate to the next as pairs enter and leave
  the active set;
- every Newton update is cut to IPC's collision-free step size (continuous collision detection,
  ``compute_collision_free_stepsize``, TightInclusion CCD with its conservative rescaling 0.8),
  so every iterate, hence every converged sub-step, is intersection-free. An update too small to
  bring any pair near the floor (``SURE_CLEARANCE_FRACTION``) gets 1 without the CCD, which is
  what the CCD returns for it. The active set's broad-phase candidates are kept across iterates
  that stay within a margin of where they were built (``CANDIDATE_MARGIN_FRACTION``).

Units: positions µm, d̂ µm, κ pN/µm³ (B in pN·µm, since b is in µm⁴).

d̂ defaults to 0.1 x the mean edge length of the surface at the reference: well below the
adhesion distance (0.4 x the side length, spec 2.6.2), so surfaces still come close enough to bind.

κ "auto" (IPC's adaptive stiffness, ``initial_barrier_stiffness`` / ``update_barrier_stiffness``):
κ_min = k̄ / d̂² with k̄ the nodal elastic stiffness of the scene (pN/µm; ``nodal_stiffness``), so
that the barrier's stiffness in the middle of its range is that of a node of tissue; κ starts at
κ_min (IPC's rule with no energy gradient given: the rule's projection needs the other parts'
gradient, which a part does not see) and doubles, up to IPC's κ_max = 100 κ_min, whenever the
minimum distance is below IPC's ε (1e-9 x the bounding-box diagonal) and still decreasing between
iterates. κ is kept across sub-steps for the run and in the state (``ContactModel`` writes it to
``TissueState.extras`` after every step), so checkpoints keep it and a resumed run continues with it.

Bound nodes (adhesion, collapse) are their masters in the collision mesh (``surface.py``), rebuilt
when the binding set changes; on a half mesh the mirror half is part of the collision mesh.
"""

from __future__ import annotations

import ipctk
import numpy as np
import scipy.sparse

from morphofold.config.schema.contact import BarrierSettings
from morphofold.contact.surface import CollisionSurface, boundary_triangles
from morphofold.physics.terms import SubstepContext, Tangent

__all__ = ["BarrierSettings", "BarrierTerm", "PreparedBarrier", "DEFAULT_ACTIVATION_FRACTION", "hessian_blocks",
           "nodal_stiffness"]

DEFAULT_ACTIVATION_FRACTION = 0.1  # d̂ / mean surface edge length when no d̂ is given
MAX_STIFFNESS_RATIO = 100.0  # IPC's κ_max / κ_min
FRACTION_TO_BOUNDARY = 0.5  # no Newton iterate comes closer than this x the current smallest distance
EXACT_WHEN_SETTLED = True  # the exact barrier Hessian once Newton has settled (PreparedBarrier._settled)
SETTLED_MOVE_FRACTION = 0.01  # settled: the surface moved less than this x the smallest distance
# the CCD is skipped when the pairs' distances provably stay above the floor by this fraction of
# their gap to it and more (TightInclusion is conservative only within its tolerance of the floor)
SURE_CLEARANCE_FRACTION = 0.5
# the active set's broad-phase candidates are kept while no vertex moves more than this x d̂
CANDIDATE_MARGIN_FRACTION = 0.5
_IPC_D0_FRACTION = 1e-8  # IPC's reference distance for κ_min, as a fraction of the bbox diagonal
# TightInclusion's default iteration cap (1e7) costs tens of seconds on a near-degenerate pair
# (faces moving exactly towards each other with a minimum distance); past the cap it returns a
# conservative, smaller time of impact, so a lower cap only shortens a step, never admits a crossing
_NARROW_PHASE_CCD = ipctk.TightInclusionCCD(tolerance=1e-6, max_iterations=100_000)


def nodal_stiffness(reference_um: np.ndarray, elements: np.ndarray, youngs_modulus_pa) -> float:
    """k̄ = E h (pN/µm): the stiffness of a cube of tissue of edge h, with E the mean Young's
    modulus of the elements on the boundary surface and h the mean edge length of its faces."""
    el = np.asarray(elements, np.int64)
    tri = boundary_triangles(el)
    e = reference_um[tri] - reference_um[np.roll(tri, 1, axis=1)]
    h = float(np.linalg.norm(e, axis=2).mean())
    E = np.broadcast_to(np.asarray(youngs_modulus_pa, float), (el.shape[0],))
    on_surface = np.zeros(reference_um.shape[0], bool)
    on_surface[tri.ravel()] = True
    return float(E[np.any(on_surface[el], axis=1)].mean()) * h


def _bbox_diagonal(vertices: np.ndarray) -> float:
    return float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))


def hessian_blocks(hessian, vertex_dofs: np.ndarray, vertex_sign: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sᵀ H S of a sparse Hessian H on the collision vertices' DOFs (3 v + component) as 2 x 2
    blocks in input DOFs: (P, 2) DOFs, (P, 2, 2) values. S maps a collision vertex's DOFs to its
    node's, times ``vertex_sign`` (a mirror image's y flips). One block per stored entry (a, b)
    of H with a < b, [[0, H_ab], [H_ba, 0]] at (S a, S b), and one per stored diagonal entry,
    [[H_aa, 0], [0, 0]] at (S a, S a): every entry of H is added once where Sᵀ H S has it and
    the zeros add nothing (a repeated DOF, a node and its mirror image in one pair, sums as in
    any assembly). H's pattern must be symmetric (ipctk sums dense symmetric pair blocks)."""
    H = scipy.sparse.csr_matrix(hessian)
    H.sum_duplicates()
    T = H.T.tocsr()  # T_ab = H_ba
    T.sum_duplicates()
    if not (np.array_equal(H.indptr, T.indptr) and np.array_equal(H.indices, T.indices)):
        raise ValueError("the barrier Hessian's nonzero pattern is not symmetric")
    sign = np.asarray(vertex_sign, float).reshape(-1)
    full = np.asarray(vertex_dofs, np.int64).reshape(-1)
    a = np.repeat(np.arange(H.shape[0], dtype=np.int64), np.diff(H.indptr))
    b = H.indices.astype(np.int64)
    flip = sign[a] * sign[b]
    upper, diagonal = a < b, a == b
    n_upper = int(upper.sum())
    dofs = np.empty((n_upper + int(diagonal.sum()), 2), np.int64)
    blocks = np.zeros((dofs.shape[0], 2, 2))
    dofs[:n_upper, 0], dofs[:n_upper, 1] = full[a[upper]], full[b[upper]]
    blocks[:n_upper, 0, 1] = H.data[upper] * flip[upper]
    blocks[:n_upper, 1, 0] = T.data[upper] * flip[upper]
    dofs[n_upper:, 0] = dofs[n_upper:, 1] = full[a[diagonal]]
    blocks[n_upper:, 0, 0] = H.data[diagonal] * flip[diagonal]
    return dofs, blocks


class BarrierTerm:
    """The IPC barrier of one mesh (built once per run); ``prepare`` gives one sub-step's part."""

    name = "barrier"

    def __init__(self, reference_um: np.ndarray, elements: np.ndarray, on_symmetry_line: np.ndarray | None,
                 settings: BarrierSettings, *, nodal_stiffness_pn_per_um: float):
        self.settings = settings
        self._reference = np.asarray(reference_um, float)
        self._elements = np.asarray(elements, np.int64)
        self._symmetry = on_symmetry_line
        self._surfaces: dict[bytes, CollisionSurface] = {}
        rest = self.surface(np.zeros((0, 2), np.int64))
        self.activation_distance_um = float(settings.activation_distance_um or
                                            DEFAULT_ACTIVATION_FRACTION * rest.mean_edge_length_um)
        self.bbox_diagonal_um = _bbox_diagonal(rest.vertices(self._reference))
        self.adaptive = settings.stiffness == "auto"
        if self.adaptive:
            self.stiffness, self.max_stiffness = self._initial_stiffness(nodal_stiffness_pn_per_um)
        else:
            self.stiffness = self.max_stiffness = float(settings.stiffness)

    @classmethod
    def for_problem(cls, problem, settings: BarrierSettings) -> "BarrierTerm":
        """The barrier part of a ``morphofold.problem.TissueProblem`` with ``[contact.barrier]``."""
        m = problem.mesh
        return cls(m.positions_um, m.elements, m.node_on_symmetry_line, settings,
                   nodal_stiffness_pn_per_um=nodal_stiffness(m.positions_um, m.elements, problem.youngs_modulus_pa))

    def _initial_stiffness(self, nodal_stiffness: float) -> tuple[float, float]:
        """IPC's ``initial_barrier_stiffness`` with the scale that makes κ_min = k̄ / d̂², and no
        energy gradient (κ = κ_min). Returns (κ, κ_max) in pN/µm³."""
        dhat = self.activation_distance_um
        barrier = ipctk.ClampedLogBarrier()
        d0 = (_IPC_D0_FRACTION * self.bbox_diagonal_um) ** 2
        # IPC: κ_min = scale * mass / (4 d0 b''(d0, d̂²)); choose the scale for κ_min = k̄ / d̂²
        scale = 4.0 * d0 * barrier.second_derivative(d0, dhat * dhat) / dhat**2
        none = np.zeros(3)
        _, kappa_max = ipctk.initial_barrier_stiffness(self.bbox_diagonal_um, barrier, dhat, nodal_stiffness,
                                                       none, none, scale)
        return kappa_max / MAX_STIFFNESS_RATIO, kappa_max

    def surface(self, bindings: np.ndarray) -> CollisionSurface:
        """The collision surface of a binding set (cached by the set)."""
        b = np.ascontiguousarray(np.asarray(bindings, np.int64).reshape(-1, 2))
        key = b.tobytes()
        if key not in self._surfaces:
            self._surfaces[key] = CollisionSurface(self._reference, self._elements, self._symmetry, b)
        return self._surfaces[key]

    def prepare(self, context: SubstepContext) -> "PreparedBarrier":
        part = PreparedBarrier(self, self.surface(context.bindings))
        part.min_distance_um(np.asarray(context.previous_positions_um, float).reshape(-1))  # the pairs at x_{n-1}
        part.counts = {"barrier_pairs": part.active_pairs}
        return part

    def raise_stiffness(self, previous_min_distance_sq: float, min_distance_sq: float) -> None:
        """IPC's adaptive κ (squared distances, µm²)."""
        if self.adaptive:
            self.stiffness = ipctk.update_barrier_stiffness(previous_min_distance_sq, min_distance_sq,
                                                            self.max_stiffness, self.stiffness, self.bbox_diagonal_um)


class PreparedBarrier:
    """The barrier of one sub-step (one binding set): a ``PreparedTerm``. The active set is
    rebuilt at every new iterate (cached for the last positions seen, so residual and tangent at
    one iterate share it)."""

    def __init__(self, term: BarrierTerm, surface: CollisionSurface):
        self.term = term
        self.surface = surface
        self.counts: dict = {}  # barrier_pairs: the active pairs at x_{n-1} (set by BarrierTerm.prepare)
        self.active_pairs = 0  # at the last iterate
        self.ccd_cuts = 0  # updates shortened by the CCD in this sub-step
        self._key: bytes | None = None
        self._collisions = ipctk.NormalCollisions()
        self._broad_phase: tuple[np.ndarray, ipctk.Candidates] | None = None  # (surface at its build, candidates)
        self._min_distance_sq = np.inf
        # CLAMP: IPC's PSD projection of each pair's Hessian; NONE gives the exact Hessian (tests)
        self.psd_projection = ipctk.PSDProjectionMethod.CLAMP
        # the exact Hessian once Newton has settled (``_settled``); False: always projected
        self.exact_when_settled = EXACT_WHEN_SETTLED
        self._last_tangent_vertices: np.ndarray | None = None
        self._last_step_cut = False
        self._last_move = np.inf
        self._last_exact = False
        self.exact_tangents = 0  # tangents with the exact Hessian in this sub-step

    # --- the active set at an iterate --------------------------------------------------------
    def _active(self, positions_flat: np.ndarray):
        x = np.asarray(positions_flat, float)
        key = x.tobytes()
        V = self.surface.vertices(x)
        if key != self._key:
            dhat = self.term.activation_distance_um
            self._collisions = ipctk.NormalCollisions()
            self._collisions.build(self._candidates(V), self.surface.mesh, V, dhat)
            d2 = self._collisions.compute_minimum_distance(self.surface.mesh, V)
            self.term.raise_stiffness(self._min_distance_sq, d2)
            self._min_distance_sq = d2
            self._key = key
            self.active_pairs = len(self._collisions)
        return V, self._collisions

    def _candidates(self, V: np.ndarray) -> ipctk.Candidates:
        """The broad phase's candidate pairs for the active set at V: built with bounding boxes
        inflated by d̂/2 + ``CANDIDATE_MARGIN_FRACTION`` d̂ at some earlier iterate, and kept while
        no vertex has moved more than that margin from there, so that they hold every pair closer
        than d̂ at V (IPC's own build inflates by d̂/2 at V itself)."""
        margin = CANDIDATE_MARGIN_FRACTION * self.term.activation_distance_um
        if self._broad_phase is not None:
            V_built, candidates = self._broad_phase
            if V_built.shape == V.shape and float(np.max(np.linalg.norm(V - V_built, axis=1), initial=0.0)) <= margin:
                return candidates
        candidates = ipctk.Candidates()
        candidates.build(self.surface.mesh, V, 0.5 * self.term.activation_distance_um + margin)
        self._broad_phase = (V.copy(), candidates)
        return candidates

    def _potential(self) -> ipctk.BarrierPotential:
        return ipctk.BarrierPotential(self.term.activation_distance_um, self.term.stiffness)

    def min_distance_um(self, positions_flat: np.ndarray) -> float:
        """Smallest distance (µm) between active primitives (inf when none is active)."""
        self._active(positions_flat)
        return float(np.sqrt(self._min_distance_sq))

    # --- the PreparedTerm protocol -----------------------------------------------------------
    def energy(self, positions_flat: np.ndarray) -> float:
        """B(x), pN·µm."""
        V, collisions = self._active(positions_flat)
        return float(self._potential()(collisions, self.surface.mesh, V))

    def residual(self, positions_flat: np.ndarray) -> np.ndarray:
        """(3N,) ∇B (pN) in input DOF numbering; zero on nodes off the surface and on slaves."""
        V, collisions = self._active(positions_flat)
        if len(collisions) == 0:
            return np.zeros(np.asarray(positions_flat).size)
        g = self._potential().gradient(collisions, self.surface.mesh, V)
        return self.surface.to_full(g)

    def _settled(self, V: np.ndarray) -> bool:
        """Whether Newton has settled near a solution (V: the surface at this tangent's iterate):
        the surface moved less than ``SETTLED_MOVE_FRACTION`` x the smallest distance since the
        last tangent, that update was not cut by the CCD, and, if it came from an exact tangent,
        it was less than half the update before (Newton contracting). Then the barrier's
        linearisation holds over the next update and its exact Hessian restores Newton's
        quadratic convergence; farther away the exact Hessian's negative curvature (b' < 0 times
        the Hessian of d²) sends updates into the barrier, and the projected one is used."""
        last, self._last_tangent_vertices = self._last_tangent_vertices, V
        if last is None or last.shape != V.shape:
            return False
        moved = float(np.max(np.linalg.norm(V - last, axis=1), initial=0.0))
        previous, self._last_move = self._last_move, moved
        contracting = not self._last_exact or moved < 0.5 * previous
        self._last_exact = (contracting and not self._last_step_cut
                            and moved < SETTLED_MOVE_FRACTION * np.sqrt(self._min_distance_sq))
        return self._last_exact

    def tangent(self, positions_flat: np.ndarray) -> Tangent:
        """The Hessian of B (pN/µm), PSD-projected pair by pair until Newton has settled, in input
        DOFs: ipctk's Hessian on the collision vertices (its pairs' 12 x 12 blocks summed), Sᵀ H S
        (``hessian_blocks``)."""
        V, collisions = self._active(positions_flat)
        settled = self._settled(V)
        if len(collisions) == 0:
            return Tangent(block_dofs=np.zeros((0, 2), np.int64), blocks=np.zeros((0, 2, 2)))
        psd = self.psd_projection
        if settled and self.exact_when_settled:
            psd = ipctk.PSDProjectionMethod.NONE
            self.exact_tangents += 1
        H = self._potential().hessian(collisions, self.surface.mesh, V, psd)
        dofs, blocks = hessian_blocks(H, self.surface.vertex_dofs, self.surface.vertex_sign)
        return Tangent(block_dofs=dofs, blocks=blocks)

    def max_step_fraction(self, positions_flat: np.ndarray, update_flat: np.ndarray) -> float:
        """IPC's collision-free step size of the update (CCD on the linear trajectory), in [0, 1]."""
        x = np.asarray(positions_flat, float)
        V0 = self.surface.vertices(x)
        V1 = self.surface.vertices(x + np.asarray(update_flat, float))
        # fraction to the boundary (interior-point rule): no iterate comes closer than half the
        # current smallest distance (d̂ when no pair is active), so that one Newton update does
        # not jump deep into the barrier, where its gradient is huge
        nearest = min(self.min_distance_um(x), self.term.activation_distance_um)
        floor = FRACTION_TO_BOUNDARY * nearest
        # every pair of primitives is at least ``nearest`` apart at x (the active set holds all
        # pairs closer than d̂), and along the linear trajectory a point-triangle or edge-edge
        # distance shrinks by at most twice the largest vertex move: when that leaves the pairs
        # well clear of the floor, no CCD can cut the update (Newton's last, small updates)
        moved = float(np.max(np.linalg.norm(V1 - V0, axis=1), initial=0.0))
        if 2.0 * moved <= SURE_CLEARANCE_FRACTION * (nearest - floor):
            alpha = 1.0
        else:
            alpha = float(ipctk.compute_collision_free_stepsize(self.surface.mesh, V0, V1, floor, None,
                                                                _NARROW_PHASE_CCD))
        self._last_step_cut = alpha < 1.0
        if alpha < 1.0:
            self.ccd_cuts += 1
        return alpha
