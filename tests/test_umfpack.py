"""ngcart.fem.umfpack: UMFPACK's LU of a free block without iterative refinement, checked
against NGSolve's own sparse inverse and scipy's sparse solver (independent implementations)
on a saddle-point matrix of the biphasic u-p kind (VectorH1 x H1, indefinite)."""
import ngsolve as ngs
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from netgen.geom2d import unit_square

from ngcart.fem import umfpack

pytestmark = pytest.mark.skipif(umfpack.library() is None,
                                reason="no UMFPACK library with the umfpack_dl API found")


def saddle(scale: float = 1.0, order: int = 2):
    """A mixed u-p matrix: elasticity minus a Darcy block, coupled by div (a poroelastic step's
    tangent), with u fixed on the left side; (bilinear form, free dofs)."""
    mesh = ngs.Mesh(unit_square.GenerateMesh(maxh=0.25))
    fes = ngs.VectorH1(mesh, order=order, dirichlet="left") * ngs.H1(mesh, order=order - 1)
    (u, p), (v, q) = fes.TnT()

    def eps(w):
        return ngs.Sym(ngs.Grad(w))

    a = ngs.BilinearForm(fes)
    a += (2 * ngs.InnerProduct(eps(u), eps(v)) + ngs.div(u) * ngs.div(v)
          - ngs.div(v) * p - ngs.div(u) * q
          - 0.1 * scale * ngs.grad(p) * ngs.grad(q) + 0.3 * u[0] * ngs.grad(q)[1]) * ngs.dx
    a.Assemble()
    return a, fes.FreeDofs()


def scipy_solve(mat, free, rhs):
    vals, cols, ptr = mat.CSR()
    full = sp.csr_matrix((np.array(vals), np.array(cols), np.array(ptr)),
                         shape=(mat.height, mat.width))
    idx = np.flatnonzero([free[i] for i in range(mat.height)])
    x = np.zeros(mat.height)
    x[idx] = spla.spsolve(full[idx][:, idx].tocsc(), rhs[idx])
    return x, full, idx


def random_vector(mat, seed=0):
    r = mat.CreateColVector()
    r.FV().NumPy()[:] = np.random.default_rng(seed).standard_normal(mat.height)
    return r


def test_solve_matches_scipy_and_ngsolve_and_is_zero_off_the_free_dofs():
    a, free = saddle()
    inv = umfpack.factorise(a.mat, free, "umfpack")
    assert isinstance(inv, umfpack.UmfpackLU)
    r = random_vector(a.mat)
    x = (inv * r).Evaluate().FV().NumPy()
    ref, _, idx = scipy_solve(a.mat, free, r.FV().NumPy())
    ngs_x = (a.mat.Inverse(free, inverse="umfpack") * r).Evaluate().FV().NumPy()
    # backward-stable LU without refinement: agreement to ~1e-14 (condition number ~1e3 here)
    assert np.linalg.norm(x - ref) <= 1e-11 * np.linalg.norm(ref)
    assert np.linalg.norm(x - ngs_x) <= 1e-11 * np.linalg.norm(ref)
    fixed = np.setdiff1d(np.arange(a.mat.height), idx)
    assert len(fixed) > 0 and np.all(x[fixed] == 0.0)


def test_transpose_solve_is_the_transposed_block():
    a, free = saddle()
    inv = umfpack.factorise(a.mat, free, "umfpack")
    r = random_vector(a.mat, seed=1)
    y = r.CreateVector()
    inv.MultTrans(r, y)
    _, full, idx = scipy_solve(a.mat, free, r.FV().NumPy())
    block = full[idx][:, idx]
    assert abs(block - block.T).max() > 1e-3          # the test matrix is unsymmetric
    ref = spla.spsolve(block.T.tocsc(), r.FV().NumPy()[idx])
    assert np.linalg.norm(y.FV().NumPy()[idx] - ref) <= 1e-11 * np.linalg.norm(ref)


def test_update_refactorises_from_the_matrix_values_on_the_cached_pattern():
    a, free = saddle(scale=1.0)
    inv = umfpack.factorise(a.mat, free, "umfpack")
    pattern = inv.pattern
    b, _ = saddle(scale=7.0)
    a.mat.AsVector().data = b.mat.AsVector()       # new values, same pattern (same mesh, space)
    inv.Update()
    r = random_vector(a.mat, seed=2)
    x = (inv * r).Evaluate().FV().NumPy()
    ref, _, _ = scipy_solve(b.mat, free, r.FV().NumPy())
    assert np.linalg.norm(x - ref) <= 1e-11 * np.linalg.norm(ref)
    again = umfpack.factorise(a.mat, free, "umfpack")
    assert again.pattern is pattern                   # symbolic analysis reused


def test_a_singular_block_raises_a_linear_solver_error():
    from ngcart.fem.stepper import LINEAR_SOLVER_ERRORS
    a, free = saddle()
    a.mat.AsVector()[:] = 0.0
    with pytest.raises(LINEAR_SOLVER_ERRORS, match="singular"):
        umfpack.factorise(a.mat, free, "umfpack")


def test_other_solvers_fall_back_to_ngsolve():
    a, free = saddle()
    inv = umfpack.factorise(a.mat, free, "sparsecholesky")
    assert not isinstance(inv, umfpack.UmfpackLU)
    assert hasattr(inv, "Update")


def test_free_dofs_changed_in_place_give_a_new_pattern():
    a, free = saddle()
    first = umfpack.factorise(a.mat, free, "umfpack")
    i = next(i for i in range(len(free)) if free[i])
    j = next(j for j in range(len(free)) if not free[j])
    free[i], free[j] = False, True          # same count, other dofs: the block changes
    try:
        second = umfpack.factorise(a.mat, free, "umfpack")
        assert second.pattern is not first.pattern
        r = random_vector(a.mat, seed=3)
        x = (second * r).Evaluate().FV().NumPy()
        ref, _, _ = scipy_solve(a.mat, free, r.FV().NumPy())
        assert np.linalg.norm(x - ref) <= 1e-10 * np.linalg.norm(ref)
    finally:
        free[i], free[j] = True, False
