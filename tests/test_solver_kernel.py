"""Tests of reinforce_edu.solver_kernel: the live-state form the solvers iterate on, and the private scipy entry
it pins.

``add_product`` calls ``scipy.sparse._sparsetools.csr_matvec`` (the C++ kernel behind ``csr_array @ x``) for speed.
A private entry can change under a scipy release, so these tests pin it: it is present in the scipy the tests
install (a release that drops it fails here, not silently slower elsewhere), and it computes exactly
``out + matrix @ x`` with the products of a row added in storage order, for both index types; the public
fallback agrees to rounding.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy
import scipy.sparse as sp

from reinforce_edu import solver_kernel, solvers
from reinforce_edu.gridworld import figure1_world, open_grid_world


def test_the_private_scipy_entry_is_present_in_the_tested_scipy():
    assert solver_kernel._csr_matvec is not None, (
        f"scipy {scipy.__version__} has no scipy.sparse._sparsetools.csr_matvec: solver_kernel.add_product falls "
        "back to the public product (correct, slower); check the replacement and update this pin"
    )


@pytest.mark.parametrize("index_dtype", [np.int32, np.int64])
def test_add_product_is_out_plus_the_product_row_by_row(index_dtype, monkeypatch):
    rng = np.random.default_rng(int(np.dtype(index_dtype).itemsize))
    dense = rng.random((50, 30)) * (rng.random((50, 30)) < 0.2)
    matrix = sp.csr_array(dense)
    matrix.indptr, matrix.indices = matrix.indptr.astype(index_dtype), matrix.indices.astype(index_dtype)
    x, start = rng.normal(size=30), rng.normal(size=50)
    out = solver_kernel.add_product(matrix, x, start.copy())
    # the reference, a plain loop: each row's products added to its entry in storage order
    expected = start.copy()
    for row in range(50):
        for k in range(matrix.indptr[row], matrix.indptr[row + 1]):
            expected[row] += matrix.data[k] * x[matrix.indices[k]]
    np.testing.assert_array_equal(out, expected)
    monkeypatch.setattr(solver_kernel, "_csr_matvec", None)  # the public fallback: the same numbers to rounding
    np.testing.assert_allclose(solver_kernel.add_product(matrix, x, start.copy()), expected, rtol=1e-14, atol=1e-14)


def test_the_kernel_keeps_the_live_states_and_is_cached_on_the_mdp():
    mdp = figure1_world().to_mdp()
    kernel = solver_kernel.kernel_of(open_grid_world(10).to_mdp())
    assert not kernel.dense and kernel.matrix.shape == (4 * kernel.n_live, kernel.n_live)  # action-major CSR
    dense = solver_kernel.Kernel(mdp)
    assert dense.dense and dense.n_live == 13 and dense.matrix.shape == (52, 13)
    grid = open_grid_world(10).to_mdp()
    assert solver_kernel.kernel_of(grid) is solver_kernel.kernel_of(grid)  # mdp.derived keeps it


def test_the_public_fallback_solves_to_the_same_values(monkeypatch):
    mdp = open_grid_world(12, gamma=0.95).to_mdp()
    for method in solvers.METHODS:
        fast = solvers.solve(mdp, method)
        with monkeypatch.context() as patch:
            patch.setattr(solver_kernel, "_csr_matvec", None)
            slow = solvers.solve(mdp.with_gamma(0.95), method)  # a copy: its own kernel
        np.testing.assert_allclose(slow.values, fast.values, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(slow.policy, fast.policy)
