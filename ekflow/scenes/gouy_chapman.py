"""A planar double layer (Gouy–Chapman): Poisson–Boltzmann only.

A wall at potential ζ at x = 0 faces the electrolyte in 0 < x < 1, closed by an insulating
wall (zero normal derivative) at x = 1; the strip is periodic along y and a few kernel
supports wide. κ is in units of that length, so for κ ≥ 10 the potential has vanished long
before x = 1. For the semi-infinite electrolyte the nonlinear solution is

    ψ = 4 artanh(tanh(ζ/4) e^{-κx}).

The errors are measured against the exact solution of the simulated problem, the half slit
ψ'' = κ² f(ψ), ψ(0) = ζ, ψ'(1) = 0, computed to 1e-13 from the first integral
(:func:`solver.electrostatics.slit_potential`), for every ``pb_model`` (``debye_huckel``:
ζ cosh(κ(1 - x))/cosh κ; ``bikerman``: its own first integral). It differs from the formula
above by at most 8 tanh(ζ/4) e^{-κ(2 - x)}, 1.8e-4 at κ = 10 (reported as
``reference_semi_infinite_difference``), which would otherwise pollute the convergence study.

Diagnostics: ``psi_max_error`` = max over κx ≥ 0.3 of |ψ - ψ_ref| (the first spacings of a
large-ζ layer, 40 → 7 within κx = 0.05, are not resolved by any lattice), its value relative
to |ζ|, Newton and Krylov iteration counts.

``pb_variable``: ``tanh`` (default) solves for w = tanh(ψ/4), in which the profile
tanh(ζ/4) e^{-κx} is smooth at any ζ (:mod:`solver.electrostatics.tanh_form`); ``potential``
for ψ itself. With the wall's linear (Morris) extrapolation of ψ the error is second order
while the layer is resolved (ζ ≲ 10 at κ dx ≲ 0.05) and first order once it is not: at ζ = 40
the unresolved layer acts as a wall shifted by about 0.55 dx. Measured at κ = 10, nx 50, 100,
200 (``tests/solver/test_tanh_form.py``): ζ = 40, potential 2.1e-2, 8.7e-3, 4.6e-3 ζ (order
1.2, 0.9), tanh 5.5e-4, 1.1e-4, 3.1e-5 ζ (2.3, 1.8); ζ = 4, potential 6.3e-3, 1.5e-3, 4.3e-4 ζ,
tanh 3.1e-3, 6.9e-4, 1.9e-4 ζ.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ekflow.scenes.geometry import wall_layers, walled_lattice
from ekflow.scenes.electrokinetics import pb_parameters
from ekflow.scenes.parameters import Parameter
from ekflow.scenes.scene import Progress, Scene, SceneResult, register_scene, shared_parameters
from solver.electrostatics import ChargedSurfaces, PoissonBoltzmann, gouy_chapman, slit_potential
from solver.kernels import KERNELS
from solver.operators import Stencil

LONG_NAMES = {
    "psi": "double-layer potential (units kT/e)",
    "psi_reference": "exact 1-D potential on electrolyte particles",
    "charge": "charge density rho_e = -kappa^2 f(psi) (dimensionless, lap psi = -rho_e)",
    "psi_max_error": "max |psi - psi_ref| over kappa x >= 0.3",
    "psi_max_error_relative": "psi_max_error / |zeta|",
    "reference_semi_infinite_difference": "max |exact half slit - 4 artanh(tanh(zeta/4) exp(-kappa x))|",
    "newton_converged": "1 when Newton reached its tolerance",
}

#: Electrolyte closer to the wall than this (in Debye lengths) is left out of the error.
ERROR_FROM = 0.3


def double_layer_strip(nx: int, zeta: float, h_per_dx: float, support: float):
    """Lattice of the strip 0 < x < 1 with a charged wall below x = 0 and an insulating one above x = 1.

    Returns
    -------
    lattice, surfaces
        The :class:`~ekflow.scenes.geometry.WalledLattice` and its :class:`ChargedSurfaces`.
    """
    support_per_dx = support * h_per_dx
    n_along = max(4, math.floor(2.0 * support_per_dx) + 1)
    lattice = walled_lattice((nx, n_along), 1.0 / nx, (True, False), wall_layers(support_per_dx))
    charged = ~lattice.fluid & (lattice.points[:, 0] < 0.0)
    surfaces = ChargedSurfaces(lattice.fluid, lattice.wall_distance, np.where(charged, zeta, 0.0), charged, lattice.mirror)
    return lattice, surfaces


class GouyChapman(Scene):
    """Planar double layer at a charged wall, against the exact 1-D solution."""

    name = "gouy_chapman"
    description = "planar double layer at a wall of potential zeta (Poisson-Boltzmann only)"
    reference = "psi = 4 artanh(tanh(zeta/4) exp(-kappa x)); errors against the exact half-slit solution of pb_model"
    error_diagnostic, error_description = "psi_max_error_relative", "max |psi - psi_ref| / |zeta| over kappa x >= 0.3"
    parameters = shared_parameters(
        nx=(200, 8, 4000),
        omit=("Re", "scheme", "frame", "dt", "t_end", "steady_tol"),
    ) + pb_parameters() + (
        Parameter("h_per_dx", float, 1.0, "smoothing length in particle spacings", minimum=0.5, maximum=3.0),
        Parameter(
            "pb_variable", str, "tanh", "Newton's unknown: tanh (w = tanh(psi/4), smooth in thin layers) or potential (psi)",
            choices=("tanh", "potential"),
        ),
    )

    def estimated_particles(self, parameters: Mapping[str, Any]) -> int | None:
        """``(nx + 2 layers) × n_along``: the strip's lattice and its two walls, as :func:`double_layer_strip` builds it."""
        support_per_dx = KERNELS[parameters["kernel"]].support * parameters["h_per_dx"]
        n_along = max(4, math.floor(2.0 * support_per_dx) + 1)
        return (parameters["nx"] + 2 * wall_layers(support_per_dx)) * n_along

    def run(self, parameters: dict, progress: Progress | None = None) -> SceneResult:
        zeta, kappa, nx = parameters["zeta"], parameters["kappa"], parameters["nx"]
        kernel = KERNELS[parameters["kernel"]]
        lattice, surfaces = double_layer_strip(nx, zeta, parameters["h_per_dx"], kernel.support)
        points, dx = lattice.points, lattice.spacing
        volume = np.full(points.shape[0], dx * dx)
        stencil = Stencil.build(points, volume, lattice.box, parameters["h_per_dx"] * dx, kernel)
        pb = PoissonBoltzmann(
            stencil, kappa, surfaces, parameters["pb_model"], parameters["nu"], parameters["operators"], variable=parameters["pb_variable"]
        )
        psi, info = pb.solve()
        if progress is not None:
            progress(1.0)
        x = points[surfaces.electrolyte, 0]
        reference = slit_potential(1.0 - x, zeta, kappa, 1.0, pb.model)
        measured = kappa * x >= ERROR_FROM
        diagnostics: dict[str, float | int] = {
            "n_electrolyte": pb.n_electrolyte,
            "n_boundary": int((~surfaces.electrolyte).sum()),
            "newton_iterations": info.iterations,
            "linear_iterations": info.linear_iterations,
            "newton_residual": info.residual,
            "newton_converged": int(info.converged),
        }
        if measured.any():
            error = float(np.abs(psi - reference)[measured].max())
            diagnostics.update(psi_max_error=error, psi_max_error_relative=error / abs(zeta) if zeta != 0 else error)
        if parameters["pb_model"] == "nonlinear":
            diagnostics["reference_semi_infinite_difference"] = float(np.abs(reference - gouy_chapman(x, zeta, kappa)).max())
        charge = np.zeros(points.shape[0])
        charge[surfaces.electrolyte] = pb.charge_density(psi)
        reference_all = np.where(surfaces.electrolyte, 0.0, np.nan)
        reference_all[surfaces.electrolyte] = reference
        fields = {
            "x": points[:, 0],
            "y": points[:, 1],
            "psi": pb.boundary_values(psi),
            "psi_reference": reference_all,
            "charge": charge,
            "volume": volume,
            "kind": np.where(surfaces.electrolyte, 0, 1).astype(np.int8),
        }
        long_names = {name: text for name, text in LONG_NAMES.items() if name in fields or name in diagnostics}
        return SceneResult(
            fields=fields,
            diagnostics=diagnostics,
            status="ok" if info.converged else "failed",
            reason="" if info.converged else f"Newton did not converge: relative residual {info.residual:.1e} after {info.iterations} steps",
            units={"psi": "1", "psi_reference": "1", "charge": "1"},
            long_names=long_names,
        )


register_scene(GouyChapman())
