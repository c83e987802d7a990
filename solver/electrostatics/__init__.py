"""Electrostatics of the double layer: the Poisson–Boltzmann equation ∇²ψ = κ² f(ψ), and Poisson–Nernst–Planck.

Charged surfaces carry Dirichlet ζ, insulating ones a zero normal derivative, periodic axes
come with the stencil; see :class:`PoissonBoltzmann` for the discretisation and the Newton
solver, :mod:`solver.electrostatics.models` for the charge models f, and
:mod:`solver.electrostatics.reference` for accurate 1-D solutions (planar wall and slit).
Where the ions are not in equilibrium (currents, depletion at reacting surfaces),
:class:`PoissonNernstPlanck` solves for both ion concentrations with ψ.
"""

from solver.electrostatics.boundaries import ChargedSurfaces, charged_surface_distance
from solver.electrostatics.models import PB_MODELS, PBModel, make_model
from solver.electrostatics.pnp import IonState, PNPInfo, PoissonNernstPlanck
from solver.electrostatics.poisson_boltzmann import NewtonInfo, PoissonBoltzmann
from solver.electrostatics.reference import gouy_chapman, slit_potential

__all__ = [
    "PB_MODELS",
    "ChargedSurfaces",
    "IonState",
    "NewtonInfo",
    "PBModel",
    "PNPInfo",
    "PoissonBoltzmann",
    "PoissonNernstPlanck",
    "charged_surface_distance",
    "gouy_chapman",
    "make_model",
    "slit_potential",
]
