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

Modelled: fixed (Eulerian) particles, Morris/Holmes no-slip walls, mirrored Neumann pressure.
Not yet: the Lagrangian frame.
"""

from __future__ import annotations

import csv
from functools import cache
from importlib import resources
from typing import Any, Mapping

import numpy as np

from ekflow.scenes.geometry import wall_layers, walled_lattice
from ekflow.scenes.flow_results import OUTPUT_EVERY, SNAPSHOT_LONG_NAMES, FlowRecorder, flow_result, particle_fields, run_diagnostics
from ekflow.scenes.parameters import Parameter
from ekflow.scenes.scene import Progress, Scene, SceneResult, register_scene, shared_parameters
from solver.flow import FlowModel, FlowState, Walls, integrate, stable_time_step
from solver.kernels import KERNELS
from solver.operators import Stencil

GHIA_REYNOLDS = (100, 1000)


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


class LidDrivenCavity(Scene):
    """Steady flow in a square cavity driven by its lid, against Ghia et al. (1982)."""

    name = "lid_driven_cavity"
    description = "steady lid-driven cavity flow on the unit square, lid u = 1 at y = 1"
    reference = "Ghia, Ghia & Shin (1982) centreline tables, Re 100 and 1000"
    error_diagnostic, error_description = "ghia_max_error", "largest centreline deviation from Ghia et al. (1982)"
    parameters = shared_parameters(
        nx=(64, 8, 512),
        Re=(100.0, 1.0, 1000.0),
        frame=("eulerian", ("eulerian",)),
        t_end=(100.0, None, 1e4),
        steady_tol=(1e-5, 1e-12, 1.0),
    ) + (
        Parameter("h_per_dx", float, 1.0, "smoothing length in particle spacings", minimum=0.5, maximum=3.0),
        Parameter("cfl", float, 0.5, "dt = cfl·dx / U when dt is not given (implicit schemes)", minimum=0.01, maximum=2.0),
        OUTPUT_EVERY,
    )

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
        stencil = Stencil.build(points, np.full(points.shape[0], dx * dx), lattice.box, h, kernel)
        model = FlowModel(stencil, reynolds, parameters["operators"], walls=walls)
        scheme = parameters["scheme"]
        dt = parameters["dt"]
        if dt is None:
            dt = stable_time_step(h, reynolds, 1.0, scheme) if scheme == "explicit" else parameters["cfl"] * dx
        n_fluid = model.n_fluid
        state = FlowState(np.zeros((n_fluid, 2)), np.zeros(n_fluid))
        recorder = FlowRecorder(parameters["output_every"], lattice.fluid, np.full(points.shape[0], dx * dx), wall_velocity)
        recorder.start(state)
        state, statistics = integrate(
            model, scheme, state, dt, parameters["t_end"], observe=recorder.observe, progress=progress, steady_tol=parameters["steady_tol"]
        )
        fluid_points = points[lattice.fluid]
        diagnostics = {**run_diagnostics(dt, state, statistics), "n_fluid": n_fluid}
        long_names = {}
        if statistics.status == "ok" and int(reynolds) in GHIA_REYNOLDS and reynolds == int(reynolds):
            y_line, u_line = centreline(state.velocity[:, 0], fluid_points[:, 1], fluid_points[:, 0], dx)
            x_line, v_line = centreline(state.velocity[:, 1], fluid_points[:, 0], fluid_points[:, 1], dx)
            y_line, u_line = np.r_[0.0, y_line, 1.0], np.r_[0.0, u_line, 1.0]
            x_line, v_line = np.r_[0.0, x_line, 1.0], np.r_[0.0, v_line, 0.0]
            y_ref, u_ref = ghia_reference()[("u_vertical", int(reynolds))]
            x_ref, v_ref = ghia_reference()[("v_horizontal", int(reynolds))]
            diagnostics["ghia_max_error_u"] = float(np.abs(np.interp(y_ref, y_line, u_line) - u_ref).max())
            diagnostics["ghia_max_error_v"] = float(np.abs(np.interp(x_ref, x_line, v_line) - v_ref).max())
            diagnostics["ghia_max_error"] = max(diagnostics["ghia_max_error_u"], diagnostics["ghia_max_error_v"])
            long_names.update(
                ghia_max_error_u="largest |u - u_Ghia| along the vertical centreline",
                ghia_max_error_v="largest |v - v_Ghia| along the horizontal centreline",
                ghia_max_error="largest centreline deviation from Ghia et al.",
            )
        volume = np.full(points.shape[0], dx * dx)
        fields = particle_fields(points, lattice.fluid, state, volume, boundary_velocity=wall_velocity)
        recorded = recorder.result()
        if recorded:
            long_names.update({name: SNAPSHOT_LONG_NAMES[name] for group in recorded.values() for name in group if name in SNAPSHOT_LONG_NAMES})
        return flow_result(fields, diagnostics, statistics, long_names, **recorded)


register_scene(LidDrivenCavity())
