"""Taylor–Aris dispersion of a tracer pulse in plane Poiseuille flow between insulating walls.

A slit of gap h = 1 between zero-flux walls at y = 0 and y = 1, periodic along x, carries the
exact plane Poiseuille profile U(y) = 6 Ū y (1 - y) with mean speed Ū = 1. A pulse uniform
across the gap, c = exp(-(x - L/2)² / (2 σ₀²)), spreads along x; once the cross-section has
mixed (t ≫ h²/D) the cross-section-averaged concentration obeys a diffusion equation with the
effective axial dispersion

    D_eff = D (1 + Pe² / 210),   Pe = Ū h / D

(Taylor 1953; Aris 1956; for plates a gap h apart, D_eff = D + Ū² h² / (210 D)). D_eff is
measured from the growth of the pulse's variance, D_eff = ½ dσ²/dt, by a least-squares line
through σ²(t) over ``measure_from`` ≤ t D/h² ≤ ``diffusion_times`` (the slowest
cross-sectional mode, cos(πy), decays as e^{-π² D t/h²}: 7e-3 at t = ½ h²/D).

Frame and units. The transport is solved in the frame moving with Ū, velocity U(y) - Ū: on a
periodic slit this is exact (a Galilean change of the x coordinate), keeps the pulse in the
middle of the box so that its moments need no unwrapping, and keeps the given velocity
bounded by Ū. The velocity is the exact profile, not a flow solve: the ISPH flow solver's
Poiseuille profile is verified by the ``poiseuille`` scene; here only the transport is under
test. For Pe > 0 lengths are in h and times in h/Ū, so D = 1/Pe and ``dispersion_coefficient``
is in units of Ū h. At Pe = 0 there is no flow and no velocity scale: times are in h²/D
(D = 1) and ``dispersion_coefficient`` is in units of D, against the reference 1.

Modelled: fixed lattice particles, the symmetric (Morris/Brookshaw) diffusion and the central
pair advection of :mod:`solver.transport`, zero-flux walls by mirrored ghosts. The mass
balance error (the walls are insulating and x periodic, so the mass must stay put) is a
diagnostic. ``output_every`` keeps snapshots of the concentration ``snapshot_c`` from t = 0
at the first step at or past each multiple of it, and at the end. Not modelled: the flow
solve, any feedback of the tracer on the flow.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ekflow.scenes.flow_results import MAX_SNAPSHOTS
from ekflow.scenes.geometry import wall_layers, walled_lattice
from ekflow.scenes.parameters import Parameter
from ekflow.scenes.scene import Progress, Scene, SceneResult, register_scene, shared_parameters
from solver.kernels import KERNELS
from solver.operators import Stencil
from solver.transport import TRANSPORT_SCHEMES, ZERO_FLUX, MassLedger, TransportModel, box_boundaries, step

#: Initial standard deviation of the pulse along x (units h).
PULSE_WIDTH = 0.5
#: The slit is this many final standard deviations long (the tails at ±5σ are 4e-6 of the peak).
LENGTH_PER_SIGMA = 10.0
#: Samples of σ² per run.
SAMPLES = 101


def taylor_aris(peclet: float) -> float:
    """D_eff / D = 1 + Pe²/210 for plane Poiseuille flow between plates (Taylor 1953; Aris 1956)."""
    return 1.0 + peclet**2 / 210.0


def poiseuille_profile(y: np.ndarray) -> np.ndarray:
    """U(y) = 6 y (1 - y): mean speed 1 between walls at y = 0 and 1."""
    return 6.0 * y * (1.0 - y)


def variance(x: np.ndarray, c: np.ndarray, volume: np.ndarray) -> float:
    """σ² of the tracer along x: Σ V c (x - x̄)² / Σ V c."""
    mass = volume * c
    total = mass.sum()
    centre = float(np.dot(mass, x) / total)
    return float(np.dot(mass, (x - centre) ** 2) / total)


class SlitDispersion(Scene):
    """A tracer pulse in plane Poiseuille flow, against Taylor–Aris dispersion."""

    name = "slit_dispersion"
    description = "Taylor-Aris dispersion of a tracer pulse in plane Poiseuille flow between zero-flux walls (Taylor 1953; Aris 1956)"
    reference = "D_eff = D (1 + Pe^2/210), Pe = U h / D (plane Poiseuille flow between plates a gap h apart)"
    error_diagnostic, error_description = "dispersion_error", "relative error of the measured axial dispersion against D(1 + Pe^2/210)"
    parameters = shared_parameters(
        nx=(16, 8, 64),
        omit=("Re", "scheme", "operators", "frame", "dt", "t_end", "steady_tol"),
    ) + (
        Parameter(
            "dt", float, None, "time step (units h/U; Pe = 0: h^2/D)", minimum=0.0, exclusive_minimum=True,
            none_means="min(0.05, 0.01 h^2/D); Pe = 0: 0.01",
        ),
        Parameter("Pe", float, 10.0, "Peclet number U h / D (0: no flow, pure diffusion)", minimum=0.0, maximum=100.0),
        Parameter("scheme", str, "crank_nicolson", "transport time scheme", choices=tuple(TRANSPORT_SCHEMES.names())),
        Parameter("h_per_dx", float, 1.3, "smoothing length in particle spacings", minimum=0.8, maximum=3.0),
        Parameter("diffusion_times", float, 1.0, "final time in units of h^2/D", minimum=0.05, maximum=10.0),
        Parameter("measure_from", float, 0.5, "start of the variance fit in units of h^2/D (Pe = 0: from t = 0)", minimum=0.0, maximum=10.0),
        Parameter(
            "output_every", float, None, "time between snapshots of the concentration (units h/U; Pe = 0: h^2/D)",
            minimum=0.0, exclusive_minimum=True, none_means="the final state only",
        ),
    )

    def estimated_particles(self, parameters: Mapping[str, Any]) -> int | None:
        """``n_along × (nx + 2 layers)``: ten final pulse widths along x (from Pe and ``diffusion_times``) by the gap and its walls."""
        nx = parameters["nx"]
        diffusivity = 1.0 / parameters["Pe"] if parameters["Pe"] > 0 else 1.0
        t_end = parameters["diffusion_times"] / diffusivity
        sigma_end = math.sqrt(PULSE_WIDTH**2 + 2.0 * taylor_aris(parameters["Pe"]) * diffusivity * t_end)
        n_along = max(8, math.ceil(LENGTH_PER_SIGMA * sigma_end * nx))
        return n_along * (nx + 2 * wall_layers(KERNELS[parameters["kernel"]].support * parameters["h_per_dx"]))

    def warmup_parameters(self, parameters: Mapping[str, Any]) -> dict[str, Any]:
        """The default's (``nx`` at most :data:`ekflow.scenes.scene.WARMUP_NX`) for the shortest
        ``diffusion_times`` (0.05), fitted from t = 0, without snapshots: its length is not ``t_end``."""
        warm = super().warmup_parameters(parameters)
        warm.pop("output_every", None)
        warm.update(diffusion_times=0.05, measure_from=0.0)
        return warm

    def run(self, parameters: dict, progress: Progress | None = None) -> SceneResult:
        peclet, nx = parameters["Pe"], parameters["nx"]
        flowing = peclet > 0
        diffusivity = 1.0 / peclet if flowing else 1.0
        diffusion_time = 1.0 / diffusivity  # h²/D
        t_end = parameters["diffusion_times"] * diffusion_time
        t_fit = parameters["measure_from"] * diffusion_time if flowing else 0.0
        if t_fit >= t_end:
            raise ValueError(f"measure_from ({parameters['measure_from']}) must be below diffusion_times ({parameters['diffusion_times']})")
        reference = taylor_aris(peclet) * diffusivity
        # measured at Pe 30: dt 0.05 and 0.0125 give D_eff equal to 1e-9 (the slow mode's rate is
        # what the variance sees; the fast cross-stream modes only need to be damped)
        dt = parameters["dt"] or (min(0.05, 0.01 * diffusion_time) if flowing else 0.01)
        n_steps = max(1, math.ceil(t_end / dt - 1e-9))
        dt = t_end / n_steps

        kernel = KERNELS[parameters["kernel"]]
        spacing = 1.0 / nx
        sigma_end = math.sqrt(PULSE_WIDTH**2 + 2.0 * reference * t_end)
        n_along = max(8, math.ceil(LENGTH_PER_SIGMA * sigma_end * nx))
        length = n_along * spacing
        lattice = walled_lattice((n_along, nx), spacing, (False, True), wall_layers(kernel.support * parameters["h_per_dx"]))
        faces = {(1, -1): ZERO_FLUX, (1, 1): ZERO_FLUX}
        # in the frame moving with the mean speed the walls move at -U
        wall_velocity = np.zeros_like(lattice.points)
        wall_velocity[:, 0] = -1.0 if flowing else 0.0
        boundaries = box_boundaries(lattice.points, np.zeros(2), np.array([length, 1.0]), faces, mirror=lattice.mirror, wall_velocity=wall_velocity)
        volume = np.full(lattice.points.shape[0], spacing * spacing)
        stencil = Stencil.build(lattice.points, volume, lattice.box, parameters["h_per_dx"] * spacing, kernel)
        x, y = lattice.points[boundaries.fluid].T
        lab_velocity = np.zeros((x.shape[0], 2))
        if flowing:
            lab_velocity[:, 0] = poiseuille_profile(y)
        comoving = lab_velocity - np.array([1.0 if flowing else 0.0, 0.0])
        model = TransportModel(stencil, boundaries, 1.0 / diffusivity, comoving)

        c = np.exp(-((x - 0.5 * length) ** 2) / (2.0 * PULSE_WIDTH**2))
        ledger = MassLedger.start(model, c)
        sample_every = max(1, n_steps // (SAMPLES - 1))
        times, variances, iterations = [0.0], [variance(x, c, model.volume)], 0
        every = parameters["output_every"]
        snapshot_times, snapshot_c = [], []

        def keep(time: float, fluid_c: np.ndarray) -> None:
            everything = np.zeros(lattice.points.shape[0])
            everything[boundaries.fluid] = fluid_c
            snapshot_times.append(time)
            snapshot_c.append(everything)

        if every is not None:
            keep(0.0, c)
        for k in range(1, n_steps + 1):
            c, info = step(model, c, dt, parameters["scheme"])
            ledger.record(info.fluxes)
            iterations += info.iterations
            if every is not None and len(snapshot_c) < MAX_SNAPSHOTS and (k == n_steps or k * dt >= len(snapshot_c) * every * (1.0 - 1e-9)):
                keep(k * dt, c)
            if k % sample_every == 0 or k == n_steps:
                times.append(k * dt)
                variances.append(variance(x, c, model.volume))
                if progress is not None:
                    progress(k / n_steps)
        times, variances = np.asarray(times), np.asarray(variances)
        fit = times >= t_fit - 1e-12
        slope = float(np.polyfit(times[fit], variances[fit], 1)[0])
        measured = 0.5 * slope
        mass = model.mass(c)
        diagnostics = {
            "dispersion_coefficient": measured,
            "dispersion_reference": reference,
            "dispersion_error": abs(measured - reference) / reference,
            "dispersion_ratio": measured / diffusivity,
            "mass_balance_error": abs(ledger.error(mass)),
            "dt": float(dt),
            "n_steps": int(n_steps),
            "t_final": float(times[-1]),
            "slit_length": float(length),
            "n_fluid": int(model.n_fluid),
            "n_wall": int((~boundaries.fluid).sum()),
            "linear_iterations": int(iterations),
        }
        concentration = np.zeros(lattice.points.shape[0])
        concentration[boundaries.fluid] = c
        velocity = np.zeros_like(lattice.points)
        velocity[boundaries.fluid] = lab_velocity
        fields = {
            "x": lattice.points[:, 0], "y": lattice.points[:, 1], "u": velocity[:, 0], "v": velocity[:, 1],
            "c": concentration, "volume": volume, "kind": np.where(boundaries.fluid, 0, 1).astype(np.int8),
        }
        return SceneResult(
            fields=fields,
            diagnostics=diagnostics,
            series={"time": times, "variance": variances},
            snapshots={"snapshot_time": np.asarray(snapshot_times), "snapshot_c": np.asarray(snapshot_c)} if snapshot_c else {},
            long_names={
                **({"snapshot_c": "tracer concentration at the snapshot times (frame moving with the mean speed)"} if snapshot_c else {}),
                "c": "tracer concentration (frame moving with the mean speed)",
                "dispersion_coefficient": "effective axial dispersion, half the growth rate of the variance (units U h; Pe = 0: units D)",
                "dispersion_reference": "Taylor-Aris D (1 + Pe^2/210), same units",
                "dispersion_error": "relative error of dispersion_coefficient against dispersion_reference",
                "dispersion_ratio": "measured D_eff / D",
                "mass_balance_error": "relative error of mass(t) - mass(0) - integral of the boundary fluxes (insulated: 0)",
                "slit_length": "periodic length of the slit (units h)",
                "linear_iterations": "Krylov iterations over all steps",
                "variance": "variance of the tracer along x",
            },
        )


register_scene(SlitDispersion())
