"""The discrete Poisson–Boltzmann problem ∇²ψ = κ² f(ψ) on fixed particles, solved by Newton.

The Laplacian of the electrolyte unknowns is assembled once from the stencil's pair weights
a_ij (∇²ψ_i = Σ_j a_ij (ψ_j - ψ_i)), the way :class:`solver.flow.FlowModel` assembles the
velocity Laplacian: charged boundary pairs contribute a_ij β_ij (ζ_j - ψ_i) (the diagonal and
a constant part b), insulating pairs read their mirror's ψ, periodic axes come with the
stencil. Then

    F(ψ) = L ψ + b - κ² f(ψ),   J(ψ) = L - κ² diag(f'(ψ)),

and inexact Newton (Eisenstat–Walker forcing η_k = min(0.9, ‖F_k‖ / s_k), s_k = ‖b‖ + κ²‖f(ψ_k)‖
the size of the terms that balance) with a pyamg-preconditioned Krylov solve and
backtracking on ‖F‖. Every iterate is projected onto [min(0, ζ_min), max(0, ζ_max)], where
the exact solution lies by the maximum principle: with |ζ| ≤ 40 no sinh or cosh can overflow.
The initial guess is the Gouy–Chapman profile of the nearest charged surface,
ψ0 = 4 artanh(tanh(ζ/4) e^{-κ d}), exact for a single plane.

``variable="tanh"`` solves the same problem for w = tanh(ψ/4) instead
(:mod:`solver.electrostatics.tanh_form`): the Gouy–Chapman profile is smooth in w at any ζ,
so the wall's linear extrapolation stays second order when the layer of large ψ is thinner
than a spacing; Newton, its forcing, line search and bounds are the same, in w.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from solver.electrostatics.boundaries import ChargedSurfaces, charged_surface_distance
from solver.electrostatics.models import PBModel, make_model
from solver.electrostatics.tanh_form import BoundaryPairs, TanhForm, gradient_operators
from solver.linalg import LinearSolver
from solver.operators import Operators, Stencil, make_operators
from solver.operators.assembly import pair_matrix

#: The unknowns Newton may solve for (see :class:`PoissonBoltzmann`).
VARIABLES = ("potential", "tanh")

#: Armijo constant and the most halvings of one backtracking line search.
_ARMIJO = 1e-4
_MAX_HALVINGS = 30


@dataclass(frozen=True)
class NewtonInfo:
    """What one Newton solve did.

    Attributes
    ----------
    iterations
        Newton steps taken.
    linear_iterations
        Krylov iterations over all steps.
    residual
        Final ‖F‖ / s, s = ‖b‖ + κ²‖f(ψ)‖ (see the module docstring).
    converged
        Whether ``residual <= rtol`` was reached.
    residuals
        ‖F‖ / s of the initial guess and after every step.
    hierarchy_builds
        AMG hierarchies built during this solve.
    """

    iterations: int
    linear_iterations: int
    residual: float
    converged: bool
    residuals: tuple[float, ...] = ()
    hierarchy_builds: int = 0


class PoissonBoltzmann:
    """Poisson–Boltzmann on the electrolyte particles of one stencil.

    Parameters
    ----------
    stencil
        The stencil of every particle, electrolyte and boundary.
    kappa
        κ, the inverse Debye length in units of the reference length; finite and > 0.
    surfaces
        Electrolyte, charged and insulating particles.
    model
        A name in :data:`solver.electrostatics.PB_MODELS`.
    nu
        Bikerman's packing fraction (``bikerman`` only), 0 ≤ ν ≤ 1.
    operators
        Operator family name, or operators already built on ``stencil`` (shared with a flow
        model to avoid computing the corrected weights twice).
    rtol
        Newton's tolerance on ‖F‖ / s.
    max_iterations
        Newton steps before giving up (``converged=False``, no exception).
    preconditioner
        pyamg preconditioner of the Krylov solves (see :mod:`solver.linalg`).
    variable
        ``potential``: Newton on ψ; ``tanh``: on w = tanh(ψ/4) (see the module docstring).
        ``laplacian`` and ``boundary_part`` are those of ψ in both.
    linear_solver
        The Krylov solver of an earlier PB problem to continue with (its hierarchy is reused,
        see :meth:`solver.linalg.LinearSolver.keep_unknowns` for fewer electrolyte particles);
        ignored when its method does not fit this problem's symmetry.
    """

    def __init__(
        self,
        stencil: Stencil,
        kappa: float,
        surfaces: ChargedSurfaces,
        model: str = "nonlinear",
        nu: float = 0.0,
        operators: str | Operators = "corrected",
        rtol: float = 1e-10,
        max_iterations: int = 50,
        preconditioner: str = "ruge_stuben",
        variable: str = "potential",
        linear_solver: LinearSolver | None = None,
    ) -> None:
        if variable not in VARIABLES:
            raise ValueError(f"variable must be one of {VARIABLES}, got {variable!r}")
        if not (isinstance(kappa, (int, float, np.floating)) and math.isfinite(kappa) and kappa > 0):
            raise ValueError(f"kappa must be a finite number > 0, got {kappa!r}")
        if surfaces.electrolyte.shape[0] != stencil.n_particles:
            raise ValueError("surfaces need one entry per particle of the stencil")
        if not (rtol > 0 and max_iterations >= 1):
            raise ValueError("rtol must be > 0 and max_iterations >= 1")
        self.stencil, self.surfaces = stencil, surfaces
        self.kappa = float(kappa)
        self.model: PBModel = make_model(model, nu)
        self.operators = make_operators(stencil, operators, surfaces.electrolyte) if isinstance(operators, str) else operators
        self.rtol, self.max_iterations = float(rtol), int(max_iterations)
        self.lower, self.upper = surfaces.zeta_range
        self.variable = variable
        self._assemble()
        symmetric = bool(abs(self.laplacian - self.laplacian.T).max() <= 1e-12 * abs(self.laplacian).max())
        # the tanh form's gradient term makes its Jacobian non-symmetric
        self.method = "cg" if symmetric and variable == "potential" else "bicgstab"
        self.preconditioner = preconditioner
        # a hierarchy of the first Jacobian is reused while it keeps converging fast, also one
        # handed over from an earlier solve of the same kind (``linear_solver``)
        if linear_solver is not None and linear_solver.method != self.method:
            linear_solver = None
        self.linear_solver = linear_solver or LinearSolver(self.method, preconditioner, rtol=0.5, maxiter=1000)

    def _assemble(self) -> None:
        # the operators' own pairs: the corrected Laplacian may widen some rows' support
        stencil, surfaces = self.operators.stencil, self.surfaces
        electrolyte = surfaces.electrolyte
        n_all = stencil.n_particles
        number = np.full(n_all, -1, dtype=np.int64)
        n = int(electrolyte.sum())
        number[electrolyte] = np.arange(n)
        rows_all = stencil.neighbours.row_of_pairs()
        keep = electrolyte[rows_all]
        rows, columns = rows_all[keep], stencil.neighbours.indices[keep]
        weights = self.operators.laplacian_weights[keep]
        inner = electrolyte[columns]
        charged = surfaces.charged[columns]
        insulating = ~inner & ~charged
        if surfaces.mirror is not None:
            mirrored = insulating
            mirror_columns = number[surfaces.mirror[columns[mirrored]]]
        else:
            mirrored = np.zeros_like(insulating)
            mirror_columns = np.zeros(0, dtype=np.int64)
        beta = surfaces.extrapolation_factor(rows[charged], columns[charged])
        scaled = weights[charged] * beta
        i = number[rows]
        coupled = inner | mirrored
        diagonal = -np.bincount(i[coupled], weights[coupled], minlength=n) - np.bincount(i[charged], scaled, minlength=n)
        self.laplacian = pair_matrix(
            np.concatenate([i[inner], i[mirrored]]),
            np.concatenate([number[columns[inner]], mirror_columns]),
            np.concatenate([weights[inner], weights[mirrored]]),
            diagonal,
            n,
        )
        self.boundary_part = np.bincount(i[charged], scaled * surfaces.zeta[columns[charged]], minlength=n)
        self._boundary_norm = float(np.linalg.norm(self.boundary_part))
        self.tanh_form: TanhForm | None = None
        if self.variable == "tanh":
            index = np.flatnonzero(keep)
            pairs = BoundaryPairs(
                n,
                (i[inner], number[columns[inner]], index[inner]),
                (i[mirrored], mirror_columns, index[mirrored]),
                (i[charged], index[charged], beta, surfaces.zeta[columns[charged]]),
            )
            gradients, gradient_part = gradient_operators(pairs, self.operators.gradient_weights)
            boundary_w = np.bincount(i[charged], scaled * np.tanh(0.25 * surfaces.zeta[columns[charged]]), minlength=n)
            self.tanh_form = TanhForm(self.laplacian, boundary_w, gradients, gradient_part, self.kappa, self.model)
        self.n_electrolyte = n
        self._number = number

    # --- the equations -------------------------------------------------------------------

    def residual(self, psi: np.ndarray) -> np.ndarray:
        """F(ψ) = ∇²ψ - κ² f(ψ) on the electrolyte particles."""
        return self.laplacian @ psi + self.boundary_part - self.kappa**2 * self.model.f(psi)

    def jacobian(self, psi: np.ndarray) -> sp.csr_matrix:
        """J(ψ) = L - κ² diag(f'(ψ))."""
        return (self.laplacian - sp.diags(self.kappa**2 * self.model.df(psi))).tocsr()

    def _scale(self, psi: np.ndarray) -> float:
        return self._boundary_norm + self.kappa**2 * float(np.linalg.norm(self.model.f(psi)))

    def _relative(self, residual: np.ndarray, psi: np.ndarray) -> float:
        norm = float(np.linalg.norm(residual))
        scale = self._scale(psi)
        return norm / scale if scale > 0 else norm

    def project(self, psi: np.ndarray) -> np.ndarray:
        """ψ clipped to [min(0, ζ_min), max(0, ζ_max)] (the maximum principle)."""
        return np.clip(psi, self.lower, self.upper)

    def initial_guess(self) -> np.ndarray:
        """ψ0 = 4 artanh(tanh(ζ/4) e^{-κ d}), d and ζ those of the nearest charged surface."""
        distance, zeta = charged_surface_distance(self.stencil, self.surfaces)
        argument = np.tanh(0.25 * zeta) * np.exp(-self.kappa * distance)
        # tanh(ζ/4) < 1 in float64 for |ζ| ≤ 70; the clip only guards the artanh
        limit = np.nextafter(1.0, 0.0)
        return self.project(4.0 * np.arctanh(np.clip(argument, -limit, limit)))

    # --- Newton --------------------------------------------------------------------------

    def solve(self, guess: np.ndarray | None = None) -> tuple[np.ndarray, NewtonInfo]:
        """Solve F(ψ) = 0 from ``guess`` (a previous solution) or the Gouy–Chapman profile.

        Returns
        -------
        psi, info
            ψ on the electrolyte particles, and what Newton did. A solve that does not
            converge returns its last iterate with ``info.converged`` False.
        """
        if guess is None:
            psi = self.initial_guess()
        else:
            psi = np.asarray(guess, dtype=np.float64)
            if psi.shape != (self.n_electrolyte,) or not np.all(np.isfinite(psi)):
                raise ValueError(f"guess must be finite with shape ({self.n_electrolyte},)")
            psi = self.project(psi)
        if self.tanh_form is None:
            return self._newton(psi, self.residual, self.jacobian, self.project, self._relative)
        form = self.tanh_form
        lower, upper = np.tanh(0.25 * self.lower), np.tanh(0.25 * self.upper)

        def relative(residual: np.ndarray, w: np.ndarray) -> float:
            norm, scale = float(np.linalg.norm(residual)), form.scale(w)
            return norm / scale if scale > 0 else norm

        w, info = self._newton(np.tanh(0.25 * psi), form.residual, form.jacobian, lambda w: np.clip(w, lower, upper), relative)
        return self.project(4.0 * np.arctanh(w)), info

    def _newton(self, psi, residual_of, jacobian_of, project, relative_of) -> tuple[np.ndarray, NewtonInfo]:
        """Inexact Newton with backtracking on ‖F‖ from ``psi`` (see the module docstring)."""
        solver = self.linear_solver
        builds = solver.n_builds
        residual = residual_of(psi)
        norm = float(np.linalg.norm(residual))
        relative = relative_of(residual, psi)
        history = [relative]
        linear_iterations = iterations = 0
        while relative > self.rtol and iterations < self.max_iterations:
            # forcing term: loose far away, tightening quadratically near the solution
            solver.rtol = max(min(0.9, relative), 0.1 * self.rtol)
            solver.set_matrix(jacobian_of(psi))
            step, linear = solver.solve(-residual)
            linear_iterations += linear.iterations
            iterations += 1
            accepted = False
            t = 1.0
            for _ in range(_MAX_HALVINGS):
                trial = project(psi + t * step)
                trial_residual = residual_of(trial)
                trial_norm = float(np.linalg.norm(trial_residual))
                if trial_norm <= (1.0 - _ARMIJO * t) * norm:
                    accepted = True
                    break
                t *= 0.5
            if not accepted:
                break
            psi, residual, norm = trial, trial_residual, trial_norm
            relative = relative_of(residual, psi)
            history.append(relative)
        info = NewtonInfo(
            iterations, linear_iterations, relative, bool(relative <= self.rtol), tuple(history), solver.n_builds - builds
        )
        return psi, info

    # --- output --------------------------------------------------------------------------

    def charge_density(self, psi: np.ndarray) -> np.ndarray:
        """ρ_e = -κ² f(ψ) on the electrolyte particles (∇²ψ = -ρ_e)."""
        return -(self.kappa**2) * self.model.f(psi)

    def osmotic_pressure(self, psi: np.ndarray) -> np.ndarray:
        """κ² G(ψ), G' = f: the EDL force is -ρ_e ∇ψ = ∇(κ² G(ψ))."""
        return self.kappa**2 * self.model.energy(psi)

    def boundary_values(self, psi: np.ndarray) -> np.ndarray:
        """ψ on every particle: electrolyte ψ, charged ζ, insulating the mirror's ψ.

        Without mirrors an insulating particle gets the mean ψ of its electrolyte neighbours.
        """
        surfaces = self.surfaces
        values = np.zeros(surfaces.electrolyte.shape[0])
        values[surfaces.electrolyte] = psi
        values[surfaces.charged] = surfaces.zeta[surfaces.charged]
        insulating = surfaces.insulating
        if surfaces.mirror is not None:
            values[insulating] = values[surfaces.mirror[insulating]]
        elif insulating.any():
            rows = self.stencil.neighbours.row_of_pairs()
            columns = self.stencil.neighbours.indices
            pairs = insulating[rows] & surfaces.electrolyte[columns]
            total = np.bincount(rows[pairs], values[columns[pairs]], minlength=values.size)
            count = np.bincount(rows[pairs], minlength=values.size)
            values[insulating] = np.where(count[insulating] > 0, total[insulating] / np.maximum(count[insulating], 1), 0.0)
        return values
