"""Advection–diffusion of a dissolved species on fixed particles, conservative to round-off.

:class:`TransportModel` (the discrete problem and its solvers), :func:`step` (the θ-schemes
of :data:`TRANSPORT_SCHEMES`), :class:`MassLedger` (the mass balance of a run) and the
boundary kinds of :mod:`solver.transport.boundaries`.
"""

from solver.transport.balance import MassLedger
from solver.transport.boundaries import FIXED, REACTIVE, ZERO_FLUX, TransportBoundaries, box_boundaries
from solver.transport.model import BoundaryFluxes, TransportModel
from solver.transport.schemes import TRANSPORT_SCHEMES, ThetaScheme, TransportStep, step

__all__ = [
    "FIXED",
    "REACTIVE",
    "TRANSPORT_SCHEMES",
    "ZERO_FLUX",
    "BoundaryFluxes",
    "MassLedger",
    "ThetaScheme",
    "TransportBoundaries",
    "TransportModel",
    "TransportStep",
    "box_boundaries",
    "step",
]
