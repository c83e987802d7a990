"""SPH differential operators, matrix-free and assembled, in registered families.

Both families are written as pair weights over the stencil (see
:mod:`solver.operators._pair_kernels`): a vector Γ_ij for the gradient and divergence and a
scalar a_ij for the Laplacian. Applying an operator and assembling its CSR matrix share those
weights, so the two always agree.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from solver.operators import _corrected_kernels, _pair_kernels, _standard_kernels
from solver.operators.stencil import Stencil, widened_pairs
from solver.registry import Registry


class Operators:
    """Gradient, divergence and Laplacian on one stencil, from precomputed pair weights.

    Parameters
    ----------
    stencil
        The particles' stencil.
    gradient_weights
        Γ_ij, shape (n_pairs, dim).
    laplacian_weights
        a_ij, shape (n_pairs,).
    """

    family = ""
    #: whether the family takes ``used_rows`` (see :func:`make_operators`)
    widens_rows = False

    def __init__(self, stencil: Stencil, gradient_weights: np.ndarray, laplacian_weights: np.ndarray) -> None:
        self.stencil = stencil
        self.gradient_weights = gradient_weights
        self.laplacian_weights = laplacian_weights

    @property
    def _csr(self) -> tuple[np.ndarray, np.ndarray]:
        neighbours = self.stencil.neighbours
        return neighbours.indptr, neighbours.indices

    def _scalar_field(self, f: np.ndarray) -> np.ndarray:
        f = np.ascontiguousarray(f, dtype=np.float64)
        if f.shape != (self.stencil.n_particles,):
            raise ValueError(f"field must have shape ({self.stencil.n_particles},), got {f.shape}")
        return f

    def gradient(self, f: np.ndarray) -> np.ndarray:
        """∇f at every particle, shape (N, dim)."""
        return _pair_kernels.apply_vector_weights(*self._csr, self.gradient_weights, self._scalar_field(f))

    def divergence(self, u: np.ndarray) -> np.ndarray:
        """∇·u at every particle for a vector field ``u`` of shape (N, dim)."""
        u = np.ascontiguousarray(u, dtype=np.float64)
        if u.shape != (self.stencil.n_particles, self.stencil.dim):
            raise ValueError(f"vector field must have shape ({self.stencil.n_particles}, {self.stencil.dim}), got {u.shape}")
        return _pair_kernels.apply_divergence(*self._csr, self.gradient_weights, u)

    def laplacian(self, f: np.ndarray) -> np.ndarray:
        """∇²f at every particle, shape (N,)."""
        return _pair_kernels.apply_scalar_weights(*self._csr, self.laplacian_weights, self._scalar_field(f))

    def _assemble(self, weights: np.ndarray) -> list[sp.csr_matrix]:
        n = self.stencil.n_particles
        row_ptr, columns, data = _pair_kernels.assemble_with_diagonal(*self._csr, weights)
        return [sp.csr_matrix((component, columns, row_ptr), shape=(n, n)) for component in data]

    def gradient_matrices(self) -> list[sp.csr_matrix]:
        """One N × N CSR matrix per axis: ``G[a] @ f`` is the a-component of ∇f."""
        return self._assemble(self.gradient_weights)

    def divergence_matrix(self) -> sp.csr_matrix:
        """N × (dim·N) CSR matrix acting on the components stacked axis by axis."""
        return sp.hstack(self.gradient_matrices(), format="csr")

    def laplacian_matrix(self) -> sp.csr_matrix:
        """N × N CSR matrix of the Laplacian."""
        return self._assemble(self.laplacian_weights[:, None])[0]


OPERATOR_FAMILIES: Registry[type[Operators]] = Registry("operator family")
#: Reach, in kernel supports, of the corrected Laplacian's rows that need more neighbours for a
#: positive quadratic-exact row, tried in turn (``python benchmarks/disorder_spectrum.py``).
WIDENING = (4.0 / 3.0, 5.0 / 3.0, 2.0)


@OPERATOR_FAMILIES.register("standard")
class StandardOperators(Operators):
    """Zeroth-order SPH operators.

    ∇f_i = Σ_j (f_j - f_i) ∇W_ij V_j and ∇²f_i = 2 Σ_j (f_i - f_j) (x_ij·∇W_ij)/(r_ij² + η²) V_j.

    Parameters
    ----------
    stencil
        The particles' stencil.
    eta
        η in units of h; it only keeps coincident particles finite. Morris et al.'s 0.1 biases
        the Laplacian by a relative η²/r² ≈ 1e-2, which stops its convergence on a lattice at
        about 1 % (measured: rate 0.8 instead of 1.8 over nx = 25..200); 1e-3 does not.
    """

    family = "standard"

    def __init__(self, stencil: Stencil, eta: float = 1e-3) -> None:
        n = stencil.neighbours
        gradient = _standard_kernels.gradient_weights(n.indptr, n.indices, stencil.grad_w, stencil.volume)
        laplacian = _standard_kernels.laplacian_weights(
            n.indptr, n.indices, n.dx, n.r, stencil.grad_w, stencil.volume, (eta * stencil.h) ** 2
        )
        super().__init__(stencil, gradient, laplacian)


@OPERATOR_FAMILIES.register("corrected")
class CorrectedOperators(Operators):
    """First-order corrected operators: Oger et al. (2007) gradient, Fatehi & Manzari (2011) Laplacian.

    The gradient is exact for linear fields and the Laplacian for quadratic ones wherever the
    correction tensors are well conditioned. Where they are not (near-empty or one-sided
    neighbourhoods), the particle falls back to the standard form; the counts are kept in
    :attr:`n_gradient_fallback` and :attr:`n_laplacian_fallback`.

    A Fatehi–Manzari row with a negative pair weight is replaced by the positive row, exact
    for quadratics, closest to the standard weights in relative entropy, wherever its
    neighbours allow one (:attr:`n_laplacian_entropy`; on a lattice none is replaced). A
    Laplacian of positive rows has no eigenvalue with a positive real part (Gershgorin), the
    source of growing implicit steps on disordered particles (``docs/design.md``, section
    "Operators"). Where a particle's neighbours allow no positive quadratic-exact row (4 to 7
    neighbours on disorder at h 0.75 dx), its row's support is widened, by the factors of
    :data:`WIDENING` in turn, and its entropy row found there with the standard weights of
    the kernel at the same larger reach as prior (:attr:`n_laplacian_widened`); the
    operators' :attr:`stencil` is then the widened one (:meth:`Stencil.widened`), and every
    assembly takes its pairs from there. Rows that stay negative even so are counted in
    :attr:`n_laplacian_negative`.

    Parameters
    ----------
    stencil
        The particles' stencil.
    min_rcond
        Smallest reciprocal condition number (1-norm) of a correction system that is trusted.
    entropy_rows
        Replace the rows with a negative weight by positive entropy rows, widening their
        support where needed (False: the plain Fatehi–Manzari Laplacian, for comparison).
    used_rows
        (N,) bool: the particles whose Laplacian rows a model uses (its fluid or electrolyte
        particles), the only ones widened; None: every particle. A wall particle's row is
        one-sided at the edge of the particles, and no reach would make it positive.
    """

    family = "corrected"
    widens_rows = True

    def __init__(self, stencil: Stencil, min_rcond: float = 1e-3, entropy_rows: bool = True, used_rows: np.ndarray | None = None) -> None:
        if used_rows is not None and np.shape(used_rows) != (stencil.n_particles,):
            raise ValueError(f"used_rows must be a bool mask of shape ({stencil.n_particles},), got shape {np.shape(used_rows)}")
        used = np.ones(stencil.n_particles, dtype=bool) if used_rows is None else np.asarray(used_rows, dtype=bool)
        n = stencil.neighbours
        weights = _corrected_kernels.corrected_weights(
            n.indptr, n.indices, n.dx, n.r, stencil.grad_w, stencil.volume, float(min_rcond), bool(entropy_rows), stencil.grad_w
        )
        for reach in WIDENING if entropy_rows else ():
            negative = np.flatnonzero(weights[-1].astype(bool) & used)
            wider = stencil.widened(negative, reach) if negative.size else None
            if wider is None:
                break
            weights = self._widened_weights(stencil, wider, negative, reach, weights, float(min_rcond))
            stencil = wider
        gradient, laplacian, gradient_fallback, laplacian_fallback, laplacian_entropy, laplacian_negative = weights
        super().__init__(stencil, gradient, laplacian)
        self.gradient_fallback = gradient_fallback.astype(bool)
        self.laplacian_fallback = laplacian_fallback.astype(bool)
        self.laplacian_entropy = laplacian_entropy.astype(bool)
        self.laplacian_negative = laplacian_negative.astype(bool)
        self.laplacian_widened = np.zeros(stencil.n_particles, dtype=bool) if stencil.reach is None else stencil.reach > 1.0

    @staticmethod
    def _widened_weights(
        stencil: Stencil, wider: Stencil, rows: np.ndarray, reach: float, weights: tuple[np.ndarray, ...], min_rcond: float
    ) -> tuple[np.ndarray, ...]:
        """``weights`` of ``stencil`` on ``wider``: ``rows`` computed again on their widened pairs, the rest kept."""
        n = wider.neighbours
        taken = widened_pairs(n.indptr, rows)
        kept = ~widened_pairs(stencil.neighbours.indptr, rows)
        indptr = np.zeros(rows.size + 1, dtype=np.int64)
        np.cumsum(np.diff(n.indptr)[rows], out=indptr[1:])
        dx, r = n.dx[taken], n.r[taken]
        # the entropy prior of a widened row: the standard weights of the kernel at its reach
        prior = wider.kernel.gradient(dx, r, reach * wider.h)
        again = _corrected_kernels.corrected_weights(
            indptr, n.indices[taken], dx, r, wider.grad_w[taken], wider.volume, min_rcond, True, prior
        )
        merged = []
        for old, new in zip(weights[:2], again[:2]):  # Γ_ij and a_ij, per pair
            out = np.empty((taken.size,) + old.shape[1:], dtype=old.dtype)
            out[~taken], out[taken] = old[kept], new
            merged.append(out)
        for old, new in zip(weights[2:], again[2:]):  # the flags, per particle
            out = old.copy()
            out[rows] = new
            merged.append(out)
        return tuple(merged)

    @property
    def n_gradient_fallback(self) -> int:
        """Particles whose gradient correction was ill-conditioned and fell back to L_i = I."""
        return int(self.gradient_fallback.sum())

    @property
    def n_laplacian_fallback(self) -> int:
        """Particles whose Laplacian correction was ill-conditioned and fell back to B̂_i = I."""
        return int(self.laplacian_fallback.sum())

    @property
    def n_laplacian_entropy(self) -> int:
        """Particles whose Laplacian row is the positive maximum-entropy row."""
        return int(self.laplacian_entropy.sum())

    @property
    def n_laplacian_widened(self) -> int:
        """Particles whose Laplacian row reaches beyond the kernel's support (see the class)."""
        return int(self.laplacian_widened.sum())

    @property
    def n_laplacian_negative(self) -> int:
        """Particles whose Laplacian row keeps a negative pair weight (no positive exact row found)."""
        return int(self.laplacian_negative.sum())


def make_operators(stencil: Stencil, family: str = "corrected", used_rows: np.ndarray | None = None, **options: float) -> Operators:
    """The operators of a registered ``family`` (``standard`` or ``corrected``) on ``stencil``.

    ``used_rows`` (the particles whose rows a model uses) reaches the families that can widen
    a row's support (:class:`CorrectedOperators`).
    """
    cls = OPERATOR_FAMILIES[family]
    if cls.widens_rows:
        options["used_rows"] = used_rows
    return cls(stencil, **options)
