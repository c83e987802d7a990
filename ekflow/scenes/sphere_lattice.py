"""Stokes flow through a periodic array of spheres (Zick & Homsy 1982): the seed's BCC verification.

The periodic unit cube holds the spheres of one cell of a simple (``sc``), body-centred
(``bcc``) or face-centred (``fcc``) cubic array, n = 1, 2 or 4 of them, each of radius
a = (3c / 4πn)^{1/3} for the solid fraction c. A body force g along x drives the fluid;
ν = 1/Re, density 1. As in ``cylinder_lattice``, the references drive the flow by a mean
pressure gradient G = g, whose push on the spheres' own volume is part of their drag: the
force per sphere is F = g · V_cell / n. The diagnostic is Zick & Homsy's

    K = F / (6π μ a U),

U the superficial velocity (the mean of u over the whole cell, spheres included), against
their Table 2 (``data/zick_homsy1982_spheres.csv``, interpolated in log K between tabulated
fractions). The flow is slow (U ≪ 1 for the defaults): Stokes flow.

Frames: ``eulerian`` (default), fixed particles of the cubic lattice, ``nx`` across the cell;
particles inside a sphere are solid, carry the Morris/Holmes no-slip extrapolation (β capped as
in ``cylinder_lattice``) and the pressure of their mirror image through the sphere. By default
the steady Stokes equations are solved directly (``method`` steady, :mod:`solver.flow.steady`)
to ``steady_rtol``; ``method`` march runs implicit1 from rest to ``steady_tol`` or ``t_end``.
``lagrangian``: as in ``cylinder_lattice``, the fluid particles move with the flow past the
fixed solid particles (:mod:`solver.flow.lagrangian`, each sphere a 3D
:class:`~solver.flow.surfaces.WallCylinder`), with shifting that keeps its component normal to
the surfaces and a wall layer that holds every fluid particle at least half a spacing off them
(:mod:`solver.flow.shifting`), from the lattice relaxed at rest (``settle_iterations``), whose
first steps stay on it until the start-up's projection defect has fallen below 0.8 of the
disorder limit (:func:`ekflow.scenes.electrokinetics.run_lagrangian`, ``lattice_steps``). It
only marches (``method`` march, the default for this frame) to ``t_end``, without a steady
stop; K is checked once per viscous time (Re), ``drag_coefficient_error_max`` the largest error
over those checks, and ``min_wall_distance`` is the closest fluid particle to a sphere at the
end. ``h_per_dx`` defaults to 1.6 for moving particles (about 140 neighbours in 3D), whose K at
small nx lies below the h = dx one by the wider kernel, not by the motion: measured in
docs/validation.md.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ekflow.scenes.cylinder_lattice import BETA_MAX
from ekflow.scenes.electrokinetics import LAGRANGIAN_LONG_NAMES, frame_diagnostics, method_from_frame, run_lagrangian
from ekflow.scenes.flow_results import (
    OUTPUT_EVERY, SNAPSHOT_LONG_NAMES, FlowRecorder, LAGRANGIAN_PARAMETERS, SETTLE_ITERATIONS, SOLID_H_PER_DX, flow_result, h_per_dx_from_frame, particle_fields,
    run_diagnostics, run_flow, steady_parameters,
)
from ekflow.scenes.parameters import Parameter, ParameterError
from ekflow.scenes.references import log_interpolated, reference_rows
from ekflow.scenes.scene import Progress, Scene, SceneResult, register_scene, shared_parameters
from ekflow.scenes.solids import carve_solids
from solver.box import Box
from solver.flow import FlowModel, FlowState, Walls
from solver.flow.lagrangian import LagrangianFrame, WallCylinder
from solver.flow.shifting import settle
from solver.kernels import KERNELS
from solver.operators import Stencil
from solver.particles import make_particles

#: Sphere centres of one cubic cell of each arrangement (the corner sphere once, by periodicity).
CENTRES = {
    "sc": ((0.5, 0.5, 0.5),),
    "bcc": ((0.0, 0.0, 0.0), (0.5, 0.5, 0.5)),
    "fcc": ((0.0, 0.0, 0.0), (0.5, 0.5, 0.0), (0.5, 0.0, 0.5), (0.0, 0.5, 0.5)),
}
#: Solid fraction at which neighbouring spheres touch.
CLOSE_PACKED = {"sc": math.pi / 6.0, "bcc": math.pi * math.sqrt(3.0) / 8.0, "fcc": math.pi * math.sqrt(2.0) / 6.0}
#: Default step in units of Re (the viscous time of the cell): the steady drag moves by 2e-5
#: between Re/50 and Re/10 (sc, c = 0.125, nx = 16, measured).
DT_PER_RE = 0.05


def sphere_radius(arrangement: str, solid_fraction: float) -> float:
    """a with n (4/3) π a³ = c for the n spheres of the unit cell."""
    return (3.0 * solid_fraction / (4.0 * math.pi * len(CENTRES[arrangement]))) ** (1.0 / 3.0)


def reference_drag(arrangement: str, solid_fraction: float) -> float:
    """Zick & Homsy's K for ``arrangement`` at ``solid_fraction``, interpolated in log K (NaN outside their table)."""
    rows = [row for row in reference_rows("zick_homsy1982_spheres.csv") if row["arrangement"] == arrangement]
    fractions = np.array([float(row["solid_fraction"]) for row in rows])
    if fractions.size == 0 or not fractions.min() <= solid_fraction <= fractions.max():
        return math.nan
    return log_interpolated(fractions, np.array([float(row["drag"]) for row in rows]), solid_fraction)


def lattice_distance(arrangement: str, radius: float):
    """Signed distance to the nearest sphere of the periodic array (positive in the fluid)."""
    centres = np.asarray(CENTRES[arrangement])

    def distance(points: np.ndarray) -> np.ndarray:
        nearest = np.full(points.shape[0], np.inf)
        for centre in centres:
            offset = points - centre
            offset -= np.round(offset)
            nearest = np.minimum(nearest, np.sqrt((offset**2).sum(axis=1)))
        return nearest - radius

    return distance


class SphereLattice(Scene):
    """Body-force-driven Stokes flow through a periodic cubic array of spheres."""

    name = "sphere_lattice"
    description = "Stokes flow through a periodic sc, bcc or fcc array of spheres driven by a body force (3D)"
    reference = "Zick & Homsy (1982), Table 2: K = F/(6 pi mu a U), U superficial"
    error_diagnostic, error_description = "drag_coefficient_error", "relative error of K against Zick & Homsy (1982)"
    parameters = shared_parameters(
        nx=(32, 8, 256),
        Re=(1.0, 1e-4, 1e3),
        scheme="implicit1",
        frame=("eulerian", ("eulerian", "lagrangian")),
        t_end=(3.0, None, 1e4),
        steady_tol=(1e-4, 1e-12, 1.0),
    ) + (
        Parameter("arrangement", str, "sc", "cubic array of the spheres", choices=tuple(CENTRES)),
        Parameter("solid_fraction", float, 0.125, "volume fraction of the cell taken by the spheres", minimum=0.01, maximum=0.74),
        Parameter("body_force", float, 1.0, "body force g along x (units U^2/L)", minimum=1e-8, maximum=1e3),
        *LAGRANGIAN_PARAMETERS,
        SETTLE_ITERATIONS,
        OUTPUT_EVERY,
    ) + steady_parameters(None, "steady eulerian, march lagrangian")

    def resolve(self, overrides):
        """The resolved parameters, ``h_per_dx`` and ``method`` derived from the frame; spheres that touch are refused."""
        parameters = super().resolve(overrides)
        h_per_dx_from_frame(parameters, SOLID_H_PER_DX)
        method_from_frame(parameters, self.name)
        limit = CLOSE_PACKED[parameters["arrangement"]]
        if parameters["solid_fraction"] >= limit:
            raise ParameterError(
                f"parameter 'solid_fraction' = {parameters['solid_fraction']:g} is out of range for arrangement "
                f"{parameters['arrangement']}; allowed: below {limit:.4f}, where the spheres touch"
            )
        return parameters

    def estimated_particles(self, parameters: Mapping[str, Any]) -> int | None:
        """``nx³``, the periodic lattice, less a lower bound on the particles buried in the spheres.

        A particle closer than a - reach to a sphere's centre is deeper than the kernel reach and
        left out (:meth:`SolidGeometry.near_fluid`); every lattice cell that meets the ball of
        radius a - reach - (√3/2) dx has its centre in there, so at least that ball's volume
        over dx³ particles are, per sphere.
        """
        nx, arrangement = parameters["nx"], parameters["arrangement"]
        dx = 1.0 / nx
        reach = KERNELS[parameters["kernel"]].support * parameters["h_per_dx"] * dx
        core = sphere_radius(arrangement, parameters["solid_fraction"]) - reach - (0.5 * math.sqrt(3.0) + 1e-6) * dx
        buried = math.floor(4.0 / 3.0 * math.pi * core**3 / dx**3) if core > 0.0 else 0
        return nx**3 - len(CENTRES[arrangement]) * buried

    def estimated_dimension(self, parameters: Mapping[str, Any]) -> int:
        """3: the arrays are of spheres."""
        return 3

    def run(self, parameters: dict, progress: Progress | None = None) -> SceneResult:
        arrangement, fraction, reynolds = parameters["arrangement"], parameters["solid_fraction"], parameters["Re"]
        kernel = KERNELS[parameters["kernel"]]
        box = Box.periodic_cube(1.0, 3)
        particles = make_particles("cartesian", box, parameters["nx"])
        dx = particles.spacing
        h = parameters["h_per_dx"] * dx
        radius = sphere_radius(arrangement, fraction)
        geometry = carve_solids(particles.points, box, dx, [lattice_distance(arrangement, radius)])
        geometry = geometry.near_fluid(kernel.support * h + 1e-9 * dx)
        points, fluid = geometry.points, geometry.fluid
        volume = np.full(points.shape[0], dx**3)
        walls = Walls(fluid, geometry.surface_distance, np.zeros_like(points), geometry.mirror, beta_max=BETA_MAX)
        n_fluid = int(fluid.sum())
        force = np.zeros((n_fluid, 3))
        force[:, 0] = parameters["body_force"]
        dt = parameters["dt"] or DT_PER_RE * reynolds
        state = FlowState(np.zeros_like(force), np.zeros(n_fluid))
        recorder = FlowRecorder(parameters["output_every"] if parameters["method"] == "march" else None, fluid, volume)
        force_per_sphere = parameters["body_force"] * box.volume / len(CENTRES[arrangement])
        viscosity = 1.0 / reynolds
        expected = reference_drag(arrangement, fraction)
        extra: dict[str, float | int] = {}
        long_names = {
            "sphere_radius": "radius a of the spheres (units L)",
            "superficial_velocity": "mean of u over the whole cell, spheres included",
            "reynolds_actual": "U (2a) / nu of the flow that formed",
        }
        if parameters["frame"] == "lagrangian":
            spheres = tuple(WallCylinder(centre, radius, box) for centre in CENTRES[arrangement])
            frame = LagrangianFrame(
                box, volume, h, kernel, reynolds, parameters["operators"], shifting=parameters["shifting"],
                body_force=lambda t: force, walls=walls, surfaces=spheres, wall_shift=parameters["wall_shift"],
                wall_layer=parameters["wall_layer"],
            )
            if parameters["settle_iterations"] > 0:
                points, _ = settle(points, fluid, volume, box, h, kernel, frame.surfaces, frame.wall_layer, parameters["settle_iterations"])
            # the first steps on the settled lattice (the start-up's projection defect), then
            # the march in pieces of a viscous time; no double layer
            run = run_lagrangian(frame, None, points, parameters, dt, recorder, progress, axis=0)
            if run.failed is not None:
                return run.failed
            state, statistics = run.state, run.statistics
            points = state.positions
            extra.update(frame_diagnostics(frame, run, spheres))
            long_names.update({name: LAGRANGIAN_LONG_NAMES[name] for name in extra})
            long_names["min_wall_distance"] = "smallest distance of a fluid particle to a sphere at t_final (units L)"
            # a check's flow rate ∫ u_x dV over the fluid is U V_cell
            drags = [force_per_sphere / (6.0 * math.pi * viscosity * radius * q / box.volume) if q > 0 else math.inf for _, q in run.checks]
            if statistics.status == "ok" and drags and math.isfinite(expected):
                extra["drag_coefficient_error_max"] = max(abs(k / expected - 1.0) for k in drags)
                long_names["drag_coefficient_error_max"] = "largest relative error of K over the checks at every viscous time"
        else:
            recorder.start(state)
            # the stencil is not kept past the model's assembly (most of a 3D run's memory)
            model = FlowModel(Stencil.build(points, volume, box, h, kernel), reynolds, parameters["operators"], lambda t: force, walls)
            state, statistics = run_flow(model, parameters, state, dt, progress, observe=recorder.observe)
        superficial = float((state.velocity[:, 0] * volume[fluid]).sum() / box.volume)
        diagnostics = {
            **run_diagnostics(dt, state, statistics),
            "n_fluid": n_fluid,
            "n_solid": int((~fluid).sum()),
            "sphere_radius": radius,
            "superficial_velocity": superficial,
            "reynolds_actual": superficial * 2.0 * radius * reynolds,
            **extra,
        }
        if statistics.status == "ok" and superficial > 0:
            drag = force_per_sphere / (6.0 * math.pi * viscosity * radius * superficial)
            diagnostics["drag_coefficient"] = drag
            long_names["drag_coefficient"] = "K = F / (6 pi mu a U), F = g V_cell / spheres per cell"
            if math.isfinite(expected):
                diagnostics.update(drag_coefficient_reference=expected, drag_coefficient_error=abs(drag / expected - 1.0))
                long_names.update(drag_coefficient_reference="Zick & Homsy (1982), Table 2", drag_coefficient_error="relative error of K")
        fields = particle_fields(points, fluid, state, volume, boundary_kind=2)
        recorded = recorder.result()
        if recorded:
            long_names.update({name: SNAPSHOT_LONG_NAMES[name] for group in recorded.values() for name in group if name in SNAPSHOT_LONG_NAMES})
        return flow_result(fields, diagnostics, statistics, long_names, **recorded)


register_scene(SphereLattice())
