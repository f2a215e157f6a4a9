"""The FEniCSx path: DOLFINx meshes of 6-node prisms, UFL forms, PETSc solvers.

Every call whose spelling depends on the DOLFINx release lives in :mod:`morphofold.fenicsx.dolfinx_compat`
(written for Debian 12's DOLFINx 0.5.2 / basix 0.5.1 / UFL 2022.2 / petsc4py 3.18); the rest of
this package imports DOLFINx only through it, so moving to a newer DOLFINx is a one-module change.
Nothing here is imported by ``import morphofold``: DOLFINx, PETSc and MPI load on first use.
"""
