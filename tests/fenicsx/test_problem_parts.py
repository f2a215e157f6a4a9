"""The problem's parts (morphofold.physics.terms) on both engines: a part that limits the Newton
step is honoured before the inversion back-tracking, and a part whose tangent blocks change
their DOFs (and their size) from one iterate to the next is assembled right."""

from __future__ import annotations

import numpy as np
from jacobian_checks import reduced_jacobian_errors  # noqa: E402
from slab import SuperLUSolver, slab_mesh  # noqa: E402

from morphofold.bespoke.engine import BespokeEngine  # noqa: E402
from morphofold.constraints import DofConstraints  # noqa: E402
from morphofold.convergence import NewtonOptions  # noqa: E402
from morphofold.fenicsx import dolfinx_compat  # noqa: F401  (DOLFINx through the compat module)
from morphofold.fenicsx.engine import FenicsxEngine  # noqa: E402
from morphofold.growth import UniformGrowth  # noqa: E402
from morphofold.physics.terms import SubstepContext, Tangent  # noqa: E402

TIGHT = NewtonOptions(update_tolerance_um=1e-11, residual_rtol=1e-12)


class _HalfFirstStep:
    """A part with no force that admits only half of the first Newton update of a sub-step."""

    name = "half_first_step"

    def __init__(self):
        self.asked: list[tuple[np.ndarray, np.ndarray]] = []

    def prepare(self, context: SubstepContext):
        part = self

        class Prepared:
            counts = {"limited_steps": 0}

            def residual(self, x):
                return np.zeros_like(x)

            def tangent(self, x):
                return Tangent()

            def max_step_fraction(self, x, dx):
                part.asked.append((x.copy(), dx.copy()))
                return 0.5 if len(part.asked) == 1 else 1.0

        return Prepared()


def _scene():
    mesh = slab_mesh(3, 2, 2, lx=3.0, ly=2.0, lz=1.0, jitter=0.1)
    bottom = np.flatnonzero(mesh.positions_um[:, 2] < 1e-9)
    c = DofConstraints(mesh.num_dofs)
    for k in range(3):
        c = c.fix(3 * bottom + k, mesh.positions_um[bottom, k])
    growth = UniformGrowth((0.3, 0.1, 0.0), 0.0, 0.0, 1e12, np.ones(mesh.num_elements, bool))
    kw = dict(youngs_modulus_pa=100.0, poisson_ratio=0.3, apical_viscosity_pa_s_per_um=50.0, constraints=c,
              growth_sources=[growth])
    return mesh, kw


def _solve(engine_class, mesh, kw, dt_s=1800.0, **extra):
    engine = engine_class(mesh, **kw, **extra)
    x0 = mesh.positions_um
    fg = engine.grown(x0, np.tile(np.eye(3), (mesh.num_elements, 1, 1)), 0.0, dt_s)
    result, counts = engine.solve_substep(x0, fg, dt_s, None, linear_solver=SuperLUSolver(), options=TIGHT)
    assert result.converged, result.reason
    return result, counts


def test_both_engines_shorten_every_update_to_the_parts_step_limit():
    mesh, kw = _scene()
    for engine_class in (BespokeEngine, FenicsxEngine):
        free, _ = _solve(engine_class, mesh, kw)
        part = _HalfFirstStep()
        limited, counts = _solve(engine_class, mesh, kw, terms=(part,))
        assert counts["limited_steps"] == 0  # a part's counts reach the step report
        # asked once per update, with the full update: the first one is halved, so the next
        # iterate is x0 + dx0 / 2; the solve still reaches the same solution
        assert len(part.asked) == limited.iterations >= 2
        (x0, dx0), (x1, _) = part.asked[0], part.asked[1]
        assert np.abs(dx0).max() > 1e-3
        np.testing.assert_allclose(x1, x0 + 0.5 * dx0, rtol=0, atol=1e-12)
        assert limited.damped_updates == 1 and free.damped_updates == 0
        # the convergence test sees the shortened update (a damped one, never accepted as converged)
        assert abs(limited.update_norms[0] - 0.5 * np.abs(dx0).max()) <= 1e-12 * np.abs(dx0).max()
        assert free.update_norms[0] == np.abs(dx0).max()  # the same first full update
        np.testing.assert_allclose(limited.positions_flat, free.positions_flat, rtol=0, atol=1e-9)


class _SwitchingSprings:
    """Linear springs between node pairs (k pN/µm, rest length their reference distance), whose
    tangent comes as one 6 x 6 block per pair at one call and as 12 x 12 blocks of two pairs (in
    reverse order) at the next: the block DOFs change between iterates, the matrix does not."""

    name = "springs"

    def __init__(self, pairs, reference_positions_um, stiffness_pn_per_um):
        self.pairs = np.asarray(pairs, np.int64)
        self.rest = reference_positions_um[self.pairs[:, 0]] - reference_positions_um[self.pairs[:, 1]]
        self.k = stiffness_pn_per_um
        self.calls = 0

    def prepare(self, context):
        return self

    counts: dict = {}

    def residual(self, x_flat):
        x = x_flat.reshape(-1, 3)
        f = self.k * (x[self.pairs[:, 0]] - x[self.pairs[:, 1]] - self.rest)  # dE/dx_a
        out = np.zeros_like(x)
        np.add.at(out, self.pairs[:, 0], f)
        np.add.at(out, self.pairs[:, 1], -f)
        return out.reshape(-1)

    def tangent(self, x_flat):
        self.calls += 1
        eye = self.k * np.eye(3)
        pair_block = np.block([[eye, -eye], [-eye, eye]])
        dofs = (3 * self.pairs[:, :, None] + np.arange(3)).reshape(-1, 6)
        if self.calls % 2:
            return Tangent(block_dofs=dofs, blocks=np.broadcast_to(pair_block, (len(dofs), 6, 6)).copy())
        rev = dofs[::-1]
        two = rev.reshape(-1, 12)  # pairs (2m, 2m + 1) of the reversed list in one block each
        blocks = np.zeros((len(two), 12, 12))
        blocks[:, :6, :6] = pair_block
        blocks[:, 6:, 6:] = pair_block
        return Tangent(block_dofs=two, blocks=blocks)

    def max_step_fraction(self, x, dx):
        return 1.0


def test_a_part_whose_blocks_change_between_iterates_is_assembled_on_both_engines():
    mesh, kw = _scene()
    top = np.flatnonzero(mesh.positions_um[:, 2] > mesh.positions_um[:, 2].max() - 1e-9)
    # springs across the slab that share no element: entries outside the element pattern
    pairs = np.stack([top[:2], top[-2:]], axis=1)
    assert len(pairs) == 2
    springs = lambda: _SwitchingSprings(pairs, mesh.positions_um, 200.0)  # noqa: E731
    fx_engine = FenicsxEngine(mesh, **kw, terms=(springs(),))
    x0 = mesh.positions_um
    fg = fx_engine.grown(x0, np.tile(np.eye(3), (mesh.num_elements, 1, 1)), 0.0, 1800.0)
    system = fx_engine.substep_system(x0, fg, 1800.0)
    rng = np.random.default_rng(3)
    x = fx_engine.reduced.enforce(x0.ravel() + 0.05 * rng.normal(size=mesh.num_dofs))
    for _ in range(2):  # both block layouts of the springs
        _, asymmetry, fd_error = reduced_jacobian_errors(system, fx_engine.reduced, x, rng, directions=3)
        assert asymmetry <= 1e-10 and fd_error <= 1e-6
    bs, _ = _solve(BespokeEngine, mesh, kw, terms=(springs(),))
    fx, _ = _solve(FenicsxEngine, mesh, kw, terms=(springs(),))
    plain, _ = _solve(BespokeEngine, mesh, kw)
    d = bs.positions_flat.reshape(-1, 3)
    stretched = np.abs(d[pairs[:, 0]] - d[pairs[:, 1]] - (x0[pairs[:, 0]] - x0[pairs[:, 1]])).max()
    p = plain.positions_flat.reshape(-1, 3)
    assert stretched < 0.5 * np.abs(p[pairs[:, 0]] - p[pairs[:, 1]] - (x0[pairs[:, 0]] - x0[pairs[:, 1]])).max()
    assert bs.iterations >= 2  # the solve met both block layouts
    np.testing.assert_allclose(fx.positions_flat, bs.positions_flat, rtol=0, atol=1e-9)
