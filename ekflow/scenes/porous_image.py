"""The user's own electrode: any labelled 2D or 3D image becomes a scene.

``image`` is the path of a ``.npy`` array, a TIFF stack or a netCDF file
(:func:`ekflow.scenes.images.load_image`): labels 0 pore (electrolyte), 1 carbon, 2 Li₂O₂
deposit, any other non-zero value solid (carbon); axes (y, x) in 2D, (z, y, x) in 3D. Each
voxel is a square or cube of side ``voxel_size`` (default 1/n_x: the image spans the unit
length along x), and its solid surface is the voxel faces (:mod:`ekflow.scenes.voxels`), with
``refine`` particles per voxel along every axis. The physics, units and diagnostics are those
of :mod:`ekflow.scenes.porous_media`, in either frame (``frame`` lagrangian: the electrolyte
particles move past the solid's voxel faces, :class:`solver.flow.surfaces.WallVoxels`). Without ``image`` the scene runs the bundled 2D example
``data/example_electrode.npy``: 64 × 64 voxels of overlapping carbon grains (porosity 0.58, three
isolated pores), the grains of its left half coated by a one-voxel Li₂O₂ deposit (label 2).

The image is read and checked before anything runs, and its sha256 joins the resolved
parameters (``image_sha256``), so a campaign run's key follows the file's content: a file that is missing, unreadable, of
the wrong type or shape, without pore space or without a connected pore path along
``flow_axis`` is refused in one line (exit 2 from the command line, nothing written).
"""

from __future__ import annotations

import hashlib
import math
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ekflow.scenes.electrokinetics import electrokinetic_parameters, method_from_frame
from ekflow.scenes.flow_results import LAGRANGIAN_PARAMETERS, SOLID_H_PER_DX, h_per_dx_from_frame, steady_parameters
from ekflow.scenes.images import axis_index, check_percolation, load_image
from ekflow.scenes.parameters import Parameter, ParameterError
from ekflow.scenes.porous_media import TREND_DIAGNOSTICS, porous_parameters, run_porous_medium
from ekflow.scenes.scene import WARMUP_DT, WARMUP_STEADY_RTOL, Progress, Scene, SceneResult, register_scene, shared_parameters
from solver.kernels import KERNELS

EXAMPLE = "data/example_electrode.npy"
#: The generated image an image scene's campaign warms its workers up on
#: (:func:`image_warmup`): voxels along each axis, porosity, grain radius and seed.
WARMUP_IMAGE = {"size": 8, "porosity": 0.6, "grain_radius": 0.2, "seed": 0}


def image_path(value: str | None) -> Path:
    """The file of the ``image`` parameter (the bundled example when None)."""
    if value is None:
        return Path(str(resources.files("ekflow.scenes").joinpath(EXAMPLE)))
    return Path(value).expanduser()


def image_shape(path: Path) -> tuple[int, ...]:
    """The shape of the image in ``path``, axes (y, x) or (z, y, x), from its header where the format allows.

    ``.npy``: memory-mapped, nothing read past the header; TIFF: the pages' metadata, as
    :func:`~ekflow.scenes.images.load_image` stacks them; netCDF: the loader itself (it also
    puts the axes in order).
    """
    suffix = path.suffix.lower()
    if suffix == ".npy":
        return tuple(int(n) for n in np.load(path, mmap_mode="r", allow_pickle=False).shape)
    if suffix in (".tif", ".tiff"):
        import tifffile

        with tifffile.TiffFile(path) as tif:
            series = tif.series
            first = tuple(int(n) for n in series[0].shape)
            return first if len(series) == 1 else (len(series), *first)
    return tuple(load_image(path).shape)


def voxel_particles(shape: Sequence[int], refine: int, walled: Sequence[bool], support_per_dx: float) -> int:
    """Upper bound on the particles :func:`ekflow.scenes.voxels.voxel_geometry` makes of an image of ``shape``.

    ``refine`` particles per voxel along every axis, and on each walled axis (``walled`` in
    particle-axis order x, y, z; ``shape`` in image order) the layers of the padding within the
    kernel reach of ``support_per_dx`` spacings: a padding particle k + 1/2 spacings behind the
    face is kept only when that is within the reach. Every solid particle of the image is
    counted, also those deeper than the reach, which the geometry leaves out: the bound is the
    closer the more porous the image.
    """
    layers = math.floor(support_per_dx + 0.5 + 1e-6)
    counts = [n * refine + (2 * layers if wall else 0) for n, wall in zip(shape, tuple(walled)[::-1])]
    return math.prod(counts)


def walled_axes(parameters: Mapping[str, Any], dim: int) -> tuple[bool, ...]:
    """Per particle axis (x, y, z): walled by ``sides`` walls, every axis but the flow axis."""
    flow_axis = dim - 1 - axis_index(parameters["flow_axis"], dim)
    return tuple(parameters["sides"] == "walls" and a != flow_axis for a in range(dim))


def porous_flow_parameters() -> tuple[Parameter, ...]:
    """The shared and electrokinetic parameters of the image scenes, both frames."""
    return (
        shared_parameters(
            omit=("nx",),
            Re=(1.0, 1e-4, 1e3),
            scheme="implicit1",
            frame=("eulerian", ("eulerian", "lagrangian")),
            t_end=(2.0, None, 1e4),
            steady_tol=(1e-4, 1e-12, 1.0),
        )
        + electrokinetic_parameters(zeta=-2.0, kappa=20.0, field=0.1)
        + porous_parameters()
        + LAGRANGIAN_PARAMETERS
        + steady_parameters(None, "steady eulerian, march lagrangian")
    )


def image_warmup(parameters: Mapping[str, Any], dim: int) -> tuple[str, dict[str, Any]]:
    """A tiny ``random_electrode`` run calling the compiled kernels of an image scene's run with ``parameters``.

    Which kernels a run calls follows from its dimension and its flow and electrokinetic
    parameters (frame, method, scheme, operators, kernel, sides, the charge model, a charged
    wall, a field), not from the image: those are kept, on the generated image of
    :data:`WARMUP_IMAGE` in ``dim`` dimensions, with two steps of the run's ``dt`` (else
    :data:`ekflow.scenes.scene.WARMUP_DT`) when marched and a steady solve to
    :data:`ekflow.scenes.scene.WARMUP_STEADY_RTOL` when steady.
    """
    flow = {parameter.name for parameter in porous_flow_parameters()}
    warm = {name: value for name, value in parameters.items() if name in flow and value is not None}
    warm.update(WARMUP_IMAGE, dim=dim)
    warm["dt"] = float(parameters.get("dt") or WARMUP_DT)
    warm["t_end"] = 2 * warm["dt"]
    if parameters.get("method") == "steady":
        warm["steady_rtol"] = WARMUP_STEADY_RTOL
    return "random_electrode", warm


def resolve_frame(parameters: dict, scene: str) -> dict:
    """``parameters`` with ``h_per_dx`` (:data:`SOLID_H_PER_DX`) and ``method`` derived from the frame where not given; a steady Lagrangian run is refused."""
    h_per_dx_from_frame(parameters, SOLID_H_PER_DX)
    return method_from_frame(parameters, scene)


class PorousImage(Scene):
    """Flow, double layer and conduction through a labelled voxel image."""

    name = "porous_image"
    description = "the user's electrode: flow, double layer and conduction through a labelled 2D or 3D voxel image"
    reference = "none in general (tests: slit, cylinder and sphere images against exact and published values)"
    error_diagnostic = None
    trend_diagnostics, trend_axis = TREND_DIAGNOSTICS, "porosity"
    parameters = porous_flow_parameters() + (
        Parameter("image", str, None, "path of the labelled image (.npy, .tif, .tiff, .nc)", none_means=f"the bundled example {EXAMPLE}"),
        Parameter("voxel_size", float, None, "side of a voxel (units L)", minimum=0.0, exclusive_minimum=True, none_means="1 / voxels along x"),
        Parameter(
            "image_sha256", str, None, "sha256 of the image file, checked when given; part of a campaign run's key",
            none_means="computed from the file",
        ),
    )

    def resolve(self, overrides):
        parameters = resolve_frame(super().resolve(overrides), self.name)
        path = image_path(parameters["image"])
        labels = load_image(path)
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        if parameters["image_sha256"] is not None and parameters["image_sha256"].lower() != digest:
            raise ParameterError(
                f"parameter 'image_sha256' = {parameters['image_sha256']!r} does not match the file {str(path)!r} "
                f"(sha256 {digest}); allowed: its sha256, or none"
            )
        # the digest joins the resolved parameters, so a campaign's key changes with the image's content
        parameters["image_sha256"] = digest
        walled = parameters["sides"] == "walls"
        image_axis = axis_index(parameters["flow_axis"], labels.ndim)
        check_percolation(labels == 0, parameters["flow_axis"], tuple(not walled or a == image_axis for a in range(labels.ndim)))
        return parameters

    def estimated_particles(self, parameters: Mapping[str, Any]) -> int | None:
        """``refine^dim`` particles per voxel of the image's shape (read from its header), plus the walls' padding within the reach."""
        shape = image_shape(image_path(parameters["image"]))
        support_per_dx = KERNELS[parameters["kernel"]].support * parameters["h_per_dx"]
        return voxel_particles(shape, parameters["refine"], walled_axes(parameters, len(shape)), support_per_dx)

    def estimated_dimension(self, parameters: Mapping[str, Any]) -> int:
        """The image's number of axes (from its header)."""
        return len(image_shape(image_path(parameters["image"])))

    def warmup_run(self, parameters: Mapping[str, Any]) -> tuple[str, dict[str, Any]]:
        """A generated image of the user's image's dimension (:func:`image_warmup`): the user's may be large."""
        return image_warmup(parameters, self.estimated_dimension(parameters))

    def run(self, parameters: dict, progress: Progress | None = None) -> SceneResult:
        path = image_path(parameters["image"])
        labels = load_image(path)
        if parameters["image_sha256"] is not None and hashlib.sha256(path.read_bytes()).hexdigest() != parameters["image_sha256"]:
            return SceneResult(fields={}, diagnostics={}, status="failed", reason=f"image {path} changed after its run was resolved")
        voxel_size = parameters["voxel_size"] or 1.0 / labels.shape[-1]
        return run_porous_medium(labels, voxel_size, parameters, progress)


register_scene(PorousImage())
