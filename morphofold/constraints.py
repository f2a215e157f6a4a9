"""One master-slave mechanism for every nodal constraint (spec section 2.6.2, eq. 27-30).

A degree of freedom (DOF, index 3 * node + component) is either free, a slave bound to a master
(x_slave = x_master: no-bending circumference columns, later adhesion and node collapse), or
fixed to a prescribed position (symmetry line, supports). The spec writes the bound system as
K_bound = N^T K N + I_bar, g_bound = N^T g (eq. 27-28) with N the 0/1 master-slave matrix of
eq. (29). We use the same N but drop the slave (and fixed) rows/columns instead of adding the
identity I_bar on them: the reduced system N_r^T K N_r has one unknown per independent DOF,
which is mathematically the same solution and a smaller matrix. Because every row of N has a
single 1, N_r^T K N_r is assembled directly by scattering element entries to the masters'
reduced indices (see ``assembly.py``), never by sparse matrix products.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from morphofold.mesh.prism_mesh import PrismMesh

__all__ = ["DofConstraints", "ReducedDofs", "ConstraintError", "standard_constraints", "constraints_with_bindings"]


class ConstraintError(ValueError):
    """Inconsistent constraints (e.g. a DOF fixed to two different values)."""


@dataclass(frozen=True, eq=False)
class ReducedDofs:
    """Map from full DOFs to the reduced unknowns.

    dof_map[d] is the reduced index of DOF d (a slave gets its master's index) or -1 if the
    DOF is fixed. ``fixed_dofs``/``fixed_values_um`` are the prescribed positions (µm);
    ``slave_dofs``/``master_dofs`` the resolved binding (master never a slave itself).
    """

    dof_map: np.ndarray  # (n_full,) int64
    num_reduced: int
    fixed_dofs: np.ndarray  # (n_fixed,) int64
    fixed_values_um: np.ndarray  # (n_fixed,) float64
    slave_dofs: np.ndarray  # (n_slave,) int64
    master_dofs: np.ndarray  # (n_slave,) int64
    free_dofs: np.ndarray = field(repr=False)  # (num_reduced,) the DOF owning each reduced index

    @property
    def num_full(self) -> int:
        return int(self.dof_map.shape[0])

    def reduce_vector(self, full: np.ndarray) -> np.ndarray:
        """N_r^T g: sum slave entries onto masters, drop fixed entries. (n_full,) -> (n_red,)."""
        full = np.asarray(full, float).reshape(-1)
        keep = self.dof_map >= 0
        return np.bincount(self.dof_map[keep], weights=full[keep], minlength=self.num_reduced)

    def expand_increment(self, reduced: np.ndarray) -> np.ndarray:
        """N_r delta: slaves move with their masters, fixed DOFs do not move. (n_red,) -> (n_full,)."""
        out = np.zeros(self.num_full)
        keep = self.dof_map >= 0
        out[keep] = reduced[self.dof_map[keep]]
        return out

    def enforce(self, positions_flat: np.ndarray) -> np.ndarray:
        """Copy of the (n_full,) positions with fixed values set and slaves on their masters."""
        x = np.array(positions_flat, dtype=float).reshape(-1)
        x[self.fixed_dofs] = self.fixed_values_um
        x[self.slave_dofs] = x[self.master_dofs]
        return x


@dataclass(frozen=True)
class DofConstraints:
    """A set of constraints to be resolved into ``ReducedDofs``.

    Build with ``fix`` and ``bind`` (each returns a new object). Fixed values are positions in µm.
    """

    num_dofs: int
    fixed: tuple[tuple[np.ndarray, np.ndarray], ...] = ()
    bindings: tuple[tuple[np.ndarray, np.ndarray], ...] = ()

    def fix(self, dofs, values_um) -> "DofConstraints":
        dofs = np.asarray(dofs, dtype=np.int64).reshape(-1)
        values = np.broadcast_to(np.asarray(values_um, float), dofs.shape).copy()
        self._check_range(dofs)
        return DofConstraints(self.num_dofs, self.fixed + ((dofs, values),), self.bindings)

    def bind(self, slave_dofs, master_dofs) -> "DofConstraints":
        """x[slave] = x[master] (eq. 29)."""
        s = np.asarray(slave_dofs, dtype=np.int64).reshape(-1)
        m = np.asarray(master_dofs, dtype=np.int64).reshape(-1)
        if s.shape != m.shape:
            raise ConstraintError("bind: slave and master arrays differ in length")
        self._check_range(s)
        self._check_range(m)
        return DofConstraints(self.num_dofs, self.fixed, self.bindings + ((s, m),))

    def _check_range(self, dofs: np.ndarray) -> None:
        if dofs.size and (dofs.min() < 0 or dofs.max() >= self.num_dofs):
            raise ConstraintError(f"DOF index out of range 0..{self.num_dofs - 1}")

    def reduce(self) -> ReducedDofs:
        n = self.num_dofs
        # Union-find on the binding graph (hand-written: scipy's connected_components would do
        # the grouping, but we also need each group's designated master, which it cannot give).
        parent = np.arange(n)

        def find(i: int) -> int:
            root = i
            while parent[root] != root:
                root = parent[root]
            while parent[i] != root:
                parent[i], i = root, parent[i]
            return root

        is_slave = np.zeros(n, dtype=bool)
        for s, m in self.bindings:
            is_slave[s] = True
        for s, m in self.bindings:
            for si, mi in zip(s.tolist(), m.tolist()):
                rs, rm = find(si), find(mi)
                if rs == rm:
                    continue
                # keep a non-slave DOF as the root so the group's master is a designated master
                if is_slave[rm] and not is_slave[rs]:
                    rs, rm = rm, rs
                parent[rs] = rm
        roots = np.array([find(i) for i in range(n)]) if self.bindings else parent.copy()

        fixed_value = {}
        for dofs, values in self.fixed:
            for d, v in zip(dofs.tolist(), values.tolist()):
                r = int(roots[d])
                if r in fixed_value and abs(fixed_value[r] - v) > 1e-12 * max(1.0, abs(v)):
                    raise ConstraintError(
                        f"DOF {d} (node {d // 3}, component {'xyz'[d % 3]}) is fixed to two "
                        f"values ({fixed_value[r]} and {v}) through its constraints"
                    )
                fixed_value[r] = v
        group_fixed = np.zeros(n, dtype=bool)
        if fixed_value:
            group_fixed[list(fixed_value)] = True
        dof_fixed = group_fixed[roots]

        is_root = roots == np.arange(n)
        free_roots = np.flatnonzero(is_root & ~group_fixed)
        root_index = np.full(n, -1, dtype=np.int64)
        root_index[free_roots] = np.arange(free_roots.size)
        dof_map = root_index[roots]
        dof_map[dof_fixed] = -1

        fixed_dofs = np.flatnonzero(dof_fixed)
        fixed_values = np.array([fixed_value[int(roots[d])] for d in fixed_dofs], dtype=float)
        slaves = np.flatnonzero(~is_root & ~dof_fixed)
        return ReducedDofs(
            dof_map=dof_map,
            num_reduced=int(free_roots.size),
            fixed_dofs=fixed_dofs,
            fixed_values_um=fixed_values,
            slave_dofs=slaves,
            master_dofs=roots[slaves],
            free_dofs=free_roots,
        )


def standard_constraints(
    mesh: PrismMesh, *, symmetry_y_fixed: bool = True, circumference_no_bending: bool = True
) -> DofConstraints:
    """The paper's boundary conditions (section 1, Fig. S1F).

    symmetry_y_fixed: nodes on the y = 0 symmetry line keep their reference y.
    circumference_no_bending: in every column of circumference nodes, x and y of all nodes are
    bound to the basal node (the column's master) through the master-slave mechanism (eq. 27-30).
    """
    c = DofConstraints(mesh.num_dofs)
    if symmetry_y_fixed and np.any(mesh.node_on_symmetry_line):
        nodes = np.flatnonzero(mesh.node_on_symmetry_line)
        c = c.fix(3 * nodes + 1, mesh.positions_um[nodes, 1])
    if circumference_no_bending and mesh.node_columns.size:
        cols = mesh.node_columns
        valid = cols >= 0
        # a column is on the circumference if any of its nodes is
        on_circ = np.any(valid & mesh.node_on_circumference[np.where(valid, cols, 0)], axis=1)
        slaves, masters = [], []
        for col in cols[on_circ]:
            col = col[col >= 0]
            for node in col[1:]:
                slaves.append(node)
                masters.append(col[0])
        if slaves:
            s, m = np.asarray(slaves), np.asarray(masters)
            for comp in (0, 1):
                c = c.bind(3 * s + comp, 3 * m + comp)
    return c


def constraints_with_bindings(constraints: DofConstraints, bindings: np.ndarray) -> DofConstraints:
    """``constraints`` with extra node bindings (k, 2) rows (master, slave): x_slave = x_master in
    all three components (adhesion and node collapse, eq. 27-30)."""
    bindings = np.asarray(bindings, np.int64).reshape(-1, 2)
    m, s = bindings[:, 0], bindings[:, 1]
    for comp in range(3):
        constraints = constraints.bind(3 * s + comp, 3 * m + comp)
    return constraints
