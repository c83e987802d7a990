"""``ekflow scenes [NAME]``, ``ekflow scene NAME``, ``ekflow plot RUN.nc``, ``ekflow export RUN.nc --vtk``."""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path
from typing import Any, Sequence

from ekflow.cli.common import EXIT_DIVERGED, EXIT_FAILED, EXIT_INTERRUPTED, UsageError, command_line, comma_list


def parse_settings(items: Sequence[str] | None) -> dict[str, str]:
    """``--set key=value`` options as a mapping; the scene validates the values."""
    settings: dict[str, str] = {}
    for item in items or ():
        key, equals, value = item.partition("=")
        key = key.strip()
        if not equals or not key:
            raise UsageError(f"--set: {item!r} is not key=value; give one parameter per --set, e.g. --set nx=50")
        if key in settings:
            raise UsageError(f"--set: parameter {key!r} is given twice; give each parameter once")
        settings[key] = value
    return settings


def _scene_output(text: str) -> Path:
    """``--out``, checked writable before the run: a probe file is made and removed there."""
    out = Path(os.path.expanduser(text))
    if out.suffix != ".nc" or out.is_dir():
        raise UsageError(f"--out: {text!r} is not allowed; it must be a file name ending in .nc")
    folder = out.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent  # the folders still to make are made by the write itself
    try:
        if not folder.is_dir():
            raise NotADirectoryError(20, "not a folder", str(folder))
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as error:
        raise UsageError(f"--out: cannot write in {folder}: {error.strerror or error}; allowed: a writable place") from None
    return out


def _compact(value: object) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def list_scenes(arguments: argparse.Namespace) -> int:
    """``ekflow scenes [NAME...]``: the scenes (or the ones named), references and parameters."""
    from ekflow.scenes import scene as framework  # importing the package registers the scenes

    names = arguments.names or framework.SCENES.names()
    scenes = [framework.SCENES[name] for name in names]  # an unknown name: one line, with a suggestion
    if not scenes:
        print("no scenes registered")
    for index, scene in enumerate(scenes):
        if index:
            print()
        print(f"{scene.name}: {scene.description}")
        print(f"  reference: {scene.reference}")
        for parameter in scene.parameters:
            units = f" [{parameter.units}]" if parameter.units != "1" else ""
            print(f"  {parameter.describe()}{units}; {parameter.description}")
    return 0


def scene_command(arguments: argparse.Namespace) -> int:
    """``ekflow scene NAME --set key=value ... [--out FILE.nc]``: one run, one netCDF file."""
    from ekflow.scenes import scene as framework  # importing the package registers the scenes
    from ekflow.scenes.progress import ProgressBar
    from ekflow.storage import write_netcdf_atomically

    scene = framework.SCENES[arguments.name]
    overrides = parse_settings(arguments.set)
    # Refuse bad input before anything runs or is written; run_scene resolves again, cheaply.
    scene.resolve(overrides)
    out = _scene_output(arguments.out or f"{scene.name}.nc")
    command = command_line(arguments)
    try:
        with ProgressBar(scene.name) as progress:
            dataset, result = framework.run_scene(scene.name, overrides, progress, command=command)
    except KeyboardInterrupt:
        print(f"ekflow: interrupted; nothing written to {out}", file=sys.stderr)
        return EXIT_INTERRUPTED
    try:
        write_netcdf_atomically(dataset, out)
    except OSError as error:
        print(f"ekflow: error: cannot write {out}: {error.strerror or error}", file=sys.stderr)
        return EXIT_FAILED
    where = f" at step {result.failed_step}" if result.failed_step is not None and result.status != "ok" else ""
    diagnostics = " ".join(f"{key}={_compact(value)}" for key, value in result.diagnostics.items())
    wall_time = float(dataset["wall_time"])
    print(f"{scene.name}: {result.status}{where} in {wall_time:.2f} s{'; ' + diagnostics if diagnostics else ''}; wrote {out}")
    if result.status in framework.RESULT_STATUSES:  # exit 0: a clogged discharge is a result
        if result.status != "ok":
            print(f"ekflow: scene {scene.name} {result.status}: {result.reason}", file=sys.stderr)
        return 0
    print(f"ekflow: scene {scene.name} {result.status}{where}: {result.reason or 'no reason given'}", file=sys.stderr)
    return EXIT_DIVERGED if result.status == "diverged" else EXIT_FAILED


def _open_run(text: str) -> Any:
    import xarray as xr

    path = Path(os.path.expanduser(text))
    if not path.is_file():
        raise UsageError(f"RUN: {text!r} is not a file; give a run file (ekflow scene ... --out RUN.nc, or OUTPUT/runs/KEY.nc)")
    try:
        return xr.load_dataset(path)
    except Exception as error:  # noqa: BLE001 - netCDF and HDF fail in many types
        raise UsageError(f"RUN: cannot read {text!r} as netCDF ({type(error).__name__}); give a run file") from None


def plot_command(arguments: argparse.Namespace) -> int:
    """``ekflow plot RUN.nc [--field psi,u] [--snapshot K] [--out F.png]``: particle maps."""
    from ekflow.visual import PlotError, plot_run

    dataset = _open_run(arguments.run)
    out = Path(arguments.out) if arguments.out else Path(arguments.run).with_suffix(".png")
    if out.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise UsageError(f"--out: {arguments.out!r} is not allowed; give a .png, .pdf or .svg file")
    try:
        written = plot_run(dataset, out, comma_list(arguments.field) if arguments.field else None, snapshot=arguments.snapshot, source=arguments.run)
    except PlotError as error:
        raise UsageError(str(error)) from None
    print(f"wrote {written}")
    return 0


def export_command(arguments: argparse.Namespace) -> int:
    """``ekflow export RUN.nc --vtk [--out F.vtu]``: the particles for ParaView."""
    from ekflow.visual import ExportError, export_vtk

    if not arguments.vtk:
        raise UsageError("export: give a format; allowed: --vtk (a .vtu of the particles for ParaView)")
    dataset = _open_run(arguments.run)
    out = Path(arguments.out) if arguments.out else Path(arguments.run).with_suffix(".vtu")
    if out.suffix != ".vtu":
        raise UsageError(f"--out: {arguments.out!r} is not allowed; give a .vtu file")
    try:
        written = export_vtk(dataset, out)
    except ExportError as error:
        raise UsageError(str(error)) from None
    more = f", {len(written) - 2} snapshot files and their series {written[-1].name}" if len(written) > 1 else ""
    print(f"wrote {written[0]}{more}")
    return 0


def add_parsers(commands: Any) -> None:
    """The ``scenes``, ``scene``, ``plot`` and ``export`` commands."""
    scenes = commands.add_parser("scenes", help="list the scenes (or those named), their references and parameters")
    scenes.add_argument("names", nargs="*", metavar="NAME", help="scenes to describe (default: all)")
    scenes.set_defaults(handler=list_scenes)
    scene = commands.add_parser("scene", help="run one scene and write its dataset")
    scene.add_argument("name", metavar="NAME", help="a scene listed by 'ekflow scenes'")
    scene.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="a parameter of the scene (repeatable); see 'ekflow scenes NAME'"
    )
    scene.add_argument("--out", metavar="FILE.nc", help="the run's netCDF file, written even when it fails (default: NAME.nc here)")
    scene.set_defaults(handler=scene_command)
    plot = commands.add_parser("plot", help="particle maps of a run's fields (PNG)")
    plot.add_argument("run", metavar="RUN.nc", help="a run file")
    plot.add_argument("--field", metavar="NAMES", help="comma-separated fields, e.g. speed,psi (default: speed and psi or p)")
    plot.add_argument("--snapshot", type=int, metavar="K", help="a saved snapshot (0 first, -1 last) instead of the final fields")
    plot.add_argument("--out", metavar="FILE.png", help="the figure (default: RUN.png beside the run file)")
    plot.set_defaults(handler=plot_command)
    export = commands.add_parser("export", help="a run's particles as VTK (.vtu) for ParaView")
    export.add_argument("run", metavar="RUN.nc", help="a run file")
    export.add_argument("--vtk", action="store_true", help="write VTK XML unstructured grid (.vtu); snapshots also as a .pvd series")
    export.add_argument("--out", metavar="FILE.vtu", help="the file (default: RUN.vtu beside the run file)")
    export.set_defaults(handler=export_command)
