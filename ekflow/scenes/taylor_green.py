"""The Taylor–Green vortex: a periodic decaying vortex with an exact solution.

On the unit periodic square (3D: the same vortex extruded along a periodic z),

    u = -e^{bt} cos 2πx sin 2πy,  v = e^{bt} sin 2πx cos 2πy,
    p = -¼ e^{2bt} (cos 4πx + cos 4πy),  b = -8π²/Re

(the case of PySPH's example). The nonlinear term is balanced by the pressure gradient, so the
vortex only decays; its error measures the viscous operator, the projection and the time
scheme together.

Frames: ``eulerian`` (default), fixed particles on the Cartesian lattice with the convective
term; ``lagrangian``, particles that move with the flow, with particle shifting (Lind et al.
2012), every step's operators rebuilt on the new configuration
(:mod:`solver.flow.lagrangian`), h 1.5 dx and dt 0.15 h unless given (:data:`DEFAULT_H_PER_DX`,
:data:`LAGRANGIAN_DT_PER_H`); the exact solution is then compared at the particles' final
positions. ``noise`` starts from a perturbed lattice (uniform noise of ``noise``·dx per
coordinate), with the exact fields sampled at the perturbed points.

``output_every`` keeps snapshots of the velocity (and, in the Lagrangian frame, of the
particles' positions) from t = 0 at each multiple of it and at ``t_end``
(:class:`~ekflow.scenes.flow_results.FlowRecorder`); the series stay those of every step,
``max_speed`` against ``exact_max_speed``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ekflow.scenes.flow_results import OUTPUT_EVERY, SNAPSHOT_LONG_NAMES, FlowRecorder, flow_result, h_per_dx_from_frame, particle_fields, run_diagnostics
from ekflow.scenes.parameters import Parameter
from ekflow.scenes.scene import Progress, Scene, SceneResult, register_scene, shared_parameters
from solver.box import Box
from solver.flow import FlowModel, FlowState, integrate, stable_time_step
from solver.flow.lagrangian import LagrangianFrame
from solver.kernels import KERNELS
from solver.operators import Stencil
from solver.particles import make_particles

TWO_PI = 2.0 * math.pi

#: Smoothing lengths (in spacings) when ``h_per_dx`` is not given. On the fixed lattice the
#: compact stencil is the most accurate. Moving particles need a support wider than the gaps
#: that open where the vortex strains a lattice start into lines: at the four hyperbolic
#: stagnation points the strain axes are the lattice's, the columns part as e^{2πt} dx while
#: the particles in a column close up, and the concentration stays uniform there, so shifting
#: (∇C = 0) cannot even them out until the strain around has. With h = 1.4 dx (support 2.8 dx)
#: at nx 100 the columns reach 2.6 dx at t 0.154 and 16 particles next to those points take a
#: velocity error of 0.15 to 0.35 for three steps (projection defect 0.79: the run ends
#: diverged at dt 0.18 h; without the check it recovers, error 4.6e-4 at t 2; at 0.15 h it ends
#: ok). 1.5 dx (support 3.0 dx, about 27 neighbours) runs nx 100 at 0.18 h, nx 128 at 0.25 h,
#: and at the default step nx 16 to 128 and the 0.3 dx start (docs/validation.md,
#: ``python benchmarks/lagrangian.py --sweep``). The error falls with h: at nx 50, 2.0e-3 at
#: 1.5 dx (dt 0.0045), 3.5e-3 at 1.6 dx (dt 0.004).
DEFAULT_H_PER_DX = {"eulerian": 0.75, "lagrangian": 1.5}

#: The Lagrangian frame's default step in units of h/U (U = 1, the initial largest speed), or
#: the stability limits where they are smaller. Measured at nx 50 (Re 100, t 2, h 1.5 dx):
#: dt 0.006 (h/5) gives 3.5e-3, 0.005 (h/6) 2.7e-3, 0.0045 (0.15 h) 2.0e-3, 0.0043 (h/7)
#: 1.9e-3; at 1.6 dx h/4 gives 5.7e-3 and h/8 3.5e-3. Most of the error is the amplitude,
#: whose part that changes with dt is second order (1.6 dx: 1.43, 0.58, 0.33 % too high at
#: dt 0.016, 0.008, 0.004). Much smaller steps are not better: at 1.6 dx, dt 0.002 and 0.001
#: (h/16, h/32) leave the amplitude 0.54 and 2.5 % too low, and the pressure that the
#: incremental scheme carries is the noisier the more steps it takes (its L2 error at t 1:
#: 34 % at h/16, 6 % at h/4).
LAGRANGIAN_DT_PER_H = 0.15


def decay_rate(reynolds: float) -> float:
    """b = -8π²/Re, the exponential decay rate of the velocity."""
    return -2.0 * TWO_PI**2 / reynolds


def exact_solution(points: np.ndarray, time: float, reynolds: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact velocity (N, dim) and pressure (N,) at ``time``."""
    x, y = points[:, 0], points[:, 1]
    amplitude = math.exp(decay_rate(reynolds) * time)
    velocity = np.zeros_like(points)
    velocity[:, 0] = -amplitude * np.cos(TWO_PI * x) * np.sin(TWO_PI * y)
    velocity[:, 1] = amplitude * np.sin(TWO_PI * x) * np.cos(TWO_PI * y)
    pressure = -0.25 * amplitude**2 * (np.cos(2 * TWO_PI * x) + np.cos(2 * TWO_PI * y))
    return velocity, pressure


def relative_l2(approximate: np.ndarray, exact: np.ndarray) -> float:
    """‖approximate - exact‖₂ / ‖exact‖₂; NaN once the exact field has decayed to zero (underflow)."""
    scale = np.linalg.norm(exact)
    return float(np.linalg.norm(approximate - exact) / scale) if scale > 0 else math.nan


LONG_NAMES = {
    "speed_l1_error": "mean ||u| - |u_exact|| / mean |u_exact| at t_final",
    "speed_l1_error_vs_initial": "mean ||u| - |u_exact|| / mean |u(0)|: the error on the scale of the initial flow",
    "velocity_l2_error": "relative L2 error of the velocity at t_final",
    "pressure_l2_error": "relative L2 error of the mean-free pressure at t_final",
    "decay_rate_error": "relative error of the fitted decay rate of max |u|",
    "max_divergence": "largest |div u| at t_final",
    "max_speed": "largest particle speed",
    "exact_max_speed": "exact largest speed",
}


class TaylorGreen(Scene):
    """Periodic decaying vortex, 2D or extruded 3D, against the exact solution."""

    name = "taylor_green"
    description = "periodic decaying Taylor-Green vortex on the unit square (3D: extruded along z)"
    reference = "exact: u = -e^{bt} cos 2pi x sin 2pi y, v = e^{bt} sin 2pi x cos 2pi y, b = -8 pi^2/Re"
    error_diagnostic, error_description = "speed_l1_error", "mean absolute speed error over mean exact speed at t_end"
    stability_diagnostic = "speed_l1_error_vs_initial"
    parameters = tuple(
        dataclasses.replace(parameter, none_means="0.25 h eulerian, 0.15 h lagrangian; explicit: at most 0.1 h^2 Re")
        if parameter.name == "dt" else parameter
        for parameter in shared_parameters(
            nx=(50, 8, 1000),
            Re=(100.0, 0.01, 1e5),
            frame=("eulerian", ("eulerian", "lagrangian")),
            t_end=(2.0, None, 1e3),
            omit=("steady_tol",),
        )
    ) + (
        Parameter("dim", int, 2, "spatial dimension (3: the vortex extruded along a periodic z)", choices=(2, 3)),
        Parameter(
            "h_per_dx",
            float,
            None,
            "smoothing length in particle spacings",
            minimum=0.5,
            maximum=3.0,
            none_means="0.75 eulerian (the compact lattice stencil), 1.5 lagrangian",
        ),
        Parameter(
            "noise",
            float,
            0.0,
            "start from a perturbed lattice: uniform noise of noise*dx per coordinate",
            minimum=0.0,
            maximum=0.5,
        ),
        Parameter("shifting", bool, True, "particle shifting (lagrangian frame only)"),
        OUTPUT_EVERY,
    )

    def resolve(self, overrides: Mapping[str, Any]) -> dict[str, Any]:
        """The resolved parameters, with ``h_per_dx`` derived from the frame when not given."""
        parameters = super().resolve(overrides)
        h_per_dx_from_frame(parameters, DEFAULT_H_PER_DX)
        return parameters

    def estimated_particles(self, parameters: Mapping[str, Any]) -> int | None:
        """``nx^2``, times the slab's ``nz`` layers in 3D (as :meth:`run` builds them)."""
        nx, dim = parameters["nx"], parameters["dim"]
        support_cells = KERNELS[parameters["kernel"]].support * parameters["h_per_dx"]
        return nx * nx * (max(4, math.floor(2.0 * support_cells) + 1) if dim == 3 else 1)

    def run(self, parameters: dict, progress: Progress | None = None) -> SceneResult:
        nx, dim, reynolds = parameters["nx"], parameters["dim"], parameters["Re"]
        kernel = KERNELS[parameters["kernel"]]
        support_cells = kernel.support * parameters["h_per_dx"]
        # along z the vortex is uniform: a slab just thick enough for the kernel support
        nz = max(4, math.floor(2.0 * support_cells) + 1)
        dx = 1.0 / nx
        box = Box.periodic_cube(1.0, 2) if dim == 2 else Box((0.0,) * 3, (1.0, 1.0, nz * dx), (True,) * 3)
        noise = parameters["noise"]
        particles = make_particles("perturbed", box, nx, noise=noise) if noise > 0 else make_particles("cartesian", box, nx)
        h = parameters["h_per_dx"] * particles.spacing
        velocity, pressure = exact_solution(particles.points, 0.0, reynolds)
        frame = None
        if parameters["frame"] == "lagrangian":
            frame = LagrangianFrame(box, particles.volume, h, kernel, reynolds, parameters["operators"], shifting=parameters["shifting"])
            initial = frame.start(particles.points, velocity, pressure)
            model = frame.model(initial.positions)  # for the diagnostics of a run that diverges
        else:
            model = FlowModel(Stencil.build(particles.points, particles.volume, box, h, kernel), reynolds, parameters["operators"])
            initial = FlowState(velocity, pressure)
        dt = parameters["dt"] or stable_time_step(h, reynolds, 1.0, parameters["scheme"])
        if frame is not None and not parameters["dt"]:
            dt = min(dt, LAGRANGIAN_DT_PER_H * h)
        times, speeds = [0.0], [float(np.sqrt((velocity**2).sum(axis=1)).max())]
        initial_mean_speed = float(np.sqrt((velocity**2).sum(axis=1)).mean())
        recorder = FlowRecorder(parameters["output_every"], np.ones(particles.points.shape[0], dtype=bool), particles.volume)
        recorder.start(initial)
        record = recorder.observe

        def observe(state: FlowState) -> None:
            times.append(state.time)
            speeds.append(float(np.sqrt((state.velocity**2).sum(axis=1)).max()))
            if record is not None:
                record(state)

        state, statistics = integrate(model, parameters["scheme"], initial, dt, parameters["t_end"], observe, progress, frame=frame)
        points = particles.points if frame is None else state.positions
        if frame is not None and statistics.status == "ok":
            model = frame.model(points)  # the final configuration, for its divergence
        exact_velocity, exact_pressure = exact_solution(points, state.time, reynolds)
        speed = np.sqrt((state.velocity**2).sum(axis=1))
        exact_speed = np.sqrt((exact_velocity**2).sum(axis=1))
        times_array, speeds_array = np.asarray(times), np.asarray(speeds)
        diagnostics = {
            **run_diagnostics(dt, state, statistics),
            "n_particles": model.n_fluid,
            "mean_neighbours": model.mean_neighbours,
        }
        if statistics.status == "ok":
            # at Re = 0.01 the vortex decays by e^{-7896 t}: past t ~ 0.09 the exact field is 0 in
            # double precision, and only errors on the scale of the initial flow mean anything
            decaying = speeds_array > 0
            observed_rate = np.polyfit(times_array[decaying], np.log(speeds_array[decaying]), 1)[0] if decaying.sum() > 1 else math.nan
            speed_error = float(np.abs(speed - exact_speed).mean())
            diagnostics.update(
                speed_l1_error=speed_error / exact_speed.mean() if exact_speed.mean() > 0 else math.nan,
                speed_l1_error_vs_initial=speed_error / initial_mean_speed,
                velocity_l2_error=relative_l2(state.velocity, exact_velocity),
                pressure_l2_error=relative_l2(state.pressure - state.pressure.mean(), exact_pressure - exact_pressure.mean()),
                decay_rate_error=float(abs(observed_rate / decay_rate(reynolds) - 1.0)),
                max_divergence=float(np.abs(model.divergence(state.velocity)).max()),
            )
        fields = particle_fields(points, np.ones(model.n_fluid, dtype=bool), state, particles.volume)
        exact_max = speeds_array[0] * np.exp(decay_rate(reynolds) * times_array)
        snapshots = recorder.snapshots()
        long_names = {name: text for name, text in LONG_NAMES.items() if name in diagnostics or name in ("max_speed", "exact_max_speed")}
        long_names.update({name: SNAPSHOT_LONG_NAMES[name] for name in snapshots if name in SNAPSHOT_LONG_NAMES})
        return flow_result(
            fields,
            diagnostics,
            statistics,
            long_names,
            series={"time": times_array, "max_speed": speeds_array, "exact_max_speed": exact_max},
            snapshots=snapshots,
            units={"dt": "1", "max_speed": "1", "exact_max_speed": "1"},
        )


register_scene(TaylorGreen())
