"""The lid-driven cavity (Ghia, Ghia & Shin 1982), run to a steady state.

The unit square between no-slip walls, the lid y = 1 moving with u = 1 (its corners at rest),
Re = U L / ν. The run stops once max |u^{n+1} - u^n| / dt ≤ ``steady_tol`` (or at ``t_end``).

Centreline values. Particles sit on a cell-centred lattice, so no particle lies on x = 0.5 or
y = 0.5 when nx is even: u on the vertical centreline is the linear interpolation between the
two particle columns either side of x = 0.5 (second-order accurate), completed by the wall
values u = 0 at y = 0 and u = 1 at the lid; v on the horizontal centreline likewise between the
two rows either side of y = 0.5, with v = 0 at both side walls. Those profiles are then
interpolated linearly in y (x) to Ghia's points, and the diagnostics are the largest absolute
deviations from Ghia's Tables I and II (shipped in ``data/ghia1982_cavity.csv``).

Frames: ``eulerian`` (default), fixed particles with the convective term, Morris/Holmes no-slip
walls and mirrored Neumann pressure; ``lagrangian``, fluid particles that move with the flow
past the fixed wall particles (:mod:`solver.flow.lagrangian`: the four sides are
:class:`WallPlane` surfaces, each wall particle's no-slip extrapolation goes through its own
side, shifting keeps its wall-normal component, and no displacement leaves a particle closer
than half a spacing to a wall, :mod:`solver.flow.shifting`). In the
Lagrangian frame the particles leave the lattice lines, so the centreline values are the
piecewise-linear interpolation (Delaunay triangles) of the fluid particles' velocities and the
walls' velocities on the four sides, taken at Ghia's points; the particle velocity is the
material one, so the run does not stop on ``steady_tol`` but once those interpolated
centreline values change by less than ``profile_tol`` per unit time, checked every
``profile_every`` (or at ``t_end``). Measured (``ekflow scene lid_driven_cavity --set
frame=lagrangian``, Re 100, nx 64): see docs/validation.md.
"""

from __future__ import annotations

import csv
from functools import cache
from importlib import resources
from typing import Any, Mapping

import numpy as np

from ekflow.scenes.geometry import wall_layers, walled_lattice
from ekflow.scenes.flow_results import (
    OUTPUT_EVERY, SNAPSHOT_LONG_NAMES, FlowRecorder, LAGRANGIAN_WALL_PARAMETERS, SOLID_H_PER_DX, flow_result, h_per_dx_from_frame, march_in_pieces, particle_fields, run_diagnostics,
)
from ekflow.scenes.parameters import Parameter
from ekflow.scenes.scene import Progress, Scene, SceneResult, register_scene, shared_parameters
from solver.flow import FlowModel, FlowState, RunStatistics, Walls, integrate, stable_time_step
from solver.flow.lagrangian import LagrangianFrame, LagrangianState, WallPlane
from solver.kernels import KERNELS
from solver.operators import Stencil

GHIA_REYNOLDS = (100, 1000)

#: Cap of the no-slip extrapolation factor β = 1 + d_j/d_i for moving particles. The frame
#: extrapolates each wall pair through the wall particle's own side (a fluid particle next to the
#: left wall sees the lid's wall particles at its distance to the lid), so a large β is left
#: only where the wall layer holds a fluid particle half a spacing off a side: its pairs with
#: that side's deeper wall layers reach 1 + 2.5/0.5 = 6 (the third layer, within the support of
#: h 1.6 dx). The cap
#: bounds those, as in the scenes with curved or cornered solids (:mod:`solver.flow.boundaries`).
#: The Eulerian frame keeps the uncapped β of the nearest side it is validated with
#: (docs/validation.md).
LAGRANGIAN_BETA_MAX = 3.0

#: The cavity's four sides as wall surfaces, the fluid inside the unit square.
SIDES = (WallPlane(0, 0.0, 1.0), WallPlane(0, 1.0, -1.0), WallPlane(1, 0.0, 1.0), WallPlane(1, 1.0, -1.0))


@cache
def ghia_reference() -> dict[tuple[str, int], tuple[np.ndarray, np.ndarray]]:
    """(line, Re) -> (coordinate, value) from Ghia et al.'s tables."""
    text = resources.files("ekflow.scenes").joinpath("data/ghia1982_cavity.csv").read_text()
    rows = list(csv.DictReader(line for line in text.splitlines() if not line.startswith("#")))
    table = {}
    for line in ("u_vertical", "v_horizontal"):
        selected = sorted((r for r in rows if r["line"] == line), key=lambda r: float(r["coord"]))
        for reynolds in GHIA_REYNOLDS:
            coordinate = np.array([float(r["coord"]) for r in selected])
            table[(line, reynolds)] = coordinate, np.array([float(r[f"Re{reynolds}"]) for r in selected])
    return table


def centreline(values: np.ndarray, along: np.ndarray, across: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """``values`` on the line across = 0.5, interpolated between the two nearest particle lines."""
    below = np.abs(across - (0.5 - 0.5 * spacing)) < 1e-6 * spacing
    above = np.abs(across - (0.5 + 0.5 * spacing)) < 1e-6 * spacing
    if not below.any():  # odd nx: a particle line lies on the centreline
        below = above = np.abs(across - 0.5) < 1e-6 * spacing
    order_below, order_above = np.argsort(along[below]), np.argsort(along[above])
    return along[below][order_below], 0.5 * (values[below][order_below] + values[above][order_above])


def scattered_centrelines(points: np.ndarray, velocity: np.ndarray, spacing: float, y: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """u at (0.5, y) and v at (x, 0.5), interpolated from particles anywhere in the cavity.

    Piecewise-linear on the Delaunay triangles of the fluid particles and of points on the four
    sides, a quarter spacing apart, that carry the walls' velocity (u = 1 on the lid between
    its corners, 0 elsewhere): exact for a linear field, second-order accurate for a smooth one.
    """
    from scipy.interpolate import LinearNDInterpolator  # on use: `ekflow run` imports this module, not its runs (docs/performance.md, "Start-up")

    side = np.linspace(0.0, 1.0, int(round(4.0 / spacing)) + 1)
    zero, one = np.zeros_like(side), np.ones_like(side)
    boundary = np.concatenate([np.c_[side, zero], np.c_[side, one], np.c_[zero, side], np.c_[one, side]])
    boundary_u = np.concatenate([zero, np.where((side > 0) & (side < 1), 1.0, 0.0), zero, zero])
    boundary_velocity = np.c_[boundary_u, np.zeros_like(boundary_u)]
    interpolate = LinearNDInterpolator(np.concatenate([points, boundary]), np.concatenate([velocity, boundary_velocity]))
    u = interpolate(np.c_[np.full_like(y, 0.5), y])[:, 0]
    v = interpolate(np.c_[x, np.full_like(x, 0.5)])[:, 1]
    return u, v


def ghia_deviation(reynolds: int, u_line: np.ndarray, v_line: np.ndarray) -> dict[str, float]:
    """The largest |u - u_Ghia| and |v - v_Ghia| of centreline values taken at Ghia's points."""
    _, u_ref = ghia_reference()[("u_vertical", reynolds)]
    _, v_ref = ghia_reference()[("v_horizontal", reynolds)]
    errors = {"ghia_max_error_u": float(np.abs(u_line - u_ref).max()), "ghia_max_error_v": float(np.abs(v_line - v_ref).max())}
    errors["ghia_max_error"] = max(errors.values())
    return errors


GHIA_LONG_NAMES = {
    "ghia_max_error_u": "largest |u - u_Ghia| along the vertical centreline",
    "ghia_max_error_v": "largest |v - v_Ghia| along the horizontal centreline",
    "ghia_max_error": "largest centreline deviation from Ghia et al.",
}


class LidDrivenCavity(Scene):
    """Steady flow in a square cavity driven by its lid, against Ghia et al. (1982)."""

    name = "lid_driven_cavity"
    description = "steady lid-driven cavity flow on the unit square, lid u = 1 at y = 1"
    reference = "Ghia, Ghia & Shin (1982) centreline tables, Re 100 and 1000"
    error_diagnostic, error_description = "ghia_max_error", "largest centreline deviation from Ghia et al. (1982)"
    parameters = shared_parameters(
        nx=(64, 8, 512),
        Re=(100.0, 1.0, 1000.0),
        frame=("eulerian", ("eulerian", "lagrangian")),
        t_end=(100.0, None, 1e4),
        steady_tol=(1e-5, 1e-12, 1.0),
    ) + (
        Parameter(
            "h_per_dx", float, None, "smoothing length in particle spacings", minimum=0.5, maximum=3.0,
            none_means="1.0 eulerian, 1.6 lagrangian",
        ),
        Parameter("cfl", float, 0.5, "dt = cfl·dx / U when dt is not given (implicit schemes)", minimum=0.01, maximum=2.0),
        Parameter("shifting", bool, True, "particle shifting (lagrangian frame only)"),
        *LAGRANGIAN_WALL_PARAMETERS,
        Parameter(
            "profile_tol", float, 5e-3,
            "lagrangian frame: stop once the interpolated centreline values change by less than this per unit time",
            minimum=0.0,
        ),
        Parameter("profile_every", float, 2.0, "lagrangian frame: time between the centreline checks (units L/U)", minimum=0.01, maximum=100.0),
        OUTPUT_EVERY,
    )

    def resolve(self, overrides: Mapping[str, Any]) -> dict[str, Any]:
        """The resolved parameters, with ``h_per_dx`` derived from the frame when not given."""
        parameters = super().resolve(overrides)
        h_per_dx_from_frame(parameters, SOLID_H_PER_DX)
        return parameters

    def estimated_particles(self, parameters: Mapping[str, Any]) -> int | None:
        """``(nx + 2 layers)²``: the cavity's lattice and the wall layers on its four sides."""
        layers = wall_layers(KERNELS[parameters["kernel"]].support * parameters["h_per_dx"])
        return (parameters["nx"] + 2 * layers) ** 2

    def run(self, parameters: dict, progress: Progress | None = None) -> SceneResult:
        nx, reynolds = parameters["nx"], parameters["Re"]
        kernel = KERNELS[parameters["kernel"]]
        lattice = walled_lattice((nx, nx), 1.0 / nx, (True, True), wall_layers(kernel.support * parameters["h_per_dx"]))
        points, dx = lattice.points, lattice.spacing
        lid = (points[:, 1] > 1.0) & (points[:, 0] > 0.0) & (points[:, 0] < 1.0)
        wall_velocity = np.zeros_like(points)
        wall_velocity[lid, 0] = 1.0
        walls = Walls(lattice.fluid, lattice.wall_distance, wall_velocity, lattice.mirror)
        h = parameters["h_per_dx"] * dx
        volume = np.full(points.shape[0], dx * dx)
        scheme = parameters["scheme"]
        dt = parameters["dt"]
        if dt is None:
            dt = stable_time_step(h, reynolds, 1.0, scheme) if scheme == "explicit" else parameters["cfl"] * dx
        n_fluid = int(lattice.fluid.sum())
        recorder = FlowRecorder(parameters["output_every"], lattice.fluid, volume, wall_velocity)
        ghia = int(reynolds) in GHIA_REYNOLDS and reynolds == int(reynolds)
        long_names = {}
        if parameters["frame"] == "lagrangian":
            walls = Walls(lattice.fluid, lattice.wall_distance, wall_velocity, lattice.mirror, beta_max=LAGRANGIAN_BETA_MAX)
            frame = LagrangianFrame(
                lattice.box, volume, h, kernel, reynolds, parameters["operators"], shifting=parameters["shifting"],
                walls=walls, planes=SIDES, wall_shift=parameters["wall_shift"], wall_layer=parameters["wall_layer"],
            )
            state = frame.start(points, np.zeros((n_fluid, 2)), np.zeros(n_fluid))
            recorder.start(state)
            state, statistics, change = self._march_lagrangian(frame, parameters, state, dt, recorder, progress)
            final_points = state.positions
            fluid_points = final_points[lattice.fluid]
            diagnostics = {**run_diagnostics(dt, state, statistics), "n_fluid": n_fluid}
            diagnostics["min_wall_distance"] = float(np.min([side.signed_distance(fluid_points) for side in SIDES]))
            diagnostics["wall_layer_moves"] = frame.layer_moves
            diagnostics["largest_wall_layer_move"] = frame.largest_layer_move
            long_names.update(
                min_wall_distance="smallest distance of a fluid particle to a wall at t_final",
                wall_layer_moves="particle moves by the wall layer (no particle closer than half a spacing to a wall)",
                largest_wall_layer_move="longest move by the wall layer, in particle spacings",
            )
            if change is not None:
                diagnostics["centreline_change"] = change
                long_names["centreline_change"] = "largest change of the interpolated centreline values per unit time, over the last check"
            if statistics.status == "ok" and ghia:
                y_ref, _ = ghia_reference()[("u_vertical", int(reynolds))]
                x_ref, _ = ghia_reference()[("v_horizontal", int(reynolds))]
                diagnostics.update(ghia_deviation(int(reynolds), *scattered_centrelines(fluid_points, state.velocity, dx, y_ref, x_ref)))
                long_names.update(GHIA_LONG_NAMES)
        else:
            stencil = Stencil.build(points, volume, lattice.box, h, kernel)
            model = FlowModel(stencil, reynolds, parameters["operators"], walls=walls)
            state = FlowState(np.zeros((n_fluid, 2)), np.zeros(n_fluid))
            recorder.start(state)
            state, statistics = integrate(
                model, scheme, state, dt, parameters["t_end"], observe=recorder.observe, progress=progress, steady_tol=parameters["steady_tol"]
            )
            final_points = points
            fluid_points = points[lattice.fluid]
            diagnostics = {**run_diagnostics(dt, state, statistics), "n_fluid": n_fluid}
            if statistics.status == "ok" and ghia:
                y_line, u_line = centreline(state.velocity[:, 0], fluid_points[:, 1], fluid_points[:, 0], dx)
                x_line, v_line = centreline(state.velocity[:, 1], fluid_points[:, 0], fluid_points[:, 1], dx)
                y_line, u_line = np.r_[0.0, y_line, 1.0], np.r_[0.0, u_line, 1.0]
                x_line, v_line = np.r_[0.0, x_line, 1.0], np.r_[0.0, v_line, 0.0]
                y_ref, _ = ghia_reference()[("u_vertical", int(reynolds))]
                x_ref, _ = ghia_reference()[("v_horizontal", int(reynolds))]
                diagnostics.update(ghia_deviation(int(reynolds), np.interp(y_ref, y_line, u_line), np.interp(x_ref, x_line, v_line)))
                long_names.update(GHIA_LONG_NAMES)
        fields = particle_fields(final_points, lattice.fluid, state, volume, boundary_velocity=wall_velocity)
        recorded = recorder.result()
        if recorded:
            long_names.update({name: SNAPSHOT_LONG_NAMES[name] for group in recorded.values() for name in group if name in SNAPSHOT_LONG_NAMES})
        return flow_result(fields, diagnostics, statistics, long_names, **recorded)

    @staticmethod
    def _march_lagrangian(
        frame: LagrangianFrame, parameters: dict, state: LagrangianState, dt: float, recorder: FlowRecorder, progress: Progress | None
    ) -> tuple[LagrangianState, RunStatistics, float | None]:
        """March to ``t_end`` in pieces of ``profile_every``, stopping once the centreline values change slower than ``profile_tol``.

        Returns the state, the statistics of the whole march and the last change per unit time
        (None before a second check).
        """
        y_ref, _ = ghia_reference()[("u_vertical", 100)]
        x_ref, _ = ghia_reference()[("v_horizontal", 100)]
        fluid, spacing = frame.fluid, frame.spacing
        last = {"profiles": None, "change": None}

        def check(state: LagrangianState, start: float) -> bool:
            profiles = np.concatenate(scattered_centrelines(state.positions[fluid], state.velocity, spacing, y_ref, x_ref))
            previous, last["profiles"] = last["profiles"], profiles
            if previous is None:
                return False
            last["change"] = float(np.abs(profiles - previous).max()) / (state.time - start)
            return last["change"] <= parameters["profile_tol"]

        state, totals = march_in_pieces(
            frame, parameters["scheme"], state, dt, parameters["t_end"], parameters["profile_every"], check, recorder.observe, progress
        )
        change = last["change"]
        return state, totals, change


register_scene(LidDrivenCavity())
