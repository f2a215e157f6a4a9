"""The one place that maps morphofold's DOF numbering to DOLFINx's, and the constraint
prolongation x = P x_r + x_fixed (spec eq. 27-30) as a PETSc matrix.

morphofold numbers the DOFs of the input mesh as 3 * input_node + component; DOLFINx numbers
the P1 vector space's blocks (one per node) by its own partition, owned blocks first. A
``DofLayout`` holds, for this rank's owned DOLFINx DOFs, the morphofold DOF of each; a
``ReducedLayout`` numbers the reduced unknowns of ``morphofold.constraints.ReducedDofs`` by
rank (each reduced unknown is owned by the rank that owns its master DOF) and builds P
(full DOLFINx rows x reduced columns, one 1 per free or slave row, none on fixed rows), so the
reduced system is Pᵀ K P, Pᵀ g, in serial and in parallel alike. Since P has at most one 1 per
row, Pᵀ K P is the element matrices summed at the reduced unknown of each row and column
(``local_reduced_index``; -1 drops a fixed DOF): ``morphofold.fenicsx.cell_assembly`` assembles
it that way, without forming K; P itself maps vectors (Pᵀ g, x = P x_r + x_fixed).

Every rank keeps the whole state in NumPy (input order); only the solve is distributed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from morphofold.constraints import ReducedDofs
from morphofold.fenicsx import dolfinx_compat as compat

__all__ = ["DofLayout", "ReducedLayout"]


class DofLayout:
    """morphofold DOF of every local DOLFINx DOF of the P1 vector space ``space``."""

    def __init__(self, space, num_input_nodes: int):
        mesh = space.mesh
        self.comm: MPI.Comm = mesh.comm
        self.num_input_nodes = int(num_input_nodes)
        blocks = compat.cell_dofs(space)  # (cells, 6) local block of each cell vertex
        nodes = compat.geometry_cell_nodes(mesh)  # (cells, 6) local geometry node of each vertex
        num_blocks = blocks.max(initial=-1) + 1
        # P1 on P1 geometry: a cell's DOF blocks and geometry nodes follow the same vertices
        input_node = np.full(num_blocks, -1, np.int64)
        input_node[blocks.ravel()] = compat.input_node_indices(mesh)[nodes.ravel()]
        self.num_owned_blocks = compat.owned_size(space)
        #: (local DOFs,) morphofold DOF of every local DOLFINx DOF, owned ones first, then ghosts
        self.local_input_dofs = (3 * input_node[:, None] + np.arange(3)).ravel()
        #: (owned blocks,) input node of each owned block; (owned DOFs,) its morphofold DOFs
        self.owned_input_nodes = input_node[: self.num_owned_blocks]
        self.owned_input_dofs = (3 * self.owned_input_nodes[:, None] + np.arange(3)).ravel()
        #: (owned DOFs,) global PETSc index of each owned DOF
        self.owned_global_dofs = (3 * compat.global_block_indices(space)[: self.num_owned_blocks, None]
                                  + np.arange(3)).ravel()
        # owner rank of every input node (each node is owned by exactly one rank)
        owner = np.full(self.num_input_nodes, -1, np.int64)
        for rank, owned in enumerate(self.comm.allgather(self.owned_input_nodes)):
            owner[owned] = rank
        if np.any(owner < 0):
            raise RuntimeError("DOLFINx mesh lost input nodes (unused nodes in the input mesh?)")
        self.node_owner = owner

    def owned(self, full_flat: np.ndarray) -> np.ndarray:
        """This rank's owned DOFs, in DOLFINx order, of a (3 N,) array in morphofold order."""
        return np.asarray(full_flat, float).reshape(-1)[self.owned_input_dofs]

    def gather_full(self, owned_values: np.ndarray) -> np.ndarray:
        """(3 N,) array in morphofold order on every rank from every rank's owned DOFs."""
        out = np.empty(3 * self.num_input_nodes)
        for dofs, vals in zip(self.comm.allgather(self.owned_input_dofs), self.comm.allgather(owned_values)):
            out[dofs] = vals
        return out


@dataclass(frozen=True, eq=False)
class ReducedLayout:
    """The reduced unknowns of ``reduced`` distributed over the ranks, with P and x_fixed."""

    layout: DofLayout
    reduced: ReducedDofs
    petsc_index: np.ndarray  # (num_reduced,) global PETSc index of each reduced unknown
    owned_reduced: np.ndarray  # this rank's reduced unknowns in PETSc order
    prolongation: PETSc.Mat  # P: (full DOFs, reduced)
    fixed_offset_um: np.ndarray  # (owned DOFs,) x_fixed - X on the owned DOFs (u = P x_r + this)
    #: (local DOFs, owned then ghosts) global PETSc index of the reduced unknown of each local
    #: DOLFINx DOF (a slave's master's), -1 on fixed DOFs: P's column per row, for assembling
    #: Pᵀ K P from element matrices (``morphofold.fenicsx.cell_assembly.ReducedMatrix``)
    local_reduced_index: np.ndarray

    @classmethod
    def build(cls, layout: DofLayout, reduced: ReducedDofs, reference_positions_um: np.ndarray) -> "ReducedLayout":
        comm = layout.comm
        owner = layout.node_owner[reduced.free_dofs // 3]  # (num_reduced,) rank of each unknown
        order = np.lexsort((np.arange(reduced.num_reduced), owner))  # by rank, then morphofold order
        petsc_index = np.empty(reduced.num_reduced, np.int64)
        petsc_index[order] = np.arange(reduced.num_reduced)
        owned_reduced = order[owner[order] == comm.rank]
        # P rows: owned DOLFINx DOFs; a free or slave DOF maps to its (master's) reduced unknown
        col = reduced.dof_map[layout.owned_input_dofs]  # (owned DOFs,) reduced index or -1
        has = col >= 0
        indptr = np.concatenate([[0], np.cumsum(has)]).astype(PETSc.IntType)
        indices = petsc_index[col[has]].astype(PETSc.IntType)
        P = PETSc.Mat().createAIJ(
            size=((layout.owned_input_dofs.size, PETSc.DECIDE), (owned_reduced.size, PETSc.DECIDE)),
            csr=(indptr, indices, np.ones(indices.size)), comm=comm,
        )
        P.assemble()
        fixed = np.zeros(reduced.num_full)
        fixed[reduced.fixed_dofs] = reduced.fixed_values_um
        is_fixed = np.zeros(reduced.num_full, bool)
        is_fixed[reduced.fixed_dofs] = True
        X = np.asarray(reference_positions_um, float).reshape(-1)
        d = layout.owned_input_dofs
        offset = np.where(is_fixed[d], fixed[d] - X[d], -X[d])
        local = reduced.dof_map[layout.local_input_dofs]
        local_reduced_index = np.where(local >= 0, petsc_index[np.maximum(local, 0)], -1)
        return cls(layout, reduced, petsc_index, owned_reduced, P, offset, local_reduced_index)

    def create_reduced_vector(self) -> PETSc.Vec:
        return self.prolongation.createVecRight()

    def set_reduced_from_positions(self, x_r: PETSc.Vec, positions_flat: np.ndarray) -> None:
        """x_r = the reduced unknowns of (3 N,) positions (each master's position)."""
        x_r.array[:] = np.asarray(positions_flat, float).reshape(-1)[self.reduced.free_dofs[self.owned_reduced]]

    def positions_from_reduced(self, x_r: PETSc.Vec) -> np.ndarray:
        """(3 N,) positions in morphofold order on every rank: x = P x_r + x_fixed."""
        comm = self.layout.comm
        values = np.empty(self.reduced.num_reduced)
        for idx, vals in zip(comm.allgather(self.owned_reduced), comm.allgather(x_r.array.copy())):
            values[idx] = vals
        out = np.zeros(self.reduced.num_full)
        keep = self.reduced.dof_map >= 0
        out[keep] = values[self.reduced.dof_map[keep]]
        out[self.reduced.fixed_dofs] = self.reduced.fixed_values_um
        return out
