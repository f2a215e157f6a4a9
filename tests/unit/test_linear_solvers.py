"""Sparse direct solver backends on real prism-sheet FE tangents (bench/fe_matrices.py).

Every backend in ``ALL`` is parametrised; one that is not installed is skipped, except superlu
and qdldl (core dependencies), which must always run.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from morphofold.bespoke.linear import (
    PREFERENCE_ORDER,
    CheckedFactorization,
    LinearSolverError,
    available_solvers,
    make_solver,
)

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
from fe_matrices import on_pattern, sheet_matrix  # noqa: E402

ALL = ("superlu", "qdldl", "cholespy", "cholmod", "pardiso")
ALWAYS = {"superlu", "qdldl"}
INDEFINITE_CAPABLE = ("superlu", "qdldl", "pardiso")
TOL = 1e-10


def _require(name: str) -> None:
    if name not in available_solvers():
        if name in ALWAYS:
            pytest.fail(f"{name} must always be available")
        pytest.skip(f"{name} is not installed")


def _relres(a, x, b) -> float:
    return float(np.linalg.norm(a @ x - b) / np.linalg.norm(b))


@pytest.fixture(scope="module")
def spd():
    """3 072 DOF sheet tangent, SPD (condition number about 1.2e4)."""
    return sheet_matrix(16).matrix


@pytest.fixture(scope="module")
def indefinite():
    """Same pattern with exactly four negative eigenvalues (condition about 3.4e5)."""
    return sheet_matrix(16, indefinite=True, num_negative=4).matrix


@pytest.fixture(scope="module")
def spd_10k():
    return sheet_matrix(29).matrix


@pytest.fixture(scope="module")
def x_true(spd):
    return np.random.default_rng(7).standard_normal(spd.shape[0])


def test_test_matrices_have_the_intended_inertia(spd, indefinite):
    import qdldl

    # Sylvester: the signs of D in P A P^T = L D L^T are the signs of the eigenvalues.
    for a, negatives in ((spd, 0), (indefinite, 4)):
        _, d, _ = qdldl.Solver(sp.triu(a, format="csc"), upper=True).factors()
        assert int(np.sum(d < 0)) == negatives
    assert np.array_equal(spd.indices, indefinite.indices)
    assert abs(spd - spd.T).max() == 0.0


@pytest.mark.parametrize("name", ALL)
def test_solves_spd(name, spd, x_true):
    _require(name)
    b = spd @ x_true
    f = make_solver(name).factorize(spd)
    x = f.solve(b)
    assert f.backend == name  # no silent fallback on an SPD matrix
    assert _relres(spd, x, b) < TOL
    assert np.linalg.norm(x - x_true) / np.linalg.norm(x_true) < 1e-8
    assert f.last_residual < TOL


@pytest.mark.parametrize("name", ALL)
def test_solves_spd_10k(name, spd_10k):
    _require(name)
    b = np.random.default_rng(3).standard_normal(spd_10k.shape[0])
    x = make_solver(name).factorize(spd_10k).solve(b)
    assert _relres(spd_10k, x, b) < TOL


@pytest.mark.parametrize("name", INDEFINITE_CAPABLE)
def test_solves_indefinite(name, indefinite, x_true):
    _require(name)
    b = indefinite @ x_true
    f = make_solver(name).factorize(indefinite)
    x = f.solve(b)
    assert f.backend == name
    assert _relres(indefinite, x, b) < TOL
    assert np.linalg.norm(x - x_true) / np.linalg.norm(x_true) < 1e-7
    if name == "pardiso":
        assert f.num_negative_eigenvalues == 4


def test_cholespy_on_indefinite_falls_back_to_superlu(indefinite, x_true, caplog):
    _require("cholespy")
    b = indefinite @ x_true
    with caplog.at_level(logging.WARNING, logger="morphofold.bespoke.linear"):
        f = make_solver("cholespy").factorize(indefinite)
    assert f.backend == "superlu"
    assert any("falling back to superlu" in r.message for r in caplog.records)
    x = f.solve(b)
    assert _relres(indefinite, x, b) < TOL
    assert np.linalg.norm(x - x_true) / np.linalg.norm(x_true) < 1e-7


def test_cholespy_sends_the_rest_of_a_failed_pattern_to_superlu(spd, indefinite, x_true):
    """cholespy leaks each failed factor: after one failure it is not tried on that pattern."""
    _require("cholespy")
    solver = make_solver("cholespy")
    assert solver.factorize(indefinite).backend == "superlu"
    f = solver.factorize(on_pattern(indefinite, spd))
    assert f.backend == "superlu"
    b = spd @ x_true
    assert _relres(spd, f.solve(b), b) < TOL
    assert solver.analyses == 1  # the second matrix never reached CHOLMOD
    other = sheet_matrix(12).matrix  # a new pattern is tried again
    assert solver.factorize(other).backend == "cholespy"


@pytest.mark.parametrize(
    "name, options, reuses",
    [
        ("superlu", {"reuse_ordering": True}, True),
        ("superlu", {}, False),  # the default orders every matrix anew (it does not pay)
        ("qdldl", {}, True),
        ("cholespy", {}, False),  # cholespy cannot refactorise
        ("cholmod", {}, True),
        ("pardiso", {}, True),
        ("pardiso", {"mtype": 11}, True),
    ],
)
def test_pattern_reuse_new_values(name, options, reuses, spd, indefinite):
    """Newton-like sequence on one pattern: analysed once where the backend can, all right."""
    _require(name)
    solver = make_solver(name, **options)
    rng = np.random.default_rng(11)
    capable = name in INDEFINITE_CAPABLE
    sequence = [spd, 2.5 * spd, indefinite if capable else 0.5 * spd, spd + sp.diags_array(
        np.full(spd.shape[0], 0.1)
    )]
    for a in sequence:
        a = on_pattern(spd, a)  # the same index arrays (new objects) with new values
        b = rng.standard_normal(a.shape[0])
        f = solver.factorize(a)
        assert f.backend == name
        assert _relres(a, f.solve(b), b) < TOL
    expected = 1 if reuses else len(sequence)
    assert solver.analyses == expected
    # A new pattern is noticed and analysed anew.
    other = sheet_matrix(12).matrix
    b = rng.standard_normal(other.shape[0])
    assert _relres(other, solver.factorize(other).solve(b), b) < TOL
    assert solver.analyses == expected + 1


@pytest.mark.parametrize("name", ALL)
def test_caller_may_overwrite_values_after_factorize(name, spd, x_true):
    _require(name)
    a = spd.copy()
    b = spd @ x_true
    f = make_solver(name).factorize(a)
    a.data *= 3.0  # the next Newton iteration assembles into the same arrays
    x = f.solve(b)
    assert _relres(spd, x, b) < TOL


@pytest.mark.parametrize("name", ALL)
def test_several_right_hand_sides(name, spd):
    _require(name)
    f = make_solver(name).factorize(spd)
    bs = np.random.default_rng(5).standard_normal((spd.shape[0], 3))
    xs = f.solve(bs)
    assert xs.shape == bs.shape
    for k in range(3):
        assert _relres(spd, xs[:, k], bs[:, k]) < TOL
    assert np.array_equal(f.solve(np.zeros(spd.shape[0])), np.zeros(spd.shape[0]))


@pytest.mark.parametrize("name", ALL)
def test_empty_row_is_singular(name, spd):
    _require(name)
    a = spd.tolil()
    a[5, :] = 0.0
    a[:, 5] = 0.0
    a = sp.csr_array(a)
    a.eliminate_zeros()
    with pytest.raises(LinearSolverError, match="singular"):
        make_solver(name).factorize(a)


@pytest.mark.parametrize("name", ALL)
def test_rigid_body_modes_without_drag_are_singular(name, spd):
    """Elastic stiffness alone: six zero eigenvalues, only round-off away from singular."""
    _require(name)
    k = on_pattern(spd, sheet_matrix(16, drag=0.0).matrix)
    b = np.random.default_rng(2).standard_normal(k.shape[0])
    with pytest.raises(LinearSolverError, match="singular"):
        make_solver(name).factorize(k).solve(b)


@pytest.mark.parametrize("name", ALL)
def test_non_finite_matrix_raises(name, spd):
    _require(name)
    a = spd.copy()
    a.data[10] = np.nan
    with pytest.raises(LinearSolverError, match="non-finite"):
        make_solver(name).factorize(a)


@pytest.mark.parametrize("name", ALL)
def test_unsymmetric_matrix_is_still_solved(name, spd):
    """LDL^T backends read one triangle; the residual check sends such a matrix to SuperLU."""
    _require(name)
    a = spd.copy()
    a.data[np.flatnonzero(a.indices > np.repeat(np.arange(a.shape[0]), np.diff(a.indptr)))[
        ::7
    ]] *= 1.2
    b = np.random.default_rng(4).standard_normal(a.shape[0])
    f = make_solver(name).factorize(a)
    x = f.solve(b)
    assert _relres(a, x, b) < TOL
    if name != "superlu":
        assert f.backend == "superlu"


@pytest.mark.parametrize("name", ["qdldl", "cholespy", "cholmod", "pardiso"])
def test_stale_factorization_raises(name, spd):
    """Backends that overwrite their native storage refuse to answer from it afterwards."""
    _require(name)
    solver = make_solver(name)
    first = solver.factorize(spd)
    solver.factorize(2.0 * spd)
    with pytest.raises(LinearSolverError, match="stale"):
        first.solve(np.ones(spd.shape[0]))


def test_superlu_factorizations_are_independent(spd, x_true):
    solver = make_solver("superlu")
    first = solver.factorize(spd)
    solver.factorize(on_pattern(spd, 2.0 * spd))
    b = spd @ x_true
    assert _relres(spd, first.solve(b), b) < TOL


def test_auto_is_an_installed_backend_handling_indefinite(indefinite):
    solver = make_solver("auto")
    installed = available_solvers()
    assert solver.name in installed
    assert solver.name == next(n for n in installed if n != "cholespy")
    # an SPD-only backend picked by auto (cholmod) hands the indefinite matrix to SuperLU
    b = np.ones(indefinite.shape[0])
    assert _relres(indefinite, solver.factorize(indefinite).solve(b), b) < TOL


def test_available_solvers_follow_the_preference_order():
    installed = available_solvers()
    assert ALWAYS <= set(installed)
    assert installed == [n for n in PREFERENCE_ORDER if n in installed]
    assert set(PREFERENCE_ORDER) == set(ALL)


def test_unknown_solver_name():
    with pytest.raises(ValueError, match="unknown linear solver"):
        make_solver("umfpack")


class _PerturbedNative:
    """Solves with a slightly wrong matrix: what a factorisation with tiny pivots does."""

    def __init__(self, a, eps):
        from scipy.sparse.linalg import splu

        self._lu = splu(sp.csc_array(a * (1.0 + eps)))
        self.calls = 0

    def solve(self, b):
        self.calls += 1
        return self._lu.solve(b)


def test_one_refinement_step_rescues_a_slightly_wrong_factorization(spd, x_true):
    native = _PerturbedNative(spd, 1e-6)  # first residual ~1e-6, refined ~1e-12

    def fallback():
        raise AssertionError("refinement should have been enough")

    f = CheckedFactorization(
        spd, native, backend="fake", residual_tol=1e-8, fallback=fallback
    )
    b = spd @ x_true
    x = f.solve(b)
    assert native.calls == 2
    assert _relres(spd, x, b) < TOL
    assert f.backend == "fake"


class _NaNNative:
    def solve(self, b):
        return np.full(b.shape, np.nan)


class _FailingNative:
    """A backend whose solve phase reports an error (e.g. a PARDISO error code)."""

    def solve(self, b):
        from morphofold.bespoke.linear import _BackendFailure

        raise _BackendFailure("phase 33 error -4")


class _WrongNative:
    def solve(self, b):
        return 1e3 * b


@pytest.mark.parametrize("native", [_NaNNative(), _FailingNative(), _WrongNative()])
def test_garbage_falls_back_with_a_warning(native, spd, x_true, caplog):
    solver = make_solver("superlu")
    f = CheckedFactorization(
        spd, native, backend="fake", residual_tol=1e-8,
        fallback=lambda: solver.factorize(spd),
    )
    b = spd @ x_true
    with caplog.at_level(logging.WARNING, logger="morphofold.bespoke.linear"):
        x = f.solve(b)
    assert _relres(spd, x, b) < TOL
    assert f.backend == "superlu"
    assert any("fake" in r.message and "falling back" in r.message for r in caplog.records)


def test_pardiso_thread_count_is_honoured(spd, x_true):
    _require("pardiso")
    solver = make_solver("pardiso", threads=1)
    assert solver.threads == 1
    b = spd @ x_true
    assert _relres(spd, solver.factorize(spd).solve(b), b) < TOL


@pytest.mark.parametrize("mtype", [-2, 11])
def test_pardiso_matrix_types(mtype, indefinite, x_true):
    _require("pardiso")
    b = indefinite @ x_true
    f = make_solver("pardiso", mtype=mtype).factorize(indefinite)
    assert f.backend == "pardiso"
    assert _relres(indefinite, f.solve(b), b) < TOL


@pytest.mark.parametrize("name", ALL)
def test_unsorted_csr_matrix_input(name, spd, x_true):
    """scipy.sparse.csr_matrix with unsorted column indices: sorted on a copy, same answer."""
    _require(name)
    order = np.concatenate(
        [np.arange(spd.indptr[i], spd.indptr[i + 1])[::-1] for i in range(spd.shape[0])]
    )
    a = sp.csr_matrix((spd.data[order], spd.indices[order], spd.indptr), shape=spd.shape)
    a.has_sorted_indices = False
    indices_before = a.indices.copy()
    b = spd @ x_true
    x = make_solver(name).factorize(a).solve(b)
    assert _relres(spd, x, b) < TOL
    assert np.array_equal(a.indices, indices_before)  # the caller's arrays are untouched


def test_cholmod_hands_indefinite_matrices_to_superlu_and_recovers(spd, indefinite, x_true):
    """Past a buckling point the tangent is indefinite: CHOLMOD fails cheaply, SuperLU answers,
    and the next SPD tangent of the same pattern is CHOLMOD's again (same symbolic analysis)."""
    _require("cholmod")
    solver = make_solver("cholmod")
    b = indefinite @ x_true
    f = solver.factorize(on_pattern(spd, indefinite))
    assert f.backend == "superlu"
    assert _relres(indefinite, f.solve(b), b) < TOL
    g = solver.factorize(on_pattern(spd, spd))
    assert g.backend == "cholmod" and g.num_negative_eigenvalues == 0
    b = spd @ x_true
    assert _relres(spd, g.solve(b), b) < TOL
    assert solver.analyses == 1
    B = np.column_stack([b, 2 * b])
    assert np.allclose(g.solve(B)[:, 1], 2 * g.solve(b))
