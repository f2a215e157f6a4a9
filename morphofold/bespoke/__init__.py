"""The bespoke reference engine: JAX element kernels and SciPy sparse assembly and solvers.

This is morphofold's own implementation of the model of Method S1, written without FEniCSx:

- ``neohookean``, ``elasticity``: the compressible neo-Hookean law (eq. 7-10) and the prism
  element's residual and tangent, one JAX kernel per element batched with ``vmap``; the
  tangent by forward-mode autodiff.
- ``assembly``: the scatter of element vectors and matrices into the reduced system (with the
  master-slave constraints of ``morphofold.constraints`` folded in).
- ``linear``: the sparse direct solvers (PARDISO, CHOLMOD, SuperLU, ...), picked by name.
- ``newton``: Newton-Raphson with the convergence layer of ``morphofold.convergence``.
- ``engine``: ``BespokeEngine``, a ``morphofold.problem.TissueProblem`` (mesh, materials, drag,
  constraints, growth, the problem's parts) turned into the nonlinear problem of one
  backward-Euler sub-step (``BespokeSubstep``).

It stays as the reference engine that the tests compare the FEniCSx engine against. Nothing
here is imported by ``import morphofold``; the modules load JAX on first use.
"""
