"""pyamg-preconditioned CG, GMRES and BiCGSTAB, with hierarchy reuse and singular systems.

Singular systems. A periodic or all-Neumann Laplacian L has the constant vector in its null
space (its rows sum to zero). Its left null vector y is the constant only when L is symmetric;
the corrected Laplacian is not, and y is not known. Instead of projecting the right-hand side
onto an unknown range, :class:`LinearSolver` solves the rank-one bordered system

    (L + c 1 wᵀ) x = b,    w = 1 / N,

which is nonsingular. Its solution satisfies L x = b - c (wᵀx) 1: the constant part of b that
L cannot produce is removed along the null direction, whatever y is. The mean of x is then
fixed to zero (L x does not change). The AMG hierarchy is built on L itself and applied to the
mean-free part of a vector only; on the constant direction, where the bordered operator is c
times the identity, the preconditioner is 1/c. Without that split, a V-cycle of a singular
matrix amplifies the constant mode and the true residual stalls while the preconditioned one
converges.

A domain of several disconnected fluid regions (the pores of an image that percolate apart)
has one constant null vector per region: with ``components`` (the region of each unknown) the
bordering is Σ_k c 1_k w_kᵀ, w_k = 1_k / N_k, and every "mean" above is the region's own.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import pyamg
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from solver.linalg._smoothers import GaussSeidel
from solver.linalg.history import SolutionHistory
from solver.registry import Registry

KRYLOV_METHODS: Registry[Callable] = Registry("Krylov method")
KRYLOV_METHODS.add("cg", spla.cg)
KRYLOV_METHODS.add("gmres", spla.gmres)
KRYLOV_METHODS.add("bicgstab", spla.bicgstab)

def _gauss_seidel_sweeps(options: dict) -> tuple[str, str] | None:
    """(pre, post) sweep directions when both smoothers are single Gauss–Seidel sweeps, else None."""
    sweeps = []
    for key in ("presmoother", "postsmoother"):
        spec = options.get(key)
        if not (isinstance(spec, tuple) and len(spec) == 2 and spec[0] == "gauss_seidel" and set(spec[1]) <= {"sweep"}):
            return None
        sweep = spec[1].get("sweep", "forward")
        if sweep not in ("forward", "backward"):
            return None
        sweeps.append(sweep)
    return sweeps[0], sweeps[1]


class _JacobiLevel:
    def __init__(self, matrix: sp.csr_matrix) -> None:
        self.A = matrix


class JacobiPreconditioner:
    """Diagonal scaling, shaped like a pyamg hierarchy (``levels``, ``aspreconditioner``).

    For well-conditioned matrices (a Helmholtz matrix I - cL with a small c) a Krylov
    iteration costs one matrix-vector product this way, against tens for an AMG V-cycle.
    """

    def __init__(self, matrix: sp.csr_matrix, **_: object) -> None:
        self.levels = [_JacobiLevel(matrix)]
        diagonal = matrix.diagonal()
        self._inverse = np.where(diagonal != 0.0, 1.0 / np.where(diagonal != 0.0, diagonal, 1.0), 1.0)

    def aspreconditioner(self, cycle: str = "V") -> spla.LinearOperator:
        n = self._inverse.shape[0]
        return spla.LinearOperator((n, n), matvec=lambda v: self._inverse * np.ravel(v), dtype=np.float64)


class FactorizedPreconditioner:
    """A sparse LU factorisation (SuperLU, COLAMD column ordering), shaped like a pyamg hierarchy.

    An exact preconditioner: a Krylov method converges in one iteration on the matrix it was
    factored from, and in a few on a small change of it (:meth:`LinearSolver.keep_unknowns`).
    Its fill grows as N log N in 2D and as N^{4/3} in 3D (the transport's step matrix: 9x the
    nonzeros at 1.1e4 particles in 2D, 44x at 9.6e3 in 3D, ``benchmarks/discharge.py``), so it
    pays where a sequence of solves in 2D shares one matrix.
    """

    def __init__(self, matrix: sp.csr_matrix, **_: object) -> None:
        self.levels = [_JacobiLevel(matrix)]
        self._factor = spla.splu(sp.csc_matrix(matrix), permc_spec="COLAMD")

    def aspreconditioner(self, cycle: str = "V") -> spla.LinearOperator:
        n = self.levels[0].A.shape[0]
        return spla.LinearOperator((n, n), matvec=lambda v: self._factor.solve(np.ravel(np.asarray(v, dtype=np.float64))), dtype=np.float64)


def restricted_preconditioner(preconditioner: spla.LinearOperator, kept: np.ndarray) -> spla.LinearOperator:
    """``preconditioner`` of N unknowns applied to the subset ``kept``: r ↦ (M [r on kept, 0 elsewhere])[kept].

    With M = A⁻¹ of the full matrix this is the inverse of A's Schur complement on the kept
    unknowns, which differs from the inverse of the kept block by a correction of the rank of
    the dropped ones; a matrix of the kept unknowns that differs from A's block in a few rows
    (a wall where dropped unknowns were) is another change of low rank. So a Krylov method
    preconditioned this way needs a few iterations more than with M of its own matrix when
    few unknowns are dropped.
    """
    n = preconditioner.shape[0]
    kept = np.asarray(kept, dtype=np.int64)

    def apply(vector: np.ndarray) -> np.ndarray:
        extended = np.zeros(n)
        extended[kept] = np.ravel(vector)
        return np.ravel(preconditioner @ extended)[kept]

    return spla.LinearOperator((kept.size, kept.size), matvec=apply, dtype=np.float64)


def multigrid_cycle(hierarchy, cycle: str = "V", compiled: tuple[str, str] | None = None) -> spla.LinearOperator:
    """One multigrid cycle of a pyamg hierarchy from a zero guess, as a preconditioner.

    ``hierarchy.aspreconditioner`` runs ``hierarchy.solve(maxiter=1)``, which also forms the
    residual norm before and after the cycle: two products with the finest matrix that a
    preconditioner does not need (2 of the 10-20 SpMV-equivalents of a V-cycle here).
    ``cycle`` is ``V`` or ``W``. ``compiled`` = (pre, post) sweep directions replaces the
    hierarchy's Gauss–Seidel smoothers by the compiled ones of :mod:`solver.linalg._smoothers`
    (the same sweeps, faster).
    """
    if cycle not in ("V", "W"):
        raise ValueError(f"unknown cycle {cycle!r}; allowed: V, W")
    coarse_solver = hierarchy.coarse_solver
    # smoothed aggregation keeps its coarse matrices as 1x1-block BSR: CSR kernels are faster
    matrices = [sp.csr_matrix(level.A) for level in hierarchy.levels]
    transfers = [(sp.csr_matrix(level.P), sp.csr_matrix(level.R)) for level in hierarchy.levels[:-1]]
    smoothers = [
        (level.presmoother, level.postsmoother) if compiled is None else (GaussSeidel(matrix, compiled[0]), GaussSeidel(matrix, compiled[1]))
        for level, matrix in zip(hierarchy.levels[:-1], matrices)
    ]
    last = len(matrices) - 1

    def solve(index: int, b: np.ndarray) -> np.ndarray:
        A = matrices[index]
        if index == last:
            return np.ravel(coarse_solver(A, b))
        (P, R), (presmoother, postsmoother) = transfers[index], smoothers[index]
        x = np.zeros_like(b)
        presmoother(A, x, b)
        coarse_b = R @ (b - A @ x)
        coarse_x = solve(index + 1, coarse_b)
        if cycle == "W" and index + 1 < last:
            coarse_x += solve(index + 1, coarse_b - matrices[index + 1] @ coarse_x)
        x += P @ coarse_x
        postsmoother(A, x, b)
        return x

    n = matrices[0].shape[0]
    return spla.LinearOperator((n, n), matvec=lambda v: solve(0, np.ravel(np.asarray(v, dtype=np.float64))), dtype=np.float64)


PRECONDITIONERS: Registry[Callable | None] = Registry("preconditioner")
PRECONDITIONERS.add("smoothed_aggregation", pyamg.smoothed_aggregation_solver)
PRECONDITIONERS.add("ruge_stuben", pyamg.ruge_stuben_solver)
PRECONDITIONERS.add("jacobi", JacobiPreconditioner)
PRECONDITIONERS.add("lu", FactorizedPreconditioner)
PRECONDITIONERS.add("none", None)

_GMRES_RESTART = 50
#: Sweeps of iterative refinement with a factorisation before a Krylov method takes over.
REFINEMENT_SWEEPS = 2


def _refine(operator, factor: spla.LinearOperator, rhs: np.ndarray, x0: np.ndarray | None, residual: np.ndarray, target: float):
    """Iterative refinement x ← x + F(b - A x) with F ≈ A⁻¹, from ``x0`` and its ``residual`` b - A x0.

    Returns (x, A x, sweeps) once ‖b - A x‖ ≤ target, else (x, None, sweeps).
    """
    solution = np.zeros_like(rhs) if x0 is None else np.array(x0, dtype=np.float64)
    for sweep in range(1, REFINEMENT_SWEEPS + 1):
        solution += np.ravel(factor @ residual)
        image = operator @ solution
        residual = rhs - image
        if float(np.linalg.norm(residual)) <= target:
            return solution, image, sweep
    return solution, None, REFINEMENT_SWEEPS


#: Relative singular-value cutoff of the coarse pseudo-inverse in singular hierarchies.
SINGULAR_COARSE_CUTOFF = 1e-10


@dataclass(frozen=True)
class SolveInfo:
    """What one solve did.

    Attributes
    ----------
    iterations
        Krylov iterations.
    residual
        Final ‖b - A x‖ / ‖b‖ (of the bordered system when singular).
    converged
        Whether ``residual <= rtol`` was reached within ``maxiter``.
    rebuilt
        Whether the AMG hierarchy was (re)built for this solve.
    """

    iterations: int
    residual: float
    converged: bool
    rebuilt: bool


class LinearSolver:
    """Solves a sequence of systems with one matrix family, reusing the AMG hierarchy.

    Parameters
    ----------
    method
        ``cg`` (symmetric matrices only), ``gmres`` or ``bicgstab``.
    preconditioner
        ``smoothed_aggregation``, ``ruge_stuben``, ``jacobi``, ``lu`` (a sparse LU
        factorisation, :class:`FactorizedPreconditioner`) or ``none``.
    rtol
        Relative residual tolerance.
    maxiter
        Iteration limit of one solve.
    singular
        Whether the matrix has the constant null space (periodic or all-Neumann Laplacian).
    refresh_ratio
        The hierarchy kept from an earlier matrix is rebuilt once a solve needs more than
        ``refresh_ratio`` times (plus one) the iterations that the convergence rate of the
        first solve after the last build predicts for it (a rate, not an iteration count, so
        that solves from good initial guesses are judged fairly).
    amg_options
        Keyword arguments of the pyamg solver that builds the hierarchy (smoothers,
        ``max_coarse``, ``strength``, ``smooth``...).
    cycle
        Multigrid cycle of one preconditioner application, ``V`` or ``W``.
    history
        Number of earlier solutions of the current matrix whose best combination is the
        initial guess of the next solve (:class:`~solver.linalg.history.SolutionHistory`);
        0 starts every solve from ``x0``. ``set_matrix`` forgets them.
    """

    def __init__(
        self,
        method: str = "gmres",
        preconditioner: str = "smoothed_aggregation",
        rtol: float = 1e-10,
        maxiter: int = 500,
        singular: bool = False,
        refresh_ratio: float = 1.5,
        amg_options: dict | None = None,
        cycle: str = "V",
        history: int = 0,
    ) -> None:
        self._krylov = KRYLOV_METHODS[method]
        self._build_hierarchy = PRECONDITIONERS[preconditioner]
        self.method, self.preconditioner = method, preconditioner
        if not (rtol > 0 and maxiter > 0 and refresh_ratio >= 1):
            raise ValueError("rtol and maxiter must be > 0 and refresh_ratio >= 1")
        self.rtol, self.maxiter, self.singular, self.refresh_ratio = float(rtol), int(maxiter), bool(singular), float(refresh_ratio)
        if cycle not in ("V", "W"):
            raise ValueError(f"unknown cycle {cycle!r}; allowed: V, W")
        self.amg_options, self.cycle = dict(amg_options or {}), cycle
        self._matrix: sp.csr_matrix | None = None
        self._components: tuple[np.ndarray, np.ndarray] | None = None
        self._positive: sp.csr_matrix | None = None
        self._sign = 1.0
        self._hierarchy = None
        self._preconditioner_operator = None
        # the hierarchy's unknowns that the current matrix keeps (None: all of them)
        self._embedding: np.ndarray | None = None
        self._restricted_operator = None
        self._baseline_rate: float | None = None
        self._stale = True
        self.n_builds = 0
        if history < 0:
            raise ValueError(f"history must be >= 0, got {history}")
        self._history = SolutionHistory(history) if history else None

    def set_matrix(self, matrix: sp.spmatrix, rebuild: bool = False, components: np.ndarray | None = None) -> None:
        """Use ``matrix`` from now on; the hierarchy is kept unless ``rebuild`` (or it stops converging fast).

        ``components`` (singular matrices only): the connected region of each unknown, each
        with its own constant null vector; None: the whole matrix is one region.
        """
        matrix = sp.csr_matrix(matrix, dtype=np.float64)
        if matrix.shape[0] != matrix.shape[1]:
            raise ValueError(f"matrix must be square, got shape {matrix.shape}")
        # AMG wants positive diagonals: the Laplacian is solved as -L x = -b. The negated copy
        # is made only when a hierarchy is built (a Lagrangian run sets a new matrix every
        # step and builds a few times a run; negating 5e6 entries cost 50 SpMV a step)
        diagonal = matrix.diagonal()
        self._sign = -1.0 if diagonal.sum() < 0 else 1.0
        self._matrix, self._positive = matrix, (matrix if self._sign > 0 else None)
        # weight of the bordering row of a singular system: the size of the diagonal
        self._border = float(np.abs(diagonal).mean())
        self._components = None
        if components is not None:
            components = np.asarray(components, dtype=np.int64)
            if components.shape != (matrix.shape[0],) or (components.size and components.min() < 0):
                raise ValueError(f"components must give a region >= 0 for each of the {matrix.shape[0]} unknowns")
            counts = np.bincount(components)
            if np.count_nonzero(counts) > 1:
                self._components = (components, np.maximum(counts, 1).astype(np.float64))
        self.forget_solutions()
        if rebuild or self._hierarchy is None or self._unknowns() != matrix.shape[0]:
            self._stale = True

    def _unknowns(self) -> int:
        """Size of the matrices the kept hierarchy serves."""
        return self._hierarchy.levels[0].A.shape[0] if self._embedding is None else self._embedding.size

    def keep_unknowns(self, kept: np.ndarray) -> None:
        """The next matrices are of the unknowns ``kept`` (indices of the current ones): the hierarchy stays.

        Until it is rebuilt, the hierarchy (or factorisation) of the larger matrix is applied
        to vectors extended by zeros (:func:`restricted_preconditioner`), and judged by the same
        convergence-rate check as a hierarchy kept for a changed matrix (``refresh_ratio``).
        Diagonal scaling and no preconditioner are simply rebuilt.
        """
        kept = np.asarray(kept, dtype=np.int64)
        if self._hierarchy is None or self._build_hierarchy in (None, JacobiPreconditioner):
            self._stale = True
            return
        current = self._unknowns()
        if kept.ndim != 1 or (kept.size and (kept.min() < 0 or kept.max() >= current)) or np.unique(kept).size != kept.size:
            raise ValueError(f"kept must be distinct indices of the {current} current unknowns")
        self._embedding = kept if self._embedding is None else self._embedding[kept]
        self._restricted_operator = restricted_preconditioner(self._preconditioner_operator, self._embedding)
        self._matrix = self._positive = None
        self.forget_solutions()

    def forget_solutions(self) -> None:
        """Drop the kept earlier solutions (see ``history``); the hierarchy stays."""
        if self._history is not None:
            self._history.clear()

    def prepare(self) -> None:
        """Build the hierarchy of the current matrix now instead of at the next solve."""
        if self._matrix is None:
            raise ValueError("set_matrix must be called before prepare")
        if self._stale:
            self._build()

    @property
    def operator_complexity(self) -> float:
        """Nonzeros of every level over those of the matrix (1 without a hierarchy; 0 before one is built)."""
        if self._hierarchy is None:
            return 0.0 if self._build_hierarchy is not None else 1.0
        if isinstance(self._hierarchy, pyamg.MultilevelSolver):
            return float(self._hierarchy.operator_complexity())
        return 1.0

    def _build(self) -> None:
        if self._positive is None:
            self._positive = -self._matrix
        matrix = self._positive
        if self._build_hierarchy is None:
            self._preconditioner_operator = None
        else:
            options = dict(self.amg_options)
            if self.singular:
                # The hierarchy of a singular matrix ends in a singular coarse matrix whose null
                # singular value sits at rounding level: measured 4.6e-16 of the largest on the
                # 4 x 4 coarsest level of a periodic corrected Laplacian, against pinv's default
                # cutoff 8.9e-16, so whether it is inverted (a 1e15 gain on the constant mode)
                # depends on rounding: with it inverted, a solve that takes 18 GMRES iterations
                # took 416. A cutoff far above rounding and far below the
                # coarse Laplacian's smallest nonzero mode:
                options.setdefault("coarse_solver", ("pinv", {"rtol": SINGULAR_COARSE_CUTOFF}))
            if self._build_hierarchy is pyamg.smoothed_aggregation_solver:
                options.setdefault("B", np.ones((matrix.shape[0], 1)))
                if self.method != "cg":
                    options.setdefault("symmetry", "nonsymmetric")
            self._hierarchy = self._build_hierarchy(matrix, **options)
            if isinstance(self._hierarchy, pyamg.MultilevelSolver):
                self._preconditioner_operator = multigrid_cycle(self._hierarchy, self.cycle, _gauss_seidel_sweeps(options))
            else:
                self._preconditioner_operator = self._hierarchy.aspreconditioner(cycle=self.cycle)
        self._embedding = self._restricted_operator = None
        self._baseline_rate = None
        self._stale = False
        self.n_builds += 1

    def _operators(self) -> tuple[spla.LinearOperator | sp.csr_matrix, spla.LinearOperator | None]:
        """The system operator and its preconditioner (bordered when singular)."""
        matrix, sign = self._matrix, self._sign
        preconditioner = self._preconditioner_operator if self._embedding is None else self._restricted_operator
        n, scale = matrix.shape[0], self._border
        if not self.singular:
            if sign > 0:
                return matrix, preconditioner
            return spla.LinearOperator((n, n), matvec=lambda vector: -(matrix @ np.ravel(vector)), dtype=np.float64), preconditioner

        mean = self._null_mean

        def apply(vector: np.ndarray) -> np.ndarray:
            vector = np.ravel(vector)
            product = matrix @ vector
            if sign < 0:
                np.negative(product, out=product)
            product += scale * mean(vector)
            return product

        def precondition(vector: np.ndarray) -> np.ndarray:
            vector = np.ravel(vector)
            average = mean(vector)
            if preconditioner is None:
                return vector - average + average / scale
            corrected = np.ravel(preconditioner @ (vector - average))
            return corrected - mean(corrected) + average / scale

        system = spla.LinearOperator((n, n), matvec=apply, dtype=np.float64)
        return system, spla.LinearOperator((n, n), matvec=precondition, dtype=np.float64)

    def _null_mean(self, vector: np.ndarray) -> float | np.ndarray:
        """The mean of ``vector`` over its region: a number for one region, else one value per unknown."""
        if self._components is None:
            return vector.mean()
        components, counts = self._components
        return (np.bincount(components, vector, minlength=counts.shape[0]) / counts)[components]

    def solve(self, rhs: np.ndarray, x0: np.ndarray | None = None, atol: float = 0.0) -> tuple[np.ndarray, SolveInfo]:
        """Solve ``A x = rhs`` for the current matrix (mean of x zero when singular, in every region).

        ``x0`` is the initial guess while no earlier solution of this matrix is kept (see
        ``history``); afterwards the kept solutions give it. A hierarchy kept from an earlier
        matrix that fails to converge is rebuilt and the solve repeated once. ``atol``: a
        residual norm that is enough whatever ``rtol`` asks of this right-hand side (one
        component of a vector field, solved to the field's scale: a component that is zero
        up to rounding has no relative accuracy to reach).
        """
        solution, info = self._solve_once(rhs, x0, atol)
        if not info.converged and not info.rebuilt and self._build_hierarchy is not None:
            self._stale = True
            solution, info = self._solve_once(rhs, x0, atol)
        return solution, info

    def _solve_once(self, rhs: np.ndarray, x0: np.ndarray | None, atol: float = 0.0) -> tuple[np.ndarray, SolveInfo]:
        if self._matrix is None:
            raise ValueError("set_matrix must be called before solve")
        rhs = np.asarray(rhs, dtype=np.float64) * self._sign
        rebuilt = self._stale
        if self._stale:
            self._build()
        operator, preconditioner = self._operators()
        norm = float(np.linalg.norm(rhs))
        history = self._history
        projected = None if history is None else history.guess(rhs)
        # the initial residual judges a hierarchy (refresh_ratio); a diagonal scaling or no
        # preconditioner has none to judge, and a product with the matrix is saved
        judged = self._build_hierarchy not in (None, JacobiPreconditioner)
        start = rhs  # the initial residual, where it is formed
        if projected is not None:
            x0, initial = projected
            start = None
        elif x0 is None:
            initial = norm
        elif judged:
            start = rhs - operator @ x0
            initial = float(np.linalg.norm(start))
        else:
            initial, start = None, None
        iterations = 0

        def count(_: object) -> None:
            nonlocal iterations
            iterations += 1

        enough = max(self.rtol * norm, atol)
        options = {"rtol": self.rtol, "atol": atol, "maxiter": self.maxiter, "M": preconditioner}
        if self.method == "gmres":
            # scipy counts restart cycles in maxiter
            restart = min(_GMRES_RESTART, self.maxiter)
            options.update(restart=restart, maxiter=-(-self.maxiter // restart), callback=count, callback_type="pr_norm")
        else:
            options["callback"] = count
        image = None
        exact = isinstance(self._hierarchy, FactorizedPreconditioner) and self._embedding is None and not self.singular
        if initial is not None and initial <= enough:
            # the guess already solves it: scipy would still take one iteration
            solution = np.array(x0, dtype=np.float64)
        elif exact:
            # the factorisation of this very matrix: refinement needs no Krylov space (a GMRES
            # iteration would apply it three times)
            if start is None:
                start = rhs - operator @ x0
            solution, image, iterations = _refine(operator, preconditioner, rhs, x0, start, enough)
            if image is None:
                solution, _ = self._krylov(operator, rhs, x0=solution, **options)
        else:
            solution, _ = self._krylov(operator, rhs, x0=x0, **options)
        if image is None:
            image = operator @ solution
        final = float(np.linalg.norm(rhs - image))
        residual = final / norm if norm > 0 else 0.0
        if self.singular:
            mean = self._null_mean(solution)
            # the bordering adds scale·mean(x) to every entry of the image
            solution, image = solution - mean, image - mean * self._border
        converged = bool(np.isfinite(residual) and (residual <= 10 * self.rtol or final <= atol))
        if judged:
            self._check_rate(iterations, initial, enough, final)
        if history is not None and converged:
            history.add(solution, image)
        return solution, SolveInfo(iterations, residual, converged, rebuilt)

    def _check_rate(self, iterations: int, initial: float, target: float, final: float) -> None:
        """Mark the hierarchy stale once a solve takes ``refresh_ratio`` times the iterations its build's rate predicts.

        The rate is decades of residual reduction per iteration of the first solve after a
        build. A later solve is judged by the iterations that rate needs from its own initial
        residual down to ``target`` (at least one, plus one of slack for rounding up), so a
        solve that starts from a good guess and needs one or two iterations is no sign of a
        worn-out hierarchy.
        """
        if not np.isfinite(final):
            self._stale = True
            return
        if iterations == 0 or not (initial > 0 and final > 0 and target > 0):
            return
        if self._baseline_rate is None:
            self._baseline_rate = max(np.log10(initial / final), 1e-3) / iterations
            return
        predicted = max(1, int(np.ceil(np.log10(initial / target) / self._baseline_rate)))
        if iterations > self.refresh_ratio * predicted + 1:
            self._stale = True
