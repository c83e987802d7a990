"""The porous_image scene: a user's labelled image against exact, published and finite-volume answers."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from ekflow.scenes import SCENES, ParameterError, run_scene
from ekflow.scenes.cylinder_lattice import reference_drag
from voxel_fv import formation_factor, stokes_permeability
from solver.electrostatics import slit_potential


def slit_image(rows: int = 12, columns: int = 8, wall: int = 2) -> np.ndarray:
    """A slit along x: ``wall`` solid rows at the bottom and the top (periodic: one wall between copies)."""
    labels = np.zeros((rows, columns), dtype=np.uint8)
    labels[:wall] = 1
    labels[-wall:] = 1
    return labels


def run_image(tmp_path, labels: np.ndarray, **overrides):
    path = tmp_path / "image.npy"
    np.save(path, labels)
    dataset, result = run_scene("porous_image", {"image": str(path), **overrides})
    assert result.status == "ok", result.reason
    return dataset, result.diagnostics


def test_slit_permeability_converges_at_second_order_to_poiseuille(tmp_path) -> None:
    """k = φ w²/12 for plane Poiseuille flow in a slit of width w and porosity φ."""
    labels = slit_image()
    width, porosity = 8 / 8, 8 / 12
    exact = porosity * width**2 / 12.0
    errors = []
    for refine in (2, 4):
        _, diagnostics = run_image(tmp_path, labels, zeta=0.0, E=0.0, refine=refine, steady_tol=1e-7, t_end=20.0)
        errors.append(abs(diagnostics["permeability"] / exact - 1.0))
        # conduction along a straight slit: sigma_eff / sigma = porosity, exactly
        assert diagnostics["formation_factor"] == pytest.approx(1.0 / porosity, rel=1e-9)
        assert diagnostics["porosity"] == pytest.approx(porosity) and diagnostics["n_isolated_pores"] == 0
    assert errors[0] < 0.01
    assert math.log2(errors[0] / errors[1]) == pytest.approx(2.0, abs=0.15)


def test_walled_sides_make_a_channel_of_the_whole_image(tmp_path) -> None:
    """sides=walls on an all-pore image: a slit of the image's full height (k = h²/12, porosity 1)."""
    labels = np.zeros((8, 8), dtype=np.uint8)
    _, diagnostics = run_image(tmp_path, labels, zeta=0.0, E=0.0, refine=4, sides="walls", steady_tol=1e-7, t_end=20.0)
    assert diagnostics["permeability"] == pytest.approx(1.0 / 12.0, rel=3e-3)
    assert diagnostics["formation_factor"] == pytest.approx(1.0, rel=1e-9)


def test_slit_electroosmosis_matches_the_nonlinear_slit_solution(tmp_path) -> None:
    """u(y) = U_HS (1 - ψ(y)/ζ), U_HS = -ζE, ψ the exact 1-D nonlinear PB potential (eof_channel's reference)."""
    zeta, kappa, field, half_width = 4.0, 10.0, 0.25, 0.5
    labels = slit_image()
    dataset, diagnostics = run_image(
        tmp_path, labels, zeta=zeta, kappa=kappa, E=field, body_force=0.0, refine=8, steady_tol=1e-7, t_end=20.0
    )
    fluid = dataset["kind"].values == 0
    across = dataset["y"].values[fluid] - 0.75  # the slit's centre line
    u = dataset["u"].values[fluid]
    slip = -zeta * field
    expected = slip * (1.0 - slit_potential(across, zeta, kappa, half_width) / zeta)
    y = np.linspace(-half_width, half_width, 40001)
    mean_expected = np.trapezoid(slip * (1.0 - slit_potential(y, zeta, kappa, half_width) / zeta), y) / (2 * half_width)
    assert u.mean() == pytest.approx(mean_expected, rel=0.01)
    assert np.sqrt(np.mean((u - expected) ** 2)) < 0.01 * abs(slip)
    # mobility: the superficial velocity (over the whole image) per unit field
    assert diagnostics["electroosmotic_mobility"] == pytest.approx(mean_expected * (8 / 12) / field, rel=0.01)
    assert diagnostics["flow_rate_body_force"] == 0.0


def test_two_slits_apart_each_keep_their_own_pressure(tmp_path) -> None:
    """Two channels that no stencil pair joins: two pressure regions, twice one channel's flux."""
    one = slit_image(rows=8, wall=1)
    two = np.vstack([one, one])
    _, single = run_image(tmp_path, one, zeta=0.0, E=0.0, refine=2)
    _, double = run_image(tmp_path, two, zeta=0.0, E=0.0, refine=2, voxel_size=1.0 / 8)
    assert double["n_pressure_regions"] == 2 and single["n_pressure_regions"] == 1
    # the same superficial velocity over twice the area
    assert double["flow_rate"] == pytest.approx(single["flow_rate"], rel=1e-6)


@pytest.mark.parametrize("dim", [2, 3])
def test_isolated_pores_run_and_are_reported(tmp_path, dim) -> None:
    """A closed pore beside a slit: counted, its own pressure region, and its electrolyte at rest under g."""
    n = 10 if dim == 2 else 8
    labels = np.ones((n,) * dim, dtype=np.uint8)
    labels[(slice(1, 4),) + (slice(None),) * (dim - 1)] = 0  # the slit, along x, open along the other axes
    cavity = (slice(6, 8),) * dim
    labels[cavity] = 0
    dataset, diagnostics = run_image(tmp_path, labels, zeta=0.0, E=0.0, refine=2)
    assert diagnostics["n_isolated_pores"] == 1 and diagnostics["n_pressure_regions"] == 2
    fluid = dataset["kind"].values == 0
    axes = ["x", "y", "z"][:dim]
    position = np.stack([dataset[a].values for a in axes], axis=1)
    in_cavity = fluid & np.all((position[:, ::-1] > 6 / n) & (position[:, ::-1] < 8 / n), axis=1)
    speed = np.sqrt(sum(dataset[c].values ** 2 for c in ["u", "v", "w"][:dim]))
    assert in_cavity.any()
    assert speed[in_cavity].max() < 1e-3 * speed[fluid].max()


def test_cylinder_image_permeability_converges_with_refine_to_the_staircase_and_reference(tmp_path) -> None:
    """A rasterised disc (c = 0.1): SPH permeability and formation factor at refine 1, 2 against the
    finite-volume solves of the same staircase (tests/reference/voxel_fv.py, refine 8), and the
    staircase against Sangani & Acrivos (1982) at the rasterised fraction."""
    n, fraction = 32, 0.1
    centres = (np.arange(n) + 0.5) / n
    x, y = np.meshgrid(centres, centres, indexing="xy")
    labels = ((x - 0.5) ** 2 + (y - 0.5) ** 2 < fraction / math.pi).astype(np.uint8)
    staircase = stokes_permeability(labels, refine=8)["permeability"]
    conduction = formation_factor(labels, refine=8)["formation_factor"]
    errors, conduction_errors = [], []
    for refine in (1, 2):
        _, diagnostics = run_image(tmp_path, labels, zeta=0.0, E=0.0, refine=refine)
        errors.append(abs(diagnostics["permeability"] / staircase - 1.0))
        conduction_errors.append(abs(diagnostics["formation_factor"] / conduction - 1.0))
    assert errors[1] < 0.6 * errors[0] and errors[1] < 0.03
    assert conduction_errors[1] < 0.7 * conduction_errors[0] and conduction_errors[1] < 0.015  # measured 2.5 % -> 1.1 %
    rasterised = 1.0 - float((labels == 0).mean())
    # the staircase of a 32-voxel disc is 6 % draggier than the smooth disc (its rasterisation error)
    assert 1.0 / staircase == pytest.approx(reference_drag(rasterised), rel=0.08)


@pytest.mark.parametrize(
    "name, make",
    [
        ("missing.npy", lambda p: None),
        ("garbage.tif", lambda p: p.write_bytes(b"not a tiff at all")),
        ("four_d.npy", lambda p: np.save(p, np.zeros((3, 3, 3, 3), dtype=np.uint8))),
        ("no_pore.npy", lambda p: np.save(p, np.ones((6, 6), dtype=np.uint8))),
        ("float.npy", lambda p: np.save(p, np.zeros((6, 6), dtype=np.float64))),
        ("image.png", lambda p: p.write_bytes(b"png")),
    ],
    ids=["missing", "unreadable-tiff", "4d", "no-pore", "float", "unknown-suffix"],
)
def test_bad_images_are_refused_in_one_line_before_anything_runs(tmp_path, name, make) -> None:
    path = tmp_path / name
    make(path)
    with pytest.raises(ParameterError, match="^image: ") as error:
        SCENES["porous_image"].resolve({"image": str(path)})
    assert "\n" not in str(error.value)


def test_an_image_without_a_path_along_the_flow_axis_is_refused_naming_the_axis(tmp_path) -> None:
    labels = np.zeros((8, 8), dtype=np.uint8)
    labels[:, 3] = 1  # a solid column across y: no path along x
    path = tmp_path / "blocked.npy"
    np.save(path, labels)
    with pytest.raises(ParameterError, match="x axis"):
        SCENES["porous_image"].resolve({"image": str(path)})
    assert SCENES["porous_image"].resolve({"image": str(path), "flow_axis": "y"})["flow_axis"] == "y"


def test_the_command_line_refuses_a_bad_image_with_exit_2_and_writes_nothing(tmp_path) -> None:
    out = tmp_path / "run.nc"
    missing = tmp_path / "nowhere.npy"
    completed = subprocess.run(
        [sys.executable, "-m", "ekflow.cli", "scene", "porous_image", "--set", f"image={missing}", "--out", str(out)],
        capture_output=True, text=True,
    )
    assert completed.returncode == 2
    assert completed.stderr.count("\n") == 1 and "image" in completed.stderr
    assert not out.exists() and not list(tmp_path.iterdir())


def test_the_image_digest_joins_the_parameters_and_is_checked(tmp_path) -> None:
    path = tmp_path / "slit.npy"
    np.save(path, slit_image())
    resolved = SCENES["porous_image"].resolve({"image": str(path)})
    assert len(resolved["image_sha256"]) == 64
    assert SCENES["porous_image"].resolve({"image": str(path), "image_sha256": resolved["image_sha256"]}) == resolved
    np.save(path, slit_image(wall=3))
    with pytest.raises(ParameterError, match="image_sha256"):
        SCENES["porous_image"].resolve({"image": str(path), "image_sha256": resolved["image_sha256"]})
    assert SCENES["porous_image"].resolve({"image": str(path)})["image_sha256"] != resolved["image_sha256"]


def test_a_3d_slit_image_carries_the_nonlinear_electroosmotic_flow(tmp_path) -> None:
    """The slit of the 2D test extruded along z (3D walls, mirrors, Poisson-Boltzmann and the field's
    force): the mean velocity of U_HS (1 - ψ/ζ) within 1 % at refine 4 (measured 0.4 %, as in 2D)."""
    zeta, kappa, field, half_width = 4.0, 10.0, 0.25, 0.5
    labels = np.repeat(slit_image()[None, :, :], 2, axis=0)  # (z, y, x)
    dataset, diagnostics = run_image(tmp_path, labels, zeta=zeta, kappa=kappa, E=field, body_force=0.0, refine=4)
    fluid = dataset["kind"].values == 0
    y = np.linspace(-half_width, half_width, 40001)
    slip = -zeta * field
    mean_expected = np.trapezoid(slip * (1.0 - slit_potential(y, zeta, kappa, half_width) / zeta), y) / (2 * half_width)
    assert dataset["u"].values[fluid].mean() == pytest.approx(mean_expected, rel=0.01)
    assert np.abs(dataset["w"].values[fluid]).max() < 1e-6 * abs(slip)
    assert diagnostics["newton_converged"] == 1


# --- the Lagrangian frame ---------------------------------------------------------------------


def test_the_lagrangian_frame_defaults_and_a_steady_lagrangian_run_is_refused(tmp_path) -> None:
    path = tmp_path / "image.npy"
    np.save(path, slit_image())
    scene = SCENES["porous_image"]
    lagrangian = scene.resolve({"image": str(path), "frame": "lagrangian"})
    assert (lagrangian["h_per_dx"], lagrangian["method"]) == (1.6, "march")
    assert scene.resolve({"image": str(path)})["method"] == "steady"
    with pytest.raises(ParameterError, match="method march"):
        scene.resolve({"image": str(path), "frame": "lagrangian", "method": "steady"})


def test_moving_particles_leave_an_isolated_pore_at_rest_and_keep_off_the_solid(tmp_path) -> None:
    """The closed pore of the Eulerian test: its particles sit while the slit's flow along x develops."""
    labels = np.ones((10, 10), dtype=np.uint8)
    labels[1:4] = 0
    labels[6:8, 6:8] = 0
    dataset, diagnostics = run_image(tmp_path, labels, zeta=0.0, E=0.0, refine=2, frame="lagrangian", t_end=1.0)
    assert diagnostics["n_isolated_pores"] == 1 and diagnostics["n_pressure_regions"] == 2
    fluid = dataset["kind"].values == 0
    position = np.stack([dataset["x"].values, dataset["y"].values], axis=1)
    in_cavity = fluid & np.all((position > 0.6) & (position < 0.8), axis=1)
    speed = np.hypot(dataset["u"].values, dataset["v"].values)
    assert in_cavity.sum() == 16
    # measured: 1.4e-3 of the slit's largest speed at t 1 (still decaying), 0.0015 spacings off the lattice
    assert speed[in_cavity].max() < 3e-3 * speed[fluid].max()
    lattice = (np.floor(position[in_cavity] / 0.05) + 0.5) * 0.05
    assert np.abs(position[in_cavity] - lattice).max() < 0.01 * 0.05
    assert diagnostics["min_wall_distance"] >= 0.5 / 20 * (1.0 - 1e-9)
