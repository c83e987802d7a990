"""Every scene's particle estimate (:meth:`Scene.estimated_particles`) against the particles its run holds.

The estimate is what :mod:`ekflow.campaigns.bounds` checks a run's memory with, before the run
starts: it must not be below the run's particles (an under-estimate lets a run through that
does not fit), nor far above them (an over-estimate refuses runs that would). Each registered
scene is run once at small, fast parameters, its dataset's particles (fluid and boundary:
every particle the run built) counted against the estimate; a second, larger set of
parameters checks that the estimate grows as the particle count does.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ekflow.cli import main
from ekflow.scenes import SCENES, run_scene

#: Small, fast overrides of every registered scene (a few seconds each on a loaded machine).
SMALL: dict[str, dict[str, Any]] = {
    "taylor_green": {"nx": 8, "t_end": 0.01},
    "poiseuille": {"nx": 16, "t_end": 0.0005},
    "lid_driven_cavity": {"nx": 16, "t_end": 0.1},
    "cylinder_lattice": {"nx": 16, "t_end": 0.1, "method": "march"},
    "gouy_chapman": {"nx": 16},
    "eof_channel": {"nx": 8, "t_end": 4.0},
    "ek_corners": {"nx": 16, "t_end": 0.01, "method": "march"},
    "li_air_pore": {"nx": 16, "t_end": 0.01, "method": "march"},
    "sphere_lattice": {"nx": 12, "t_end": 0.1, "method": "march"},
    "porous_image": {"refine": 1, "t_end": 0.1, "method": "march"},
    "random_electrode": {"size": 16, "grain_radius": 0.15, "t_end": 0.1, "method": "march"},
    "slit_dispersion": {"nx": 8, "diffusion_times": 0.05, "measure_from": 0.0},
    "li_air_discharge": {"size": 16, "grain_radius": 0.1, "zeta": 0.0, "t_end": 1.0, "output_every": 1.0, "dt": 0.5},
}

#: Per scene: overrides on top of SMALL that scale the particle count, and by how much: nx
#: (size) doubled gives 2^dim, or 2 where nx counts the particles across a strip of fixed
#: length; refine doubled in 2D gives 4.
LARGER: dict[str, tuple[dict[str, Any], float]] = {
    "taylor_green": ({"nx": 16}, 4.0),
    "poiseuille": ({"nx": 32}, 2.0),
    "lid_driven_cavity": ({"nx": 32}, 4.0),
    "cylinder_lattice": ({"nx": 32}, 4.0),
    "gouy_chapman": ({"nx": 32}, 2.0),
    "eof_channel": ({"nx": 16}, 2.0),
    "ek_corners": ({"nx": 32}, 4.0),
    "li_air_pore": ({"nx": 32}, 4.0),
    "sphere_lattice": ({"nx": 24}, 8.0),
    "porous_image": ({"refine": 2}, 4.0),
    "random_electrode": ({"size": 32}, 4.0),
    "slit_dispersion": ({"nx": 16}, 4.0),
    "li_air_discharge": ({"size": 32}, 4.0),
}

#: The largest estimate allowed, as a multiple of the run's particles.
TOLERANCE = 1.5
#: Diagnostics that count a run's fluid particles, and its boundary (wall, solid) ones.
FLUID_COUNTS = ("n_fluid", "n_electrolyte", "n_particles")
BOUNDARY_COUNTS = ("n_solid", "n_wall", "n_boundary")


def periodic_copy_particles(parameters: dict[str, Any]) -> int:
    """Particles of li_air_discharge's periodic copy of its image (the permeability's), built as its run builds them."""
    from ekflow.scenes.random_electrode import electrode_image
    from ekflow.scenes.voxels import voxel_geometry
    from solver.kernels import KERNELS

    assert parameters["image"] is None, "the table's li_air_discharge run uses a generated electrode"
    labels = electrode_image(parameters["dim"], parameters["size"], parameters["porosity"], parameters["grain_radius"], parameters["seed"])
    voxel_size = 1.0 / labels.shape[-1]
    spacing = voxel_size / parameters["refine"]
    reach = KERNELS[parameters["kernel"]].support * parameters["h_per_dx"] * spacing + 1e-9 * spacing
    return int(voxel_geometry(labels, parameters["refine"], voxel_size, (False,) * labels.ndim, reach).points.shape[0])


def test_the_tables_name_every_registered_scene() -> None:
    assert sorted(SMALL) == sorted(SCENES.names()) == sorted(LARGER)


@pytest.mark.parametrize("name", SCENES.names())
def test_the_estimate_bounds_the_particles_of_a_run_from_above_closely(name: str) -> None:
    assert name in SMALL, f"scene {name!r} has no small parameters here: add them to SMALL and LARGER"
    scene = SCENES[name]
    parameters = scene.resolve(SMALL[name])
    estimate = scene.estimated_particles(parameters)
    assert isinstance(estimate, int) and estimate > 0, f"{name}: estimate {estimate!r}"
    dataset, result = run_scene(name, SMALL[name])
    assert result.status in ("ok", "clogged"), f"{name}: {result.status} {result.reason}"
    # the dataset holds every particle of the run: its fluid and boundary counts are the run's own
    held = dataset.sizes["particle"]
    kind = dataset["kind"].values
    assert kind.shape == (held,)
    fluid = [result.diagnostics[key] for key in FLUID_COUNTS if key in result.diagnostics]
    boundary = [result.diagnostics[key] for key in BOUNDARY_COUNTS if key in result.diagnostics]
    assert fluid, f"{name}: no fluid count among the diagnostics"
    assert fluid[0] == int(np.count_nonzero(kind == 0)), (name, fluid, np.bincount(kind))
    if boundary:
        assert boundary[0] == int(np.count_nonzero(kind != 0)), (name, boundary, np.bincount(kind))
    actual = held
    if name == "li_air_discharge":
        actual += periodic_copy_particles(parameters)  # held for the whole run beside the cell's
    ratio = estimate / actual
    assert 1.0 <= ratio <= TOLERANCE, f"{name}: estimate {estimate} for {actual} particles (ratio {ratio:.3f})"


@pytest.mark.parametrize("name", SCENES.names())
def test_the_estimate_grows_with_the_resolution(name: str) -> None:
    assert name in LARGER, f"scene {name!r} has no larger parameters here: add them to LARGER"
    scene = SCENES[name]
    larger, factor = LARGER[name]
    small = scene.estimated_particles(scene.resolve(SMALL[name]))
    large = scene.estimated_particles(scene.resolve({**SMALL[name], **larger}))
    # walls of a fixed number of layers grow more slowly than the interior; solids buried
    # deeper than the kernel reach are left out of a finer lattice a little more
    assert 0.7 * factor <= large / small <= 1.05 * factor, f"{name}: {small} -> {large} ({large / small:.3f}, expected about {factor:g})"


def test_the_walls_padding_is_counted_for_image_scenes() -> None:
    scene = SCENES["random_electrode"]
    periodic = scene.estimated_particles(scene.resolve({"size": 16, "grain_radius": 0.15}))
    walled = scene.estimated_particles(scene.resolve({"size": 16, "grain_radius": 0.15, "sides": "walls"}))
    # refine 2: 32 particles along x, 32 + 2 x 2 padding layers within the reach (2 dx) along y
    assert (periodic, walled) == (32 * 32, 32 * 36)


def test_an_image_estimate_reads_the_shape_of_the_given_file(tmp_path: Path) -> None:
    import tifffile

    from ekflow.scenes.images import load_image
    from ekflow.scenes.porous_image import image_shape

    labels = np.zeros((6, 10, 12), dtype=np.uint8)
    labels[:, :2] = 1
    path = tmp_path / "block.npy"
    np.save(path, labels)
    stack, pages = tmp_path / "stack.tif", tmp_path / "pages.tif"
    tifffile.imwrite(stack, labels)
    with tifffile.TiffWriter(pages) as writer:
        for page in labels:
            writer.write(page)
    for file in (path, stack, pages):
        assert image_shape(file) == load_image(file).shape == (6, 10, 12), file
    scene = SCENES["porous_image"]
    assert scene.estimated_particles(scene.resolve({"image": str(path), "refine": 2})) == 12 * 20 * 24
    discharge = SCENES["li_air_discharge"]
    # the cell padded along x (2 layers within the reach at each end, refine 1), and its periodic copy
    assert discharge.estimated_particles(discharge.resolve({"image": str(path)})) == (12 + 4) * 10 * 6 + 12 * 10 * 6


@pytest.mark.parametrize(
    ("scene", "parameters", "sweep", "expected"),
    [
        ("random_electrode", "{dim: 3, refine: 8}", "size: [16, 256]", "run 1 (size=256) needs about 8.59e+09 particles"),
        ("sphere_lattice", "{method: march}", "nx: [16, 256]", "run 1 (nx=256) needs about 1.49e+07 particles"),
    ],
)
def test_a_run_of_another_scene_too_large_for_a_worker_is_refused_with_its_estimate(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch, scene: str, parameters: str, sweep: str, expected: str
) -> None:
    import ekflow.campaigns.bounds as bounds

    monkeypatch.setattr(bounds, "machine_memory", lambda: 8.0 * (1 << 30))
    path = tmp_path / "big.yaml"
    path.write_text(
        f"name: big\nscene: {scene}\nparameters: {parameters}\nsweep: {{grid: {{{sweep}}}}}\n"
        f"cluster: {{workers: 1}}\noutput: {tmp_path / 'big'}\n"
    )
    for command in ("validate", "run"):
        assert main([command, str(path)]) == 2
        error = capsys.readouterr().err
        assert error.count("\n") == 1 and expected in error, error
        assert "GiB of memory, more than a worker has (8.0 GiB" in error
    assert not (tmp_path / "big").exists()


def test_the_small_run_of_the_same_campaign_passes_the_check(tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch) -> None:
    import ekflow.campaigns.bounds as bounds

    monkeypatch.setattr(bounds, "machine_memory", lambda: 8.0 * (1 << 30))
    path = tmp_path / "small.yaml"
    path.write_text(
        "name: small\nscene: random_electrode\nparameters: {dim: 3, refine: 1}\nsweep: {grid: {size: [16, 24]}}\n"
        f"cluster: {{workers: 1}}\noutput: {tmp_path / 'small'}\n"
    )
    assert main(["validate", str(path)]) == 0, capsys.readouterr().err


def test_the_memory_estimate_takes_the_dimension_and_frame_from_the_scene() -> None:
    """sphere_lattice (3D without a ``dim``) and gouy_chapman (fixed particles without a ``frame``) are costed as such."""
    from ekflow.campaigns.bounds import BASE_BYTES, BYTES_PER_PARTICLE, estimated_memory

    for name, per_particle in (("sphere_lattice", BYTES_PER_PARTICLE[("eulerian", 3)]), ("gouy_chapman", BYTES_PER_PARTICLE[("eulerian", 2)])):
        scene = SCENES[name]
        parameters = scene.resolve({})
        particles, memory = estimated_memory(scene, parameters)
        assert memory == BASE_BYTES + particles * per_particle
