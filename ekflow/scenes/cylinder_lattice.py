"""Stokes flow through a periodic square array of cylinders (Sangani & Acrivos 1982).

One cylinder of radius a = √(c/π) at the centre of the periodic unit cell (c the solid
fraction), fluid driven along x by the body force g; ν = 1/Re, density 1. Sangani & Acrivos drive the
flow by a mean pressure gradient G instead; the velocity fields agree for g = G, but their
drag per cylinder also carries the mean gradient's push on the cylinder's own area, so it is
F = G·A_cell, not the body force on the fluid g·V_fluid (which would be (1 - c) times
smaller). The diagnostic is K = F / (μU) with F = g·A_cell and U the superficial velocity (the
mean of u over the whole cell, solid included), against Sangani & Acrivos's values (shipped in
``data/sangani_acrivos1982_square.csv``, interpolated in log K between tabulated fractions).
The flow is slow, U ≪ 1 for the defaults, so it is Stokes flow.

Frames: ``eulerian`` (default), fixed particles of the lattice; particles inside the cylinder
are solid and carry the Morris/Holmes no-slip extrapolation and a mirrored pressure.
``lagrangian``: the fluid particles move with the flow past the fixed solid particles
(:mod:`solver.flow.lagrangian`, the surface a :class:`WallCylinder`), with shifting that keeps
its component normal to the surface and a wall layer that holds every fluid particle at least
half a spacing off it (:mod:`solver.flow.shifting`). The lattice leaves fluid particles as
close as 0.02 dx to the surface; the run starts from the lattice relaxed at rest
(:func:`solver.flow.shifting.settle`, ``settle_iterations``), so that the first layer is even
before the flow starts. The Lagrangian frame marches (``method`` march) to ``t_end`` without a
steady stop (a moving particle's velocity changes along its path in steady flow); K is
checked once per viscous time (t_ν = L²/ν = Re) as well, and ``drag_K_error_max`` is the
largest error over those checks. Measured: see docs/validation.md.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ekflow.scenes.flow_results import (
    OUTPUT_EVERY, SNAPSHOT_LONG_NAMES, FlowRecorder, LAGRANGIAN_PARAMETERS, SETTLE_ITERATIONS, SOLID_H_PER_DX, flow_result, h_per_dx_from_frame, march_in_pieces, particle_fields,
    run_diagnostics, run_flow, steady_parameters,
)
from ekflow.scenes.parameters import Parameter, ParameterError
from ekflow.scenes.references import log_interpolated, reference_rows
from ekflow.scenes.scene import Progress, Scene, SceneResult, register_scene, shared_parameters
from solver.box import Box
from solver.flow import FlowModel, FlowState, Walls
from solver.flow.lagrangian import LagrangianFrame, WallCylinder
from solver.flow.shifting import settle
from solver.kernels import KERNELS
from solver.operators import Stencil
from solver.particles import make_particles

#: On a curved surface a lattice particle can sit 0.02 dx from it, and β = 1 + d_j/d_i grows
#: without bound; uncapped, nx = 64 with dt = 0.02 diverged at step 15 (measured), capped at 3
#: it is stable and the drag within 1.4 % of the reference (c = 0.05 to 0.3).
BETA_MAX = 3.0



def reference_drag(solid_fraction: float) -> float:
    """K at ``solid_fraction``, interpolated in log K."""
    rows = reference_rows("sangani_acrivos1982_square.csv")
    fractions = np.array([float(row["solid_fraction"]) for row in rows])
    return log_interpolated(fractions, np.array([float(row["drag"]) for row in rows]), solid_fraction)


class CylinderLattice(Scene):
    """Body-force-driven Stokes flow through a square array of cylinders."""

    name = "cylinder_lattice"
    description = "Stokes flow through a periodic square array of cylinders driven by a body force"
    reference = "Sangani & Acrivos (1982): dimensionless drag K = F/(mu U), U superficial"
    error_diagnostic, error_description = "drag_K_error", "relative error of the drag K against Sangani & Acrivos (1982)"
    parameters = shared_parameters(
        nx=(64, 16, 1024),
        Re=(1.0, 1e-4, 1e3),
        frame=("eulerian", ("eulerian", "lagrangian")),
        t_end=(3.0, None, 1e4),
        steady_tol=(1e-4, 1e-12, 1.0),
    ) + (
        Parameter("solid_fraction", float, 0.1, "area fraction of the cell taken by the cylinder", minimum=0.05, maximum=0.5),
        Parameter("body_force", float, 1.0, "body force g along x (units U^2/L)", minimum=1e-8, maximum=1e3, exclusive_minimum=False),
        *LAGRANGIAN_PARAMETERS,
        SETTLE_ITERATIONS,
        OUTPUT_EVERY,
    ) + steady_parameters("march")

    def resolve(self, overrides: Mapping[str, Any]) -> dict[str, Any]:
        """The resolved parameters, with ``h_per_dx`` derived from the frame; the Lagrangian frame only marches."""
        parameters = super().resolve(overrides)
        h_per_dx_from_frame(parameters, SOLID_H_PER_DX)
        if parameters["frame"] == "lagrangian" and parameters["method"] != "march":
            raise ParameterError("cylinder_lattice: the lagrangian frame marches in time (method march)")
        return parameters

    def estimated_particles(self, parameters: Mapping[str, Any]) -> int | None:
        """``nx²``: the whole periodic lattice, the cylinder's solid particles included (none is left out)."""
        return parameters["nx"] ** 2

    def run(self, parameters: dict, progress: Progress | None = None) -> SceneResult:
        nx, reynolds, fraction = parameters["nx"], parameters["Re"], parameters["solid_fraction"]
        kernel = KERNELS[parameters["kernel"]]
        box = Box.periodic_cube(1.0, 2)
        particles = make_particles("cartesian", box, nx)
        points, dx = particles.points, particles.spacing
        radius = math.sqrt(fraction / math.pi)
        offset = points - 0.5
        distance_to_axis = np.sqrt((offset**2).sum(axis=1))
        fluid = distance_to_axis >= radius
        surface_distance = np.abs(distance_to_axis - radius)
        # particles exactly on the surface would make β infinite: they join the solid
        on_surface = surface_distance < 1e-6 * dx
        fluid &= ~on_surface
        surface_distance[on_surface] = 1e-6 * dx
        # mirror of a solid particle through the circle: the nearest fluid particle to it
        direction = offset / np.maximum(distance_to_axis, 1e-300)[:, None]
        image = 0.5 + direction * (2.0 * radius - distance_to_axis)[:, None]
        fluid_index = np.flatnonzero(fluid)
        from scipy.spatial import cKDTree  # on use: `ekflow run` imports this module, not its runs (docs/performance.md, "Start-up")

        _, nearest = cKDTree(points[fluid], boxsize=1.0).query(np.mod(image, 1.0))
        mirror = np.where(fluid, np.arange(points.shape[0]), fluid_index[nearest])
        walls = Walls(fluid, surface_distance, np.zeros_like(points), mirror, beta_max=BETA_MAX)
        h = parameters["h_per_dx"] * dx
        force = np.zeros((int(fluid.sum()), 2))
        force[:, 0] = parameters["body_force"]
        # the viscous time L²/ν is Re: fifty steps per viscous time reach the Stokes steady state
        dt = parameters["dt"] or reynolds / 50.0
        state = FlowState(np.zeros_like(force), np.zeros(force.shape[0]))
        recorder = FlowRecorder(parameters["output_every"] if parameters["method"] == "march" else None, fluid, particles.volume)
        volume = particles.volume
        drag = parameters["body_force"] * box.volume
        viscosity = 1.0 / reynolds
        expected = reference_drag(fraction)
        extra: dict[str, float | int] = {}
        long_names = {"reynolds_actual": "U (2a) / nu of the flow that formed"}
        if parameters["frame"] == "lagrangian":
            cylinder = WallCylinder((0.5, 0.5), radius, box)
            frame = LagrangianFrame(
                box, volume, h, kernel, reynolds, parameters["operators"], shifting=parameters["shifting"],
                body_force=lambda t: force, walls=walls, surfaces=(cylinder,), wall_shift=parameters["wall_shift"],
                wall_layer=parameters["wall_layer"],
            )
            if parameters["settle_iterations"] > 0:
                points, _ = settle(points, fluid, volume, box, h, kernel, frame.surfaces, frame.wall_layer, parameters["settle_iterations"])
            state = frame.start(points, state.velocity, state.pressure)
            recorder.start(state)
            state, statistics, checks = self._march_lagrangian(frame, parameters, state, dt, recorder, progress)
            points = state.positions
            errors = [abs(drag / (viscosity * u) / expected - 1.0) if u > 0 else math.inf for _, u in checks]
            extra["min_wall_distance"] = float(cylinder.signed_distance(points[fluid]).min())
            extra["wall_layer_moves"] = frame.layer_moves
            extra["largest_wall_layer_move"] = frame.largest_layer_move
            long_names.update(
                min_wall_distance="smallest distance of a fluid particle to the cylinder at t_final",
                wall_layer_moves="particle moves by the wall layer (no particle closer than half a spacing to the surface)",
                largest_wall_layer_move="longest move by the wall layer, in particle spacings",
            )
            if statistics.status == "ok" and errors:
                extra["drag_K_error_max"] = max(errors)
                long_names["drag_K_error_max"] = "largest relative error of K over the checks at every viscous time"
        else:
            recorder.start(state)
            stencil = Stencil.build(points, volume, box, h, kernel)
            model = FlowModel(stencil, reynolds, parameters["operators"], lambda t: force, walls)
            state, statistics = run_flow(model, parameters, state, dt, progress, observe=recorder.observe)
        superficial = float((state.velocity[:, 0] * volume[fluid]).sum() / box.volume)
        diagnostics = {
            **run_diagnostics(dt, state, statistics),
            "n_fluid": int(fluid.sum()),
            "n_solid": int((~fluid).sum()),
            "superficial_velocity": superficial,
            "reynolds_actual": superficial * 2.0 * radius * reynolds,
            **extra,
        }
        if statistics.status == "ok" and superficial > 0:
            drag_coefficient = drag / (viscosity * superficial)
            diagnostics.update(drag_K=drag_coefficient, drag_K_reference=expected, drag_K_error=abs(drag_coefficient / expected - 1.0))
            long_names.update(
                drag_K="dimensionless drag F/(mu U)",
                drag_K_reference="Sangani & Acrivos (1982)",
                drag_K_error="relative error of K",
            )
        fields = particle_fields(points, fluid, state, volume, boundary_kind=2)
        recorded = recorder.result()
        if recorded:
            long_names.update({name: SNAPSHOT_LONG_NAMES[name] for group in recorded.values() for name in group if name in SNAPSHOT_LONG_NAMES})
        return flow_result(fields, diagnostics, statistics, long_names, **recorded)

    @staticmethod
    def _march_lagrangian(frame, parameters, state, dt, recorder, progress):
        """March to ``t_end`` one viscous time (Re) at a time; returns the state, the statistics and (t, U) at each check."""
        volume, fluid, checks = frame.volume, frame.fluid, []

        def check(state, start: float) -> bool:
            checks.append((state.time, float((state.velocity[:, 0] * volume[fluid]).sum() / frame.box.volume)))
            return False

        state, totals = march_in_pieces(
            frame, parameters["scheme"], state, dt, parameters["t_end"], parameters["Re"], check, recorder.observe, progress
        )
        return state, totals, checks


register_scene(CylinderLattice())
