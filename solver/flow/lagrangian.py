"""The Lagrangian frame: particles that move with the flow, with particle shifting.

Du/Dt = -∇p + ν ∇²u + f, ∇·u = 0, dx/dt = u, on fluid particles of fixed, equal volumes in a
box periodic along every axis, bounded along some axes by fixed no-slip walls of planar
surfaces, or periodic around fixed no-slip cylinders or spheres (wall particles never move; see "Walls"
below). There is no convective term: the particles carry the velocity. Every step
rebuilds the neighbour lists, operators and matrices on the particles' new configuration,
while the AMG hierarchies (and Jacobi scalings) live on in one set of :class:`LinearSolver`
objects that take each step's matrices and rebuild a hierarchy only once it stops converging
fast (the particle count never changes).

One step from (xⁿ, uⁿ, pⁿ), all fields carried by the particles:

1. Predict the new configuration with the scheme's extrapolation, Adams–Bashforth 2 for
   ``implicit2``, x̂ = xⁿ + Δt [(1 + ω/2) uⁿ - (ω/2) uⁿ⁻¹] with ω = Δt/Δtⁿ⁻¹, or forward
   Euler x̂ = xⁿ + Δt uⁿ for the first-order schemes.
2. Build the model M̂ on x̂ (with the frame's :class:`SharedSolvers`) and take the
   registered scheme's projection step there (:func:`solver.flow.stepping.projection_step`,
   without a convective term), so that ∇·uⁿ⁺¹ = 0 holds on the configuration the particles
   end up in. The explicit parts act on the old configuration Mⁿ (kept from the last step)
   with the weight 1 - θ; for ``implicit2`` (θ = ½) that is Crank–Nicolson along the
   trajectories,

       (u* - uⁿ)/Δt = -½ (∇pⁿ|Mⁿ + ∇̂pⁿ) + (ν/2)(∇²uⁿ|Mⁿ + ∇̂²u*) + fⁿ⁺½,
       ∇̂²φ = ∇̂·u*/Δt,  uⁿ⁺¹ = u* - Δt ∇̂φ,  pⁿ⁺¹ = pⁿ + φ - (ν/2) ∇̂·u*.

   The applied pressure force is ∇̂pⁿ⁺¹ - ½(∇̂pⁿ - ∇pⁿ|Mⁿ): the trapezoid between the two
   configurations up to a gradient on M̂, which the projection absorbs. Using ∇̂pⁿ alone
   misses the change of a carried field's gradient as the particles move, (∇u)ᵀ∇p Δt, which
   is not a gradient and costs an O(Δt) global error; the plain trapezoid ½(∇pⁿ + ∇̂pⁿ⁺¹)
   would leave an undamped (-1)ⁿ pressure mode.
   Where the projection leaves max|∇·u| h / max|u| above
   :data:`solver.flow.cleanup.CLEANUP_TARGET` on the fluid within a kernel support of a
   surface (the rows next to a jump of the walls' velocity left out),
   :func:`solver.flow.cleanup.remove_divergence` removes it there with the smallest
   kinetic-energy change (a few CG iterations on D V⁻¹ Dᵀ); the disorder check
   (:data:`DISORDER_LIMIT`) reads the velocity after it, so that the interior's defect
   still tells of disordered particles.
3. Shift (Lind et al. 2012): δx_i = -D ∇C_i, ∇C_i = Σ_j V_j [1 + R ((W_ij/W(Δp))⁴ - 1)₊] ∇W_ij with
   R = ``pairing`` (the anti-pairing term, on the fluid within a kernel support of a surface;
   elsewhere R = 0), D = A h U_max Δt, capped at ``max_shift``
   spacings, and Taylor-correct every carried field f_i ← f_i + δx_i·∇f_i
   with the corrected gradient on M̂: u, p, φ, uⁿ (for the extrapolation) and the kept
   old-configuration terms.

Walls (:mod:`solver.flow.surfaces`: :class:`WallPlane` normal to a bounded axis,
:class:`WallCylinder` (a circle in 2D, a sphere in 3D), :class:`WallBox` (a rectangle with convex corners, beyond which its
normal is the direction from the corner) and :class:`WallVoxels` (the faces of a voxel image's solid voxels) in a box
that may be periodic along every axis; the particles are
:class:`solver.flow.boundaries.Walls`): the wall particles keep their positions, distances and
velocities; only the fluid rows of the positions move. Every model rebuilds the walls' data for
the moved fluid: the distance of a fluid particle to the nearest surface, with several
surfaces its distance to each of them, and each wall particle's pressure mirror, the fluid
particle nearest to its image through the surfaces it lies behind (a periodic k-d tree). With
several surfaces a wall pair's no-slip extrapolation goes through the wall particle's side, the
surface it lies least deep behind: β_ij = 1 + d_j/d_i with d_i the fluid particle's distance
to that surface (:mod:`solver.flow.boundaries`), not to the one nearest to it, which next to a
corner of two surfaces is the other one. The velocity fields are Taylor-corrected with the no-slip
velocity gradient (Morris/Holmes extrapolation), the pressure-like ones with the mirrored
pressure gradient.

Next to a surface (:mod:`solver.flow.shifting`) the shift keeps its normal component
(``wall_shift`` ``full``): the wall particles' share of ∇C pushes a crowding fluid particle
away. Fickian shifting alone does not keep the first layer off a surface where the flow speeds
up along it (a lid leaving a corner, a cylinder's flank): that layer thins along the normal and
spreads along the surface at about the same concentration, and the wall particles' pressure
mirrors, which assume it at the mirror distance, then turn tangential pressure gradients into
normal ones. So no displacement (the predicted motion, the shift) leaves a fluid particle
closer than ``wall_layer`` (½ spacing, the first wall layer's distance behind the surface) to a
surface: :meth:`_moved` reflects it off that level set along the normal, its fields unchanged.
A displacement that carries a particle onto or through a surface in one step is not undone:
the run ends as diverged ("a fluid particle reached a wall").

Measured (``python benchmarks/lagrangian_walls.py``; docs/validation.md): the lid-driven
cavity at Re 100, nx 64 reaches its steady centrelines within 0.012 of Ghia et al.'s; Stokes
flow through the square array of cylinders at solid fractions 0.1, 0.2 and 0.3 (nx 64, Re 1,
Δt 0.02, ``implicit2``) runs 20 viscous times with K within 1.2 % of Sangani & Acrivos's and
no particle closer than ½ spacing to the surface. Without the layer (``wall_layer`` 0, the
normal part of the shift removed within a support, ``wall_shift`` ``slide``: the scenes'
``--set wall_layer=0 --set wall_shift=slide``, and for the cylinders ``--set
settle_iterations=0``) a particle reaches the cylinder at fraction 0.3 (nx 24 and 32, t 8.2
and 2.7) and the cavity's lid (nx 24 and 48, steps 9 and 10, t < 0.2).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from solver.box import Box
from solver.flow.boundaries import Walls
from solver.flow import cleanup as _cleanup
from solver.flow.model import POISSON_RTOL, BodyForce, FlowModel
from solver.flow.schemes import TIME_SCHEMES, TimeScheme
from solver.flow.shared_solvers import SharedSolvers
from solver.flow.shifting import concentration_gradient, keep_off_surfaces
from solver.flow.state import DivergedError, FlowState, StepInfo
from solver.flow.stepping import extrapolate, projection_step
from solver.flow.surfaces import WallBox, WallCylinder, WallPlane, WallSurface
from solver.kernels import KERNELS, Kernel
from solver.linalg import LinearSolver
from solver.operators import Stencil

# the surfaces lived here first: callers import WallPlane from this module
__all__ = [
    "DISORDER_LIMIT", "Configuration", "LagrangianFrame", "LagrangianState",
    "WALL_SHIFTS", "WallBox", "WallCylinder", "WallPlane", "WallSurface", "incompressibility_defect", "velocity_jump_rows",
]

#: How the shift treats the fluid next to a wall surface (:meth:`LagrangianFrame.shift`).
WALL_SHIFTS = ("full", "slide")


#: Largest max|∇·u| h / max|u| after a projection that still counts as incompressible. The
#: projection leaves a small defect (the discrete ∇·∇ is not the SPH Laplacian); on a degenerate
#: particle distribution it no longer removes the divergence at all. Measured (Taylor–Green,
#: Re 100, t 0.5, nx 16 to 48, both operator families, both implicit schemes): at most 0.13 with
#: shifting (standard operators at nx 16; corrected 0.06), also from a 0.3 dx disordered start;
#: 0.40 to 0.92 without shifting from that start (velocity errors 0.07 to 0.17); 2e-6 in the
#: Lagrangian Poiseuille flow.
DISORDER_LIMIT = 0.25


def incompressibility_defect(model: FlowModel, velocity: np.ndarray, exclude: np.ndarray | None = None) -> float:
    """max|∇·u| h / max|u| on the model's configuration (0 for fluid at rest), without the fluid rows ``exclude``.

    The frame leaves out the fluid particles within two kernel supports of a jump of the walls'
    prescribed velocity (:func:`velocity_jump_rows`: the top corners of a lid-driven cavity).
    There the continuous velocity gradient is unbounded, ~U/r at a distance r from the jump, so
    max|u|/h does not bound it and the measure reads the singularity as much as the particles'
    disorder. Measured on the cavity (Re 100, h 1.6 dx): the first step from rest on the
    lattice leaves 2.4 at the corner particles and 0.026 at most further away
    (tests/ekflow/test_lid_driven_cavity.py, nx 24); with one support left out instead of two,
    the Lagrangian cavity at nx 20 ended diverged at t 2 (0.27 at 3.3 spacings from a corner).
    """
    speed = float(np.sqrt((velocity**2).sum(axis=1)).max())
    if speed == 0.0:
        return 0.0
    divergence = np.abs(model.divergence(velocity))
    if exclude is not None:
        if exclude.all():
            return 0.0
        divergence = divergence[~exclude]
    return float(divergence.max()) * model.h / speed


def velocity_jump_rows(stencil: Stencil, walls: Walls) -> np.ndarray:
    """(n_fluid,) True for the fluid particles within two kernel supports of a jump of the walls' velocity.

    A fluid particle is next to a jump when its support holds wall particles of different
    prescribed velocities; the fluid neighbours of those particles are marked as well.
    """
    neighbours, fluid = stencil.neighbours, walls.fluid
    all_rows, all_columns = neighbours.row_of_pairs(), neighbours.indices
    wall_pair = fluid[all_rows] & ~fluid[all_columns]
    rows, columns = all_rows[wall_pair], all_columns[wall_pair]
    n = fluid.shape[0]
    jump = np.zeros(n, dtype=bool)
    for axis in range(walls.wall_velocity.shape[1]):
        value = walls.wall_velocity[columns, axis]
        high = np.full(n, -np.inf)
        low = np.full(n, np.inf)
        np.maximum.at(high, rows, value)
        np.minimum.at(low, rows, value)
        jump |= high > low
    if jump.any():
        near = np.zeros(n, dtype=bool)
        near[all_rows[jump[all_columns] & fluid[all_rows]]] = True
        jump |= near
    return jump[fluid]


#: A force that depends on the particles' configuration: f(stencil, walls) → (n_fluid, dim).
ConfigurationForce = Callable[[Stencil, "Walls | None"], np.ndarray]


def _plus_steady(body_force: BodyForce | None, steady: np.ndarray) -> BodyForce:
    """f(t) + ``steady`` (``steady`` alone without f)."""
    if body_force is None:
        return lambda time: steady
    return lambda time: np.asarray(body_force(time), dtype=np.float64) + steady


@dataclass
class Configuration:
    """One configuration of the particles: their positions, stencil and the flow model on them.

    Attributes
    ----------
    positions
        (N, dim) all particles, fluid and wall.
    stencil
        The stencil on ``positions`` (kept for the shift's concentration gradient).
    model
        The flow model on ``positions``, with the frame's shared solvers.
    fluid
        (N,) which particles are fluid.
    spacing, pairing, support
        The particle spacing Δp, the anti-pairing weight R of the concentration gradient and
        the kernel support, within which of a surface a fluid particle's row carries it.
    """

    positions: np.ndarray
    stencil: Stencil
    model: FlowModel
    fluid: np.ndarray
    spacing: float
    pairing: float
    support: float

    @functools.cached_property
    def near_surface(self) -> np.ndarray | None:
        """(N,) the fluid particles within a kernel support of a surface (None without walls)."""
        walls = self.model.walls
        return None if walls is None else self.fluid & (walls.wall_distance < self.support)

    def concentration_gradient(self) -> np.ndarray:
        """∇C of the fluid particles over fluid and wall neighbours (:func:`solver.flow.shifting.concentration_gradient`), the anti-pairing term on the rows within a support of a surface."""
        if self.near_surface is None or self.pairing == 0:
            return concentration_gradient(self.stencil, self.fluid)
        return concentration_gradient(self.stencil, self.fluid, self.spacing, self.pairing, self.near_surface)


@dataclass
class LagrangianState(FlowState):
    """A flow state on moving particles.

    Attributes
    ----------
    positions
        (N, dim) positions of all particles, fluid and wall, inside the box.
    previous_velocity
        uⁿ⁻¹ at the particles (for the position extrapolation), or None at the start.
    previous_dt
        The step that produced this state (0 at the start).
    old_pressure_gradient, old_viscous
        ∇p and ∇²u on the configuration this state was projected on (``implicit2``).
    """

    positions: np.ndarray | None = None
    previous_velocity: np.ndarray | None = None
    previous_dt: float = 0.0
    old_pressure_gradient: np.ndarray | None = None
    old_viscous: np.ndarray | None = None


class LagrangianFrame:
    """Moves fluid particles with the flow, with shifting; one model per step.

    Parameters
    ----------
    box
        The domain: periodic along every axis, or bounded by walls along the others.
    volume
        (N,) volumes of all particles (fluid and wall), fixed.
    h
        Smoothing length.
    kernel
        The kernel (name or :class:`Kernel`).
    reynolds
        Re.
    operators
        ``standard`` or ``corrected``.
    shifting
        Whether particles are shifted (Lind et al. 2012).
    shift_coefficient
        A in D = A h U_max Δt.
    max_shift
        Largest shift of one step, in particle spacings.
    body_force
        f(t) returning (n_fluid, dim), or None.
    rtol
        Relative tolerance of the Helmholtz solves; None: the model's defaults
        (``solver.flow.model.helmholtz_tolerance``).
    pressure_rtol
        Relative tolerance of the pressure Poisson solve (``solver.flow.model.POISSON_RTOL``).
    walls
        The wall particles at the start: which particles are fluid, the wall particles'
        distances behind the surface and velocities, β_max, and (``pressure_source`` not None)
        whether pressure mirrors are used; the fluid distances and the mirrors are recomputed
        for every configuration. None: every particle is fluid (fully periodic box).
    planes
        Planar wall surfaces (with ``walls``), each normal to a non-periodic axis.
    surfaces
        Further wall surfaces (with ``walls``), any :class:`WallSurface`; the frame uses
        ``planes`` and ``surfaces`` together.
    configuration_force
        A steady force that depends on where the particles are, ``f(stencil, walls)`` →
        (n_fluid, dim), called once for every configuration the frame builds and added to
        ``body_force`` (the applied field's force on a double layer that moves with the
        particles, :class:`solver.electrostatics.moving.MovingDoubleLayer`); ``walls`` is
        the configuration's (None without walls).
    wall_shift
        ``full``: the shift keeps its component along the normal next to walls (the wall
        particles' share of ∇C pushes the fluid away from a surface it crowds); ``slide``:
        within a kernel support of a surface that component is removed, so that shifting only
        slides particles along it.
    wall_layer
        With walls: no displacement leaves a fluid particle closer than ``wall_layer``
        particle spacings to a surface (:func:`solver.flow.shifting.keep_off_surfaces`; 0:
        none). The default ½ is the distance of the first wall layer behind the surface.
    pairing
        R of the shift's anti-pairing term (:func:`solver.flow.shifting.concentration_gradient`)
        on the fluid within a kernel support of a surface (0: the plain Fickian gradient
        everywhere; :data:`solver.flow.shifting.PAIRING_WEIGHT` is Lind et al. 2012's R, which
        the image scenes use).
    cleanup_iterations
        Most CG iterations of the divergence clean-up after each projection, on the fluid
        within a kernel support of a surface (:func:`solver.flow.cleanup.remove_divergence`,
        down to :data:`solver.flow.cleanup.CLEANUP_TARGET`; 0: none, the default;
        :data:`solver.flow.cleanup.CLEANUP_ITERATIONS` in the image scenes).

    Attributes
    ----------
    layer_moves
        How many times the wall layer has moved a particle by more than 1e-6 spacings (one
        count per particle and surface).
    largest_layer_move
        The longest of those moves, in particle spacings.
    cleanup_steps, cleanup_total
        Steps whose projection left more than the clean-up's target next to a surface, and
        the CG iterations the clean-up spent on them.
    largest_projection_defect
        The largest max|∇·u| h / max|u| a projection left next to a surface before its
        clean-up.
    """

    def __init__(
        self,
        box: Box,
        volume: np.ndarray,
        h: float,
        kernel: str | Kernel,
        reynolds: float,
        operators: str = "corrected",
        shifting: bool = True,
        shift_coefficient: float = 2.0,
        max_shift: float = 0.2,
        body_force: BodyForce | None = None,
        rtol: float | None = None,
        walls: Walls | None = None,
        planes: Sequence[WallPlane] = (),
        pressure_rtol: float = POISSON_RTOL,
        surfaces: Sequence[WallSurface] = (),
        configuration_force: ConfigurationForce | None = None,
        wall_shift: str = "full",
        wall_layer: float = 0.5,
        pairing: float = 0.0,
        cleanup_iterations: int = 0,
    ) -> None:
        surfaces = tuple(planes) + tuple(surfaces)
        if wall_shift not in WALL_SHIFTS:
            raise ValueError(f"wall_shift must be one of {', '.join(WALL_SHIFTS)}, got {wall_shift!r}")
        if not (np.isfinite(wall_layer) and 0.0 <= wall_layer < 1.0):
            raise ValueError(f"wall_layer must be in [0, 1) particle spacings, got {wall_layer!r}")
        if (walls is None) != (len(surfaces) == 0):
            raise ValueError("the Lagrangian frame needs walls and their surfaces (planes) together")
        if walls is None and not all(box.periodic):
            raise ValueError("the Lagrangian frame needs a fully periodic box, or walls and planes on the bounded axes")
        if walls is not None and walls.fluid.shape[0] != np.asarray(volume).shape[0]:
            raise ValueError("walls and volume need one entry per particle")
        # a plane across a periodic axis would cut the box's own wrap-around; a cylinder's
        # distances use the minimum image, so it may sit in a fully periodic box
        if any(box.periodic[surface.axis] for surface in surfaces if isinstance(surface, WallPlane)):
            raise ValueError("a wall plane must be normal to a non-periodic axis of the box")
        if not (np.isfinite(reynolds) and reynolds > 0):
            raise ValueError(f"Re must be a finite number > 0, got {reynolds!r}")
        self.box, self.volume, self.h, self.kernel = box, np.asarray(volume, dtype=np.float64), float(h), kernel
        self.reynolds, self.family, self.body_force, self.rtol = float(reynolds), operators, body_force, rtol
        self.configuration_force = configuration_force
        self.shifting, self.shift_coefficient = bool(shifting), float(shift_coefficient)
        self.walls, self.surfaces = walls, surfaces
        self.fluid = np.ones(self.volume.shape[0], dtype=bool) if walls is None else walls.fluid
        self.support = (KERNELS[kernel] if isinstance(kernel, str) else kernel).cutoff(self.h)
        if walls is None:
            self.spacing = (box.volume / self.volume.shape[0]) ** (1.0 / box.dim)
        else:  # the wall layers widen the box beyond the fluid: the fluid's mean spacing
            self.spacing = float(np.mean(self.volume[self.fluid]) ** (1.0 / box.dim))
        self.max_shift = float(max_shift) * self.spacing
        self.pairing = float(pairing)
        if not (np.isfinite(self.pairing) and self.pairing >= 0):
            raise ValueError(f"pairing must be a finite number >= 0, got {pairing!r}")
        self.wall_shift = wall_shift
        self.wall_layer = float(wall_layer) * self.spacing if walls is not None else 0.0
        self.layer_moves, self.largest_layer_move = 0, 0.0
        if not (isinstance(cleanup_iterations, (int, np.integer)) and cleanup_iterations >= 0):
            raise ValueError(f"cleanup_iterations must be an integer >= 0, got {cleanup_iterations!r}")
        self.cleanup_iterations = int(cleanup_iterations)
        self.cleanup_steps, self.cleanup_total, self.largest_projection_defect = 0, 0, 0.0
        self._sides: tuple[np.ndarray, np.ndarray] | None = None
        # the walls' velocities never change: whether they jump anywhere (a moving lid) is known
        # now, and the per-step search for the particles next to a jump is needed only then
        wall_velocity = None if walls is None else np.asarray(walls.wall_velocity)[~walls.fluid]
        self._velocity_jumps = wall_velocity is not None and wall_velocity.size > 0 and bool(np.any(np.ptp(wall_velocity, axis=0) > 0))
        # the corrected Laplacian of disordered particles is not symmetric; decided once so
        # that one solver (and its hierarchy) serves every step
        method = "cg" if operators == "standard" else "bicgstab"
        # A wall-bounded parallel flow keeps its transverse velocity at rounding level
        # (|b| ~ 1e-17): scipy's BiCGSTAB declares breakdown once ρ = r̂₀·r falls below eps²,
        # an absolute threshold, and returns x0 unconverged (measured on Poiseuille: step 2,
        # relative residual 0.44). GMRES has no absolute breakdown test.
        helmholtz_method = "gmres" if walls is not None and method == "bicgstab" else method
        self.solvers = SharedSolvers(method, helmholtz_method, pressure_rtol, rtol)
        self.n_models = 0

    def configuration(self, positions: np.ndarray) -> Configuration:
        """The stencil and model on ``positions``; the model shares the frame's solvers.

        Raises DivergedError (step -1) for non-finite positions or a fluid particle on or
        behind a wall surface.
        """
        if not np.all(np.isfinite(positions)):
            raise DivergedError(-1, "non-finite particle positions")
        walls = None if self.walls is None else self.walls_at(positions)
        stencil = Stencil.build(positions, self.volume, self.box, self.h, self.kernel)
        self.n_models += 1
        body_force = self.body_force
        if self.configuration_force is not None:
            body_force = _plus_steady(body_force, np.asarray(self.configuration_force(stencil, walls), dtype=np.float64))
        # consistent projection: the orthogonal one would build a hierarchy of D Dᵀ each step
        model = FlowModel(stencil, self.reynolds, self.family, body_force, walls, projection="consistent", solvers=self.solvers)
        return Configuration(positions, stencil, model, self.fluid, self.spacing, self.pairing, self.support)

    def model(self, positions: np.ndarray) -> FlowModel:
        """The flow model on ``positions`` (:meth:`configuration`)."""
        return self.configuration(positions).model

    @property
    def pressure_solver(self) -> LinearSolver:
        """The pressure solver every configuration shares."""
        return self.solvers.pressure_solver

    def prepare(self) -> None:
        """Nothing to forget: the solvers keep no earlier solutions across configurations."""

    def walls_at(self, positions: np.ndarray) -> Walls:
        """The walls seen from the fluid at ``positions``: fluid distances to the surfaces and pressure mirrors.

        Raises DivergedError when a fluid particle is on or behind a wall surface.
        """
        walls, fluid = self.walls, self.fluid
        fluid_points = positions[fluid]
        to_sides = np.array([surface.signed_distance(fluid_points) for surface in self.surfaces])
        fluid_distance = to_sides.min(axis=0)
        if not np.all(fluid_distance > 0):
            raise DivergedError(-1, f"a fluid particle reached a wall (distance {fluid_distance.min():.3g})")
        distance = walls.wall_distance.copy()
        distance[fluid] = fluid_distance
        side_distance = wall_side = None
        if len(self.surfaces) > 1:
            side_distance, wall_side = self._wall_sides(positions)
            side_distance = side_distance.copy()
            side_distance[fluid] = to_sides.T
        source = None
        if walls.pressure_source is not None:
            images = positions[~fluid]
            for surface in self.surfaces:
                behind = surface.signed_distance(images) < 0
                images = np.where(behind[:, None], surface.reflect(images), images)
            lower, lengths = np.asarray(self.box.lower), self.box.lengths
            periodic = np.asarray(self.box.periodic)
            # cKDTree wraps axes of boxsize > 0 and wants the data in [0, L) there (np.mod can
            # round up to L itself); boxsize 0 leaves an axis open
            def shifted(points: np.ndarray) -> np.ndarray:
                local = points - lower
                local[:, periodic] = np.mod(local[:, periodic], lengths[periodic])
                local[:, periodic] = np.where(local[:, periodic] >= lengths[periodic], 0.0, local[:, periodic])
                return local

            from scipy.spatial import cKDTree  # on use: `ekflow run` imports this module, not its runs (docs/performance.md, "Start-up")

            tree = cKDTree(shifted(fluid_points), boxsize=np.where(periodic, lengths, 0.0))
            _, nearest = tree.query(shifted(images))
            source = np.arange(fluid.shape[0])  # fluid entries are ignored: themselves
            source[~fluid] = np.flatnonzero(fluid)[nearest]
        return Walls(fluid, distance, walls.wall_velocity, source, walls.beta_max, side_distance, wall_side)

    def _wall_sides(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, n_surfaces) the wall particles' depths behind every surface (fluid rows 0), and (N,) each one's side.

        A wall particle's side is the surface it lies least deep behind (the one of its
        ``wall_distance``). The wall particles never move: computed once.
        """
        if self._sides is None:
            wall = ~self.fluid
            depth = -np.array([surface.signed_distance(positions[wall]) for surface in self.surfaces]).T
            side_distance = np.zeros((self.fluid.shape[0], len(self.surfaces)))
            side_distance[wall] = depth
            wall_side = np.zeros(self.fluid.shape[0], dtype=np.int64)
            wall_side[wall] = np.argmin(np.where(depth > 0, depth, np.inf), axis=1)
            self._sides = side_distance, wall_side
        return self._sides

    def _moved(self, positions: np.ndarray, displacement: np.ndarray) -> np.ndarray:
        """``positions`` with the fluid rows displaced by ``displacement`` (n_fluid, dim), wrapped.

        With walls and ``wall_layer`` > 0, a fluid particle that the displacement leaves within
        ``wall_layer`` of a surface (but in the fluid) is reflected off that distance along the
        surface's normal (:func:`solver.flow.shifting.keep_off_surfaces`), its fields unchanged.
        """
        if self.walls is None:
            return self.box.wrap(positions + displacement)
        # only the fluid rows are wrapped: re-wrapping lower + mod(x - lower, L) could move a
        # wall particle by a rounding error
        moved = positions.copy()
        fluid_points = self.box.wrap(positions[self.fluid] + displacement)
        if self.wall_layer > 0:
            fluid_points, lengths = keep_off_surfaces(fluid_points, self.surfaces, self.wall_layer)
            if lengths.size:
                fluid_points = self.box.wrap(fluid_points)
                # moves below a millionth of a spacing are a particle resting on the layer
                self.layer_moves += int((lengths > 1e-6 * self.spacing).sum())
                self.largest_layer_move = max(self.largest_layer_move, float(lengths.max()) / self.spacing)
        moved[self.fluid] = fluid_points
        return moved

    def start(
        self, positions: np.ndarray, velocity: np.ndarray, pressure: np.ndarray, time: float = 0.0, model: FlowModel | None = None
    ) -> LagrangianState:
        """The initial state; the old-configuration terms come from a model on ``positions``.

        ``model``: the frame's model on ``positions`` (:meth:`model`) where the caller has
        built it already (to solve for the start's flow on it), so that it is not built, and
        its configuration force not computed, a second time; ``positions`` must then lie in
        the box.
        """
        if model is None:
            positions = self.box.wrap(positions)
            model = self.model(positions)
        else:
            positions = np.array(positions, dtype=np.float64)
        return LagrangianState(
            np.array(velocity, dtype=np.float64), np.array(pressure, dtype=np.float64), time, 0, positions=positions,
            old_pressure_gradient=model.gradient(pressure), old_viscous=model.vector_laplacian(velocity),
        )

    def step(self, scheme: str | TimeScheme, state: LagrangianState, dt: float) -> tuple[LagrangianState, StepInfo]:
        """One step of ``scheme`` (a registered name or scheme; see the module docstring); raises DivergedError."""
        coefficients = TIME_SCHEMES[scheme] if isinstance(scheme, str) else scheme
        u = state.velocity
        ratio = dt / state.previous_dt if state.previous_dt > 0 else 1.0
        drift = extrapolate(u, state.previous_velocity, ratio, coefficients.extrapolation_order)
        positions = self._moved(state.positions, dt * drift)
        try:
            configuration = self.configuration(positions)
        except DivergedError as error:
            raise DivergedError(state.step + 1, error.reason) from None
        model = configuration.model
        new, info = projection_step(
            coefficients, model, state, dt, old_pressure_gradient=state.old_pressure_gradient, old_viscous=state.old_viscous
        )
        exclude = velocity_jump_rows(configuration.stencil, model.walls) if self._velocity_jumps else None
        if self.cleanup_iterations > 0 and model.walls is not None:
            # the rows within a support of a surface, where the mirrors' pressure and the
            # no-slip extrapolation part L_p from D G; the interior's defect stays the
            # disorder check's to read
            rows = configuration.near_surface[self.fluid]
            if exclude is not None:
                rows &= ~exclude
            new.velocity, cleanup = _cleanup.remove_divergence(model, new.velocity, self.volume[self.fluid], rows, _cleanup.CLEANUP_TARGET, self.cleanup_iterations)
            self.cleanup_steps += cleanup.iterations > 0
            self.cleanup_total += cleanup.iterations
            self.largest_projection_defect = max(self.largest_projection_defect, cleanup.before)
        disorder = incompressibility_defect(model, new.velocity, exclude)
        if disorder > DISORDER_LIMIT:
            raise DivergedError(
                state.step + 1, f"particle disorder: max |div u| h / max |u| = {disorder:.2g} > {DISORDER_LIMIT:g} after the projection"
            )
        carried = {
            "velocity": new.velocity,
            "pressure": new.pressure[:, None],
            "previous_velocity": u,
            "old_pressure_gradient": model.gradient(new.pressure),
            "old_viscous": model.vector_laplacian(new.velocity),
        }
        if new.increment is not None:
            carried["increment"] = new.increment[:, None]
        if self.shifting:
            shift = self.shift(configuration, new.velocity, dt)
            for name, field in carried.items():
                # velocities see the no-slip wall values, pressure-like fields the mirrors
                tensor = model.velocity_gradient_tensor(field) if name in ("velocity", "previous_velocity") else model.gradient_tensor(field)
                carried[name] = field + np.einsum("id,imd->im", shift, tensor)
            positions = self._moved(positions, shift)
        increment = carried["increment"][:, 0] if "increment" in carried else None
        shifted = LagrangianState(
            carried["velocity"], carried["pressure"][:, 0], new.time, new.step, increment=increment, positions=positions,
            previous_velocity=carried["previous_velocity"], previous_dt=dt,
            old_pressure_gradient=carried["old_pressure_gradient"], old_viscous=carried["old_viscous"],
        )
        return shifted, info

    def shift(self, configuration: Configuration, velocity: np.ndarray, dt: float) -> np.ndarray:
        """δx_i = -A h U_max Δt ∇C_i of the fluid, each capped at ``max_shift`` (Lind et al. 2012).

        ∇C sums over fluid and wall neighbours, so that a fluid particle crowding a wall is
        pushed away from it (``wall_shift`` ``full``, as Lind et al. 2012 and Skillen et al.
        2013 treat solid walls of fixed or mirror particles). With ``wall_shift`` ``slide``,
        within a kernel support of a wall surface the component along its normal n is removed,
        δx ← δx - (δx·n) n, so that shifting only slides particles along the wall there. (On a
        plane this zeroes the wall-normal axis exactly.) Either way the frame's wall layer
        (``wall_layer``) then holds the particles off the surfaces (:meth:`_moved`).
        """
        speed = float(np.sqrt((velocity**2).sum(axis=1)).max())
        shift = -self.shift_coefficient * self.h * speed * dt * configuration.concentration_gradient()
        length = np.sqrt((shift**2).sum(axis=1))
        too_far = length > self.max_shift
        shift[too_far] *= (self.max_shift / length[too_far])[:, None]
        if self.surfaces and self.wall_shift == "slide":
            fluid_points = configuration.positions[self.fluid]
            for surface in self.surfaces:
                near = surface.signed_distance(fluid_points) < self.support
                normal = surface.normal(fluid_points[near])
                shift[near] -= (shift[near] * normal).sum(axis=1)[:, None] * normal
        return shift

