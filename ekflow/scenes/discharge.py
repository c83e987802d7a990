"""The pieces of a Li-air discharge: the oxygen ledger, the deposit's growth, and the models of one pore space.

Units: lengths by L (the image's extent along x), velocities by U, time by L/U, the dissolved
O₂ concentration c by its saturation value c_s at the air side. O₂ diffuses with 1/Pe, is
carried by the electrolyte's flow and reacts at carbon and deposit surfaces at the rate Da c
per unit area (:mod:`solver.transport`). Every O₂ molecule consumed forms one Li₂O₂, of volume
Ω per unit of c·L^dim consumed (``molar_volume_ratio``: the molar volume of Li₂O₂ times c_s).

The deposit grows voxel by voxel: what a fluid particle consumes at the surfaces it sees is
added to the fill of its image voxel, and a voxel whose fill reaches its volume becomes
deposit (label 2): its particles turn solid, with the deposit's potential ζ_deposit and
reactivity Da·``passivation``, and their dissolved O₂ is kept as trapped. The image stays a
staircase of voxels (with ``refine`` 1, a voxel is a particle).

Oxygen balance: dissolved(t) + reacted(t) + trapped(t) = dissolved(0) + ∫ inflow dt, each
term summed exactly as the transport step integrates it (:class:`OxygenLedger`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ekflow.scenes.voxels import VoxelGeometry, staircase_crossings
from solver.transport.boundaries import FIXED, REACTIVE, ZERO_FLUX, TransportBoundaries
from solver.transport.model import BoundaryFluxes

#: Image label of Li₂O₂ deposits.
DEPOSIT = 2


@dataclass
class OxygenLedger:
    """Where the oxygen is: dissolved, reacted (Li₂O₂ formed), trapped in converted voxels, and what came in.

    Attributes
    ----------
    initial
        Σ V c at the start.
    inflow, reacted, trapped
        ∫ inflow dt through the air side, ∫ consumption dt at the surfaces, and the dissolved
        O₂ of the particles that turned to deposit.
    """

    initial: float
    inflow: float = 0.0
    reacted: float = 0.0
    trapped: float = 0.0
    _scale: float = field(default=0.0, repr=False)

    def record(self, fluxes: BoundaryFluxes) -> None:
        """Add one transport step's flux integrals."""
        self.inflow += fluxes.inflow
        self.reacted += fluxes.consumption
        self._scale = max(self._scale, abs(self.initial), abs(self.inflow), abs(self.reacted))

    def trap(self, amount: float) -> None:
        """Dissolved O₂ enclosed by particles that turned solid."""
        self.trapped += amount

    def error(self, dissolved: float) -> float:
        """(dissolved + reacted + trapped - initial - inflow) relative to the largest term."""
        scale = max(self._scale, abs(dissolved), abs(self.trapped))
        residual = dissolved + self.reacted + self.trapped - self.initial - self.inflow
        return residual / scale if scale > 0 else 0.0


class DepositGrowth:
    """The fill of every image voxel and its conversion to deposit.

    Parameters
    ----------
    labels
        The image (axes (y, x) or (z, y, x)); pore voxels are 0.
    voxel_size
        Side of a voxel.
    molar_volume_ratio
        Ω: deposit volume per unit of consumed c·L^dim.
    """

    def __init__(self, labels: np.ndarray, voxel_size: float, molar_volume_ratio: float) -> None:
        self.labels = np.array(labels, dtype=np.uint8)
        self.voxel_volume = voxel_size**self.labels.ndim
        self.voxel_size = voxel_size
        self.ratio = float(molar_volume_ratio)
        self.fill = np.zeros(self.labels.shape)  # deposit volume in each voxel

    def image_voxel(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(inside, index): which points lie in the image (not the padding) and their voxel as an image index tuple-array."""
        index = np.floor(points / self.voxel_size).astype(np.int64)[:, ::-1]  # image axes (z,) y, x
        shape = np.array(self.labels.shape)
        inside = np.all((index >= 0) & (index < shape), axis=1)
        return inside, index

    def deposit(self, points: np.ndarray, consumed: np.ndarray) -> None:
        """Add Ω × what each fluid particle (at ``points``) consumed to its voxel's fill."""
        active = np.flatnonzero(consumed)  # the particles next to a reactive surface
        inside, index = self.image_voxel(points[active])
        flat = np.ravel_multi_index(tuple(index[inside].T), self.labels.shape)
        self.fill += np.bincount(flat, self.ratio * consumed[active[inside]], minlength=self.fill.size).reshape(self.fill.shape)

    def full(self) -> np.ndarray:
        """Pore voxels whose fill has reached their volume (boolean image)."""
        return (self.labels == 0) & (self.fill >= self.voxel_volume)

    def convert(self, full: np.ndarray) -> int:
        """Turn the ``full`` voxels into deposit; returns how many."""
        self.labels[full] = DEPOSIT
        return int(full.sum())

    @property
    def deposit_volume(self) -> float:
        """Volume of deposit formed: the fill of every voxel, converted or not."""
        return float(self.fill.sum())


def transport_boundaries(geometry: VoxelGeometry, image_length: float, damkohler: float, passivation: float) -> TransportBoundaries:
    """O₂ boundaries of the cell: reservoir c = 1 below x = 0 (air side), closed above x = image_length (separator), reactive solids.

    Carbon reacts at ``damkohler``, deposit (label 2) at ``damkohler`` × ``passivation``; each
    fluid-solid pair crosses the staircase face it meets (:func:`ekflow.scenes.voxels.staircase_crossings`).
    """
    x = geometry.points[:, 0]
    solid = ~geometry.fluid
    kind = np.full(x.shape[0], REACTIVE, dtype=np.int64)
    kind[solid & (x < 0.0)] = FIXED
    kind[solid & (x > image_length)] = ZERO_FLUX
    rate = np.where(geometry.label == DEPOSIT, damkohler * passivation, damkohler)
    return TransportBoundaries(
        points=geometry.points,
        fluid=geometry.fluid,
        kind=kind,
        normal=np.zeros_like(geometry.points),
        depth=geometry.surface_distance,
        value=1.0,
        damkohler=rate,
        mirror=geometry.mirror,
        pair_geometry=staircase_crossings(geometry),
    )
