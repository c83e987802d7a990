"""A generated electrode: overlapping carbon grains of a given porosity, through the image path.

The microstructure is a periodic Boolean model of overlapping discs (``dim`` 2) or spheres (3)
of radius ``grain_radius`` (units L) in a square or cube of ``size`` voxels along each axis
(:func:`ekflow.scenes.microstructures.overlapping_spheres`, reproducible by ``seed``), so a
campaign can sweep porosity and realisations; everything else is ``porous_image``
(:mod:`ekflow.scenes.porous_media`), both frames included. A realisation whose pores do not cross the image along
``flow_axis`` ends ``failed`` with that reason: at low porosity that is the answer, not bad
input.
"""

from __future__ import annotations

from typing import Any, Mapping

from ekflow.scenes.images import ImageError
from ekflow.scenes.microstructures import overlapping_spheres
from ekflow.scenes.parameters import Parameter, ParameterError
from ekflow.scenes.porous_image import image_warmup, porous_flow_parameters, resolve_frame, voxel_particles, walled_axes
from ekflow.scenes.porous_media import TREND_DIAGNOSTICS, run_porous_medium
from ekflow.scenes.scene import Progress, Scene, SceneResult, register_scene
from solver.kernels import KERNELS

#: Voxels along each axis when ``size`` is not given.
DEFAULT_SIZE = {2: 64, 3: 24}


class RandomElectrode(Scene):
    """Flow, double layer and conduction through a generated overlapping-grain electrode."""

    name = "random_electrode"
    description = "generated electrode of overlapping carbon grains (2D or 3D) at a given porosity, as porous_image"
    reference = "none (diagnostics: permeability, electro-osmotic mobility, formation factor)"
    error_diagnostic = None
    trend_diagnostics, trend_axis = TREND_DIAGNOSTICS, "porosity"
    parameters = porous_flow_parameters() + (
        Parameter("dim", int, 2, "space dimension", choices=(2, 3)),
        Parameter("size", int, None, "voxels along each axis", minimum=8, maximum=512, none_means="64 in 2D, 24 in 3D"),
        Parameter("porosity", float, 0.6, "target pore fraction of the image", minimum=0.05, maximum=0.98),
        Parameter("grain_radius", float, 0.08, "radius of the carbon grains (units L)", minimum=0.01, maximum=0.3),
        Parameter("seed", int, 0, "seed of the grain positions", minimum=0),
    )

    def resolve(self, overrides):
        parameters = resolve_frame(super().resolve(overrides), self.name)
        if parameters["size"] is None:
            parameters["size"] = DEFAULT_SIZE[parameters["dim"]]
        voxels = parameters["grain_radius"] * parameters["size"]
        if not 1.0 <= voxels <= parameters["size"] / 2:
            raise ParameterError(
                f"parameter 'grain_radius' = {parameters['grain_radius']:g} is {voxels:.3g} voxels at size {parameters['size']}; "
                f"allowed: 1 voxel to half the image ({1.0 / parameters['size']:.3g} to 0.5)"
            )
        return parameters

    def estimated_particles(self, parameters: Mapping[str, Any]) -> int | None:
        """``(size · refine)^dim``, every voxel's particles, plus the walls' padding within the reach (``sides`` walls)."""
        dim = parameters["dim"]
        support_per_dx = KERNELS[parameters["kernel"]].support * parameters["h_per_dx"]
        return voxel_particles((parameters["size"],) * dim, parameters["refine"], walled_axes(parameters, dim), support_per_dx)

    def warmup_run(self, parameters: Mapping[str, Any]) -> tuple[str, dict[str, Any]]:
        """The smallest realisation of the same dimension (:func:`ekflow.scenes.porous_image.image_warmup`)."""
        return image_warmup(parameters, parameters["dim"])

    def run(self, parameters: dict, progress: Progress | None = None) -> SceneResult:
        size = parameters["size"]
        labels = electrode_image(parameters["dim"], size, parameters["porosity"], parameters["grain_radius"], parameters["seed"])
        try:
            return run_porous_medium(labels, 1.0 / size, parameters, progress)
        except ImageError as error:
            reason = str(error).removeprefix("image: ")
            return SceneResult(fields={}, diagnostics={"porosity": float((labels == 0).mean())}, status="failed", reason=reason)


def electrode_image(dim: int, size: int, porosity: float, grain_radius: float, seed: int):
    """The labelled image of a realisation (uint8: 0 pore, 1 carbon)."""
    return overlapping_spheres((size,) * dim, porosity, grain_radius * size, seed)


register_scene(RandomElectrode())
