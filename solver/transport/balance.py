"""The mass balance of a transport run: mass(t) - mass(0) = ∫ (inflow - consumption) dt."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from solver.transport.model import BoundaryFluxes, TransportModel


@dataclass
class MassLedger:
    """Accumulates the boundary fluxes of every step against the change of the total mass.

    Attributes
    ----------
    initial
        Σ V c at the start.
    inflow, consumption
        ∫ inflow dt and ∫ consumption dt so far (each step's θ-weighted integrals).
    """

    initial: float
    inflow: float = 0.0
    consumption: float = 0.0
    _scale: float = field(default=0.0, repr=False)

    @classmethod
    def start(cls, model: TransportModel, c: np.ndarray) -> "MassLedger":
        """A ledger starting from the mass of ``c``."""
        mass = model.mass(c)
        return cls(mass, _scale=abs(mass))

    def record(self, fluxes: BoundaryFluxes) -> None:
        """Add one step's flux integrals."""
        self.inflow += fluxes.inflow
        self.consumption += fluxes.consumption
        self._scale = max(self._scale, abs(self.inflow), abs(self.consumption))

    def error(self, mass: float) -> float:
        """mass - initial - (inflow - consumption), relative to the largest of |mass|, |initial|, |∫inflow|, |∫consumption|."""
        scale = max(self._scale, abs(mass))
        residual = mass - self.initial - (self.inflow - self.consumption)
        return residual / scale if scale > 0 else 0.0
